"""Sections that check the pipeline rather than reproduce the thesis: the simulator check
(parameter recovery and calibration) and the estimation checks."""

from __future__ import annotations

import pandas as pd

from ..blocks import (
    Section,
    details,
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
from .common import collapse_rest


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
        blocks += [details("What is built in, and what is therefore not independent evidence",
                           *[para(p.replace("*", "").replace("`", ""))
                             for p in BUILT_IN_NOTE.split("\n\n") if p.strip()]),
                   h3("Calibration: the thesis bands the simulator's inputs were tuned to"),
                   para(prose("checks", "calibration_reached", reached=int(inside.sum()),
                              bands=len(judged)) if inside is not None
                        else "validation/calibration.tsv"),
                   long_table("Every calibration band: target, range, reached", calibration)]
    return Section("validation", "Simulator check: parameter recovery and calibration",
                   blocks=blocks, template="sections/validation.html.j2", nav="Simulator check")


def recovery_flag(rec: pd.DataFrame) -> dict | None:
    """The self-check's state (bdft.selfcheck.recovery_state, the words validation/recovery.png
    stamps): a paragraph when every parameter passes, else a flag naming each failure."""
    if "pass" not in rec.columns:
        return None
    from bdft.selfcheck import recovery_state

    passed, state = recovery_state(rec)
    return para(state + ".") if passed else flag(state + ".")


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
    else:
        blocks = collapse_rest(blocks)
    blocks.insert(0, note(prose("checks", "estimation_intro")))
    return Section("estimation", "Estimation checks", blocks=blocks, nav="Estimation checks")
