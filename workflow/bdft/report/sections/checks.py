"""Sections that check the pipeline rather than reproduce the thesis: the simulator check
(parameter recovery and calibration) and the estimation checks."""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..blocks import (
    Section,
    explained_table,
    flag,
    h3,
    long_table,
    note,
    para,
    prose,
    table_block,
)
from ..context import ReportContext
from ..format import _as_bool
from ..summaries import gross_failure_rows


def section_validation(ctx: ReportContext) -> Section | None:
    """Simulated cohorts: the recovery summary, the only truth-derived content."""
    rec = ctx.table("validation/recovery_summary")
    if not ctx.simulated or rec is None:
        return None
    blocks = [recovery_flag(rec),
              note(prose("checks", "recovery_truth")),
              table_block(rec, max_rows=80)]
    runs = ctx.table("validation/recovery")
    gross = gross_failure_rows(runs)
    if gross is not None:
        blocks += explained_table(
            "Gross failures that entered an average", prose("checks", "gross_failures"), gross, max_rows=50, empty="none")
    calibration = ctx.table("validation/calibration")
    if calibration is not None:
        from bdft.calibration import BUILT_IN_NOTE

        # rows without a band (e.g. a value the thesis gives no range for) are not counted
        judged = calibration[calibration["in_band"].notna()] if "in_band" in calibration \
            else None
        inside = _as_bool(judged["in_band"]) if judged is not None else None
        blocks += [h3("What is built in, and what is therefore not independent evidence"),
                   *[para(p.replace("*", "").replace("`", ""))
                     for p in BUILT_IN_NOTE.split("\n\n") if p.strip()],
                   h3("Calibration: the thesis bands the simulator's inputs were tuned to"),
                   para(prose("checks", "calibration_reached", reached=int(inside.sum()),
                              bands=len(judged)) if inside is not None
                        else "validation/calibration.tsv"),
                   long_table("Every calibration band: target, range, reached", calibration)]
    return Section("validation", "Simulator check: parameter recovery and calibration",
                   blocks=blocks, template="sections/validation.html.j2", nav="Simulator check")


def recovery_flag(rec: pd.DataFrame) -> dict | None:
    """A flag naming the rows of the recovery summary that fail their threshold (``pass``)."""
    if "pass" not in rec.columns:
        return None
    failed = rec[~_as_bool(rec["pass"])]
    if failed.empty:
        return para(prose("checks", "recovery_passed"))
    params = failed[failed.get("parameter", pd.Series("", index=failed.index)) != "all"] \
        if "parameter" in failed else failed
    reasons = [f"{row['parameter']}: {'; '.join(recovery_reasons(row))}"
               for row in params.to_dict("records")] if "parameter" in failed else []
    what = ", ".join(reasons) if reasons else ", ".join(str(v) for v in failed.index)
    return flag(f"{len(params)} of {int((rec.get('parameter') != 'all').sum())} parameters "
                f"outside a recovery threshold: {what}.")


def recovery_reasons(row: dict) -> list[str]:
    """Why a recovery summary row fails, with its numbers, e.g. 'coverage 131/135 = 97.04 %
    outside 92-97 %'."""
    def failed(key):
        return key in row and not _as_bool(pd.Series([row[key]])).iloc[0]

    out = []
    if failed("pass_p95"):
        out.append(f"95th pct |error| {row['p95_abs_error']:.3g} {row['unit']} above "
                   f"{row['p95_limit']:.3g}")
    if failed("pass_coverage"):
        n = row.get("n_with_se")
        count = (f"{int(round(row['coverage'] * n))}/{int(n)} = "
                 if n is not None and np.isfinite(n) and np.isfinite(row["coverage"]) else "")
        ci = (f" (binomial 95 % CI {100 * row['coverage_ci_low']:.1f}-"
              f"{100 * row['coverage_ci_high']:.1f} %)"
              if np.isfinite(row.get("coverage_ci_low", np.nan)) else "")
        chance = ""
        nominal = row.get("coverage_nominal", np.nan)
        if ci and np.isfinite(nominal) and row["coverage_ci_low"] <= nominal \
                <= row["coverage_ci_high"]:
            chance = (f", which contains the nominal {100 * nominal:.0f} %: consistent with "
                      "calibrated SEs and a binomial draw of which runs miss")
        out.append(f"SE coverage {count}{100 * row['coverage']:.2f} %{ci} outside "
                   f"{100 * row['coverage_low']:.0f}-{100 * row['coverage_high']:.0f} %{chance}")
    if failed("pass_gross"):
        out.append(f"{int(row['n_gross_in_average'])} gross failure(s) in an average")
    return out or ["fails"]


def section_estimation(ctx: ReportContext) -> Section:
    """Estimation checks (issue 13, docs/statistics.md): failed fits left out of the averages,
    verdicts the decision rules changed, disturbance lines hit by target harmonics, and on a
    simulated cohort the comparison of the two costs (fit.cost)."""
    blocks: list[dict | None] = []
    left = ctx.table("identification/excluded_fits")
    if left is not None:
        blocks += explained_table(
            "Failed fits and the models they would have entered", prose("checks", "failed_fits"),
            left, max_rows=100, empty="none: every fit is sound")
    hyp = ctx.table("stats/hypotheses")
    if hyp is not None and "verdict_previous_rule" in hyp:
        changed = (hyp[_as_bool(hyp["verdict_changed"])] if "verdict_changed" in hyp
                   else hyp.iloc[0:0])
        blocks += [h3("Verdicts the decision rules changed"),
                   note(prose("checks", "verdicts_changed")),
                   table_block(changed, ["hypothesis", "condition", "model", "estimate",
                                         "statistic", "p_value", "p_adjusted",
                                         "verdict_previous_rule", "verdict"],
                               empty="none: every verdict is the same under the previous rules")]
    grid = ctx.table("identification/frequency_grid")
    if grid is not None:
        hit = grid[_as_bool(grid["coincides"])] if "coincides" in grid else grid
        blocks += [h3("Disturbance lines on target harmonics or intermodulation products"),
                   note(prose("checks", "harmonics")),
                   table_block(hit, ["condition", "axis", "k", "n", "products", "remnant_bins"],
                               headers={"k": "line", "n": "bin", "products": "products",
                                        "remnant_bins": "remnant bins"})]
    costs = ctx.table("validation/cost_comparison") if ctx.simulated else None
    if costs is not None:
        blocks += [h3("Simulator check: Eq. 5 against the variance-weighted (ML) cost"),
                   note(prose("checks", "cost_comparison")),
                   table_block(costs, max_rows=20)]
    if not blocks:
        blocks = [para(prose("checks", "no_tables"))]
    blocks.insert(0, note(prose("checks", "estimation_intro")))
    return Section("estimation", "Estimation checks", blocks=blocks, nav="Estimation checks")
