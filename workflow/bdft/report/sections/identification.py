"""Section BDFT identification (thesis IV.A.1-2, Fig. 11-12, Table 3)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..blocks import Section, details, flag, h3, note, para, prose, table_block
from ..context import ReportContext
from ..format import NOT_TRANSCRIBED, PAPER_LABEL, _fmt, _missing, fmt_value, header
from ..paper import appendix_b_summary, compare, first_row, fit_limits_compare, paper_value
from ..scorecard import OUTCOME_STYLE, judge, worst
from ..summaries import (
    STAT_COLUMNS,
    condition_order,
    fits_at_bound,
    format_stats_by_row,
    low_vaf_runs,
    median_iqr,
    sort_levels,
    stat_decimals,
    vaf_medians,
)
from .common import assemble, make_section, paper_section_details


def diagnostics_blocks(ctx: ReportContext) -> list[dict]:
    """Report blocks of the plausibility diagnostics (docs/import.md section 5): the diagnosed
    participants, how the OSFA treats them (models.osfa_exclude_diagnosed), every fired check."""
    table = ctx.table("identification/diagnostics")
    flagged = ctx.table("identification/diagnosed")
    exclude = ctx.config.get("models", {}).get("osfa_exclude_diagnosed", True)
    blocks = [h3("Plausibility diagnostics (identification/diagnostics.tsv)")]
    if table is None:
        return blocks + [note("identification/diagnostics.tsv not available.")]
    if table.empty:
        return blocks + [para(prose("identification", "no_diagnosis"))]
    if flagged is not None and not flagged.empty:
        blocks.append(flag(prose("identification", "diagnosed", n=len(flagged),
                                 exclude=exclude)))
        blocks.append(table_block(flagged, max_rows=200))
    else:
        blocks.append(para(prose("identification", "single_runs_flagged")))
    blocks.append(details(f"Every fired check ({len(table)})", table_block(table, max_rows=500)))
    return blocks


def identification_verdict(ctx: ReportContext, vaf: dict[tuple[str, str], float]
                           ) -> tuple[str, str]:
    """Fig. 11 verdict: medians over runs, SA vs OSFA, each against the thesis' statement."""
    reported = ctx.paper.get("reported_values")
    conds = condition_order([c for c, _ in vaf], ctx.config)
    bits = [f"{c} SA {_fmt(vaf.get((c, 'SA'), np.nan), '%')}, OSFA "
            f"{_fmt(vaf.get((c, 'OSFA'), np.nan), '%')}" for c in conds]
    better = all(vaf.get((c, "SA"), np.nan) >= vaf.get((c, "OSFA"), np.nan) for c in conds)
    comparisons, outcomes = [], []
    for model in ("SA", "OSFA"):
        thesis = paper_value(reported, "vaf_median_pct", conds[0] if conds else None, model)
        outs = {c: judge(vaf.get((c, model), np.nan),
                         first_row(reported, "vaf_median_pct", c, model)) for c in conds}
        outcomes += outs.values()
        row = first_row(reported, "vaf_median_pct", conds[0] if conds else None, model)
        hi = row.get("value_high") if row is not None else None
        above = [c for c in conds if outs[c] != "yes" and not _missing(hi)
                 and vaf.get((c, model), np.nan) > float(hi)]
        case = ("missing" if row is None else "within" if all(o == "yes" for o in outs.values())
                else "above" if above else "outside")
        comparisons.append(prose(
            "identification", "vaf_comparison", model=model, case=case, thesis=thesis,
            conditions=", ".join(above if case == "above" else
                                 [c for c in conds if outs[c] != "yes"]),
            not_transcribed=NOT_TRANSCRIBED))
    if not ctx.replication:  # a study: its own medians, judged against nothing
        return prose("identification", "vaf_verdict", medians="; ".join(bits), better=better,
                     comparisons=""), ""
    text = prose("identification", "vaf_verdict", medians="; ".join(bits), better=better,
                 comparisons="; ".join(comparisons))
    outcome = worst(outcomes) if better else "no"
    return text, OUTCOME_STYLE[outcome]


