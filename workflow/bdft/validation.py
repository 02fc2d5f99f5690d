"""Validation on simulated cohorts: identification estimates against the simulator's truth.

Only the validation rules call this module (they are the only ones that read ``truth/``).
Recovery is judged by calibration and tails, not by fixed median limits (withdrawn, issue 14):

- per run and parameter: error (estimate - truth), relative error [%], z = error / SE, and
  whether the nominal ``confidence`` interval estimate +- z_q SE covers the truth;
- per parameter: median and 95th percentile of |error| (G, omega, zeta relative [%], tau
  absolute [ms]), coverage and median |z| over the runs that entered the SA/OSFA averages and
  have a standard error (a parameter at a bound has none), and the gross failures (|error|
  beyond config ``validation.gross_error``), also those that entered an average.

Units: G [mm/(m/s^2)], omega [rad/s], zeta [-], tau [s] (errors of tau reported in ms).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy.special import ndtri

from bdft import models
from bdft.selfcheck import recovery_failures, recovery_state  # noqa: F401 (their home)

KEYS = ["participant_id", "session", "run", "condition"]
PARAMETERS = models.SPEC_PARAMETERS
#: Bounds of the pseudo-true Eq. 4 parameters (G [mm/(m/s^2)], omega [rad/s], zeta, tau [s]):
#: wide, since the truth is not held to the analysis' Table 2 bounds.
PSEUDO_TRUTH_BOUNDS = ((0.0, 0.1, 0.0, 0.0), (1000.0, 100.0, 10.0, 2.0))
#: A calibrated |z| (standard normal) has median Phi^-1(0.75). (scipy.special's ndtri is
#: scipy.stats.norm.ppf, bit for bit; scipy.stats costs these jobs half a second to import.)
CALIBRATED_MEDIAN_Z = float(ndtri(0.75))


def _flag(column: pd.Series) -> np.ndarray:
    return (column.astype(str).str.lower() == "true").to_numpy()


def recovery_table(estimates: pd.DataFrame, truth: pd.DataFrame,
                   confidence: float = 0.95, pseudo_truth: pd.DataFrame | None = None,
                   ) -> pd.DataFrame:
    """Per run: estimates, SEs and truth of G, omega, zeta, tau; errors, z and coverage.

    ``estimates``: identification/run_parameters.tsv (with ``se_<p>``, ``in_average``,
    ``failed``, ``degenerate`` where present); ``truth``: truth/run_parameters.tsv. Columns per
    parameter p: p_estimate, p_true, se_p, p_error, p_relative_error_pct (against the truth),
    p_z, p_covered (NaN-free bool; False where there is no SE) plus the run's flags. With
    ``pseudo_truth`` (:func:`pseudo_true_parameters`), z and coverage are taken against the
    pseudo-true value the estimator targets (p_pseudo_true), the interval's coverage of the
    truth itself is p_covered_truth, and p_mismatch_bias = pseudo-true - truth (the part of the
    error that model mismatch causes at the run's noise level). Raises when a run has no
    truth row.
    """
    params = list(PARAMETERS)
    est = estimates.copy()
    n = len(est)
    for column, default in (("in_average", True), ("failed", False), ("degenerate", False)):
        est[column] = _flag(est[column]) if column in est else np.full(n, default)
    se_cols = [f"se_{p}" for p in params if f"se_{p}" in est]
    merged = est[KEYS + params + se_cols + ["in_average", "failed", "degenerate"]].merge(
        truth[KEYS + params], on=KEYS, how="left", suffixes=("_estimate", "_true"))
    missing = merged[[f"{p}_true" for p in params]].isna().any(axis=1)
    if missing.any():
        raise ValueError(f"{int(missing.sum())} estimated runs have no truth row, e.g. "
                         f"{merged.loc[missing, KEYS].iloc[0].to_dict()}")
    if pseudo_truth is not None:
        pseudo = pseudo_truth[KEYS + params].rename(columns={p: f"{p}_pseudo_true"
                                                            for p in params})
        merged = merged.merge(pseudo, on=KEYS, how="left")
        if merged[f"{params[0]}_pseudo_true"].isna().any():
            raise ValueError("some estimated runs have no pseudo-true parameters")
    q = float(ndtri(0.5 + confidence / 2.0))
    for p in params:
        e, t = merged[f"{p}_estimate"], merged[f"{p}_true"]
        target = merged[f"{p}_pseudo_true"] if pseudo_truth is not None else t
        se = merged[f"se_{p}"] if f"se_{p}" in merged else pd.Series(np.nan, index=merged.index)
        merged[f"se_{p}"] = se
        merged[f"{p}_error"] = e - t
        merged[f"{p}_relative_error_pct"] = 100.0 * (e - t) / t
        with np.errstate(divide="ignore", invalid="ignore"):
            merged[f"{p}_z"] = (e - target) / se
            z_truth = (e - t) / se
        merged[f"{p}_covered"] = (merged[f"{p}_z"].abs() <= q).fillna(False)
        if pseudo_truth is not None:
            merged[f"{p}_covered_truth"] = (z_truth.abs() <= q).fillna(False)
            merged[f"{p}_mismatch_bias"] = target - t
    return merged.sort_values(KEYS).reset_index(drop=True)


def expected_cost_draws(n_draws: int, n_lines: int, seed: int) -> np.ndarray:
    """Fixed standard circular complex normal draws (n_draws, n_lines), E|z|^2 = 1 (seeded)."""
    rng = np.random.default_rng(seed)
    return (rng.standard_normal((n_draws, n_lines))
            + 1j * rng.standard_normal((n_draws, n_lines))) / np.sqrt(2.0)


def pseudo_true_parameters(true_frf: pd.DataFrame, frf: pd.DataFrame, truth: pd.DataFrame,
                           n_draws: int = 200, seed: int = 0, cost: str = "eq5",
                           ) -> pd.DataFrame:
    """Per run: the Eq. 4 set the Eq. 5 estimator targets at the run's noise level [spec units].

    With model mismatch the Eq. 5 estimate does not converge to the noise-free projection of
    the true dynamics (the truth of run_parameters.tsv) but to the minimiser of the expected
    cost, theta* = argmin E_delta sum_k |(H_k + delta_k - H_k(theta)) / (H_k + delta_k)|, the
    pseudo-true value of an M-estimator under misspecification (Huber 1967; White 1982). Its
    standard errors describe the scatter around theta*, so their coverage is checked there;
    theta* minus the projection is the mismatch bias at this noise level, reported apart.
    H_k: the registered true dynamics (true_frf.tsv H_registered_*, or H_* where absent),
    delta_k ~ CN(0, sigma_H,k^2) with the run's estimated FRF SD (the participants' _frf.tsv
    H_sd, Eq. 3 remnant). The expectation is the mean over ``n_draws`` fixed draws (common
    random numbers: deterministic for a ``seed``), minimised by :func:`bdft.fit.refine_eq5`
    from the projection truth, within :data:`PSEUDO_TRUTH_BOUNDS`. ``cost="ml"`` (config
    ``fit.cost``): the expected cost sum_k E|H_k + delta_k - H_k(theta)|^2 / sigma_k^2 is the
    noise-free one plus a constant, so theta* is the variance-weighted fit of the registered
    dynamics themselves (no draws). Returns KEYS + G, omega, zeta, tau.
    """
    from bdft import fit

    lower, upper = PSEUDO_TRUTH_BOUNDS
    settings = fit.FitSettings("gain_msd_delay", lower, upper, upper)
    params = list(PARAMETERS)
    re, im = (("H_registered_re", "H_registered_im") if "H_registered_re" in true_frf
              else ("H_re", "H_im"))
    lines = frf[KEYS + ["k", "omega", "H_sd"]].merge(
        true_frf[KEYS + ["k", re, im]], on=KEYS + ["k"], how="inner")
    runs = truth[KEYS + params].merge(lines[KEYS].drop_duplicates(), on=KEYS, how="inner")
    runs = runs.sort_values(KEYS).reset_index(drop=True)
    if runs.empty:
        return pd.DataFrame(columns=KEYS + params)
    lines = lines.sort_values(KEYS + ["k"])
    grouped = {key: g for key, g in lines.groupby(KEYS, sort=True)}
    first = next(iter(grouped.values()))
    n_lines = len(first)
    if cost == "ml":
        H_true = np.array([grouped[key][re].to_numpy(float) + 1j * grouped[key][im].to_numpy(float)
                           for key in runs[KEYS].itertuples(index=False, name=None)])
        sd = np.array([grouped[key]["H_sd"].to_numpy(float)
                       for key in runs[KEYS].itertuples(index=False, name=None)])
        ml = fit.FitSettings("gain_msd_delay", lower, upper, upper, cost="ml")
        out = runs[KEYS].copy()
        # polished participant by participant (groups), as in the identification: one polish
        # of all runs would cost the cube of their number and a dense Jacobian of them all
        out[params] = np.array([r.params for r in fit.fit_frfs(
            first["omega"].to_numpy(float), H_true, sd, ml,
            groups=runs["participant_id"].to_numpy())])
        return out
    draws = expected_cost_draws(n_draws, n_lines, seed)
    omega = np.tile(first["omega"].to_numpy(float), n_draws)
    H_rows = []
    for key in runs[KEYS].itertuples(index=False, name=None):
        g = grouped[key]
        if len(g) != n_lines or not np.allclose(g["omega"].to_numpy(float), first["omega"]):
            raise ValueError(f"run {dict(zip(KEYS, key, strict=True))} has other lines")
        H = g[re].to_numpy(float) + 1j * g[im].to_numpy(float)
        H_rows.append((H[None, :] + draws * g["H_sd"].to_numpy(float)[None, :]).ravel())
    X, _ = fit.refine_eq5(omega, np.array(H_rows), runs[params].to_numpy(float), settings)
    out = runs[KEYS].copy()
    out[params] = X
    return out


def pseudo_truth_table(true_frf: pd.DataFrame, frf: pd.DataFrame, truth: pd.DataFrame,
                       costs, n_draws: int = 200, seed: int = 0) -> pd.DataFrame:
    """validation/pseudo_truth.tsv: :func:`pseudo_true_parameters` of every run for each cost
    of ``costs`` (config fit.cost's choices), one row per run and cost: KEYS, cost, G, omega,
    zeta, tau [spec units]."""
    tables = []
    for cost in costs:
        table = pseudo_true_parameters(true_frf, frf, truth, n_draws, seed, cost)
        table.insert(len(KEYS), "cost", cost)
        tables.append(table)
    return pd.concat(tables, ignore_index=True)


def pseudo_truth_of(table: pd.DataFrame, cost: str) -> pd.DataFrame:
    """The rows of a :func:`pseudo_truth_table` for one cost (KEYS + parameters); raises when
    the table has none (written for other costs)."""
    rows = table[table["cost"].astype(str) == cost]
    if rows.empty:
        raise ValueError(f"the pseudo-truth table has no rows for cost {cost!r}")
    return rows.drop(columns="cost").reset_index(drop=True)


def absolute_error(recovery: pd.DataFrame, p: str) -> tuple[pd.Series, str]:
    """|error| of parameter p per run in the unit the checks use: tau in ms, others in %."""
    if p == "tau":
        return recovery[f"{p}_error"].abs() * 1000.0, "ms"
    return recovery[f"{p}_relative_error_pct"].abs(), "%"


def gross_failures(recovery: pd.DataFrame, gross_error: dict,
                   gross_z: float | None = None) -> pd.Series:
    """Per run: the parameters whose estimate failed grossly, as text (e.g. ``"omega, zeta"``).

    A parameter p fails grossly when its |error| against the truth exceeds ``gross_error[p]``
    (% of the truth for G, omega, zeta; ms for tau) and, with ``gross_z`` (config
    ``validation.gross_z``), the run's own interval does not explain it: |z| > gross_z, z the
    error against the value the estimator targets over its SE (``p_z`` of
    :func:`recovery_table`). A large error that the run's SE explains (a noisy run, not a failed
    fit) is in the tails (95th percentile, coverage), not here; an estimate without an SE (at a
    bound) that misses by more than the limit is always a gross failure.
    """
    over = {}
    for p in PARAMETERS:
        beyond = absolute_error(recovery, p)[0] > float(gross_error[p])
        if gross_z is not None and f"{p}_z" in recovery:
            z = recovery[f"{p}_z"].abs()
            beyond &= ~(z <= float(gross_z))  # NaN z (no SE) stays a failure
        over[p] = beyond.to_numpy()
    return pd.Series([", ".join(p for p in PARAMETERS if over[p][i])
                      for i in range(len(recovery))], index=recovery.index, dtype=str)


def recovery_summary(recovery: pd.DataFrame, p95_limits: dict, gross_error: dict,
                     coverage_band: tuple[float, float], median_limits: dict | None = None,
                     gross_z: float | None = None, confidence: float = 0.95) -> pd.DataFrame:
    """One row per parameter and an ``all`` row: tails, coverage, median |z|, pass flags.

    Per parameter p (runs that entered the averages, ``in_average``):
    median_abs_error and p95_abs_error (% or ms, column ``unit``), coverage (share of runs with
    an SE whose interval covers the truth) with its 95 % Wilson interval (coverage_ci_low,
    coverage_ci_high: the binomial uncertainty of a share of about 140 runs is +-3.6 points, so
    a calibrated estimator lands outside a 92-97 % band by chance in about a quarter of the
    cohorts), n_with_se, median_abs_z (calibrated: 0.674), mean_z and sd_z (0 and 1), n_gross
    (all runs; the table's ``gross_failure`` column, else :func:`gross_failures` with
    ``gross_z``) and n_gross_in_average; pass = p95 <= ``p95_limits[p]``, the coverage
    consistent with ``coverage_band`` (its 95 % Wilson interval overlaps the band: a coverage
    is failed only when the runs show it outside the band, not when a calibrated estimator's
    share lands just beyond it by chance) and no gross failure in an average.
    ``median_limits`` (the earlier fixed limits) are reported as ``median_limit`` but are not
    part of the pass rule. The ``all`` row: pass when every parameter passes; n_gross counts
    runs. Its state in words, as the figure and the report print it:
    :func:`bdft.selfcheck.recovery_state`.
    """
    if "gross_failure" in recovery:  # as recovery.tsv holds it (read back: empty is NaN)
        gross = pd.Series(["" if pd.isna(v) else str(v) for v in recovery["gross_failure"]],
                          index=recovery.index, dtype=str)
    else:
        gross = gross_failures(recovery, gross_error, gross_z)
    used = recovery["in_average"].to_numpy(bool)
    low, high = coverage_band
    rows = []
    for p in PARAMETERS:
        err, unit = absolute_error(recovery, p)
        err_used = err[used]
        has_se = used & np.isfinite(recovery[f"se_{p}"].to_numpy(float))
        coverage = float(recovery.loc[has_se, f"{p}_covered"].mean()) if has_se.any() else np.nan
        ci_low, ci_high = coverage_interval(int(recovery.loc[has_se, f"{p}_covered"].sum()),
                                            int(has_se.sum()))
        coverage_truth = (float(recovery.loc[has_se, f"{p}_covered_truth"].mean())
                          if has_se.any() and f"{p}_covered_truth" in recovery else coverage)
        bias = (recovery[f"{p}_mismatch_bias"] / recovery[f"se_{p}"])[has_se] \
            if f"{p}_mismatch_bias" in recovery else pd.Series(dtype=float)
        median_bias_z = float(np.median(np.abs(bias))) if len(bias) else np.nan
        z = recovery.loc[has_se, f"{p}_z"].to_numpy(float)
        median_z = float(np.median(np.abs(z))) if z.size else np.nan
        is_gross = gross.str.contains(rf"\b{p}\b", regex=True).to_numpy()
        n_gross_avg = int(np.sum(is_gross & used))
        p95 = float(np.percentile(err_used, 95)) if len(err_used) else np.nan
        ok_p95 = bool(p95 <= float(p95_limits[p]))
        ok_cov = bool(ci_high >= low and ci_low <= high) if np.isfinite(coverage) else False
        rows.append({
            "parameter": p, "unit": unit, "n_runs": int(len(recovery)),
            "n_in_average": int(used.sum()),
            "median_abs_error": float(np.median(err_used)) if len(err_used) else np.nan,
            "median_limit": float(median_limits[p]) if median_limits else np.nan,
            "p95_abs_error": p95, "p95_limit": float(p95_limits[p]),
            "coverage": coverage, "coverage_ci_low": ci_low, "coverage_ci_high": ci_high,
            "coverage_nominal": float(confidence), "coverage_low": low, "coverage_high": high,
            "coverage_of_truth": coverage_truth, "median_abs_mismatch_bias_z": median_bias_z,
            "n_with_se": int(has_se.sum()), "median_abs_z": median_z,
            "calibrated_median_abs_z": CALIBRATED_MEDIAN_Z,
            "mean_z": float(np.mean(z)) if z.size else np.nan,
            "sd_z": float(np.std(z, ddof=1)) if z.size > 1 else np.nan,
            "gross_limit": float(gross_error[p]), "n_gross": int(is_gross.sum()),
            "n_gross_in_average": n_gross_avg,
            "pass_p95": ok_p95, "pass_coverage": ok_cov, "pass_gross": n_gross_avg == 0,
            "pass": ok_p95 and ok_cov and n_gross_avg == 0,
        })
    table = pd.DataFrame(rows)
    any_gross = gross != ""
    rows.append({
        "parameter": "all", "unit": "", "n_runs": int(len(recovery)),
        "n_in_average": int(used.sum()), "n_gross": int(any_gross.sum()),
        "n_gross_in_average": int(np.sum(any_gross.to_numpy() & used)),
        "n_failed_flagged": int(recovery["failed"].sum()),
        "n_degenerate": int(recovery["degenerate"].sum()),
        "pass_p95": bool(table["pass_p95"].all()), "pass_coverage": bool(table["pass_coverage"].all()),
        "pass_gross": bool(table["pass_gross"].all()), "pass": bool(table["pass"].all()),
    })
    return pd.DataFrame(rows)


def coverage_interval(covered: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval [share] of a coverage of ``covered`` runs out of ``n`` (Wilson
    1927): how far a cohort's coverage may stray from its expectation by the binomial chance
    of which runs happen to miss. (nan, nan) for n = 0.

    The closed form of ``scipy.stats.binomtest(covered, n).proportion_ci(confidence,
    method="wilson")`` (Newcombe 1998), the same operations in the same order (bit for bit
    scipy's interval), without importing scipy.stats."""
    if n == 0:
        return np.nan, np.nan
    p = covered / n
    z = ndtri(0.5 + 0.5 * confidence)
    denom = 2 * (n + z**2)
    center = (2 * n * p + z**2) / denom
    delta = z / denom * math.sqrt(4 * n * p * (1 - p) + z**2)
    low = 0.0 if covered == 0 else center - delta
    high = 1.0 if covered == n else center + delta
    return float(low), float(high)


