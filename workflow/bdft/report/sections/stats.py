"""Sections between-subject variability (IV.A.3, Table 4, App. C) and hypotheses H1-H3."""

from __future__ import annotations

import pandas as pd

from ..blocks import (
    Section,
    details,
    h3,
    long_table,
    note,
    prose,
    readable_variables,
    table_block,
)
from ..context import ReportContext
from ..format import (
    NOT_TRANSCRIBED,
    PAPER_LABEL,
    SKIPPED_NO_EVALUATION,
    VARIABLE_LABELS,
    _as_bool,
    _fmt,
)
from ..paper import paper_r, table4_compare, thesis_verdicts
from ..scorecard import OUTCOME_STYLE, judge_verdict, scorecard_of, worst
from ..summaries import condition_order, table4_r
from .common import _skipped, assemble, make_section, paper_section_details


def between_subject_verdict(ctx: ReportContext, table4: pd.DataFrame, alpha: float
                            ) -> tuple[str, str]:
    """Table 4 verdict: r of BDFT share ~ G beside the thesis' r, then significance (Holm and
    uncorrected, since the thesis applied no correction)."""
    conds = condition_order(table4["condition"].astype(str), ctx.config)
    row = next((r for r in scorecard_of(ctx) if r["id"] == "table4_share_G"), None)
    outcome = row["outcome"] if row else "n/a"
    rs = ", ".join(f"{_fmt(table4_r(table4, 'bdft_identification_pct', 'G', c), '', 2)} {c}"
                   for c in conds)
    thesis_r = paper_r(ctx.paper.get("table4_correlations"), "fd_variance_share", "G")
    text = f"BDFT share ~ G: r = {rs}"
    if ctx.replication:  # a study report compares with no thesis value
        text += f" (thesis Table 4: r = {thesis_r}; reproduced: {outcome})"
    n = int(table4["r"].notna().sum())
    if "significant_holm" in table4.columns:
        sig = table4[_as_bool(table4["significant_holm"])]
        names = [f"{VARIABLE_LABELS.get(r.x, r.x)} ~ {VARIABLE_LABELS.get(r.y, r.y)} "
                 f"{r.condition} (r = {r.r:.2f})" for r in sig.itertuples()]
        text += (f"; {len(sig)} of {n} Table 4 correlations significant after Holm "
                 f"(α = {alpha:g})" + (": " + "; ".join(names) if names else ""))
    if "p_value" in table4.columns:
        raw = int((table4["p_value"] < alpha).sum())
        text += prose("stats", "uncorrected", raw=raw, n=n, alpha=f"{alpha:g}")
    return text, OUTCOME_STYLE[outcome] if ctx.replication else ""


def section_between_subject(ctx: ReportContext) -> Section:
    """Table 4 correlations with the thesis' r; session change (App. C)."""
    parts: list[dict] = []
    corr = ctx.table("stats/correlations")
    verdict, kind = "stats/correlations.tsv not available", "bad"
    alpha = float(ctx.config.get("stats", {}).get("alpha", 0.05))
    if corr is not None and not corr.empty:
        table4 = corr[corr["analysis"] == "table4"] if "analysis" in corr.columns else corr
        others = corr[corr["analysis"] != "table4"] if "analysis" in corr.columns else None
        table4 = table4_compare(table4, ctx.paper.get("table4_correlations"))
        cols = ["condition", "x", "y", "n", "r", "ci_low", "ci_high", "boot_ci_low",
                "boot_ci_high", "p_value", "p_holm", "thesis r (Table 4)", "reason"]
        cols = [c for c in cols if c in table4.columns
                and not (c == "reason" and table4[c].isna().all())]
        shown = readable_variables(table4[cols])
        key = table4["x"].astype(str).eq("bdft_identification_pct").to_numpy()
        table_args = dict(paper_columns=["thesis r (Table 4)"], max_rows=120,
                          headers={"x": "row variable", "y": "column variable",
                                   "ci_low": "r CI low", "ci_high": "r CI high",
                                   "boot_ci_low": "r bootstrap CI low",
                                   "boot_ci_high": "r bootstrap CI high"},
                          decimals={"ci_low": 2, "ci_high": 2, "boot_ci_low": 2,
                                    "boot_ci_high": 2})
        parts.append(h3("Pearson correlations (Table 4), identification session: "
                        "BDFT share vs the SA parameters"))
        parts.append(table_block(
            shown[key], **table_args,
            caption=prose("stats", "table4_caption", n=len(table4), paper_label=PAPER_LABEL)))
        if (~key).any():
            parts.append(details(f"The other Table 4 correlations: anthropometrics vs BDFT share "
                                 f"and parameters ({int((~key).sum())} rows)",
                                 table_block(shown[~key], **table_args)))
        if others is not None and not others.empty:
            oc = [c for c in ("analysis", "session", "condition", "x", "y", "n", "r", "ci_low",
                              "ci_high", "p_value", "p_holm", "reason") if c in others.columns]
            parts.append(long_table(
                "Evaluation-day BDFT and change between sessions (App. C)",
                readable_variables(others[oc]), decimals={"ci_low": 2, "ci_high": 2},
                headers={"x": "x", "y": "y", "ci_low": "r CI low", "ci_high": "r CI high"}))
        computed = table4["r"].notna().sum() if "r" in table4.columns else 0
        if computed == 0:
            reason = (str(table4["reason"].dropna().iloc[0]) if "reason" in table4.columns
                      and table4["reason"].notna().any() else "no data")
            verdict, kind = f"Table 4 correlations not computed ({reason})", "skip"
        else:
            verdict, kind = between_subject_verdict(ctx, table4, alpha)
    change = ctx.table("stats/session_change")
    if change is not None:
        if ctx.has_evaluation:
            parts.append(long_table("Change of BDFT between sessions (Fig. 15, C-7, C-8)",
                                    change, max_rows=400))
        else:
            parts.append(note(f"Session change: {SKIPPED_NO_EVALUATION}."))
    parts.append(paper_section_details(ctx, "between-subject"))
    return make_section("between-subject", assemble(verdict, kind, parts, ctx.figures.get("between-subject", []), section="between-subject"))