def section_identification(ctx: ReportContext) -> Section:
    """Fig. 11 (VAF of SA/OSFA), Fig. 12 (parameters), Table 3; fits at a bound, low VAF."""
    parts: list[dict] = []
    reported = ctx.paper.get("reported_values")
    model_vaf = ctx.table("identification/model_vaf")
    vaf = median_iqr(model_vaf, ["condition", "model"], "vaf")
    verdict, kind = "identification tables not available", "bad"
    if not vaf.empty:
        vaf = sort_levels(vaf, ctx.config)
        vaf["thesis median"] = [
            paper_value(reported, "vaf_median_pct", str(r.condition), str(r.model))
            for r in vaf.itertuples()
        ]
        vaf["thesis IQR"] = [
            paper_value(reported, "vaf_iqr_pct", str(r.condition), str(r.model))
            for r in vaf.itertuples()
        ]
        parts.append(h3("Model validation (Fig. 11): VAF [%], statistics over runs"))
        parts.append(table_block(
            vaf, ["condition", "model", "n", "median", "q25", "q75", "IQR", "min", "max",
                  "thesis median", "thesis IQR"],
            paper_columns=["thesis median", "thesis IQR"], decimals=stat_decimals("vaf"),
            caption=prose("identification", "vaf_caption", paper_label=PAPER_LABEL)))
        verdict, kind = identification_verdict(ctx, vaf_medians(model_vaf))

    run_params = ctx.table("identification/run_parameters")
    if run_params is not None:
        params = [p for p in ("G", "omega", "zeta", "tau", "vaf") if p in run_params.columns]
        long = run_params.melt(id_vars=["condition"], value_vars=params, var_name="parameter")
        summary = median_iqr(long, ["condition", "parameter"], "value")
        summary = sort_levels(summary, ctx.config, "parameter", params)
        summary = format_stats_by_row(summary)
        summary["parameter"] = summary["parameter"].map(header)
        paper_b = appendix_b_summary(ctx.paper.get("appendix_b_parameters"))
        if not paper_b.empty:
            paper_b = paper_b.assign(parameter=paper_b["parameter"].map(header))
            summary = compare(summary, paper_b.rename(columns={"median": "value"}),
                              ["condition", "parameter"], "", "thesis median (App. B)")
        else:
            summary["thesis median (App. B)"] = NOT_TRANSCRIBED
        parts.append(h3("Per-run parameter estimates (Fig. 12, Appendix B)"))
        parts.append(table_block(
            summary.drop(columns=["IQR"]), paper_columns=["thesis median (App. B)"],
            align_right=STAT_COLUMNS,
            headers={"median": "median", "q25": "q25", "q75": "q75"},
            caption=prose("identification", "parameters_caption", paper_label=PAPER_LABEL)))

    models = ctx.table("identification/models")
    if models is not None:
        cols = [c for c in ("level", "participant_id", "condition", "G", "omega", "zeta", "tau",
                            "diagnosed", "excluded_participants", "diagnosed_in")
                if c in models.columns]
        sort = [c for c in ("level", "condition", "participant_id") if c in models.columns]
        parts.append(details("SA and OSFA model parameters "
                             f"(identification/models.tsv, {len(models)} models)",
                             table_block(models.sort_values(sort)[cols], max_rows=200)))

    spread = ctx.table("identification/relative_spread")
    if spread is not None:
        table3 = compare(spread, ctx.paper.get("table3_relative_spread"),
                         ["condition", "parameter"], "relative_spread_pct",
                         "thesis Table 3 [%]")
        table3 = format_stats_by_row(table3)
        table3["parameter"] = table3["parameter"].map(header)
        parts.append(h3("Relative spread of the SA parameters (Table 3)"))
        parts.append(table_block(table3, paper_columns=["thesis Table 3 [%]"], align_right=STAT_COLUMNS,
                                caption=f"SD / mean of the SA parameters; {PAPER_LABEL} shaded"))

    fit_cfg = ctx.config.get("fit", {})
    structure = ctx.config.get("model", {}).get("structure", "gain_msd_delay")
    limits = ctx.config.get("model", {}).get("structures", {}).get(structure)
    if limits:
        lim = pd.DataFrame({"parameter": limits["parameters"], "lower": limits["lower"],
                            "upper": limits["upper"], "initial": limits["initial"]})
        lim, paper_cols = fit_limits_compare(
            lim, ctx.paper.get("table2_fit_limits" if structure == "gain_msd_delay"
                               else "table5_3_fit_limits"))
        lim["parameter"] = lim["parameter"].map(header)
        parts.append(details("Fit limits used (config model.structures; Table 2)",
                             table_block(lim, paper_columns=paper_cols)))

    at_bound = fits_at_bound(ctx.table("identification/fits"))
    parts.append(h3("Fits at a bound"))
    if ctx.table("identification/fits") is None:
        parts.append(note(prose("identification", "no_fits")))
    elif at_bound.empty:
        parts.append(para(prose("identification", "no_bound")))
    else:
        parts.append(flag(prose("identification", "at_bound", n=len(at_bound),
                                tolerance=fit_cfg.get("bound_tolerance", 0.001))))
        parts.append(table_block(at_bound, max_rows=200))

    threshold = float(fit_cfg.get("low_vaf_pct", 70.0))
    low = low_vaf_runs(run_params, threshold)
    parts.append(h3(f"Runs with VAF below {fmt_value(threshold)} % (config fit.low_vaf_pct)"))
    if run_params is None:
        parts.append(note("identification/run_parameters.tsv not available."))
    elif low.empty:
        parts.append(para("None."))
    else:
        parts.append(flag(f"{len(low)} run(s) with a low VAF:"))
        parts.append(table_block(low, max_rows=200))
    parts += diagnostics_blocks(ctx)
    parts.append(paper_section_details(ctx, "identification"))
    return make_section("identification", assemble(verdict, kind, parts, ctx.figures.get("identification", []), section="identification"))
