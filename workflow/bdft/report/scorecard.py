"""The scorecard's scientific verdicts: does this cohort reproduce each headline claim of the
thesis? (pure; rule ``scorecard`` writes them to ``report/scorecard.tsv``)."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import pandas as pd

from .context import ReportContext
from .format import NOT_TRANSCRIBED, SKIPPED_NO_EVALUATION, _fmt, _missing, _per, fmt_paper
from .paper import first_row, paper_long, paper_value, thesis_verdicts
from .summaries import gain_optimum, pursuit_medians, step_medians, table4_r, vaf_medians

#: Relative tolerances of :func:`judge`: "yes" within the first, "partly" within the second.
TOLERANCE = (0.10, 0.25)


#: |r - r_thesis| for "yes" and (same sign) "partly" (:func:`judge_r`).
R_TOLERANCE = (0.15, 0.30)


OUTCOMES = ("yes", "partly", "no", "n/a")


#: Scorecard outcome -> verdict box style.
OUTCOME_STYLE = {"yes": "ok", "partly": "partly", "no": "bad", "n/a": "skip"}


SCORECARD_RULE = (
    "Reproduced? yes: within 10 % of a value the thesis gives as “=” or “≈”, beyond a “>” or "
    "“<” bound, or inside a range; partly: within 25 % of the value, or within 10 % of the bound "
    "or of the range's nearer end; no: otherwise. A claim over several conditions or models "
    "takes its worst outcome. Hypotheses: yes if the verdict is the thesis' verdict, partly if "
    "one of the two is “partially accepted”, no otherwise. Correlations: yes if |r − r_thesis| "
    "≤ 0.15, partly if r has the thesis' sign and |r − r_thesis| ≤ 0.30. Table 3: yes if every "
    "relative spread is within 25 % of the thesis' value, partly if at least half are."
)


def judge(value: float, row: pd.Series | None, tolerance: tuple[float, float] = TOLERANCE
          ) -> str:
    """Whether a cohort value reproduces a ``reported_values.tsv`` row (:data:`SCORECARD_RULE`).

    Returns "yes", "partly", "no", or "n/a" (no value or no thesis value).
    """
    if row is None or value is None or not np.isfinite(value):
        return "n/a"
    yes, partly = tolerance
    relation = str(row.get("relation", "=")).strip()
    if relation == "range" or _missing(row.get("value")):
        lo, hi = row.get("value_low"), row.get("value_high")
        if _missing(lo) or _missing(hi):
            return "n/a"
        lo, hi = float(lo), float(hi)
        if lo <= value <= hi:
            return "yes"
        bound = lo if value < lo else hi
        return "partly" if abs(value - bound) <= yes * abs(bound) else "no"
    v = float(row["value"])
    if relation in (">", "≥", "<", "≤"):
        beyond = value > v if relation in (">", "≥") else value < v
        if beyond or value == v:
            return "yes"
        return "partly" if abs(value - v) <= yes * abs(v) else "no"
    d = abs(value - v)
    scale = abs(v) if v else 1.0
    return "yes" if d <= yes * scale else "partly" if d <= partly * scale else "no"


def judge_r(r: float, r_thesis: float, tolerance: tuple[float, float] = R_TOLERANCE) -> str:
    """A correlation against the thesis' r: yes, partly (same sign), no; n/a if missing."""
    if r is None or r_thesis is None or not (np.isfinite(r) and np.isfinite(r_thesis)):
        return "n/a"
    d = abs(r - r_thesis)
    if d <= tolerance[0]:
        return "yes"
    return "partly" if d <= tolerance[1] and np.sign(r) == np.sign(r_thesis) else "no"


def judge_verdict(verdict: str, thesis: str | None) -> str:
    """A hypothesis verdict against the thesis' (:data:`SCORECARD_RULE`)."""
    if not verdict or not thesis:
        return "n/a"
    if verdict == thesis:
        return "yes"
    return "partly" if "partially" in verdict + thesis else "no"


def worst(outcomes: Iterable[str]) -> str:
    """The worst of several outcomes ("n/a" only if all are)."""
    known = [o for o in outcomes if o != "n/a"]
    return max(known, key=OUTCOMES.index) if known else "n/a"