def decision_rule_blocks(ctx: ReportContext) -> list[dict]:
    """The operating characteristics of the H1-H3 rules (stats/decision_rules.tsv, one row per
    hypothesis and scenario, a column per outcome [%]) and the verdicts with each margin
    (stats/margin_sensitivity.tsv, a column per margin)."""
    parts: list[dict] = []
    rules = ctx.table("stats/decision_rules")
    if rules is not None and not rules.empty:
        wide = rules.assign(share=100 * rules["share"].astype(float)).pivot_table(
            index=["hypothesis", "scenario", "n_cohorts"], columns="outcome", values="share",
            aggfunc="first", sort=False).reset_index()
        wide.columns.name = None
        # the headline shows the same table: here it is one click away
        parts.append(details("Operating characteristics of the decision rules "
                             "(stats/decision_rules.tsv; also in the headline)",
                             table_block(wide, caption=prose("stats", "decision_rules_caption"),
                                         decimals={c: 1 for c in wide.columns
                                                   if c not in ("hypothesis", "scenario",
                                                                "n_cohorts")})))
    sens = ctx.table("stats/margin_sensitivity")
    if sens is not None and not sens.empty:
        wide = sens.assign(margin=[f"δ = {float(m):g} pp" for m in sens["margin_pp"]]).pivot(
            index=["hypothesis", "condition", "model"], columns="margin",
            values="verdict").reset_index()
        wide.columns.name = None
        parts.append(details("Verdicts with the margin δ = "
                             + " / ".join(f"{float(m):g}" for m in
                                          sorted(set(sens["margin_pp"]))) + " pp "
                             "(stats/margin_sensitivity.tsv)", table_block(wide)))
    return parts


def section_hypotheses(ctx: ReportContext) -> Section:
    """H1-H3: estimate, CI, p, verdict beside the thesis' verdicts."""
    skipped = _skipped(ctx, "hypotheses")
    if skipped:
        return skipped
    parts: list[dict] = []
    hyp = ctx.table("stats/hypotheses")
    verdict, kind = "stats/hypotheses.tsv not available", "bad"
    if hyp is not None and not hyp.empty:
        hyp = hyp.copy()
        # a study report sets its decisions beside no thesis verdict
        thesis = (thesis_verdicts(ctx.paper.get("hypotheses_verdicts")) if ctx.replication
                  else {})
        if ctx.replication:
            hyp["thesis verdict"] = [thesis.get(str(h), NOT_TRANSCRIBED) if str(c) == "both"
                                     else "" for h, c in zip(hyp["hypothesis"],
                                                             hyp["condition"], strict=True)]
        first = ["hypothesis", "condition", "model", "estimand", "estimate", "ci_low", "ci_high",
                 "p_value", "p_adjusted", "p_reject_adjusted", "n", "verdict", "thesis verdict"]
        cols = [c for c in first if c in hyp.columns]
        # the thesis' hypotheses in view; the sensitivity variants ("H3 (SD pooled)") below
        variant = hyp["hypothesis"].astype(str).str.contains(" (", regex=False)
        parts.append(h3("Tests (stats/hypotheses.tsv)"))
        parts.append(table_block(hyp.loc[~variant, cols], paper_columns=["thesis verdict"],
                                caption=prose("stats", "hypotheses_caption",
                                              paper_label=PAPER_LABEL if ctx.replication
                                              else "")))
        if variant.any():
            parts.append(details(f"Sensitivity variants of the tests ({int(variant.sum())} rows)",
                                 table_block(hyp.loc[variant, cols],
                                             paper_columns=["thesis verdict"])))
        detail = [c for c in ("hypothesis", "condition", "model", "test", "alternative",
                              "statistic", "shapiro_p", "assumptions", "detail") if c in hyp.columns]
        if len(detail) > 3:
            parts.append(details("Tests, assumption checks and details", table_block(hyp[detail])))
        overall = hyp[hyp["condition"].astype(str) == "both"] if "condition" in hyp else hyp
        if overall.empty:
            overall = hyp
        summary = (overall.groupby("hypothesis")["verdict"]
                   .apply(lambda v: "/".join(sorted(set(map(str, v))))))
        if ctx.replication:
            verdict = "; ".join(f"{h} {v} (thesis: {thesis.get(str(h), NOT_TRANSCRIBED)})"
                                for h, v in summary.items())
            kind = OUTCOME_STYLE[worst(judge_verdict(str(v), thesis.get(str(h)))
                                       for h, v in summary.items())]
        else:
            verdict, kind = "; ".join(f"{h} {v}" for h, v in summary.items()), ""
    parts.extend(decision_rule_blocks(ctx))
    mixed = ctx.table("stats/mixed_model")
    if mixed is not None:
        parts.extend([h3("Linear mixed model for H2 (stats/mixed_model.tsv)"), table_block(mixed)])
    parts.append(paper_section_details(ctx, "hypotheses"))
    return make_section("hypotheses", assemble(verdict, kind, parts, ctx.figures.get("hypotheses", []), section="hypotheses", optional=True))