def cost_comparison(recoveries: dict[str, pd.DataFrame], gross_error: dict,
                    gross_z: float | None = None) -> pd.DataFrame:
    """validation/cost_comparison.tsv: recovery, coverage and failures per cost and parameter.

    ``recoveries``: cost name (eq5, ml) -> :func:`recovery_table` of the cohort fitted with it.
    Over all runs (failed ones included, so the costs are compared on the same runs): median
    and 95th percentile |error| (against the truth), coverage and median |z| (runs with an SE;
    against each cost's own pseudo-true value where the recovery tables have one) and the
    coverage of the truth, gross failures, and the runs flagged degenerate / failed by each
    cost.
    """
    rows = []
    for cost, rec in recoveries.items():
        gross = gross_failures(rec, gross_error, gross_z)
        for p in PARAMETERS:
            err, unit = absolute_error(rec, p)
            has_se = np.isfinite(rec[f"se_{p}"].to_numpy(float))
            rows.append({
                "cost": cost, "parameter": p, "unit": unit, "n_runs": int(len(rec)),
                "median_abs_error": float(np.median(err)),
                "p95_abs_error": float(np.percentile(err, 95)),
                "max_abs_error": float(np.max(err)),
                "coverage": float(rec.loc[has_se, f"{p}_covered"].mean()) if has_se.any()
                else np.nan,
                "coverage_of_truth": float(rec.loc[has_se, f"{p}_covered_truth"].mean())
                if has_se.any() and f"{p}_covered_truth" in rec else np.nan,
                "median_abs_z": float(np.median(np.abs(rec.loc[has_se, f"{p}_z"])))
                if has_se.any() else np.nan,
                "median_se": float(np.median(rec.loc[has_se, f"se_{p}"])) if has_se.any()
                else np.nan,
                "n_with_se": int(has_se.sum()),
                "n_gross": int(gross.str.contains(rf"\b{p}\b", regex=True).sum()),
                "n_degenerate": int(rec["degenerate"].sum()),
                "n_failed": int(rec["failed"].sum()),
            })
    return pd.DataFrame(rows)


