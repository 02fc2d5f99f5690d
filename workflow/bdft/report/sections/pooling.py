"""Section of the extension: partially pooled models and the identification-run budget."""

from __future__ import annotations

import numpy as np

from ..blocks import Section, details, h3, prose, table_block
from ..context import ReportContext
from ..format import fmt_value
from .common import assemble, make_section

POOLING_MODELS = ("SA", "PP", "OSFA")


def section_pooling(ctx: ReportContext) -> Section:
    """Extension (issue 15): partially pooled (PP) models and the identification-run budget.

    PP shrinks each participant's SA model towards the OSFA model by a one-way random-effects
    model per parameter (docs/partial_pooling.md). Shown: the variance components and the
    estimator of each, the median own-run weights, the VAF in sample and leave one run out,
    the pursuit reduction and H2b (PP at least as good as SA) when there is an evaluation
    session, and the run budget with the n at which each model comes within the tolerance of
    its all-runs value.
    """
    parts: list[dict] = []
    bits: list[str] = []
    kind = ""
    comp = ctx.table("identification/pp_components")
    models_table = ctx.table("identification/models")
    if comp is not None and not comp.empty:
        parts.append(h3("Variance components of the PP models (pooling scale: log G, log ω, "
                        "log ζ, τ)"))
        parts.append(table_block(
            comp, [c for c in ("condition", "parameter", "scale", "method", "between_var",
                               "within_var", "change_var", "change_factor", "n_participants",
                               "n_runs", "n_runs_left_out", "reason") if c in comp.columns],
            decimals={"between_var": 5, "within_var": 5, "change_var": 5, "change_factor": 1},
            headers={"between_var": "between-participant variance",
                     "within_var": "within-participant variance",
                     "change_var": "session-change variance",
                     "change_factor": "change factor f (CV)"},
            caption=prose("pooling", "components_caption")))
    else:
        kind = "bad"
        bits.append("identification/pp_components.tsv not available")
    if models_table is not None and "weight_G" in models_table:
        pp = models_table[models_table["level"] == "PP"]
        weights = [c for c in pp.columns if c.startswith("weight_")]
        if not pp.empty and weights:
            w = pp.groupby("condition")[weights].median().reset_index()
            w.columns = ["condition", *[f"median λ {c.removeprefix('weight_')}" for c in weights]]
            parts.append(details("Median own-run weight λ of the participants' PP models "
                                 "(1 = SA, 0 = OSFA)",
                                 table_block(w, decimals=dict.fromkeys(w.columns[1:], 3))))
    vaf = ctx.table("identification/model_vaf")
    if vaf is not None and not vaf.empty:
        keep = [*POOLING_MODELS, *[f"{m}_loro" for m in POOLING_MODELS]]
        v = vaf[vaf["model"].isin(keep)].copy()
        if not v.empty:
            v["validation"] = np.where(v["model"].str.endswith("_loro"), "leave one run out",
                                       "in sample")
            v["model"] = v["model"].str.removesuffix("_loro")
            med = v.groupby(["condition", "validation", "model"])["vaf"].median().unstack()
            med = med[[m for m in POOLING_MODELS if m in med]].reset_index()
            parts.append(h3("VAF [%] of the runs (median), in sample and leave one run out"))
            parts.append(table_block(med, decimals=dict.fromkeys(POOLING_MODELS, 1),
                                     caption=prose("pooling", "loro_caption")))
    pursuit = ctx.table("cancellation/pursuit") if ctx.has_evaluation else None
    if pursuit is not None and not pursuit.empty and (pursuit["model"] == "PP").any():
        per = (pursuit[pursuit["model"].isin(POOLING_MODELS)]
               .groupby(["condition", "model", "participant_id"])["reduction_pct"].mean()
               .groupby(["condition", "model"]).median().unstack())
        per = per[[m for m in POOLING_MODELS if m in per]]
        parts.insert(0, table_block(
            per.reset_index(), decimals=dict.fromkeys(POOLING_MODELS, 1),
            caption=prose("pooling", "pursuit_caption")))
        parts.insert(0, h3("Pursuit cancellation of SA, PP and OSFA"))
        for cond, row in per.iterrows():
            bits.append(f"{cond}: PP {fmt_value(row.get('PP'), 'reduction_pct')} %, "
                        f"SA {fmt_value(row.get('SA'), 'reduction_pct')} %, "
                        f"OSFA {fmt_value(row.get('OSFA'), 'reduction_pct')} %")
    hyp = ctx.table("stats/hypotheses")
    if hyp is not None and not hyp.empty and (hyp["hypothesis"] == "H2b").any():
        h = hyp[hyp["hypothesis"] == "H2b"]
        both = h[h["condition"] == "both"]
        if len(both):
            bits.append(f"H2b (PP at least as good as SA): {both['verdict'].iloc[0]}")
        parts.append(h3("H2b: PP cancels at least as well as SA (non-inferiority)"))
        parts.append(table_block(
            h, ["condition", "estimate", "ci_low", "ci_high", "p_value", "p_adjusted",
                "verdict", "test", "detail"],
            decimals={"estimate": 2, "ci_low": 2, "ci_high": 2},
            headers={"estimate": "median PP − SA [pp]"}))
    budget = ctx.table("cancellation/run_budget")
    summary = ctx.table("cancellation/run_budget_summary")
    if summary is not None and not summary.empty:
        where = ("evaluation session" if str(summary["evaluation"].iloc[0]) == "session"
                 else "held-out identification runs")
        parts.append(h3(f"Identification-run budget (Eq. 6 on the {where})"))
        parts.append(table_block(
            summary, ["condition", "model", "n_runs_all", "reduction_all_pct",
                      "n_runs_within_tolerance", "reduction_at_n_pct", "tolerance_pp"],
            decimals={"reduction_all_pct": 1, "reduction_at_n_pct": 1, "tolerance_pp": 1},
            headers={"n_runs_all": "runs (all)", "reduction_all_pct": "reduction, all runs [%]",
                     "n_runs_within_tolerance": "first n within tolerance",
                     "reduction_at_n_pct": "reduction at that n [%]",
                     "tolerance_pp": "tolerance [pp]"}))
        for cond, g in summary.groupby("condition", sort=False):
            reach = ", ".join(f"{r.model} n = {int(r.n_runs_within_tolerance)}"
                              for r in g.itertuples())
            bits.append(f"{cond} within {g['tolerance_pp'].iloc[0]:g} pp of all runs: {reach}")
    if budget is not None and not budget.empty:
        parts.append(details("cancellation/run_budget.tsv: every n (median over participants "
                             "of their mean over every subset of n runs, 95 % bootstrap CI over "
                             "participants; mean, 10th percentile; spread across draws)",
                             table_block(budget, max_rows=120, decimals={
                                 c: 2 for c in ("reduction_pct", "ci_low_pct", "ci_high_pct",
                                                "mean_pct", "q10_pct", "sd_across_draws_pp",
                                                "q05_pct", "q95_pct")})))
    verdict = "; ".join(bits) if bits else "no PP models in this cohort's tables"
    if not bits:
        kind = "bad"
    return make_section("pooling", assemble(verdict, kind, parts,
                                            ctx.figures.get("pooling", []), main=2,
                                            section="pooling"))
