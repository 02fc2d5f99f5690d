"""Power analysis of H2 (SA cancels better than OSFA, Part I III.G) on simulated designs.

Planning stage (docs/planning.md, rules in workflow/rules/planning.smk). The question: for a
design, how likely is a study of N participants to detect that individualised subject-average
(SA) models cancel more biodynamic feedthrough than the one-size-fits-all (OSFA) model, with the
test the pipeline uses (:func:`bdft.stats.h2_rows`: per condition a paired one-sided sign test
of the per-participant mean Eq. 6 reductions, SA - OSFA, Holm over the conditions, at
``alpha``)?

Method (pool resampling):

1. One pool of P simulated participants (:func:`bdft.simulate.simulate_cohort`, parameter
   source ``population``) is analysed once per participant with the package:
   :func:`pool_participant` validates the logs (:func:`bdft.io.validate_participant_runs`),
   identifies the identification runs (:func:`bdft.identification.identify_participant`: FRF of Eq. 3, fit
   of Eq. 5), averages them to the SA parameters (:func:`bdft.models.subject_average`) and keeps
   the line spectra U, A of the evaluation runs at the ten disturbance lines (evaluation session:
   :func:`bdft.cancel.extract_evaluation_features`; ``split``: the later identification-session
   runs of each condition, the earlier ones identify).
2. For each N, R cohorts of N distinct pool members are drawn (:func:`draw_cohorts`). A cohort's
   OSFA is the mean of its members' SA parameters (:func:`bdft.models.one_size_fits_all`); every
   member's SA and OSFA reduction is Eq. 6 in the frequency domain (exact continuous model at the
   disturbance lines, as ``cancellation/pursuit.tsv``), averaged over the member's evaluation
   runs (:func:`bdft.stats.pursuit_means`).
3. H2 is decided per cohort by the rule of :func:`bdft.stats.h2_rows` (:func:`h2_decisions`:
   the sign tests of :mod:`bdft.decisions`, Holm over the conditions). Power is the fraction
   of cohorts with the condition (or the hypothesis) accepted. Its CI resamples the pool too
   (``pool_resamples`` bootstrap pools); the binomial CI of the Monte-Carlo error alone
   (:func:`statsmodels.stats.proportion.proportion_confint`) is kept beside it.

The pool's members' fits are classified and failed fits left out of their SA, as in
build_models; the design's heavy tail (the session-2 gain-change override) is kept. Cohorts of
the same N share members (expected overlap N^2/P); power at N close to P would be biased
towards the pool's own verdict.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from bdft import cancel, identification, io, models, signals, stats

EVALUATIONS = ("session", "split")
"""``session``: evaluate on the design's evaluation session; ``split``: cross-validation within
the identification session (first runs of each condition identify, the rest evaluate)."""

BASE_SIMULATOR_OPTIONS = {
    "parameter_source": "population",
}
"""Simulator options of every pool, under the power block's ``options``. The design's
session-2 gain-change override (the heavy tail of the thesis' sub-18) is kept (issue 25): a
pool without its tail overstates the power of the test the cohort is decided by."""

BOTH = "both"
"""Row of :func:`power_table`: H2 detected in every condition (same cohorts)."""
BOTH_NONE_WORSE = "both_none_worse"
"""Row of :func:`power_table`: detected in every condition and no member worse under SA in any
condition: the full "accepted" of :func:`bdft.stats.h2_rows`."""

POWER_COLUMNS = ["design", "evaluation", "condition", "n_participants", "n_cohorts",
                 "n_detected", "power", "ci_low", "ci_high", "mc_ci_low", "mc_ci_high",
                 "pool_resamples", "alpha", "ci_method", "pool_size", "median_difference_pp",
                 "mean_fraction_worse"]
LINE_COLUMNS = ["participant_id", "session", "run", "condition", "k", "omega", "U_re", "U_im",
                "A_re", "A_im"]

_RESPONSES = {
    "gain_msd_delay": models.gain_msd_delay_response,
    "mass_spring_damper_delay": models.mass_spring_damper_delay_response,
}


# --------------------------------------------------------------------------------------------
# Settings


def simulator_config(power: Mapping) -> dict:
    """The ``simulate:`` block of the pool (bdft.simulate.simulate_cohort) from the power block.

    Design, seed and pool size from the block; the evaluation session is simulated only for
    ``evaluation: session``; ``options`` go over :data:`BASE_SIMULATOR_OPTIONS` key by key.
    """
    options = _merge(BASE_SIMULATOR_OPTIONS, power.get("options") or {})
    out = {
        "design": power["design"], "seed": int(power["seed"]),
        "n_participants": int(power["pool_size"]),
        "evaluation_session": power.get("evaluation", "session") == "session",
        "options": options,
    }
    if power.get("runs_per_condition") is not None:
        out["runs_per_condition"] = int(power["runs_per_condition"])
    return out


def _merge(base: Mapping, new: Mapping) -> dict:
    out = {k: (dict(v) if isinstance(v, Mapping) else v) for k, v in base.items()}
    for k, v in new.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping) and k != "gain_change_override":
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


# --------------------------------------------------------------------------------------------
# Step 1: one pool participant


def split_runs(runs: pd.DataFrame, n_identify: int | None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Cross-validation split of identification runs (one row per run and condition).

    Per participant and condition, runs in run order: the first ``n_identify`` (default: half,
    rounded down) identify, the others evaluate. Returns (identify, evaluate).
    """
    ident, evaluate = [], []
    for _, grp in runs.sort_values("run").groupby(["participant_id", "condition"], sort=True):
        k = len(grp) // 2 if n_identify is None else int(n_identify)
        if not 0 < k < len(grp):
            raise ValueError(f"{grp['participant_id'].iloc[0]} {grp['condition'].iloc[0]}: "
                             f"{len(grp)} runs cannot be split into {k} identification runs "
                             "and at least one evaluation run")
        ident.append(grp.iloc[:k])
        evaluate.append(grp.iloc[k:])
    cols = runs.columns
    return (pd.concat(ident, ignore_index=True) if ident else runs.iloc[0:0][cols],
            pd.concat(evaluate, ignore_index=True) if evaluate else runs.iloc[0:0][cols])


def _lines_from_frf(frf_table: pd.DataFrame) -> pd.DataFrame:
    return frf_table[LINE_COLUMNS].copy()


def _lines_from_features(runs: list[dict], conditions: Mapping, line_n: np.ndarray,
                         measurement_time_s: float) -> pd.DataFrame:
    rows = []
    for r in runs:
        if r["task"] != "pursuit" or r["kind"] != "motion" or r["condition"] not in conditions:
            continue
        n = int(r["window_stop_sample"]) - int(r["window_start_sample"])
        fs = float(r["sampling_frequency"])
        bins = cancel._line_bins(n, fs, measurement_time_s, line_n, r["condition"])
        omega = cancel.bin_omega(n, fs)[bins]
        # line amplitudes 2X/N like the FRF table (the features are X/N); Eq. 6 is a ratio
        U, A = 2.0 * np.asarray(r["U"])[bins], 2.0 * np.asarray(r["A"])[bins]
        rows.append(pd.DataFrame({
            "participant_id": r["participant_id"], "session": r["session"], "run": int(r["run"]),
            "condition": r["condition"], "k": np.arange(1, bins.size + 1), "omega": omega,
            "U_re": U.real, "U_im": U.imag, "A_re": A.real, "A_im": A.imag,
        }))
    return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame(columns=LINE_COLUMNS)


def pool_participant(participant_dir, participant_id: str, config: Mapping, evaluation: str = "session",
                     n_identify: int | None = None, log=None, with_fits: bool = False):
    """Analyse one pool participant as the pipeline does; returns (sa, lines).

    ``config``: the workflow config (conditions, sessions, signals, qc, fit, model, frf, step).
    ``sa``: :func:`bdft.models.subject_average` of the participant's identification fits
    (level, participant_id, condition, the structure's parameters, n_runs). ``lines``: the
    evaluation runs' line spectra at the disturbance lines (:data:`LINE_COLUMNS`; line
    amplitudes 2X/N of the measurement window, U [mm], A [m/s^2], as in the FRF table).
    With ``with_fits`` also the per-run fits (third element), for :func:`build_run_pools`.
    """
    if evaluation not in EVALUATIONS:
        raise ValueError(f"evaluation must be one of {EVALUATIONS}, not {evaluation!r}")
    settings = {k: config[k] for k in ("qc", "signals", "conditions") if k in config}
    index = io.validate_participant_runs(participant_dir, participant_id, settings,
                                         on_invalid=config.get("on_invalid_run", "error"))
    ident = identification.IdentificationSettings.from_config(config)
    runs = identification.identification_runs(index, ident.session, ident.conditions)
    if evaluation == "split":
        runs, evaluate = split_runs(runs, n_identify)
        frf_eval, _ = identification.identify_participant(evaluate, ident, log=log)
        lines = _lines_from_frf(frf_eval)
    _, fits = identification.identify_participant(runs, ident, log=log)
    names = models.STRUCTURES[ident.fit.structure]
    # failed fits classified and kept out of the average, as build_models does (issue 25)
    averaging = config.get("averaging", {})
    fits = models.classify_fits(fits, names, float(averaging.get("low_vaf_pct", 70.0)),
                                bool(averaging.get("include_failed", False)))
    sa = models.subject_average(fits, names)
    if evaluation == "session":
        step = config.get("step", {})
        features = cancel.extract_evaluation_features(
            index, config["sessions"]["evaluation"], config["conditions"],
            dwell_s=step.get("dwell_s", 3.0), endpoint_window_s=step.get("endpoint_window_s", 1.5),
            read_run=io.read_run, read_sidecar=io.read_sidecar)
        lines = _lines_from_features(_feature_rows(features), config["conditions"],
                                     signals.condition_bins(ident.forcing, config["conditions"],
                                                            "disturbance"),
                                     ident.measurement_time_s)
    lines = lines.sort_values(["participant_id", "session", "condition", "run", "k"]) \
        .reset_index(drop=True)
    if with_fits:
        keep = [*models.KEYS, *names]
        return sa, lines, fits[keep].sort_values(list(models.KEYS)).reset_index(drop=True)
    return sa, lines


def _feature_rows(arrays: Mapping[str, np.ndarray]) -> list[dict]:
    """The run rows of :func:`bdft.cancel.extract_evaluation_features` with U and A attached
    (what :func:`bdft.cancel.read_evaluation_features` returns from the npz)."""
    import json

    table = json.loads(str(arrays["runs"]))
    for row in table:
        for name in ("U", "A"):
            key = f"{row['key']}_{name}"
            if key in arrays:
                row[name] = np.asarray(arrays[key]).astype(complex)
    return table


# --------------------------------------------------------------------------------------------
# Step 2: the pool as arrays, cohorts, reductions


def responses(structure: str, theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """H(j omega) of ``structure`` for parameter vectors ``theta`` (..., n_parameters) at
    ``omega`` (L,): shape (..., L). Vectorised :func:`bdft.models.frequency_response`."""
    theta = np.asarray(theta, dtype=float)
    if theta.shape[-1] != len(models.STRUCTURES[structure]):
        raise ValueError(f"{structure} has {len(models.STRUCTURES[structure])} parameters, "
                         f"got {theta.shape[-1]}")
    args = [theta[..., i, None] for i in range(theta.shape[-1])]
    return _RESPONSES[structure](np.asarray(omega, dtype=float), *args)


def reduction_pct(U: np.ndarray, A: np.ndarray, H: np.ndarray) -> np.ndarray:
    """Eq. 6 over the last axis (the disturbance lines), broadcast over the others [%].

    Vectorised :func:`bdft.cancel.feedthrough_variance_reduction` of
    :func:`bdft.cancel.cancelled_spectrum`: 100 (Var u_fd - Var u_fd,can) / Var u_fd.
    """
    U = np.asarray(U)
    v_meas = np.sum(2.0 * np.abs(U) ** 2, axis=-1)
    v_can = np.sum(2.0 * np.abs(cancel.cancelled_spectrum(U, A, H)) ** 2, axis=-1)
    return 100.0 * (v_meas - v_can) / v_meas


class Pool:
    """One condition's pool as arrays.

    ``ids`` (P,), ``theta`` (P, n_parameters) SA parameters, ``U``, ``A`` (P, runs, L) line
    spectra of the evaluation runs (NaN-padded when participants have fewer runs), ``omega``
    (L,) and ``sa_reduction`` (P,): each participant's mean SA reduction over their runs.
    """

    def __init__(self, ids, theta, U, A, omega, structure: str):
        self.ids = list(ids)
        self.theta = np.asarray(theta, dtype=float)
        self.U, self.A = np.asarray(U, dtype=complex), np.asarray(A, dtype=complex)
        self.omega = np.asarray(omega, dtype=float)
        self.structure = structure
        H_sa = responses(structure, self.theta[:, None, :], self.omega)  # (P, 1, L)
        self.sa_reduction = np.nanmean(reduction_pct(self.U, self.A, H_sa), axis=1)

    def osfa_reduction(self, members: np.ndarray) -> np.ndarray:
        """(R, N) mean OSFA reduction of each member, the OSFA of each cohort (row of
        ``members``) being the mean of its members' SA parameters."""
        members = np.asarray(members, dtype=int)
        osfa = self.theta[members].mean(axis=1)  # (R, n_parameters)
        H = responses(self.structure, osfa[:, None, None, :], self.omega)  # (R, 1, 1, L)
        return np.nanmean(reduction_pct(self.U[members], self.A[members], H), axis=2)

    def differences(self, members: np.ndarray) -> np.ndarray:
        """(R, N) SA - OSFA mean reduction [percentage points] of each cohort member."""
        return self.sa_reduction[np.asarray(members, dtype=int)] - self.osfa_reduction(members)


def participants_in_every_condition(models_table: pd.DataFrame, lines: pd.DataFrame,
                                    conditions: Sequence[str], what: str) -> list[str]:
    """The participants (sorted) with rows of ``models_table`` (their ``what``, e.g. "an SA
    model") and evaluation lines in **every** condition; raises when there are none."""
    keep = None
    for c in conditions:
        have = set(models_table.loc[models_table["condition"] == c, "participant_id"]) & \
            set(lines.loc[lines["condition"] == c, "participant_id"])
        keep = have if keep is None else keep & have
    ids = sorted(keep or [])
    if not ids:
        raise ValueError(f"no pool participant has {what} and evaluation runs in every condition")
    return ids


def build_pools(sa: pd.DataFrame, lines: pd.DataFrame, conditions: Sequence[str],
                structure: str) -> dict[str, Pool]:
    """Per condition a :class:`Pool` of the participants that have an SA model and evaluation
    runs in **every** condition (so that a cohort is the same people in all conditions)."""
    names = list(models.STRUCTURES[structure])
    ids = participants_in_every_condition(sa, lines, conditions, "an SA model")
    pools = {}
    for c in conditions:
        s = sa[sa["condition"] == c].set_index("participant_id").loc[ids]
        ln = lines[lines["condition"] == c].sort_values(["participant_id", "session", "run", "k"])
        omega = np.sort(ln["omega"].unique())
        n_lines = omega.size
        per_pid = {pid: g for pid, g in ln.groupby("participant_id", sort=True)}
        n_runs = max(len(per_pid[p]) // n_lines for p in ids)
        U = np.full((len(ids), n_runs, n_lines), np.nan, dtype=complex)
        A = np.full_like(U, np.nan)
        for i, pid in enumerate(ids):
            g = per_pid[pid]
            runs = g[["session", "run"]].drop_duplicates()
            for j, (session, run) in enumerate(runs.itertuples(index=False)):
                r = g[(g["session"] == session) & (g["run"] == run)].sort_values("omega")
                if len(r) != n_lines or not np.allclose(r["omega"].to_numpy(), omega):
                    raise ValueError(f"{pid} {c} run {run}: lines differ from the pool's")
                U[i, j] = r["U_re"].to_numpy() + 1j * r["U_im"].to_numpy()
                A[i, j] = r["A_re"].to_numpy() + 1j * r["A_im"].to_numpy()
        pools[c] = Pool(ids, s[names].to_numpy(float), U, A, omega, structure)
    return pools


def draw_cohorts(pool_size: int, n: int, n_cohorts: int, seed: int) -> np.ndarray:
    """(n_cohorts, n) indices of n distinct pool members per cohort, seeded by (seed, n) so
    that changing the N grid changes no other N's cohorts."""
    if not 0 < n <= pool_size:
        raise ValueError(f"cohorts of {n} participants cannot be drawn from a pool of {pool_size}")
    rng = np.random.default_rng([int(seed), int(n)])
    return np.argsort(rng.random((int(n_cohorts), int(pool_size))), axis=1)[:, :n]


# --------------------------------------------------------------------------------------------
# Step 3: the decision and the power table


def h2_detected(differences: np.ndarray, alpha: float) -> np.ndarray:
    """(R,) bool: H2 accepted in each cohort (row of SA - OSFA ``differences``) of one
    condition alone: the sign test of median > 0 at ``alpha`` (:func:`bdft.decisions.h2_row_p`;
    with several conditions :func:`h2_decisions` adds Holm)."""
    from bdft import decisions

    d = np.asarray(differences, dtype=float)[..., None]
    n = np.sum(np.isfinite(d), axis=-2)[..., 0]
    p = decisions.sign_test_p(d, 0.0, "greater")[..., 0]
    return (n >= stats.MIN_N_TEST) & (p < alpha)


def h2_decisions(differences: Mapping[str, np.ndarray], alpha: float,
                 margin_pp: float = stats.H2_MARGIN_PP) -> tuple[np.ndarray, np.ndarray]:
    """H2 decided per cohort as the cohort is (:func:`bdft.stats.h2_rows`): the sign tests of
    :func:`bdft.decisions.h2_row_p` on each condition's SA - OSFA ``differences`` (R, N), Holm
    over the conditions. Returns (row outcomes (R, conditions), outcome (R,))."""
    from bdft import decisions

    d = np.stack([np.asarray(v, dtype=float) for v in differences.values()], axis=-1)
    n = np.sum(np.isfinite(d), axis=-2)
    _, _, rows, overall = decisions.decide(*decisions.h2_row_p(d, margin_pp), alpha,
                                           min_n=stats.MIN_N_TEST, n=n)
    return rows, overall


def proportion_ci(count: int, nobs: int, confidence: float = 0.95, method: str = "wilson"):
    """Binomial CI of count/nobs (statsmodels ``proportion_confint``; wilson or beta =
    Clopper-Pearson)."""
    from statsmodels.stats.proportion import proportion_confint

    low, high = proportion_confint(count, nobs, alpha=1.0 - confidence, method=method)
    # exact ends where the interval touches them (the Wilson formula leaves ~1e-18 at 0)
    low = 0.0 if count == 0 else min(float(low), count / nobs)
    high = 1.0 if count == nobs else max(float(high), count / nobs)
    return low, high


def _detections(pools, conditions, members, alpha, margin_pp):
    """Per condition the cohorts' acceptance (Holm over the conditions), every condition's
    (the hypothesis accepted), the members worse under SA and the cohorts' median difference."""
    diffs = {c: pools[c].differences(members) for c in conditions}
    rows, overall = h2_decisions(diffs, alpha, margin_pp)
    detected = {c: rows[:, j] == "accepted" for j, c in enumerate(conditions)}
    worse = {c: diffs[c] < 0 for c in conditions}
    medians = {c: np.median(diffs[c], axis=1) for c in conditions}
    return detected, overall == "accepted", worse, medians


def power_table(pools: Mapping[str, Pool], n_grid: Sequence[int], n_cohorts: int, seed: int,
                alpha: float, design: str = "", evaluation: str = "session",
                ci_method: str = "wilson", log=None, margin_pp: float = stats.H2_MARGIN_PP,
                pool_resamples: int = 0) -> pd.DataFrame:
    """Power of H2 per N and condition, plus the rows ``both`` (H2 accepted: every condition)
    and ``both_none_worse`` (and no member worse under SA in any condition).

    H2 is decided per cohort by the rule the cohort is decided by (:func:`h2_decisions`: sign
    tests, Holm over the conditions, ``margin_pp``). The same cohorts (member indices) serve
    every condition. ``mc_ci_low``/``mc_ci_high``: the binomial (``ci_method``) CI of the
    Monte-Carlo error given the pool. ``ci_low``/``ci_high``: with ``pool_resamples`` > 0 the
    percentile interval of the power over that many bootstrap pools (the pool's members
    resampled with replacement, new cohorts drawn from each: the pool's own sampling error
    too; issue 25), else the binomial CI. Columns :data:`POWER_COLUMNS`;
    ``median_difference_pp``: median over cohorts of the cohort's median SA - OSFA difference;
    ``mean_fraction_worse``: mean over cohorts of the fraction of members worse under SA
    (for the combined rows, worse in any condition).
    """
    conditions = list(pools)
    pool_size = len(pools[conditions[0]].ids)
    rows = []
    for n in sorted({int(x) for x in n_grid}):
        members = draw_cohorts(pool_size, n, n_cohorts, seed)
        detected, all_detected, worse, medians = _detections(pools, conditions, members, alpha,
                                                             margin_pp)
        any_worse = np.any([worse[c] for c in conditions], axis=0)  # (R, N)
        resampled = {c: [] for c in [*conditions, BOTH, BOTH_NONE_WORSE]}
        rng = np.random.default_rng([int(seed), int(n), 25])
        for _ in range(int(pool_resamples)):
            boot = rng.integers(0, pool_size, pool_size)
            # distinct pool slots; a member resampled twice may sit twice in a cohort
            m = boot[draw_cohorts(pool_size, n, n_cohorts, int(rng.integers(2**31)))]
            det_b, all_b, worse_b, _ = _detections(pools, conditions, m, alpha, margin_pp)
            for c in conditions:
                resampled[c].append(det_b[c].mean())
            resampled[BOTH].append(all_b.mean())
            none = ~np.any([worse_b[c] for c in conditions], axis=0).any(axis=1)
            resampled[BOTH_NONE_WORSE].append((all_b & none).mean())
        outcomes = {c: (detected[c], float(np.median(medians[c])), float(worse[c].mean()))
                    for c in conditions}
        mean_median = float(np.median(np.mean([medians[c] for c in conditions], axis=0)))
        outcomes[BOTH] = (all_detected, mean_median, float(any_worse.mean()))
        outcomes[BOTH_NONE_WORSE] = (all_detected & ~any_worse.any(axis=1), mean_median,
                                     float(any_worse.mean()))
        for c, (hit, med, frac) in outcomes.items():
            k = int(hit.sum())
            mc_low, mc_high = proportion_ci(k, len(hit), method=ci_method)
            low, high = ((float(np.percentile(resampled[c], 2.5)),
                          float(np.percentile(resampled[c], 97.5)))
                         if pool_resamples else (mc_low, mc_high))
            rows.append({"design": design, "evaluation": evaluation, "condition": c,
                         "n_participants": n, "n_cohorts": len(hit), "n_detected": k,
                         "power": k / len(hit), "ci_low": min(low, k / len(hit)),
                         "ci_high": max(high, k / len(hit)), "mc_ci_low": mc_low,
                         "mc_ci_high": mc_high, "pool_resamples": int(pool_resamples),
                         "alpha": alpha, "ci_method": ci_method, "pool_size": pool_size,
                         "median_difference_pp": med, "mean_fraction_worse": frac})
        if log is not None:
            log.info("N = %d: %s", n, ", ".join(f"{c} {outcomes[c][0].mean():.3f}" for c in outcomes))
    order = {c: i for i, c in enumerate([*conditions, BOTH, BOTH_NONE_WORSE])}
    table = pd.DataFrame(rows, columns=POWER_COLUMNS)
    return table.sort_values(["condition", "n_participants"], key=lambda s: s.map(order)
                             if s.name == "condition" else s).reset_index(drop=True)


def pool_summary(pools: Mapping[str, Pool], alpha: float) -> pd.DataFrame:
    """The whole pool as one cohort (its own OSFA): per condition the median SA and OSFA
    reductions, the median SA - OSFA difference, the fraction worse under SA and the H2 sign
    test's p (median > 0)."""
    from bdft import decisions

    rows = []
    for c, pool in pools.items():
        everyone = np.arange(len(pool.ids))[None, :]
        osfa = pool.osfa_reduction(everyone)[0]
        d = pool.sa_reduction - osfa
        test = {"p_value": float(decisions.sign_test_p(d[:, None], 0.0, "greater")[0])}
        rows.append({"condition": c, "n_participants": len(pool.ids),
                     "median_sa_reduction_pct": float(np.median(pool.sa_reduction)),
                     "median_osfa_reduction_pct": float(np.median(osfa)),
                     "median_difference_pp": float(np.median(d)),
                     "mean_difference_pp": float(np.mean(d)),
                     "sd_difference_pp": float(np.std(d, ddof=1)) if d.size > 1 else np.nan,
                     "fraction_worse": float(np.mean(d < 0)),
                     "p_value": test["p_value"], "alpha": alpha})
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------------------------
# Figure


CI_NAMES = {"wilson": "Wilson", "beta": "Clopper-Pearson"}
DESIGN_N = {"khoshnewiszadeh2020": 18, "mobertz2017": 16}
"""Participants of the study each design reproduces (drawn as a reference line)."""


def plot_power(table: pd.DataFrame, path, target: float = 0.8, title: str = "",
               reference_n: int | None = None) -> None:
    """Power against the number of participants: one line per condition (and ``both``) with
    its CI band, the ``target`` power as a dashed line, the first grid N at which each curve
    reaches it in the legend, and ``reference_n`` (default the design's study size,
    :data:`DESIGN_N`) as a dotted vertical line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 4.8), dpi=150)
    n_cond = len(set(table["condition"]) - {BOTH, BOTH_NONE_WORSE})
    every = "both conditions" if n_cond == 2 else f"all {n_cond} conditions"
    labels = {BOTH: every, BOTH_NONE_WORSE: f"{every}, no participant worse under SA"}
    # combined rows dashed and beneath, so that a condition curve they coincide with stays visible
    styles = {BOTH: {"color": "black", "lw": 1.4, "ls": "--", "zorder": 2},
              BOTH_NONE_WORSE: {"color": "0.5", "lw": 1.2, "ls": ":", "zorder": 2}}
    palette = iter(plt.rcParams["axes.prop_cycle"].by_key()["color"])
    conditions = list(dict.fromkeys(table["condition"]))
    for c in conditions:
        t = table[table["condition"] == c].sort_values("n_participants")
        style = styles.get(c, {"color": next(palette), "lw": 1.8, "zorder": 3})
        reach = t.loc[t["power"] >= target, "n_participants"]
        where = f"\u2265 {target:.0%} from N = {int(reach.iloc[0])}" if len(reach) else \
            f"< {target:.0%} up to N = {int(t['n_participants'].max())}"
        ax.fill_between(t["n_participants"], t["ci_low"], t["ci_high"], color=style["color"],
                        alpha=0.15, lw=0, zorder=1)
        ax.plot(t["n_participants"], t["power"], marker="o", ms=3.5,
                label=f"{labels.get(c, c)} ({where})", **style)
    ax.axhline(target, color="0.2", ls="-.", lw=1, zorder=2)
    ax.text(table["n_participants"].min(), target + 0.015, f"{target:.0%} power", color="0.2",
            fontsize=8, va="bottom")
    r = table.iloc[0]
    if reference_n is None:
        reference_n = DESIGN_N.get(str(r["design"]))
    if reference_n is not None:
        ax.axvline(reference_n, color="0.4", ls=":", lw=1)
        ax.text(reference_n, 0.03, f"study N = {reference_n} ", rotation=90, color="0.35",
                fontsize=7.5, ha="right", va="bottom")
    ax.set_xlabel("participants per study N")
    ax.set_ylabel("P(H2 detected: SA > OSFA)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xticks(sorted(table["n_participants"].unique()))
    ax.grid(alpha=0.3)
    ax.set_title(title or f"H2 power, design {r['design']} ({r['evaluation']} evaluation), "
                 f"paired sign tests, Holm over the conditions, alpha = {r['alpha']:g}",
                 fontsize=9, loc="left")
    ax.legend(fontsize=7.5, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    resamples = int(r["pool_resamples"]) if "pool_resamples" in r and pd.notna(
        r["pool_resamples"]) else 0
    band = (f"95 % CI over {resamples} bootstrap pools" if resamples else
            f"95 % {CI_NAMES.get(r['ci_method'], r['ci_method'])} CI")
    note = (f"{int(r['n_cohorts'])} cohorts per N drawn from a pool of {int(r['pool_size'])} "
            f"simulated participants; bands: {band} of the power.")
    if table["n_participants"].min() <= 5:
        note += ("\nN < 6: the exact one-sided sign test's p is at least 2^-N (1/32 at N = 5), "
                 "doubled by Holm: never below 0.05.")
    ax.text(1.02, 0.0, note, transform=ax.transAxes, fontsize=7, color="0.35", va="bottom",
            wrap=True)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


# --------------------------------------------------------------------------------------------
# PP and the number of identification runs as design variables (issue 15)

RUNS_POWER_COLUMNS = ["design", "evaluation", "condition", "model", "n_participants", "n_runs",
                      "n_cohorts", "n_detected", "power", "ci_low", "ci_high", "alpha",
                      "ci_method", "pool_size", "median_difference_pp"]
POWER_MODELS = ("SA", "PP")
"""Models whose "beats OSFA" power :func:`runs_power_table` computes."""


class RunPool:
    """One condition's pool with every participant's run fits (for SA(n), PP(n), OSFA(n)).

    ``ids`` (P,), ``theta`` (P, R, n_parameters) run parameters (NaN-padded), ``usable``
    (P, R) runs PP may use, ``U``, ``A`` (P, E, L) evaluation line spectra (NaN-padded),
    ``omega`` (L,).
    """

    def __init__(self, ids, theta, usable, U, A, omega, structure: str):
        self.ids = list(ids)
        self.theta = np.asarray(theta, dtype=float)
        self.usable = np.asarray(usable, dtype=bool)
        self.U, self.A = np.asarray(U, dtype=complex), np.asarray(A, dtype=complex)
        self.omega = np.asarray(omega, dtype=float)
        self.structure = structure

    @property
    def runs(self) -> np.ndarray:
        """(P,) identification runs of each participant."""
        return np.isfinite(self.theta).all(axis=-1).sum(axis=1)


def build_run_pools(fits: pd.DataFrame, lines: pd.DataFrame, conditions: Sequence[str],
                    structure: str, bounds=None, bound_tolerance: float = 0.001
                    ) -> dict[str, RunPool]:
    """Per condition a :class:`RunPool` of the participants with run fits and evaluation runs
    in **every** condition. ``fits``: the pool's per-run fits (participant_id, session, run,
    condition, the structure's parameters); ``lines``: as for :func:`build_pools`;
    ``bounds``: (lower, upper) of the fit for :func:`bdft.models.pp_usable_runs`."""
    names = list(models.STRUCTURES[structure])
    ids = participants_in_every_condition(fits, lines, conditions, "run fits")
    lower, upper = bounds if bounds is not None else (None, None)
    fits = fits.assign(_usable=models.pp_usable_runs(fits, structure, lower, upper,
                                                     bound_tolerance))
    pools = {}
    for c in conditions:
        f = fits[(fits["condition"] == c) & fits["participant_id"].isin(ids)]
        f = f.sort_values(["participant_id", "session", "run"])
        R = int(f.groupby("participant_id").size().max())
        theta = np.full((len(ids), R, len(names)), np.nan)
        usable = np.zeros((len(ids), R), dtype=bool)
        for i, (_, g) in enumerate(f.groupby("participant_id", sort=True)):
            theta[i, : len(g)] = g[names].to_numpy(float)
            usable[i, : len(g)] = g["_usable"].to_numpy(bool)
        sa = pd.DataFrame({"participant_id": ids, "condition": c,
                           **{n: np.nanmean(theta[:, :, j], axis=1) for j, n in enumerate(names)}})
        line_pool = build_pools(sa, lines, [c], structure)[c]  # the evaluation spectra
        pools[c] = RunPool(ids, theta, usable, line_pool.U, line_pool.A, line_pool.omega,
                           structure)
    return pools


def draw_run_subsets(run_counts: np.ndarray, n_runs: int, seed) -> np.ndarray:
    """(R, N, Rmax) boolean: ``n_runs`` random runs of each member of each cohort
    (``run_counts`` (R, N)); all of a member's runs when they have at most ``n_runs``."""
    counts = np.asarray(run_counts, dtype=int)
    R_max = int(counts.max())
    rng = np.random.default_rng(seed)
    keys = rng.random((*counts.shape, R_max))
    keys[np.arange(R_max) >= counts[..., None]] = np.inf
    rank = np.argsort(np.argsort(keys, axis=-1), axis=-1)
    return rank < np.minimum(n_runs, counts)[..., None]


def signed_rank_detected(differences: np.ndarray, alpha: float) -> np.ndarray:
    """(R,) bool: the one-sided paired Wilcoxon signed-rank test of each row of ``differences``
    (R, N) finds the mean above 0 at ``alpha`` (scipy.stats.wilcoxon along the rows, as
    :func:`h2_detected` row by row; rows with fewer than 3 values or all zeros: not detected)."""
    from scipy import stats as sps

    d = np.asarray(differences, dtype=float)
    out = np.zeros(d.shape[0], dtype=bool)
    testable = (d.shape[1] >= stats.MIN_N_TEST) & np.isfinite(d).all(axis=1) & (d != 0).any(axis=1)
    if testable.any():
        with np.errstate(all="ignore"):
            p = sps.wilcoxon(d[testable], axis=1, alternative="greater").pvalue
        out[testable] = np.asarray(p) < alpha
    return out


def cohort_components(pool: RunPool, members: np.ndarray) -> tuple:
    """PP's variance components (between, within, change 0) per parameter on the pooling scale
    for each cohort (rows of ``members`` (R, N)), from all of its members' usable runs: as the
    workflow's ``pp_components.tsv`` from the whole identification session, which the run budget
    uses for every n, so that PP(1) pools too (method of moments,
    :func:`bdft.models.moment_variance_components_batch`). Shapes (R, P)."""
    theta = pool.theta[members]
    full = pool.usable[members] & np.isfinite(theta).all(axis=-1)
    Z = models.to_pooling_scale(pool.structure, np.where(np.isfinite(theta), theta, 1.0))
    _, between, within = models.moment_variance_components_batch(Z, full)
    return between, within, np.zeros_like(between)


def runs_power_table(pools: Mapping[str, RunPool], n_grid: Sequence[int],
                     runs_grid: Sequence[int], n_cohorts: int, seed: int, alpha: float,
                     model_names: Sequence[str] = POWER_MODELS, design: str = "",
                     evaluation: str = "session", ci_method: str = "wilson",
                     log=None, margin_pp: float = stats.H2_MARGIN_PP,
                     leave_one_out: bool = True) -> pd.DataFrame:
    """Power of "model beats OSFA" (model SA or PP) per N participants, n identification runs
    and condition, plus the row ``both`` (detected in every condition).

    For each N the cohorts of :func:`draw_cohorts` (the same for every n and condition); for
    each n every member's model is rebuilt from n random runs (:func:`draw_run_subsets`,
    seeded by (seed, N, n, condition)): SA(n), the cohort's OSFA(n) and PP(n) of
    :func:`bdft.budget.subset_models` (shrinkage with the cohort's variance components from all
    its members' runs, :func:`cohort_components`, as the run budget: PP(1) is not SA(1); OSFA
    and PP centred without the member, ``leave_one_out``, as the cancellation); Eq. 6 on the
    member's evaluation runs; H2's rule on model - OSFA (:func:`h2_decisions`, Holm over the
    conditions; ``both``: the hypothesis accepted).
    Columns :data:`RUNS_POWER_COLUMNS`.
    """
    from bdft import budget

    conditions = list(pools)
    pool_size = len(pools[conditions[0]].ids)
    rows = []
    for n in sorted({int(x) for x in n_grid}):
        members = draw_cohorts(pool_size, n, n_cohorts, seed)
        for n_runs in sorted({int(x) for x in runs_grid}):
            detected: dict[str, dict[str, np.ndarray]] = {m: {} for m in model_names}
            medians: dict[str, dict[str, np.ndarray]] = {m: {} for m in model_names}
            diffs: dict[str, dict[str, np.ndarray]] = {}
            for ci, c in enumerate(conditions):
                pool = pools[c]
                theta = pool.theta[members]  # (R, N, Rmax, P)
                chosen = draw_run_subsets(pool.runs[members], n_runs, [seed, n, n_runs, ci])
                built = budget.subset_models(theta, chosen, pool.structure, pool.usable[members],
                                             leave_one_out, cohort_components(pool, members))
                red = {}
                for level in {*model_names, "OSFA"}:
                    X = built[level].reshape(-1, theta.shape[-1])
                    H = responses(pool.structure, X, pool.omega).reshape(
                        *members.shape, 1, pool.omega.size)
                    red[level] = np.nanmean(reduction_pct(pool.U[members], pool.A[members], H),
                                            axis=-1)
                for m in model_names:
                    d = red[m] - red["OSFA"]
                    diffs.setdefault(m, {})[c] = d
                    medians[m][c] = np.median(d, axis=1)
            accepted = {}
            for m in model_names:
                rows_m, overall = h2_decisions(diffs[m], alpha, margin_pp)
                accepted[m] = overall == "accepted"
                for j, c in enumerate(conditions):
                    detected[m][c] = rows_m[:, j] == "accepted"
            for m in model_names:
                outcomes = {c: (detected[m][c], float(np.median(medians[m][c])))
                            for c in conditions}
                outcomes[BOTH] = (accepted[m],
                                  float(np.median(np.mean([medians[m][c] for c in conditions],
                                                          axis=0))))
                for c, (hit, med) in outcomes.items():
                    k = int(hit.sum())
                    low, high = proportion_ci(k, len(hit), method=ci_method)
                    rows.append({"design": design, "evaluation": evaluation, "condition": c,
                                 "model": m, "n_participants": n, "n_runs": n_runs,
                                 "n_cohorts": len(hit), "n_detected": k, "power": k / len(hit),
                                 "ci_low": low, "ci_high": high, "alpha": alpha,
                                 "ci_method": ci_method, "pool_size": pool_size,
                                 "median_difference_pp": med})
            if log is not None:
                log.info("N = %d, n = %d runs: %s", n, n_runs, ", ".join(
                    f"{m} {np.mean(np.all([detected[m][c] for c in conditions], axis=0)):.3f}"
                    for m in model_names))
    order = {c: i for i, c in enumerate([*conditions, BOTH])}
    table = pd.DataFrame(rows, columns=RUNS_POWER_COLUMNS)
    return table.sort_values(["condition", "model", "n_runs", "n_participants"],
                             key=lambda s: s.map(order) if s.name == "condition" else s
                             ).reset_index(drop=True)


def plot_runs_power(table: pd.DataFrame, path, target: float = 0.8) -> None:
    """Power of "model beats OSFA" against N, one panel per condition (and every condition
    together): a line per model (SA solid, PP dashed) and number of runs n (colour)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = list(dict.fromkeys(table["condition"]))
    runs = sorted(table["n_runs"].unique())
    cmap = plt.get_cmap("viridis")
    colours = {r: cmap(0.1 + 0.8 * i / max(len(runs) - 1, 1)) for i, r in enumerate(runs)}
    styles = {"SA": "-", "PP": "--"}
    fig, axes = plt.subplots(1, len(panels), figsize=(2.5 + 3.6 * len(panels), 4.4),
                             sharey=True, squeeze=False)
    for ax, c in zip(axes[0], panels, strict=True):
        for (m, r), g in table[table["condition"] == c].groupby(["model", "n_runs"]):
            g = g.sort_values("n_participants")
            ax.plot(g["n_participants"], g["power"], styles.get(m, ":"), color=colours[r],
                    marker="o", ms=3, lw=1.4,
                    label=f"{m}, n = {r} run{'s' if r != 1 else ''}")
        ax.axhline(target, color="0.3", ls="-.", lw=0.9)
        ax.set_title("all conditions" if c == BOTH else c, fontsize=9)
        ax.set_xlabel("participants per study N")
        ax.grid(alpha=0.3)
        ax.set_xticks(sorted(table["n_participants"].unique()))
        ax.tick_params(axis="x", labelsize=7)
    axes[0][0].set_ylabel("P(model beats OSFA), H2's rule")
    axes[0][0].set_ylim(-0.02, 1.02)
    axes[0][-1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    r = table.iloc[0]
    fig.suptitle(f"Power of SA and PP against OSFA by participants N and identification runs n "
                 f"(paired sign tests, Holm over the conditions)\n(design {r['design']}, "
                 f"{int(r['n_cohorts'])} cohorts per N from a pool of "
                 f"{int(r['pool_size'])}, alpha = {r['alpha']:g}; dash-dot: {target:.0%})",
                 fontsize=8.5)
    fig.tight_layout()
    from bdft.figures.common import save_figure

    save_figure(fig, path, dpi=130)