def refit_runs(frf: pd.DataFrame, settings, low_vaf_pct: float) -> pd.DataFrame:
    """Fit every run of a cohort's FRF table again with ``settings`` (a bdft.fit.FitSettings,
    e.g. another ``cost``); returns a run table like identification/run_parameters.tsv
    (parameters, SEs, flags, ``vaf``, ``failed``, ``in_average``; spec parameter columns).

    ``frf``: the concatenated identification/batches/<batch>/<id>_frf.tsv tables. Runs sharing
    their lines are fitted in one batch (:func:`bdft.fit.fit_frfs`).
    """
    return _refit([_run_lines(frf)], settings, low_vaf_pct, polish_apart=False)


def refit_participants(frfs, settings, low_vaf_pct: float) -> pd.DataFrame:
    """:func:`refit_runs` of each participant's FRF lines (``frfs``: the
    identification/batches/<batch>_frf.tsv tables), concatenated in their order.

    The runs of all participants are screened and refined in one vectorised call of
    :func:`bdft.fit.fit_frfs` (each row stops on its own: the Python overhead of an iteration
    is paid once, not once per participant), and polished participant by participant (its
    ``groups``), as in their identification (bdft.identification.identify_participants): a
    participant's refit is bit for bit that of its own call. (One polish of all the cohort's
    runs would be one scipy problem whose cost grows faster than the number of runs: the 144
    runs of the default cohort in one problem take about 60 times as long as 18 problems of 8.)
    """
    # a table may hold several participants (an identification batch's): one part each
    parts = [_run_lines(own) for frf in frfs if len(frf)
             for _, own in frf.groupby("participant_id", sort=False)]
    return _refit(parts, settings, low_vaf_pct, polish_apart=True)


