"""Calibration measures of the simulator: what a cohort's result tables reach, against the bands.

The simulator (:mod:`bdft.simulate`) is calibrated on its inputs so that the default cohort's
*analysis results* land in bands taken from the thesis (issue 14; the bands are the table
``resources/paper/calibration_targets.tsv``). This module measures those results from the
pipeline's own tables (identification, cancellation, stats); it never reads the simulator's truth
and it never feeds anything back into the data. ``tools/calibrate_simulator.py`` uses
the same functions on a quick in-memory analysis, the rule ``calibration_check`` on a full run.

Every measure is one row: ``measure``, ``condition``, ``model``, ``reached`` (a number or, for
verdicts, a string). :func:`calibration_table` joins them with the targets and marks ``in_band``.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

CONDITIONS = ("HOR", "VER")
MODELS = ("SA", "OSFA")
CALIBRATION_COLUMNS = ["measure", "condition", "model", "target", "low", "high", "reached",
                       "unit", "in_band", "source"]


def _iqr(x) -> float:
    """Interquartile range (linear interpolation of the quantiles, numpy's default)."""
    q75, q25 = np.percentile(np.asarray(x, dtype=float), [75, 25])
    return float(q75 - q25)


def vaf_measures(model_vaf: pd.DataFrame) -> list[dict]:
    """Fig. 11: median and IQR of the per-run VAF [%] of the SA and OSFA models (session 1).

    ``model_vaf``: identification/model_vaf.tsv (participant_id, session, run, condition, model,
    vaf). Non-finite VAFs (failed fits) are left out.
    """
    rows = []
    for (cond, model), grp in model_vaf.groupby(["condition", "model"]):
        if model not in MODELS:
            continue
        v = grp["vaf"].to_numpy(dtype=float)
        v = v[np.isfinite(v)]
        rows.append({"measure": "fig11_vaf_median", "condition": cond, "model": model,
                     "reached": float(np.median(v))})
        rows.append({"measure": "fig11_vaf_iqr", "condition": cond, "model": model,
                     "reached": _iqr(v)})
    return rows


def participant_reduction_means(pursuit: pd.DataFrame) -> pd.DataFrame:
    """Fig. 14: per participant, condition and model the mean pursuit reduction (Eq. 6) [%].

    ``pursuit``: cancellation/pursuit.tsv (one row per evaluation run and model). Columns of the
    result: participant_id, condition, SA, OSFA.
    """
    p = pursuit[pursuit["model"].isin(MODELS)]
    return (p.groupby(["participant_id", "condition", "model"])["reduction_pct"].mean()
            .unstack("model").reset_index())


def pursuit_measures(pursuit: pd.DataFrame, special: str = "sub-18") -> list[dict]:
    """Fig. 14: medians of the participant means, number of SA means below 80 %, lowest OSFA
    participant mean, and ``special``'s HOR SA - OSFA difference [pp]."""
    means = participant_reduction_means(pursuit)
    rows = []
    for cond, grp in means.groupby("condition"):
        for model in MODELS:
            rows.append({"measure": "fig14_median_participant_mean", "condition": cond,
                         "model": model, "reached": float(grp[model].median())})
        rows.append({"measure": "fig14_n_sa_mean_below_80", "condition": cond, "model": "SA",
                     "reached": float((grp["SA"] < 80.0).sum())})
        rows.append({"measure": "fig14_lowest_osfa_participant_mean_by_condition",
                     "condition": cond, "model": "OSFA", "reached": float(grp["OSFA"].min())})
    rows.append({"measure": "fig14_lowest_osfa_participant_mean", "condition": "both",
                 "model": "OSFA", "reached": float(means["OSFA"].min())})
    hit = means[(means["participant_id"] == special) & (means["condition"] == "HOR")]
    if len(hit):
        rows.append({"measure": "fig14_sub18_sa_minus_osfa", "condition": "HOR",
                     "model": "SA - OSFA",
                     "reached": float(hit["SA"].iloc[0] - hit["OSFA"].iloc[0])})
    return rows


def spread_measures(relative_spread: pd.DataFrame) -> list[dict]:
    """Table 3: relative spread [%] of the SA parameters (identification/relative_spread.tsv)."""
    return [{"measure": "table3_relative_spread", "condition": r.condition, "model": r.parameter,
             "reached": float(r.relative_spread_pct)} for r in relative_spread.itertuples()]


def step_measures(step_endpoints: pd.DataFrame, gain_optimum: pd.DataFrame | None) -> list[dict]:
    """Fig. 17: median over participants of the mean endpoint SD [mm] per cancellation; Fig. 18:
    OSFA gain optimum [mm/(m/s^2)] and its reduction against cancellation off [%]. Both for the
    pooled endpoint SD (the ``sd_mm`` of step_endpoints.tsv, Fig. 17's definition)."""
    rows = []
    means = step_endpoints.groupby(["condition", "cancellation", "participant_id"])["sd_mm"].mean()
    for (cond, canc), grp in means.groupby(level=["condition", "cancellation"]):
        rows.append({"measure": "fig17_endpoint_sd", "condition": cond, "model": canc,
                     "reached": float(grp.median())})
    if gain_optimum is not None:
        if "endpoint_sd" in gain_optimum:  # issue 13: one optimum per SD definition; sd_mm's
            gain_optimum = gain_optimum[gain_optimum["endpoint_sd"] == "pooled"]
        for r in gain_optimum.itertuples():
            rows.append({"measure": "fig18_gain_optimum", "condition": r.condition,
                         "model": "OSFA", "reached": float(r.G_opt)})
            rows.append({"measure": "fig18_reduction_vs_off", "condition": r.condition,
                         "model": "OSFA", "reached": float(-r.change_vs_off_pct)})
    return rows


def share_measures(run_parameters: pd.DataFrame) -> list[dict]:
    """Table 5-2: mean over session-1 runs of the BDFT share sigma^2_u_fd / sigma^2_u [%]
    (identification/run_parameters.tsv, column bdft_ratio_pct)."""
    return [{"measure": "table5_2_share", "condition": cond, "model": "session 1",
             "reached": float(grp["bdft_ratio_pct"].mean())}
            for cond, grp in run_parameters.groupby("condition")]


def correlation_measures(correlations: pd.DataFrame) -> list[dict]:
    """Table 4: r(BDFT share, G) of the identification session (stats/correlations.tsv)."""
    sel = correlations[(correlations["analysis"] == "table4")
                       & (correlations["x"] == "bdft_identification_pct")
                       & (correlations["y"] == "G")]
    return [{"measure": "table4_r_share_G", "condition": r.condition, "model": "SA",
             "reached": float(r.r)} for r in sel.itertuples()]


def verdict_measures(hypotheses: pd.DataFrame) -> list[dict]:
    """Combined verdicts of H1-H3 (stats/hypotheses.tsv, rows with condition 'both')."""
    sel = hypotheses[(hypotheses["condition"] == "both")
                     & hypotheses["hypothesis"].isin(["H1", "H2", "H3"])]
    return [{"measure": "verdict", "condition": r.hypothesis, "model": "both",
             "reached": str(r.verdict)} for r in sel.itertuples()]


def calibration_measures(tables: Mapping[str, pd.DataFrame | None]) -> pd.DataFrame:
    """Every calibration measure that the given result tables allow.

    ``tables`` keys (each optional): model_vaf, relative_spread, pursuit, step_endpoints,
    gain_optimum, run_parameters, correlations, hypotheses (the pipeline's tables of those names).
    """
    rows: list[dict] = []
    t = {k: v for k, v in tables.items() if v is not None}
    if "model_vaf" in t:
        rows += vaf_measures(t["model_vaf"])
    if "pursuit" in t:
        rows += pursuit_measures(t["pursuit"])
    if "relative_spread" in t:
        rows += spread_measures(t["relative_spread"])
    if "step_endpoints" in t:
        rows += step_measures(t["step_endpoints"], t.get("gain_optimum"))
    if "run_parameters" in t:
        rows += share_measures(t["run_parameters"])
    if "correlations" in t:
        rows += correlation_measures(t["correlations"])
    if "hypotheses" in t:
        rows += verdict_measures(t["hypotheses"])
    return pd.DataFrame(rows, columns=["measure", "condition", "model", "reached"])


def _in_band(row) -> object:
    reached = row["reached"]
    if row["measure"] == "verdict":
        return None if pd.isna(reached) else str(reached) == str(row["target"])
    if pd.isna(row["low"]) or pd.isna(row["high"]) or pd.isna(reached):
        return None
    return bool(row["low"] <= float(reached) <= row["high"])


def calibration_table(measures: pd.DataFrame, targets: pd.DataFrame) -> pd.DataFrame:
    """Targets (resources/paper/calibration_targets.tsv) joined with the measures reached.

    One row per target (reached NaN where the run produced no such table) plus the measures
    without a band (e.g. the lowest OSFA mean per condition), ``in_band`` True/False, or empty
    where there is no band.
    """
    keys = ["measure", "condition", "model"]
    targets = targets.astype({k: str for k in keys})
    measures = measures.astype({k: str for k in keys})
    table = targets.merge(measures, on=keys, how="outer")
    order = {m: i for i, m in enumerate(dict.fromkeys(list(targets["measure"])
                                                       + list(measures["measure"])))}
    table["in_band"] = table.apply(_in_band, axis=1)
    table = table.sort_values(keys, key=lambda c: c.map(order) if c.name == "measure" else c,
                              kind="stable")
    return table[CALIBRATION_COLUMNS].reset_index(drop=True)


BUILT_IN_NOTE = """\
**What is built into the simulated cohort, and which agreements are therefore not evidence.**
The default cohort is simulated (`bdft.simulate`), not measured. Built in are: (1) the
session-1 truth: every identification run of participants 1-18 *is* the thesis' Appendix B
estimate of that run (the true dynamics are Eq. 4 times an arm mode, solved so that their
Eq. 5 projection is the Appendix B run); (2) the simulator's inputs (remnant level, arm-mode
mismatch, session-2 change, step-hold feedthrough) were tuned, by the documented procedure of
`tools/calibrate_simulator.py`, until this pipeline's results landed in bands taken
from the thesis: Fig. 11 (SA/OSFA VAF medians and IQRs), Fig. 14 (participant means, the
subject-18 exception, the tails), Table 3, Table 4 r(share, G), Table 5-2 (HOR share),
Fig. 17 and Fig. 18 (`validation/calibration.tsv` lists each target and what was reached).
Hence the agreement of the per-run estimates with Appendix B, of Table 3 and Table 4 with
the thesis, of Figs. 11, 14, 17 and 18 with the thesis, and of the H1-H3 verdicts (which
follow from Figs. 14 and 17) is *not* independent evidence that the thesis' results
replicate: it shows that the pipeline recovers what was put in and that the simulator is
tuned. What the simulated cohort can test is the pipeline itself: recovery of known truth
(validation/recovery.tsv, also on cohorts whose truth is not Appendix B), and how analysis
choices behave on data of realistic variance. Power analyses on this simulator inherit its
variance structure, i.e. the calibration bands above.

**Bands the built-in truth puts out of reach.** Noise-free, with the session-1 truth and the
SA/OSFA models taken from it (tools/noise_free_vaf.py), the per-run OSFA VAF of
Fig. 11 already has an IQR of 8.8 % (HOR) and 9.1 % (VER) with Appendix B as exact Eq. 4
dynamics, 8.4 / 9.5 % with the simulator's arm mode, against the band of 3-8 %. A residual
common to all models narrows it only by 1/(1 + rho) while lowering the SA median: for VER the
IQR band would need rho >= 0.13, which leaves an SA median of at most 87 %, below its band
(88-97 %), so the VER OSFA IQR cannot be reached while session-1 truth is Appendix B. For HOR it
is reachable in principle, but its expected value with the calibrated inputs is 8.1 +- 0.8 %
over remnant realisations (docs/simulator.md, Calibration), i.e. at the edge of the band.
"""


PLANNING_NOTE = """\
The power curves are a property of the simulator, not of the thesis' data: they depend on its
variance structure (between-participant spread of the population fitted to Appendix B,
run-to-run spread, the day-2 change of the feedthrough, remnant, arm-mode mismatch). That
structure was calibrated so that the default cohort lands in the thesis bands of
validation/calibration.tsv (Fig. 11 VAF medians and IQRs, Fig. 14 participant means and tails,
Table 3, Table 4, Table 5-2, Figs. 17-18); bands it does not reach are listed there, and power
inherits those misses. Another calibration within the same bands can give other power.
"""
