"""Sections of the cancellation: pursuit task (IV.B), step task (IV.C.1), gain sweep (IV.C.2)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..blocks import Section, details, flag, h3, prose, table_block, thesis_note
from ..context import ReportContext
from ..format import PAPER_LABEL, fmt_value
from ..paper import first_row, paper_value
from ..scorecard import OUTCOME_STYLE, judge, scorecard_of, worst
from ..summaries import (
    MODEL_ORDER,
    condition_order,
    gain_optimum,
    median_iqr,
    participant_means,
    sort_levels,
    stat_decimals,
)
from .common import _skipped, assemble, extra_tables, make_section, paper_section_details


def delay_summary_block(delay: pd.DataFrame) -> dict:
    """The delay sensitivity as the figure shows it: participant means, then median and IQR."""
    need = {"participant_id", "condition", "model", "delay_mismatch_ms", "reduction_pct"}
    if not need <= set(delay.columns):
        return table_block(delay, max_rows=120)
    per = delay.groupby(["condition", "model", "delay_mismatch_ms", "participant_id"])[
        "reduction_pct"].mean().reset_index()
    summary = median_iqr(per, ["condition", "model", "delay_mismatch_ms"], "reduction_pct")
    return table_block(summary, ["condition", "model", "delay_mismatch_ms", "n", "median",
                                 "q25", "q75"], max_rows=200,
                       decimals=stat_decimals("reduction_pct"), headers={"n": "participants"},
                       caption=prose("cancellation", "delay_caption"))


def pursuit_verdict(ctx: ReportContext, red: pd.DataFrame) -> tuple[str, str]:
    """Fig. 14 / H1 verdict from the medians of participant means (the table ``red``)."""
    reported = ctx.paper.get("reported_values")
    q = "pursuit_reduction_median_pct"
    med = red.set_index(["condition", "model"])["median"]
    # H1/H2 concern the SA and OSFA models; other cancellers (e.g. adaptive) are extensions
    thesis_models = med.index.get_level_values("model").isin(["SA", "OSFA"])
    med = med[thesis_models] if thesis_models.any() else med
    bits = [f"{c} {m} {fmt_value(v, 'reduction_pct')} %" for (c, m), v in med.items()]
    expected = float(ctx.config.get("hypotheses", {}).get("h1_expected_reduction_pct", 88.0))
    reach = [f"{c} {m}" for (c, m), v in med.items() if v >= expected]
    below = [f"{c} {m}" for (c, m), v in med.items() if v < expected]
    thesis = ", ".join(f"{c} {m} {paper_value(reported, q, str(c), str(m))} %"
                       for c, m in med.index)
    outcome = worst(judge(v, first_row(reported, q, str(c), str(m))) for (c, m), v in med.items())
    text = prose("cancellation", "pursuit_verdict", medians=", ".join(bits),
                 expected=f"{expected:g}", reach=", ".join(reach), below=", ".join(below),
                 thesis=thesis, outcome=outcome if ctx.replication else "")
    # a study report compares with no thesis value: an unstyled verdict
    return text, OUTCOME_STYLE[outcome] if ctx.replication else ""


def section_pursuit(ctx: ReportContext) -> Section:
    """Eq. 6 reduction of the pursuit task per condition and model (Fig. 14)."""
    skipped = _skipped(ctx, "pursuit")
    if skipped:
        return skipped
    parts: list[dict] = []
    reported = ctx.paper.get("reported_values")
    pursuit = ctx.table("cancellation/pursuit")
    verdict, kind = "cancellation/pursuit.tsv not available", "bad"
    if pursuit is not None and not pursuit.empty:
        q = "pursuit_reduction_median_pct"
        per = participant_means(pursuit)
        # the statistic of Fig. 14 and H1: per participant the mean over runs, then the median
        red = sort_levels(median_iqr(per.rename(columns={"mean": "reduction_pct"}),
                                     ["condition", "model"], "reduction_pct"), ctx.config)
        red["thesis median"] = [paper_value(reported, q, str(r.condition), str(r.model))
                                for r in red.itertuples()]
        parts.append(h3("BDFT reduction (Eq. 6) [%]: statistics of the participant means"))
        parts.append(table_block(
            red, ["condition", "model", "n", "median", "q25", "q75", "min", "max", "thesis median"],
            paper_columns=["thesis median"], decimals=stat_decimals("reduction_pct"),
            headers={"n": "participants"},
            caption=prose("cancellation", "pursuit_caption", paper_label=PAPER_LABEL)))
        runs = sort_levels(median_iqr(pursuit, ["condition", "model"], "reduction_pct"), ctx.config)
        parts.append(details(
            "The same over single runs (not the statistic of Fig. 14)",
            table_block(runs, ["condition", "model", "n", "median", "q25", "q75", "min", "max"],
                        decimals=stat_decimals("reduction_pct"), headers={"n": "runs"})))
        if not per.empty:
            wide = per.pivot_table(index="participant_id", columns=["condition", "model"],
                                   values="mean")
            wide = wide[sorted(wide.columns, key=lambda cm: (
                condition_order(per["condition"], ctx.config).index(cm[0]),
                MODEL_ORDER.index(cm[1]) if cm[1] in MODEL_ORDER else 9))]
            wide.columns = [f"{c} {m} mean [%]" for c, m in wide.columns]
            wide = wide.reset_index()
            parts.append(details("Per participant: mean reduction across runs (Fig. 14)",
                                 table_block(wide, max_rows=200,
                                             decimals=dict.fromkeys(wide.columns, 1))))
            poor = per[per["mean"] < 50]
            if not poor.empty:
                parts.append(flag(prose("cancellation", "poor_reduction", n=len(poor))))
                parts.append(table_block(
                    poor.rename(columns={"mean": "reduction_pct", "std": "SD over runs [%]",
                                         "count": "runs"})))
        if "bdft_ratio_pct" in pursuit.columns:
            ratio = median_iqr(pursuit.drop_duplicates(
                [c for c in ("participant_id", "session", "run", "condition") if c in pursuit]),
                ["condition"], "bdft_ratio_pct")
            parts.append(h3("BDFT share σ²u_fd/σ²u [%] of the evaluation runs"))
            parts.append(table_block(ratio, ["condition", "n", "median", "q25", "q75", "min", "max"],
                                     decimals=stat_decimals("bdft_ratio_pct"),
                                     headers={"n": "runs"},
                                     caption="statistics over single evaluation runs"))
        verdict, kind = pursuit_verdict(ctx, red)
    delay = ctx.table("cancellation/delay_sensitivity")
    if delay is not None:
        parts.append(details("Delay mismatch sensitivity (cancellation/delay_sensitivity.tsv; "
                             "not in the thesis, extension)", delay_summary_block(delay)))
    parts.extend(extra_tables(ctx, "cancellation/cross_run"))
    parts.append(paper_section_details(ctx, "pursuit"))
    return make_section("pursuit", assemble(verdict, kind, parts, ctx.figures.get("pursuit", []), section="pursuit"))


CANCELLATION_ORDER = ("nomotion", "off", "SA", "OSFA")


def section_step(ctx: ReportContext) -> Section:
    """Endpoint SD of the step task per condition and cancellation (Fig. 17)."""
    skipped = _skipped(ctx, "step")
    if skipped:
        return skipped
    parts: list[dict] = []
    main = 2
    reported = ctx.paper.get("reported_values")
    step = ctx.table("cancellation/step_endpoints")
    verdict, kind = "cancellation/step_endpoints.tsv not available", "bad"
    if step is not None and not step.empty:
        # Fig. 17: per participant and endpoint, averaged across runs; then the median.
        keys = [c for c in ("participant_id", "condition", "endpoint", "cancellation") if c in step]
        per = step.groupby(keys)["sd_mm"].mean().reset_index()
        sd = median_iqr(per, ["condition", "cancellation"], "sd_mm")
        sd = sort_levels(sd, ctx.config, "cancellation", CANCELLATION_ORDER)
        sd["thesis median [mm]"] = [
            paper_value(reported, "step_endpoint_sd_median_mm", str(r.condition),
                        str(r.cancellation))
            for r in sd.itertuples()
        ]
        parts.append(h3("Endpoint SD [mm] (last part of each dwell)"))
        parts.append(table_block(
            sd, ["condition", "cancellation", "n", "median", "q25", "q75", "min", "max",
                 "thesis median [mm]"],
            paper_columns=["thesis median [mm]"], decimals=stat_decimals("sd_mm"),
            headers={"n": "participant × endpoint means", "median": "median [mm]",
                     "q25": "q25 [mm]", "q75": "q75 [mm]", "min": "min [mm]", "max": "max [mm]"},
            caption=prose("cancellation", "step_caption", paper_label=PAPER_LABEL)))
        med = sd.set_index(["condition", "cancellation"])["median"]
        bits, worse = [], []
        for cond in condition_order(sd["condition"], ctx.config):
            off = med.get((cond, "off"), np.nan)
            on = {m: med.get((cond, m), np.nan) for m in ("SA", "OSFA")}
            if np.isfinite(off) and off > 0 and any(np.isfinite(v) for v in on.values()):
                bits.append(f"{cond} off {off:.2f} mm, " + ", ".join(
                    f"{m} {v:.2f} mm (× {v / off:.2f})" for m, v in on.items() if np.isfinite(v)))
                worse += [v > off for v in on.values() if np.isfinite(v)]
        if bits:
            harmful = all(worse)
            rows = [r for r in scorecard_of(ctx) if r["section"] == "step"]
            # a study's rows judge nothing: its verdict is unstyled (below)
            outcome = (worst(r["outcome"] for r in rows) if harmful else "no") \
                if ctx.replication else ""
            thesis = "; ".join(
                f"{c} ≈ {paper_value(reported, 'step_endpoint_sd_median_mm', c, 'SA')} vs "
                f"≈ {paper_value(reported, 'step_endpoint_sd_median_mm', c, 'off')} mm".replace(
                    "≈ ≈", "≈")
                for c in condition_order(sd["condition"], ctx.config))
            verdict = prose("cancellation", "step_verdict", medians="; ".join(bits),
                            harmful=harmful, thesis=thesis,
                            outcome=outcome if ctx.replication else "")
            kind = OUTCOME_STYLE[outcome] if ctx.replication else ""
            notes = [r["note"] for r in rows if r["note"]]
            if notes:
                parts.insert(2, thesis_note(prose("cancellation", "step_thesis_note",
                                                  notes="; ".join(notes))))
                main = 3
        else:
            verdict = "no 'off' reference in step_endpoints.tsv"
    parts.append(paper_section_details(ctx, "step"))
    return make_section("step", assemble(verdict, kind, parts, ctx.figures.get("step", []), section="step",
                                         main=main))


def section_gain_sweep(ctx: ReportContext) -> Section:
    """Endpoint SD against the OSFA gain (Fig. 18): optimum and its decrease vs off."""
    skipped = _skipped(ctx, "gain-sweep")
    if skipped:
        return skipped
    parts: list[dict] = []
    reported = ctx.paper.get("reported_values")
    opt = gain_optimum(ctx.table("cancellation/gain_optimum"), ctx.table("cancellation/gain_sweep"))
    verdict, kind = "cancellation/gain_optimum.tsv and gain_sweep.tsv not available", "bad"
    if not opt.empty:
        opt = opt.iloc[np.argsort([condition_order(opt["condition"], ctx.config).index(c)
                                   for c in opt["condition"]], kind="stable")]
        opt["thesis optimal G"] = [paper_value(reported, "gain_sweep_optimal_gain", c, "OSFA")
                                   for c in opt["condition"]]
        opt["thesis decrease [%]"] = [
            paper_value(reported, "gain_sweep_sd_decrease_vs_off_pct", c, "OSFA")
            for c in opt["condition"]]
        source = ("cancellation/gain_optimum.tsv" if ctx.table("cancellation/gain_optimum")
                  is not None else "the grid of cancellation/gain_sweep.tsv")
        parts.append(h3("Optimal OSFA gain (minimum of the mean endpoint SD)"))
        parts.append(table_block(
            opt, paper_columns=["thesis optimal G", "thesis decrease [%]"],
            headers={"G": "optimal G [mm/(m/s²)]", "sd_mm": "SD at optimum [mm]",
                     "sd_off_mm": "SD at G = 0 (off) [mm]", "decrease_pct": "decrease vs off [%]",
                     "thesis optimal G": "thesis optimal G [mm/(m/s²)]"},
            decimals={"G": 2, "sd_mm": 2, "sd_off_mm": 2, "decrease_pct": 1},
            caption=prose("cancellation", "gain_caption", source=source,
                          paper_label=PAPER_LABEL)))
        bits = [f"{r.condition} G = {r.G:.1f} mm/(m/s²) ({r.decrease_pct:.1f} % below off)"
                for r in opt.itertuples()]
        thesis = ", ".join(
            f"{c} G = {g}, {d} % below off"
            for c, g, d in zip(opt["condition"], opt["thesis optimal G"],
                               opt["thesis decrease [%]"], strict=True))
        outcome = (worst(r["outcome"] for r in scorecard_of(ctx) if r["section"] == "gain-sweep")
                   if ctx.replication else "")
        verdict = prose("cancellation", "gain_verdict", optima=", ".join(bits), thesis=thesis,
                        outcome=outcome if ctx.replication else "")
        kind = OUTCOME_STYLE[outcome] if ctx.replication else ""
    parts.append(paper_section_details(ctx, "gain-sweep"))
    return make_section("gain-sweep", assemble(verdict, kind, parts, ctx.figures.get("gain-sweep", []), section="gain-sweep"))