def _run_lines(frf: pd.DataFrame) -> list[tuple[dict, pd.DataFrame]]:
    """(the run's KEYS, its lines sorted by k) of every run of an FRF table, sorted by KEYS."""
    return [(dict(zip(KEYS, key, strict=True)), lines.sort_values("k"))
            for key, lines in frf.groupby(KEYS, sort=True)]


def _refit(parts, settings, low_vaf_pct: float, polish_apart: bool) -> pd.DataFrame:
    """The refit of the runs of ``parts`` (lists of :func:`_run_lines`), rows in their order:
    the runs sharing their lines in one :func:`bdft.fit.fit_frfs` call, polished part by part
    when ``polish_apart`` (else all together)."""
    from bdft import fit, identification

    groups = [run for part in parts for run in part]
    part_of = np.repeat(np.arange(len(parts)), [len(part) for part in parts])
    by_lines: dict[tuple, list[int]] = {}
    for i, (_, lines) in enumerate(groups):
        by_lines.setdefault(tuple(np.round(lines["omega"].to_numpy(float), 12)), []).append(i)
    rows: list[dict | None] = [None] * len(groups)
    for omega_key, members in by_lines.items():
        omega = np.array(omega_key)
        H = np.array([groups[i][1]["H_re"].to_numpy() + 1j * groups[i][1]["H_im"].to_numpy()
                      for i in members])
        sd = np.array([groups[i][1]["H_sd"].to_numpy(float) for i in members])
        dof = np.array([identification.remnant_dof(groups[i][1]) for i in members])
        labels = part_of[members] if polish_apart else None
        for i, res in zip(members, fit.fit_frfs(omega, H, sd, settings, dof, groups=labels),
                          strict=True):
            ids, lines = groups[i]
            U = lines["U_re"].to_numpy() + 1j * lines["U_im"].to_numpy()
            A = lines["A_re"].to_numpy() + 1j * lines["A_im"].to_numpy()
            H_model = models.frequency_response(settings.structure, res.params, omega)
            rows[i] = {**ids, "structure": settings.structure, **res.as_dict(),
                       "vaf": fit.variance_accounted_for(U, A, H_model)}
    table = pd.DataFrame(rows)
    table = models.classify_fits(table, settings.names, low_vaf_pct)
    return models.with_spec_parameters(table, settings.structure)