def scorecard_rows(ctx: ReportContext) -> list[dict]:
    """One row per headline claim of the thesis: claim, thesis value, this cohort's value,
    reproduced (yes / partly / no / n/a by :data:`SCORECARD_RULE`), section anchor, note."""
    reported = ctx.paper.get("reported_values")
    conds = list(ctx.config.get("conditions", {}) or ["HOR", "VER"])
    rows: list[dict] = []

    def add(claim, source, thesis, cohort, outcome, section, note=""):
        rows.append({"claim": claim, "source": source, "thesis": thesis, "cohort": cohort,
                     "outcome": outcome, "section": section, "note": note})

    # H1-H3
    hyp = ctx.table("stats/hypotheses")
    thesis_v = thesis_verdicts(ctx.paper.get("hypotheses_verdicts"))
    statements = {"H1": "pursuit cancellation up to 88 %",
                  "H2": "individual (SA) models cancel better than OSFA",
                  "H3": "cancellation ineffective in the step task"}
    for h, text in statements.items():
        v = ""
        if ctx.has_evaluation and hyp is not None and {"hypothesis", "verdict"} <= set(hyp):
            sel = hyp[hyp["hypothesis"].astype(str) == h]
            if "condition" in sel.columns and (sel["condition"].astype(str) == "both").any():
                sel = sel[sel["condition"].astype(str) == "both"]
            v = "/".join(sorted(set(map(str, sel["verdict"])))) if len(sel) else ""
        add(f"{h}: {text}", "Part I, V", thesis_v.get(h, NOT_TRANSCRIBED),
            v or ("not tested (no evaluation session)" if not ctx.has_evaluation else "–"),
            judge_verdict(v, thesis_v.get(h)), "hypotheses")

    # Fig. 11: median VAF over runs
    vaf = vaf_medians(ctx.table("identification/model_vaf"))
    for model in ("SA", "OSFA"):
        outs = [judge(vaf.get((c, model), np.nan), first_row(reported, "vaf_median_pct", c, model))
                for c in conds]
        add(f"Fig. 11: median VAF of the {model} models (over runs)", "IV.A.1",
            _per((c, paper_value(reported, "vaf_median_pct", c, model) + " %") for c in conds),
            _per((c, _fmt(vaf.get((c, model), np.nan), "%")) for c in conds),
            worst(outs), "identification")

    # Table 3
    spread = ctx.table("identification/relative_spread")
    paper3 = paper_long(ctx.paper.get("table3_relative_spread"), "thesis")
    if spread is not None and not paper3.empty and {"condition", "parameter"} <= set(paper3):
        m = spread.merge(paper3[["condition", "parameter", "thesis"]], on=["condition", "parameter"])
        m = m[np.isfinite(m["thesis"].astype(float))]
        close = (abs(m["relative_spread_pct"] - m["thesis"]) <= TOLERANCE[1] * m["thesis"].abs())
        n, k = len(m), int(close.sum())
        outcome = "n/a" if n == 0 else "yes" if k == n else "partly" if 2 * k >= n else "no"
        add("Table 3: relative spread (SD/mean) of the SA parameters", "IV.A.2",
            f"{n} values, {min(m['thesis']):.1f}–{max(m['thesis']):.1f} %" if n else NOT_TRANSCRIBED,
            f"{k} of {n} within 25 % of the thesis' value", outcome, "identification")
    else:
        add("Table 3: relative spread (SD/mean) of the SA parameters", "IV.A.2",
            NOT_TRANSCRIBED if paper3.empty else "–", "–", "n/a", "identification")

    # Table 4: BDFT share ~ G
    corr = ctx.table("stats/correlations")
    paper4 = ctx.paper.get("table4_correlations")
    r_thesis = {}
    if paper4 is not None and {"row_variable", "column_variable", "condition", "r"} <= set(paper4):
        sel = paper4[(paper4["row_variable"] == "fd_variance_share")
                     & (paper4["column_variable"] == "G")]
        r_thesis = {str(c): float(r) for c, r in zip(sel["condition"], sel["r"], strict=True)}
    r_cohort = {c: table4_r(corr, "bdft_identification_pct", "G", c) for c in conds}
    add("Table 4: correlation of the BDFT share with G_BDFT", "IV.A.3",
        _per((c, f"r = {r_thesis[c]:.2f}" if c in r_thesis else NOT_TRANSCRIBED) for c in conds),
        _per((c, f"r = {_fmt(r_cohort[c], '', 2)}") for c in conds),
        worst(judge_r(r_cohort[c], r_thesis.get(c, np.nan)) for c in conds), "between-subject",
        "the thesis reports r without a multiple-comparison correction")

    if not ctx.has_evaluation:
        for claim, source, section in (
                ("Fig. 14: median pursuit reduction (participant means)", "IV.B", "pursuit"),
                ("Fig. 17: endpoint SD, cancellation on vs off", "IV.C.1", "step"),
                ("Fig. 18: optimal OSFA gain of the step task", "IV.C.2", "gain-sweep")):
            add(claim, source, "", SKIPPED_NO_EVALUATION, "n/a", section)
        return rows

    # Fig. 14: median of participant means
    red = pursuit_medians(ctx.table("cancellation/pursuit"))
    for model in ("SA", "OSFA"):
        q = "pursuit_reduction_median_pct"
        outs = [judge(red.get((c, model), np.nan), first_row(reported, q, c, model)) for c in conds]
        add(f"Fig. 14: median pursuit reduction, {model} (median of participant means)", "IV.B",
            _per((c, paper_value(reported, q, c, model) + " %") for c in conds),
            _per((c, _fmt(red.get((c, model), np.nan), "%")) for c in conds), worst(outs),
            "pursuit")

    # Fig. 17: endpoint SD medians and the on/off ratio
    sd = step_medians(ctx.table("cancellation/step_endpoints"))
    q = "step_endpoint_sd_median_mm"
    for label, levels in (("cancellation off", ("off",)), ("SA and OSFA cancellation", ("SA", "OSFA"))):
        outs = [judge(sd.get((c, m), np.nan), first_row(reported, q, c, m))
                for c in conds for m in levels]
        add(f"Fig. 17: median endpoint SD, {label}", "IV.C.1",
            _per((c, paper_value(reported, q, c, levels[0]) + " mm") for c in conds),
            _per((f"{c} {m}" if len(levels) > 1 else c, _fmt(sd.get((c, m), np.nan), "mm", 2))
                 for c in conds for m in levels), worst(outs), "step")
    ratio = {(c, m): sd.get((c, m), np.nan) / sd.get((c, "off"), np.nan)
             for c in conds for m in ("SA", "OSFA")}
    outs, thesis_txt, notes = [], [], []
    for c in conds:
        discussion = first_row(reported, "step_endpoint_sd_ratio_on_over_off", c, "SA")
        on, off = first_row(reported, q, c, "SA"), first_row(reported, q, c, "off")
        fig17 = (float(on["value"]) / float(off["value"]) if on is not None and off is not None
                 and not _missing(on["value"]) and not _missing(off["value"]) else np.nan)
        disc = float(discussion["value"]) if discussion is not None else np.nan
        for m in ("SA", "OSFA"):
            o_disc = judge(ratio[c, m], discussion)
            o_fig = judge(ratio[c, m], pd.Series({"value": fig17, "relation": "≈"}))
            outs.append(o_disc if o_disc == "yes" or not np.isfinite(fig17)
                        else "partly" if o_fig == "yes" else worst([o_disc, o_fig]))
        contradicts = (np.isfinite(fig17) and np.isfinite(disc)
                       and abs(fig17 - disc) > TOLERANCE[1] * disc)
        if contradicts:
            notes.append(f"{c}: Fig. 17's text gives "
                         f"≈ {fmt_paper(on['value'])} vs ≈ {fmt_paper(off['value'])} mm "
                         f"(ratio {fig17:.1f}), the Discussion “{fmt_paper(disc)} times”")
            thesis_txt.append((c, f"≈ {fmt_paper(disc)} (Discussion) or {fig17:.1f} (Fig. 17)"))
        else:
            thesis_txt.append((c, f"≈ {fmt_paper(disc)}" if np.isfinite(disc) else NOT_TRANSCRIBED))
    add("Fig. 17 / Discussion: endpoint SD with cancellation ÷ without", "IV.C.1, V",
        _per(thesis_txt), _per((f"{c} {m}", _fmt(v, "", 2)) for (c, m), v in ratio.items()),
        worst(outs), "step", ("the thesis contradicts itself. " + "; ".join(notes)) if notes else "")

    # Fig. 18
    opt = gain_optimum(ctx.table("cancellation/gain_optimum"), ctx.table("cancellation/gain_sweep"))
    og = opt.set_index("condition") if not opt.empty else pd.DataFrame()
    g = {c: float(og.at[c, "G"]) if c in og.index else np.nan for c in conds}
    dec = {c: float(og.at[c, "decrease_pct"]) if c in og.index else np.nan for c in conds}
    add("Fig. 18: optimal OSFA gain G_BDFT of the step task", "IV.C.2",
        _per((c, paper_value(reported, "gain_sweep_optimal_gain", c, "OSFA")) for c in conds)
        + " mm/(m/s²)", _per((c, _fmt(g[c], "", 1)) for c in conds) + " mm/(m/s²)",
        worst(judge(g[c], first_row(reported, "gain_sweep_optimal_gain", c, "OSFA"))
              for c in conds), "gain-sweep")
    add("Fig. 18: decrease of the endpoint SD at the optimum vs cancellation off", "IV.C.2",
        _per((c, paper_value(reported, "gain_sweep_sd_decrease_vs_off_pct", c, "OSFA") + " %")
             for c in conds), _per((c, _fmt(dec[c], "%")) for c in conds),
        worst(judge(dec[c], first_row(reported, "gain_sweep_sd_decrease_vs_off_pct", c, "OSFA"))
              for c in conds), "gain-sweep")
    return rows