MODEL_INTERVAL_COLUMNS = ["level", "participant_id", "condition", "parameter", "estimate",
                          "ci_low", "ci_high", "truth_mean", "pseudo_truth_mean", "covered",
                          "covered_pseudo_truth"]
MODEL_COVERAGE_COLUMNS = ["level", "condition", "parameter", "n_intervals", "n_covered",
                          "coverage", "n_covered_pseudo_truth", "coverage_pseudo_truth"]


def model_interval_coverage(models_table: pd.DataFrame, estimates: pd.DataFrame,
                            truth: pd.DataFrame, pseudo_truth: pd.DataFrame | None = None,
                            levels: tuple[str, ...] = ("SA", "PP"),
                            ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Do the intervals of ``identification/models.tsv`` (``ci_low_<p>``, ``ci_high_<p>``) cover
    the participant's mean truth? Per model of ``levels`` and parameter, the truth is the mean of
    ``truth`` (truth/run_parameters.tsv) over the runs that entered the SA average
    (``in_average`` of ``estimates``, identification/run_parameters.tsv); with ``pseudo_truth``
    (:func:`pseudo_truth_of`) also the mean of the pseudo-true values, what the runs'
    estimates converge to under model mismatch. Returns (intervals, summary): one row per
    interval (:data:`MODEL_INTERVAL_COLUMNS`) and per level, condition and parameter, plus
    "all" (:data:`MODEL_COVERAGE_COLUMNS`)."""
    keys = ["participant_id", "session", "run", "condition"]
    est = estimates.copy()
    est["in_average"] = _flag(est["in_average"]) if "in_average" in est else True
    used = est.loc[est["in_average"], keys]
    params = list(PARAMETERS)
    means = {}
    for name, table in (("truth_mean", truth), ("pseudo_truth_mean", pseudo_truth)):
        if table is None:
            continue
        joined = used.merge(table[keys + params], on=keys, how="left")
        if joined[params].isna().any().any() and name == "truth_mean":
            missing = joined[joined[params].isna().any(axis=1)].iloc[0]
            raise ValueError(f"truth/run_parameters.tsv: no truth for {missing['participant_id']} "
                             f"{missing['session']} run {missing['run']} {missing['condition']}")
        means[name] = joined.groupby(["participant_id", "condition"])[params].mean()
    rows = []
    for row in models_table[models_table["level"].isin(levels)].to_dict("records"):
        key = (row["participant_id"], row["condition"])
        for p in params:
            low, high = row.get(f"ci_low_{p}", np.nan), row.get(f"ci_high_{p}", np.nan)
            out = {"level": row["level"], "participant_id": key[0], "condition": key[1],
                   "parameter": p, "estimate": row[p], "ci_low": low, "ci_high": high}
            for name in ("truth_mean", "pseudo_truth_mean"):
                value = (float(means[name].loc[key, p]) if name in means
                         and key in means[name].index else np.nan)
                out[name] = value
            out["covered"] = bool(low <= out["truth_mean"] <= high)
            out["covered_pseudo_truth"] = bool(low <= out["pseudo_truth_mean"] <= high)
            rows.append(out)
    intervals = pd.DataFrame(rows, columns=MODEL_INTERVAL_COLUMNS)
    summary = []
    for (level, condition, parameter), g in intervals.groupby(["level", "condition",
                                                               "parameter"], sort=True):
        summary.append(_coverage_row(level, condition, parameter, g))
    for level, g in intervals.groupby("level", sort=True):
        summary.append(_coverage_row(level, "all", "all", g))
    return intervals, pd.DataFrame(summary, columns=MODEL_COVERAGE_COLUMNS)


def _coverage_row(level, condition, parameter, g: pd.DataFrame) -> dict:
    n = int(g["ci_low"].notna().sum())
    ok = g["ci_low"].notna()
    covered = int(g.loc[ok, "covered"].sum())
    pseudo = int(g.loc[ok, "covered_pseudo_truth"].sum())
    return {"level": level, "condition": condition, "parameter": parameter, "n_intervals": n,
            "n_covered": covered, "coverage": covered / n if n else np.nan,
            "n_covered_pseudo_truth": pseudo,
            "coverage_pseudo_truth": pseudo / n if n else np.nan}

