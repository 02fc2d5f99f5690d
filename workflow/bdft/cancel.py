"""Model-based BDFT cancellation: Eq. 1, Eq. 6 of Part I and Eq. 5.6-5.8 of Chapter 5.

Two implementations of Eq. 1 (u_can = u - u_mod, u_mod the logged cabin acceleration passed
through a BDFT model) that must agree:

- time domain: the causal discrete realisation at the logging rate
  (:func:`bdft.models.discretise` / :func:`bdft.models.apply_realisation`, the filter a real-time
  canceller runs and the one exported as JSON), used for every time trace and the step task;
- frequency domain: the exact continuous model at the disturbance lines,
  U_can(j w_d) = U(j w_d) - H(j w_d) A(j w_d), used for the multisine metrics.

Spectra are one-sided DFTs of the measurement window normalised by the window length,
X[k] = sum_n x[n] exp(-2 pi j k n / N) / N, so that a line k (0 < k < N/2) contributes
2 |X[k]|^2 to the variance of x. Units: input u in mm, acceleration a in m/s^2, H in
mm/(m/s^2), frequencies in rad/s.

Also here: the cross-run matrices of Tables 5-4 to 5-11, the step-task endpoint windows and
endpoint SDs (Section IV.C), the OSFA gain sweep (Fig. 18), the delay-mismatch sensitivity and
an adaptive (recursive least-squares) canceller.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from bdft import io, models

ADAPTIVE_HIGHPASS_HZ = 0.3
"""Corner [Hz] of the 2nd-order Butterworth high-pass applied to input and regressors before
the RLS update of the adaptive canceller: it keeps the slow target-following input (Table 1
target lines up to 1.46 rad/s) out of the estimate; most feedthrough power lies above it."""

ENDPOINT_MATCH_MM = 5.0
"""A dwell belongs to an endpoint of StepEndpoints when its target is within this distance."""


# --------------------------------------------------------------------------------------------
# Spectra and Eq. 1
# --------------------------------------------------------------------------------------------


def one_sided_dft(x: np.ndarray) -> np.ndarray:
    """One-sided DFT of a window, normalised by its length N (bins 0..N//2), unit of ``x``."""
    x = np.asarray(x, dtype=float)
    return np.fft.rfft(x) / x.size


def bin_weights(n_samples: int) -> np.ndarray:
    """Variance weight of each one-sided bin: 0 at DC, 2 inside, 1 at the Nyquist bin (even N)."""
    w = np.full(n_samples // 2 + 1, 2.0)
    w[0] = 0.0
    if n_samples % 2 == 0:
        w[-1] = 1.0
    return w


def bin_omega(n_samples: int, sampling_frequency_hz: float) -> np.ndarray:
    """Angular frequency [rad/s] of each one-sided bin of an N-sample window."""
    return 2.0 * np.pi * np.arange(n_samples // 2 + 1) * sampling_frequency_hz / n_samples


def cancelled_input_time_domain(u: np.ndarray, a: np.ndarray, realisation: dict) -> np.ndarray:
    """Eq. 1 in the time domain: u_can[n] = u[n] - u_mod[n] [mm].

    u_mod is the logged acceleration ``a`` [m/s^2] run causally (zero initial state from the
    first sample) through the discrete realisation of :func:`bdft.models.discretise`.
    """
    return np.asarray(u, dtype=float) - models.apply_realisation(realisation, a)


def cancelled_spectrum(U: np.ndarray, A: np.ndarray, H: np.ndarray) -> np.ndarray:
    """Eq. 1 in the frequency domain: U_can(j w) = U(j w) - H(j w) A(j w) [mm].

    ``U`` input spectrum [mm], ``A`` acceleration spectrum [m/s^2], ``H`` model response
    [mm/(m/s^2)], all at the same frequencies.
    """
    return np.asarray(U) - np.asarray(H) * np.asarray(A)


def line_variance(X: np.ndarray, weights: np.ndarray | float = 2.0) -> float:
    """Variance [unit^2] carried by the DFT lines ``X`` (normalised DFT; weight 2 per line)."""
    return float(np.sum(np.asarray(weights) * np.abs(np.asarray(X)) ** 2))


def feedthrough_variance_reduction(U_meas: np.ndarray, U_can: np.ndarray) -> float:
    """Eq. 6: reduction of the disturbance-frequency variance by cancellation [%].

    100 * (Var(u_fd^meas) - Var(u_fd^can)) / Var(u_fd^meas), with the variances summed over
    the disturbance lines ``U_meas`` (raw input) and ``U_can`` (cancelled input). 100 % is
    perfect cancellation, 0 % no change, negative values mean the cancellation added power.
    """
    v_meas = line_variance(U_meas)
    return 100.0 * (v_meas - line_variance(U_can)) / v_meas


def feedthrough_error_variance_change(E_fd: np.ndarray, E_fd_can: np.ndarray) -> float:
    """Eq. 5.8: change of the disturbance-frequency part of the tracking-error variance [%].

    100 * (sigma^2_e_fd,can - sigma^2_e_fd) / sigma^2_e_fd. -100 % is perfect cancellation,
    positive values mean the cancellation did more harm than good. At the disturbance lines the
    target has no power, so e_fd = -u_fd (Eq. 5.7) and the value equals minus Eq. 6.
    """
    v = line_variance(E_fd)
    return 100.0 * (line_variance(E_fd_can) - v) / v


def feedthrough_share(X: np.ndarray, line_bins: np.ndarray) -> float:
    """BDFT share sigma^2_u_fd / sigma^2_u [%] of a window with normalised one-sided DFT ``X``.

    Numerator: the variance at the disturbance bins ``line_bins``; denominator: the variance of
    the window (all bins but DC).
    """
    X = np.asarray(X)
    w = bin_weights(2 * (X.size - 1))
    total = line_variance(X, w)
    return 100.0 * line_variance(X[np.asarray(line_bins)]) / total


def window_spectrum(x: np.ndarray, window: slice) -> np.ndarray:
    """Normalised one-sided DFT of ``x[window]``."""
    return one_sided_dft(np.asarray(x, dtype=float)[window])


def pursuit_reduction_frequency_domain(
    U: np.ndarray, A: np.ndarray, line_bins: np.ndarray, n_samples: int,
    sampling_frequency_hz: float, structure: str, params,
) -> float:
    """Eq. 6 with the exact continuous model at the disturbance lines [%]."""
    omega = bin_omega(n_samples, sampling_frequency_hz)[line_bins]
    H = models.frequency_response(structure, params, omega)
    U_l = np.asarray(U)[line_bins]
    return feedthrough_variance_reduction(U_l, cancelled_spectrum(U_l, np.asarray(A)[line_bins], H))


def pursuit_reduction_time_domain(
    u: np.ndarray, a: np.ndarray, window: slice, line_bins: np.ndarray, realisation: dict,
) -> float:
    """Eq. 6 with Eq. 1 run by the causal discrete realisation over the whole run [%]."""
    u_can = cancelled_input_time_domain(u, a, realisation)
    U = window_spectrum(u, window)[line_bins]
    return feedthrough_variance_reduction(U, window_spectrum(u_can, window)[line_bins])


# --------------------------------------------------------------------------------------------
# Model variants: gain sweep, delay mismatch
# --------------------------------------------------------------------------------------------


def with_parameter(structure: str, params, name: str, value: float) -> dict[str, float]:
    """Parameters of ``structure`` as a dict with ``name`` replaced by ``value``."""
    names = models.STRUCTURES[structure]
    out = dict(zip(names, map(float, models.parameter_vector(structure, params)), strict=True))
    if name not in out:
        raise ValueError(f"{structure} has no parameter {name!r}")
    out[name] = float(value)
    return out


def gain_sweep_grid(osfa_gain: float, max_factor: float, points: int) -> np.ndarray:
    """Gains G [mm/(m/s^2)] of the Fig. 18 sweep: ``points`` values from 0 to max_factor * G."""
    return np.linspace(0.0, max_factor * float(osfa_gain), int(points))


def delay_mismatched(structure: str, params, mismatch_s: float) -> dict[str, float]:
    """Model with its delay tau changed by ``mismatch_s`` [s] (may become negative, i.e.
    non-causal: evaluated in the frequency domain only)."""
    tau = models.delay_of(structure, params)
    return with_parameter(structure, params, "tau", tau + mismatch_s)


# --------------------------------------------------------------------------------------------
# Adaptive canceller
# --------------------------------------------------------------------------------------------


def adaptive_regressors(a: np.ndarray, prior_realisation: dict) -> np.ndarray:
    """Regressors of the adaptive canceller, (n, 2): the prior model's output y0 [mm] and its
    causal derivative dy0/dt [mm/s] (backward difference). theta = [gain factor, -delay
    correction in s] is a first-order gain and delay correction of the prior model:
    u_fd(t) ~ g y0(t - d) ~ g y0(t) - g d dy0/dt."""
    fs = prior_realisation["sampling_frequency_hz"]
    y0 = models.apply_realisation(prior_realisation, a)
    dy0 = np.diff(y0, prepend=0.0) * fs
    return np.column_stack([y0, dy0])


def recursive_least_squares(
    target: np.ndarray, regressors: np.ndarray, forgetting: float, theta0: np.ndarray,
    p0: np.ndarray,
) -> np.ndarray:
    """Exponentially weighted recursive least squares; returns the a-priori estimates.

    Row n of the result is theta estimated from samples 0..n-1 only (causal), so a canceller
    using it at sample n never looks ahead. ``forgetting`` lambda in (0, 1]; memory about
    1 / (1 - lambda) samples. ``p0``: initial covariance (matrix), ``theta0``: initial estimate.

    RLS is the recursive form of weighted least squares (Ljung 1999, Eq. 11.12): with
    R_n = lambda^n P0^-1 + sum_{k<n} lambda^(n-1-k) phi_k phi_k^T and
    r_n = lambda^n P0^-1 theta0 + sum_{k<n} lambda^(n-1-k) phi_k y_k, the estimate after
    n samples is theta_n = R_n^-1 r_n. The exponentially weighted sums are first-order
    recursive filters along time (``scipy.signal.lfilter``), so the estimates of a whole run
    are computed at once instead of in a per-sample Python loop.
    """
    y = np.asarray(target, dtype=float)
    phi = np.asarray(regressors, dtype=float)
    n, p = phi.shape
    lam = float(forgetting)
    R0 = np.linalg.inv(np.asarray(p0, dtype=float))
    outer = (phi[:, :, None] * phi[:, None, :]).reshape(n, p * p)
    from scipy import signal  # imported when first needed (start-up time of the jobs)

    sum_outer = signal.lfilter([1.0], [1.0, -lam], outer, axis=0).reshape(n, p, p)
    sum_cross = signal.lfilter([1.0], [1.0, -lam], phi * y[:, None], axis=0)
    decay = lam ** np.arange(n)
    R = decay[:, None, None] * R0[None]
    r = decay[:, None] * (R0 @ np.asarray(theta0, dtype=float))[None]
    R[1:] += sum_outer[:-1]
    r[1:] += sum_cross[:-1]
    return np.linalg.solve(R, r[..., None])[..., 0]


def adaptive_cancel(
    u: np.ndarray, a: np.ndarray, prior_realisation: dict, forgetting: float,
    highpass_hz: float = ADAPTIVE_HIGHPASS_HZ,
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 1 with a model re-estimated within the run (causal RLS around a prior model).

    The prior (e.g. the OSFA model) gives y0 = H0 a; RLS with forgetting ``forgetting``
    estimates u_fd ~ theta . [y0, dy0/dt] on high-passed copies of u and of the regressors
    (the same filter on both sides leaves the linear relation intact). Starts at theta = [1, 0]
    (the prior model) with an initial covariance worth about one memory length of data.
    Returns (u_can [mm], theta history (n, 2)).
    """
    fs = prior_realisation["sampling_frequency_hz"]
    u = np.asarray(u, dtype=float)
    phi = adaptive_regressors(a, prior_realisation)
    from scipy import signal

    b_hp, a_hp = signal.butter(2, highpass_hz, btype="highpass", fs=fs)
    u_f = signal.lfilter(b_hp, a_hp, u)
    phi_f = signal.lfilter(b_hp, a_hp, phi, axis=0)
    memory = 1.0 / max(1.0 - forgetting, 1e-9)
    # prior strength: the covariance of an estimate from `memory` samples of a regressor with
    # the variance of the prior model's output at a nominal scale (1 mm, 1 mm / (0.1 s)).
    scale = np.array([1.0, 10.0]) ** 2
    p0 = np.diag(1.0 / (memory * scale))
    theta = recursive_least_squares(u_f, phi_f, forgetting, np.array([1.0, 0.0]), p0)
    u_mod = np.sum(theta * phi, axis=1)
    return u - u_mod, theta


# --------------------------------------------------------------------------------------------
# Cross-run matrices (Eq. 5.8, Tables 5-4 to 5-11)
# --------------------------------------------------------------------------------------------


def cross_run_matrix(
    frf: pd.DataFrame, fits: pd.DataFrame, sa: Mapping[str, float] | None,
    osfa: Mapping[str, float] | None, structure: str, pp: Mapping[str, float] | None = None,
) -> pd.DataFrame:
    """Eq. 5.8 for every (model, run) pair of one participant and condition.

    ``frf``: the identification FRF rows of one participant and condition (run, n, omega, U_re,
    U_im, A_re, A_im); ``fits``: their per-run fits (run, the structure's parameters, var_e,
    var_e_fd). Rows: every run's own model, then SA, OSFA and PP (when given); columns: every
    run. Returns a long table: model (run number as text, ``SA``, ``OSFA``, ``PP``), model_run
    (int or -1),
    run, change_pct (Eq. 5.8), share_pct of the cancelled run (100 var_e_fd / var_e).
    """
    names = models.STRUCTURES[structure]
    runs = sorted(int(r) for r in frf["run"].unique())
    fits = fits.set_index(fits["run"].astype(int))
    spectra = {}
    for run in runs:
        rows = frf[frf["run"] == run].sort_values("n")
        spectra[run] = (
            rows["omega"].to_numpy(float),
            rows["U_re"].to_numpy(float) + 1j * rows["U_im"].to_numpy(float),
            rows["A_re"].to_numpy(float) + 1j * rows["A_im"].to_numpy(float),
        )
    candidates: list[tuple[str, int, dict]] = [
        (str(r), r, {n: float(fits.loc[r, n]) for n in names}) for r in runs if r in fits.index
    ]
    if sa is not None:
        candidates.append(("SA", -1, dict(sa)))
    if osfa is not None:
        candidates.append(("OSFA", -1, dict(osfa)))
    if pp is not None:
        candidates.append(("PP", -1, dict(pp)))
    out = []
    for label, model_run, params in candidates:
        for run in runs:
            omega, U, A = spectra[run]
            H = models.frequency_response(structure, params, omega)
            # Eq. 5.7: e = f_t - u; the target has no power at the disturbance lines
            E, E_can = -U, -cancelled_spectrum(U, A, H)
            share = (
                100.0 * fits.loc[run, "var_e_fd"] / fits.loc[run, "var_e"]
                if run in fits.index else np.nan
            )
            out.append({
                "model": label, "model_run": model_run, "run": run,
                "change_pct": feedthrough_error_variance_change(E, E_can),
                "share_pct": float(share),
            })
    return pd.DataFrame(out)


def order_positions(matrix: pd.DataFrame) -> pd.DataFrame:
    """Add the positions of a participant's runs in the two orderings of Tables 5-4..5-11.

    ``run_position``: 1 = the participant's first run of the condition; ``share_position``:
    1 = the run with the highest feedthrough share sigma^2_e_fd / sigma^2_e. The same positions
    are given to the model rows of run models (``model_run_position``, ``model_share_position``).
    """
    shares = matrix.drop_duplicates("run").set_index("run")["share_pct"]
    by_run = {r: i + 1 for i, r in enumerate(sorted(shares.index))}
    order = sorted(shares.index, key=lambda r: (-np.nan_to_num(shares[r], nan=-np.inf), r))
    by_share = {r: i + 1 for i, r in enumerate(order)}
    out = matrix.copy()
    out["run_position"] = out["run"].map(by_run)
    out["share_position"] = out["run"].map(by_share)
    out["model_run_position"] = out["model_run"].map(by_run).astype("Int64")
    out["model_share_position"] = out["model_run"].map(by_share).astype("Int64")
    return out


def average_cross_run(long: pd.DataFrame) -> pd.DataFrame:
    """Average the per-participant matrices by position (Tables 5-4..5-11).

    Returns rows: condition, ordering (``run`` or ``share``), row (model position as text,
    ``SA``, ``OSFA``, ``PP``), column (run position), change_pct (mean across participants),
    n_participants. Participants with fewer runs only contribute to the positions they have.
    """
    frames = []
    for ordering in ("run", "share"):
        d = long.copy()
        d["column"] = d[f"{ordering}_position"]
        pos = d[f"model_{ordering}_position"]
        d["row"] = np.where(pos.isna(), d["model"], pos.astype("string"))
        g = d.groupby(["condition", "row", "column"], sort=False)["change_pct"]
        agg = g.agg(change_pct="mean", n_participants="count").reset_index()
        agg.insert(1, "ordering", ordering)
        frames.append(agg)
    out = pd.concat(frames, ignore_index=True)
    out["row_order"] = out["row"].map(_row_key)
    out = out.sort_values(["condition", "ordering", "row_order", "column"]).drop(columns="row_order")
    return out.reset_index(drop=True)


def _row_key(label: str) -> float:
    return {"SA": 1e9, "OSFA": 1e9 + 1, "PP": 1e9 + 2}.get(
        label, float(label) if label.isdigit() else 1e9 + 3)


# --------------------------------------------------------------------------------------------
# Step task (Section IV.C)
# --------------------------------------------------------------------------------------------


def dwell_segments(target_yz: np.ndarray, sampling_frequency_hz: float,
                   dwell_s: float | None) -> list[tuple[int, int]]:
    """Half-open sample ranges during which the step target stays put.

    Segments are cut at the target jumps (any change of target_y or target_z); when the target
    never jumps and ``dwell_s`` is given, the run is cut into consecutive dwells of dwell_s.
    """
    t = np.atleast_2d(np.asarray(target_yz, dtype=float).T).T
    n = t.shape[0]
    jumps = np.flatnonzero(np.any(np.abs(np.diff(t, axis=0)) > 1e-6, axis=1)) + 1
    if jumps.size == 0 and dwell_s:
        step = int(round(dwell_s * sampling_frequency_hz))
        jumps = np.arange(step, n, step)
    bounds = np.concatenate([[0], jumps, [n]])
    return [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b > a]


def endpoint_windows(
    target_yz: np.ndarray, sampling_frequency_hz: float, dwell_s: float,
    endpoint_window_s: float, endpoints: Iterable | None = None,
    valid: tuple[int, int] | None = None,
) -> np.ndarray:
    """Endpoint windows of a step run: the last ``endpoint_window_s`` of every full dwell.

    A dwell counts when it lasts at least 95 % of ``dwell_s`` and lies inside ``valid`` (sample
    range, e.g. the measurement window). Its endpoint is the index (0-based) of the nearest of
    ``endpoints`` ([y, z] mm, the sidecar's StepEndpoints) within ENDPOINT_MATCH_MM, else (no
    list) the index among the distinct target positions; dwells at other positions (a home
    position) are skipped. Returns an int array (n_windows, 3): start, stop, endpoint.
    """
    fs = float(sampling_frequency_hz)
    t = np.asarray(target_yz, dtype=float).reshape(len(target_yz), -1)
    width = int(round(endpoint_window_s * fs))
    min_len = int(math.floor(0.95 * dwell_s * fs))
    lo, hi = valid if valid is not None else (0, t.shape[0])
    segments = [
        (a, b) for a, b in dwell_segments(t, fs, dwell_s)
        if b - a >= max(min_len, width) and b - width >= lo and b <= hi
    ]
    if endpoints is not None and len(endpoints):
        locations = np.asarray(endpoints, dtype=float).reshape(-1, t.shape[1])
    else:
        locations = np.unique(np.round([t[a] for a, _ in segments], 6), axis=0)
        locations = locations.reshape(-1, t.shape[1])
    rows = []
    for a, b in segments:
        dist = np.linalg.norm(locations - t[a], axis=1)
        j = int(np.argmin(dist))
        if dist[j] <= ENDPOINT_MATCH_MM:
            rows.append((max(b - width, a), b, j))
    return np.array(rows, dtype=int).reshape(-1, 3)


def _endpoint_samples(windows: np.ndarray) -> dict[int, np.ndarray]:
    """Sample indices of each endpoint location's windows (in window order)."""
    return {int(j): np.concatenate([np.arange(a, b) for a, b, _ in windows[windows[:, 2] == j]])
            for j in np.unique(windows[:, 2])}


ENDPOINT_SD_DEFINITIONS = ("pooled", "within_window")
"""Endpoint SD definitions (config ``step.endpoint_sd``), :func:`endpoint_sd`."""
ENDPOINT_SD_COLUMNS = {"pooled": "sd_pooled_mm", "within_window": "sd_within_mm"}
"""The step tables' column of each definition (``sd_mm`` repeats the configured one)."""


def endpoint_sd(u: np.ndarray, windows: np.ndarray, definition: str = "pooled") -> dict[int, float]:
    """Endpoint SD [mm] of the input at each endpoint location of a run.

    - ``pooled`` (default): the sample SD (ddof = 1) over the samples of all of that location's
      endpoint windows in the run. The thesis "split [the input data] into the four endpoint
      locations" and reports "the variation of the finger position ... at the four possible
      endpoint locations" (Part I V, Fig. 17; Chapter 6): one SD per location over its data.
      It includes each dwell's offset from the other dwells' mean, which no model can cancel.
    - ``within_window``: the mean over the location's windows of each window's own SD
      (ddof = 1): the finger's motion during a hold only, what a BDFT model can act on.
    """
    u = np.asarray(u, dtype=float)
    if definition == "pooled":
        return {j: float(np.std(u[idx], ddof=1)) for j, idx in _endpoint_samples(windows).items()}
    if definition == "within_window":
        return {int(j): float(np.mean([np.std(u[a:b], ddof=1)
                                       for a, b, _ in windows[windows[:, 2] == j]]))
                for j in np.unique(windows[:, 2])}
    raise ValueError(f"step.endpoint_sd must be one of {list(ENDPOINT_SD_DEFINITIONS)}, "
                     f"got {definition!r}")


def mean_endpoint_sd(u: np.ndarray, windows: np.ndarray, definition: str = "pooled") -> float:
    """Mean over the endpoint locations of :func:`endpoint_sd` [mm] (one number per run)."""
    return float(np.mean(list(endpoint_sd(u, windows, definition).values())))


def gain_sweep_sd(u: np.ndarray, y_osfa: np.ndarray, osfa_gain: float, gains: np.ndarray,
                  windows: np.ndarray, definition: str = "pooled") -> np.ndarray:
    """Mean endpoint SD [mm] of one step run for every gain of the sweep.

    The model is linear in G, so the cancelled input with gain g is u - (g / G_OSFA) y_OSFA,
    where y_OSFA is the OSFA model's output for the run's acceleration. All gains at once: per
    location (``pooled``) or per window (``within_window``, then averaged per location), the SD
    (ddof = 1) of each row of u - s y over the samples (:func:`endpoint_sd`).
    """
    scale = np.asarray(gains, dtype=float) / float(osfa_gain) if osfa_gain else np.zeros(len(gains))
    u = np.asarray(u, dtype=float)
    y = np.asarray(y_osfa, dtype=float)

    def sd(idx):
        return np.std(u[idx][None, :] - scale[:, None] * y[idx][None, :], axis=1, ddof=1)

    if definition == "pooled":
        sds = [sd(idx) for idx in _endpoint_samples(windows).values()]
    elif definition == "within_window":
        sds = [np.mean([sd(np.arange(a, b)) for a, b, _ in windows[windows[:, 2] == j]], axis=0)
               for j in np.unique(windows[:, 2])]
    else:
        raise ValueError(f"unknown endpoint SD definition {definition!r}")
    return np.mean(np.array(sds), axis=0)


def gain_optimum(sweep: pd.DataFrame) -> pd.DataFrame:
    """Per condition: the gain of the smallest mean endpoint SD and its change vs G = 0 [%].

    ``sweep``: condition, G, sd_mm. change_vs_off_pct = 100 (sd(G_opt) - sd(0)) / sd(0); G = 0
    is cancellation off.
    """
    rows = []
    for condition, d in sweep.groupby("condition", sort=True):
        d = d.sort_values("G")
        best = d.loc[d["sd_mm"].idxmin()]
        off = float(d.loc[d["G"].abs().idxmin(), "sd_mm"])
        rows.append({
            "condition": condition, "G_opt": float(best["G"]), "sd_opt_mm": float(best["sd_mm"]),
            "sd_off_mm": off, "change_vs_off_pct": 100.0 * (float(best["sd_mm"]) - off) / off,
        })
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------------------------
# Evaluation features (per participant, from the raw logs)
# --------------------------------------------------------------------------------------------


def _key(task: str, condition: str, run: int) -> str:
    return f"{task}_{condition}_run{int(run):02d}"


def extract_evaluation_features(index: pd.DataFrame, session: str, conditions: Mapping,
                                dwell_s: float, endpoint_window_s: float, read_run, read_sidecar,
                                log=None) -> dict[str, np.ndarray]:
    """Compact features of one participant's evaluation session (the arrays of the npz).

    ``index``: the participant's qc run index; every ok, non-training evaluation run is passed
    to :func:`evaluation_run_features` with its log (``read_run(log_path)``). The run table is
    the JSON string ``runs``.
    """
    ok = (index["status"] == "ok") & (~index["training"].astype(bool)) & (index["session"] == session)
    runs = index[ok].sort_values(["task", "run"])
    arrays: dict[str, np.ndarray] = {}
    table: list[dict] = []
    for _, r in runs.iterrows():
        if not is_evaluation_run(r, session, conditions):
            continue
        rows, run_arrays = evaluation_run_features(r, read_run(r["log_path"]), conditions, dwell_s,
                                                   endpoint_window_s, read_sidecar)
        table += rows
        arrays.update(run_arrays)
        if log is not None:
            for row in rows:
                log.info("%s: %s", row["key"], r["log_path"])
    return features_archive(table, arrays)


def is_evaluation_run(r: Mapping, session: str, conditions: Mapping) -> bool:
    """Whether a run-index row is one :func:`evaluation_run_features` takes: a non-training
    pursuit or step run of ``session`` with a configured condition's axis, or a no-motion
    (axis ``none``) step run."""
    if r["session"] != session or bool(r["training"]) or r["task"] not in ("pursuit", "step"):
        return False
    if r["axis"] in (None, "none") or pd.isna(r["axis"]) or r["condition"] not in conditions:
        return r["task"] == "step" and str(r["axis"]) in ("none", "nan")
    return True


def evaluation_run_features(r: Mapping, data: pd.DataFrame, conditions: Mapping, dwell_s: float,
                            endpoint_window_s: float, read_sidecar
                            ) -> tuple[list[dict], dict[str, np.ndarray]]:
    """The features of one evaluation run (``r``: its run-index row, ``data``: its log).

    Pursuit runs of a condition: the normalised one-sided DFT of the window of input,
    acceleration and target of the condition's axis, and the time arrays of input and
    acceleration (float32, for the causal time-domain cancellation); step runs: the time arrays
    of input, acceleration and target plus the endpoint windows; no-motion step runs (axis
    ``none``): one entry per condition with its input axis (acceleration zero). Returns the run
    table rows and the arrays; a step run without endpoint windows raises
    :class:`bdft.io.RunError`.
    """
    task = r["task"]
    if r["axis"] in (None, "none") or pd.isna(r["axis"]) or r["condition"] not in conditions:
        entries = list(conditions.items())
        kind = "nomotion"
    else:
        entries = [(r["condition"], conditions[r["condition"]])]
        kind = "motion"
    fs = float(r["sampling_frequency"])
    win = slice(int(round(r["window_start"] * fs)),
                int(round(r["window_start"] * fs)) + int(round((r["window_end"] - r["window_start"]) * fs)))
    arrays: dict[str, np.ndarray] = {}
    rows = []
    for condition, c in entries:
        key = _key(task if kind == "motion" else "nomotion", condition, r["run"])
        u = data[c["input"]].to_numpy(float)
        a = data[c["acceleration"]].to_numpy(float) if kind == "motion" else np.zeros_like(u)
        target = data[c["target"]].to_numpy(float)
        row = {
            "key": key, "participant_id": r["participant_id"], "session": r["session"],
            "task": task, "kind": kind, "axis": str(r["axis"]), "run": int(r["run"]),
            "condition": condition, "sampling_frequency": fs,
            "window_start_sample": win.start, "window_stop_sample": win.stop,
            "input": c["input"], "acceleration": c["acceleration"],
        }
        arrays[f"{key}_u"] = u.astype(np.float32)
        arrays[f"{key}_a"] = a.astype(np.float32)
        if task == "pursuit":
            arrays[f"{key}_U"] = window_spectrum(u, win).astype(np.complex64)
            arrays[f"{key}_A"] = window_spectrum(a, win).astype(np.complex64)
            arrays[f"{key}_T"] = window_spectrum(target, win).astype(np.complex64)
        else:
            sidecar = read_sidecar(r["sidecar_path"])
            dwell = sidecar.get("StepDwell") or (
                None if pd.isna(r.get("step_dwell", np.nan)) else r.get("step_dwell")
            ) or dwell_s
            endpoints = sidecar.get("StepEndpoints")
            if endpoints is None and isinstance(r.get("step_endpoints"), str):
                endpoints = json.loads(r["step_endpoints"])
            yz = data[["target_y", "target_z"]].to_numpy(float)
            windows = endpoint_windows(yz, fs, float(dwell), endpoint_window_s, endpoints,
                                       (win.start, win.stop))
            if windows.size == 0:
                raise io.RunError(r["log_path"], f"step run without endpoint windows: the "
                                  f"target never dwells {float(dwell):g} s at one position")
            arrays[f"{key}_target"] = target.astype(np.float32)
            arrays[f"{key}_windows"] = windows
            locs = np.asarray(endpoints, float) if endpoints is not None else np.empty((0, 2))
            arrays[f"{key}_endpoints"] = locs.reshape(-1, 2)
            row["n_windows"] = int(windows.shape[0])
        rows.append(row)
    return rows, arrays


def features_archive(table: list[dict], arrays: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The npz content of a participant's evaluation features: the arrays plus ``runs``, the run
    table as a JSON string (rows in task and run order)."""
    # stable: the entries of one run (no-motion runs: one per condition) keep their order
    table = sorted(table, key=lambda row: (row["task"], row["run"]))
    return {**arrays, "runs": np.array(json.dumps(table, sort_keys=True))}


def write_evaluation_features(path, arrays: Mapping[str, np.ndarray]) -> None:
    np.savez_compressed(path, **arrays)


def batch_features_archive(archives: Mapping[str, Mapping[str, np.ndarray]]
                           ) -> dict[str, np.ndarray]:
    """The npz content of a batch of participants' evaluation features (rule analyse_batch):
    each participant's :func:`features_archive` under ``<participant_id>/``, and
    ``participants``, their ids as a JSON list."""
    out = {"participants": np.array(json.dumps(list(archives)))}
    for pid, arrays in archives.items():
        out.update({f"{pid}/{k}": v for k, v in arrays.items()})
    return out


def archive_participants(path) -> list[str]:
    """The participants of an evaluation npz: those of a batch archive, else the one its name
    gives (``<participant_id>_evaluation.npz``)."""
    with np.load(path, allow_pickle=False) as z:
        if "participants" in z.files:
            return list(json.loads(str(z["participants"])))
    return [Path(path).name.split("_evaluation")[0]]


def read_evaluation_features(path, participant_id: str | None = None) -> list[dict]:
    """The runs of an evaluation npz: the run-table rows with their arrays attached (of
    ``participant_id`` in a batch archive, :func:`batch_features_archive`)."""
    prefix = "" if participant_id is None else f"{participant_id}/"
    with np.load(path, allow_pickle=False) as z:
        if not prefix and "participants" in z.files:
            raise ValueError(f"{path}: a batch archive; name the participant")
        if prefix and f"{prefix}runs" not in z.files:
            prefix = ""  # a participant's own archive
        table = json.loads(str(z[f"{prefix}runs"]))
        files = set(z.files)
        for row in table:
            for name in ("u", "a", "U", "A", "T", "target", "windows", "endpoints"):
                k = f"{prefix}{row['key']}_{name}"
                if k in files:
                    arr = z[k]
                    if arr.dtype == np.float32:
                        arr = arr.astype(float)
                    elif arr.dtype == np.complex64:
                        arr = arr.astype(complex)
                    row[name] = arr
    return table


class CohortFeatures(Mapping):
    """Evaluation features of a cohort, participant_id -> runs, read from disk on each access.

    Cohort-level cancellation walks the participants one at a time; holding every
    participant's arrays at once would make the job's memory grow with the cohort.
    """

    def __init__(self, paths):
        self._paths = {pid: str(p) for p in paths for pid in archive_participants(p)}

    def __getitem__(self, participant_id: str) -> list[dict]:
        return read_evaluation_features(self._paths[participant_id], participant_id)

    def __iter__(self):
        return iter(sorted(self._paths))

    def __len__(self) -> int:
        return len(self._paths)


def read_cohort_features(paths) -> CohortFeatures:
    """Evaluation features of a cohort (lazy: see :class:`CohortFeatures`)."""
    return CohortFeatures(paths)


# --------------------------------------------------------------------------------------------
# Cohort tables (what the rules write)
# --------------------------------------------------------------------------------------------

MODEL_LEVELS = ("SA", "OSFA", "PP")
ADAPTIVE = "adaptive"

#: The columns of step_tables' tables (step_endpoints, gain_sweep, gain_optimum, step_trace.tsv):
#: also those of a table without rows.
ENDPOINT_COLUMNS = ("participant_id", "run", "condition", "endpoint", "endpoint_y_mm",
                    "endpoint_z_mm", "cancellation", "sd_mm", *ENDPOINT_SD_COLUMNS.values(),
                    "n_windows")
SWEEP_COLUMNS = ("condition", "G", "G_factor", "sd_mm", "sd_across_runs_mm", "n_participants",
                 *ENDPOINT_SD_COLUMNS.values())
OPTIMUM_COLUMNS = ("condition", "endpoint_sd", "G_opt", "sd_opt_mm", "sd_off_mm",
                   "change_vs_off_pct")
TRACE_COLUMNS = ("condition", "participant_id", "run", "time", "target", "raw", "endpoint",
                 *MODEL_LEVELS, ADAPTIVE)


#: ``cancellation.centres``: the OSFA and PP models a participant is cancelled with.
#: ``leave_one_participant_out`` (default): OSFA_lopo and PP_lopo of identification/models.tsv,
#: whose centres leave that participant out (an out-of-sample prediction, as for a new user);
#: ``all_participants``: the all-participant OSFA (the exported model) and PP.
CENTRES = ("leave_one_participant_out", "all_participants")
#: Levels of models.tsv the cancellation uses under the label OSFA / PP with lopo centres.
LOPO_LEVELS = {"OSFA_lopo": "OSFA", "PP_lopo": "PP"}


def model_lookup(models_table: pd.DataFrame, structure: str,
                 centres: str = "leave_one_participant_out") -> dict:
    """The models of ``identification/models.tsv`` as {(level, participant_id, condition):
    parameters}, for :func:`model_parameters`: SA per participant; the all-participant OSFA
    under participant_id ``all``; with ``centres`` ``leave_one_participant_out`` (:data:`CENTRES`)
    the OSFA_lopo and PP_lopo rows under (``OSFA`` / ``PP``, participant, condition), so that a
    participant is cancelled with the models that leave them out, else PP per participant."""
    if centres not in CENTRES:
        raise ValueError(f"cancellation.centres {centres!r}: one of {CENTRES}")
    names = models.STRUCTURES[structure]
    lopo = centres == CENTRES[0]
    lookup: dict = {}
    table = models_table.to_dict("records")
    for row in table:
        level = row["level"]
        if level in LOPO_LEVELS:
            if not lopo:
                continue
            key = (LOPO_LEVELS[level], row["participant_id"], row["condition"])
        elif lopo and level == "PP":
            continue
        else:
            key = (level, "all" if level == "OSFA" else row["participant_id"], row["condition"])
        lookup.setdefault(key, {n: float(row[n]) for n in names})
    if lopo and not any(r["level"] in LOPO_LEVELS for r in table):
        # a models table without the lopo levels (before issue 25): PP as it is
        for row in table:
            if row["level"] == "PP":
                lookup.setdefault(("PP", row["participant_id"], row["condition"]),
                                  {n: float(row[n]) for n in names})
    return lookup


def model_parameters(lookup: dict, level: str, participant_id: str,
                     condition: str, structure: str) -> dict[str, float] | None:
    """Parameters of one model of ``identification/models.tsv`` from its :func:`model_lookup`:
    the participant's own (SA, PP, and OSFA with leave-one-participant-out centres), else the
    condition's all-participant model (OSFA, participant ``all``); None when the table has no
    such model. ``structure`` names the parameters (those of the lookup)."""
    params = lookup.get((level, participant_id, condition))
    if params is None:
        params = lookup.get((level, "all", condition))
    return None if params is None else dict(params)


def exported_osfa(lookup: dict, condition: str) -> dict[str, float] | None:
    """The all-participant OSFA of a condition (the exported model): the prior of the adaptive
    canceller and the centre of the gain sweep (Fig. 18)."""
    params = lookup.get(("OSFA", "all", condition))
    return None if params is None else dict(params)


_REALISATIONS: dict = {}


def realisation_of(structure: str, params: Mapping[str, float], fs: float,
                   band: tuple[float, float] | None = None) -> dict:
    """:func:`bdft.models.discretise` of a model at ``fs``, computed once per model and rate:
    every evaluation run of a participant and condition is cancelled with the same SA, PP and
    OSFA models (about 70 distinct realisations for some 1200 uses in the default cohort).
    The realisation is shared: callers only read it."""
    key = (structure, tuple(params.items()), float(fs), band)
    if key not in _REALISATIONS:
        _REALISATIONS[key] = models.discretise(structure, params, fs, band=band)
    return _REALISATIONS[key]


def _line_bins(n_samples: int, fs: float, measurement_time_s: float, line_n,
               condition: str | None = None) -> np.ndarray:
    """The disturbance bins of a run: ``line_n`` (bins, or a mapping condition -> bins)."""
    if isinstance(line_n, Mapping):
        line_n = line_n[condition]
    if abs(n_samples / fs - measurement_time_s) > 1.5 / fs:
        raise ValueError(
            f"pursuit window of {n_samples / fs:.3f} s is not the measurement time "
            f"{measurement_time_s} s: the disturbance lines would not sit on DFT bins"
        )
    return np.asarray(line_n, dtype=int)


def pursuit_tables(
    features: Mapping[str, list[dict]], models_table: pd.DataFrame, structure: str,
    conditions: Mapping, measurement_time_s: float, line_n: np.ndarray, target_n: Mapping,
    forgetting: float, delay_mismatch_ms: Iterable[float], psd_max_omega: float = 30.0,
    log=None, bands: Mapping | None = None, centres: str = CENTRES[0],
) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """Pursuit-task cancellation of the evaluation session (Eq. 1, Eq. 6).

    ``features``: participant -> runs of :func:`read_evaluation_features`; ``line_n``: the
    disturbance bins (or condition -> bins); ``bands``: condition -> the band [rad/s] of the
    discrete realisations (:func:`bdft.signals.condition_bands`; the thesis' when None).
    Returns (pursuit, delay, psd):

    - pursuit: participant_id, session, run, condition, model (SA, OSFA, PP, adaptive),
      reduction_pct (Eq. 6; SA/OSFA/PP: exact frequency domain; adaptive: its causal time-domain
      output), reduction_td_pct (the causal discrete realisation), bdft_ratio_pct
      (sigma^2_u_fd / sigma^2_u of the raw input), bdft_ratio_cancelled_pct;
    - delay: participant_id, run, condition, model, delay_mismatch_ms, reduction_pct
      (frequency domain, the model's tau shifted by the mismatch);
    - psd: condition, k, omega, power of raw/SA/OSFA/PP/adaptive input and target per bin [mm^2]
      (mean over a participant's runs, then over participants), is_disturbance, is_target.
    """
    lookup = model_lookup(models_table, structure, centres)
    rows, delay_rows, psd_means = [], [], []
    mismatch = [float(x) for x in delay_mismatch_ms]
    for pid in sorted(features):
        psd_parts = []
        for r in features[pid]:
            if r["task"] != "pursuit" or r["kind"] != "motion" or r["condition"] not in conditions:
                continue
            cond, fs = r["condition"], float(r["sampling_frequency"])
            win = slice(int(r["window_start_sample"]), int(r["window_stop_sample"]))
            n = win.stop - win.start
            bins = _line_bins(n, fs, measurement_time_s, line_n, cond)
            band = None if bands is None else tuple(bands[cond])
            omega_all = bin_omega(n, fs)
            U, A = r["U"], r["A"]
            share = feedthrough_share(U, bins)
            spectra = {"raw": U}
            base = {"participant_id": pid, "session": r["session"], "run": int(r["run"]),
                    "condition": cond, "bdft_ratio_pct": share}
            osfa = model_parameters(lookup, "OSFA", pid, cond, structure)
            for level in MODEL_LEVELS:
                params = model_parameters(lookup, level, pid, cond, structure)
                if params is None:
                    if log is not None:
                        log.warning("%s %s run %s: no %s model", pid, cond, r["run"], level)
                    continue
                H = models.frequency_response(structure, params, omega_all)
                U_can = cancelled_spectrum(U, A, H)
                real = realisation_of(structure, params, fs, band)
                rows.append({
                    **base, "model": level,
                    "reduction_pct": feedthrough_variance_reduction(U[bins], U_can[bins]),
                    "reduction_td_pct": pursuit_reduction_time_domain(r["u"], r["a"], win, bins, real),
                    "bdft_ratio_cancelled_pct": feedthrough_share(U_can, bins),
                })
                spectra[level] = U_can
                for dm in mismatch:
                    p = delay_mismatched(structure, params, dm / 1000.0)
                    delay_rows.append({
                        "participant_id": pid, "run": int(r["run"]), "condition": cond,
                        "model": level, "delay_mismatch_ms": dm,
                        "reduction_pct": pursuit_reduction_frequency_domain(
                            U, A, bins, n, fs, structure, p),
                    })
            if osfa is not None:
                real = realisation_of(structure, osfa, fs, band)
                u_can, _ = adaptive_cancel(r["u"], r["a"], real, forgetting)
                U_can = window_spectrum(u_can, win)
                red = feedthrough_variance_reduction(U[bins], U_can[bins])
                rows.append({**base, "model": ADAPTIVE, "reduction_pct": red,
                             "reduction_td_pct": red,
                             "bdft_ratio_cancelled_pct": feedthrough_share(U_can, bins)})
                spectra[ADAPTIVE] = U_can
            keep = (omega_all > 0) & (omega_all <= psd_max_omega)
            w = bin_weights(n)
            part = pd.DataFrame({"participant_id": pid, "condition": cond, "run": int(r["run"]),
                                 "k": np.flatnonzero(keep), "omega": omega_all[keep]})
            for name, X in spectra.items():
                part[name] = w[keep] * np.abs(X[keep]) ** 2
            part["target"] = w[keep] * np.abs(r["T"][keep]) ** 2
            part["is_disturbance"] = np.isin(part["k"], bins)
            part["is_target"] = np.isin(part["k"], np.asarray(target_n.get(cond, []), dtype=int))
            psd_parts.append(part)
        if psd_parts:
            # Mean over the participant's runs now, so only one row set per participant is kept.
            allp = pd.concat(psd_parts, ignore_index=True)
            value_cols = [c for c in ("raw", *MODEL_LEVELS, ADAPTIVE, "target") if c in allp]
            keys = ["condition", "k", "omega", "is_disturbance", "is_target"]
            psd_means.append(allp.groupby(["participant_id", *keys])[value_cols].mean()
                             .reset_index())
    pursuit = pd.DataFrame(rows)
    if not pursuit.empty:
        pursuit = pursuit.sort_values(["participant_id", "session", "run", "condition", "model"])
    delay = pd.DataFrame(delay_rows)
    if not delay.empty:
        delay = delay.sort_values(["condition", "model", "participant_id", "run", "delay_mismatch_ms"])
    psd = pd.DataFrame()
    if psd_means:
        per_pid = pd.concat(psd_means, ignore_index=True)
        value_cols = [c for c in ("raw", *MODEL_LEVELS, ADAPTIVE, "target") if c in per_pid]
        keys = ["condition", "k", "omega", "is_disturbance", "is_target"]
        psd = per_pid.groupby(keys)[value_cols].mean().reset_index()
        psd["n_participants"] = per_pid.groupby(keys).size().to_numpy()
        psd = psd.sort_values(["condition", "k"])
    return pursuit.reset_index(drop=True), delay.reset_index(drop=True), psd.reset_index(drop=True)


def bdft_sessions(pursuit: pd.DataFrame, fits: pd.DataFrame) -> pd.DataFrame:
    """Fig. 15: mean BDFT share per participant and condition in both sessions [%].

    ``fits``: identification fits (participant_id, condition, bdft_ratio_pct);
    ``pursuit``: the evaluation pursuit table (one bdft_ratio_pct per run).
    """
    ident = fits.groupby(["participant_id", "condition"])["bdft_ratio_pct"].mean()
    ev = (pursuit.drop_duplicates(["participant_id", "run", "condition"])
          .groupby(["participant_id", "condition"])["bdft_ratio_pct"].mean())
    out = pd.DataFrame({"identification_pct": ident, "evaluation_pct": ev}).reset_index()
    return out.sort_values(["condition", "participant_id"]).reset_index(drop=True)


def step_tables(
    features: Mapping[str, list[dict]], models_table: pd.DataFrame, structure: str,
    conditions: Mapping, forgetting: float, sweep_max_factor: float, sweep_points: int,
    log=None, endpoint_sd_definition: str = "pooled", bands: Mapping | None = None,
    centres: str = CENTRES[0],
) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """Step-task cancellation (Section IV.C), all with the causal time-domain realisation.

    Endpoint SDs under both definitions of :func:`endpoint_sd`: columns ``sd_pooled_mm`` and
    ``sd_within_mm``; ``sd_mm`` is the one of ``endpoint_sd_definition`` (config
    ``step.endpoint_sd``). The sweep carries both too; the optimum has one row per condition
    and definition (column ``endpoint_sd``).

    Returns (endpoints, sweep, optimum, trace):

    - endpoints: participant_id, run, condition, endpoint (1-based index of StepEndpoints),
      endpoint_y_mm, endpoint_z_mm (its screen position), cancellation (nomotion, off, SA, OSFA, PP,
      adaptive), sd_mm, n_windows;
    - sweep (Fig. 18): condition, G, G_factor (G / G_OSFA), sd_mm (mean over participants of
      their mean over runs of the mean endpoint SD), sd_across_runs_mm (SD across run positions
      of the participant-averaged value), n_participants;
    - optimum: :func:`gain_optimum` of the sweep;
    - trace (Fig. 16): the first run of the typical participant (median off SD) per condition:
      time, target, raw, SA, OSFA, PP, adaptive, endpoint (-1 outside the endpoint windows).
    """
    lookup = model_lookup(models_table, structure, centres)
    ep_rows, sweep_rows, runs_store = [], [], []
    for pid in sorted(features):
        for r in features[pid]:
            if r["task"] != "step" or r["condition"] not in conditions:
                continue
            cond, fs, windows = r["condition"], float(r["sampling_frequency"]), r["windows"]
            band = None if bands is None else tuple(bands[cond])
            base = {"participant_id": pid, "run": int(r["run"]), "condition": cond}
            u = r["u"]

            locations = np.asarray(r.get("endpoints", np.empty((0, 2))), dtype=float)

            def add(label, x, base=base, windows=windows, locations=locations):
                both = {d: endpoint_sd(x, windows, d) for d in ENDPOINT_SD_DEFINITIONS}
                for j, sd in both[endpoint_sd_definition].items():
                    where = locations[j] if j < len(locations) else (np.nan, np.nan)
                    ep_rows.append({**base, "endpoint": j + 1, "endpoint_y_mm": float(where[0]),
                                    "endpoint_z_mm": float(where[-1]), "cancellation": label,
                                    "sd_mm": sd,
                                    **{ENDPOINT_SD_COLUMNS[d]: both[d][j] for d in both},
                                    "n_windows": int(np.sum(windows[:, 2] == j))})

            if r["kind"] == "nomotion":
                add("nomotion", u)
                continue
            add("off", u)
            outputs = {}
            for level in MODEL_LEVELS:
                params = model_parameters(lookup, level, pid, cond, structure)
                if params is None:
                    continue
                real = realisation_of(structure, params, fs, band)
                outputs[level] = models.apply_realisation(real, r["a"])
                add(level, u - outputs[level])
            osfa = model_parameters(lookup, "OSFA", pid, cond, structure)
            if osfa is not None:
                u_ad, _ = adaptive_cancel(u, r["a"], realisation_of(structure, osfa, fs, band),
                                          forgetting)
                add(ADAPTIVE, u_ad)
                # the sweep scales the exported (all-participant) OSFA: one gain grid
                exported = exported_osfa(lookup, cond) or osfa
                y = (outputs["OSFA"] if exported == osfa else models.apply_realisation(
                    realisation_of(structure, exported, fs, band), r["a"]))
                gains = gain_sweep_grid(exported["G"], sweep_max_factor, sweep_points)
                sds = {d: gain_sweep_sd(u, y, exported["G"], gains, windows, d)
                       for d in ENDPOINT_SD_DEFINITIONS}
                for i, g in enumerate(gains):
                    sweep_rows.append({**base, "G": g,
                                       "G_factor": g / exported["G"] if exported["G"] else 0.0,
                                       "sd_mm": sds[endpoint_sd_definition][i],
                                       **{ENDPOINT_SD_COLUMNS[d]: sds[d][i] for d in sds}})
                runs_store.append((pid, cond, int(r["run"])))
    endpoints = pd.DataFrame(ep_rows) if ep_rows else pd.DataFrame(columns=list(ENDPOINT_COLUMNS))
    if not endpoints.empty:
        endpoints = endpoints.sort_values(
            ["participant_id", "run", "condition", "endpoint", "cancellation"]
        ).reset_index(drop=True)
    per_run = pd.DataFrame(sweep_rows)
    # a design without step runs under motion has no sweep: its tables are written with their
    # columns and no row, which every later stage reads as "no data" (a file without a header
    # cannot be read as a table)
    sweep = pd.DataFrame(columns=list(SWEEP_COLUMNS))
    if not per_run.empty:
        per_run["position"] = per_run.groupby(["participant_id", "condition", "G"])["run"].rank(
            method="first").astype(int)
        keys = ["condition", "G", "G_factor"]
        value_columns = ["sd_mm", *ENDPOINT_SD_COLUMNS.values()]
        per_pid = per_run.groupby([*keys, "participant_id"])[value_columns].mean()
        agg = per_pid.groupby(keys)
        by_pos = per_run.groupby([*keys, "position"])["sd_mm"].mean()
        spread = by_pos.groupby(keys).std(ddof=1)
        sweep = agg[value_columns].mean()
        sweep["sd_across_runs_mm"] = spread
        sweep["n_participants"] = agg["sd_mm"].count()
        sweep = sweep.reset_index()[[*keys, "sd_mm", "sd_across_runs_mm", "n_participants",
                                     *ENDPOINT_SD_COLUMNS.values()]]
        sweep = sweep.sort_values(["condition", "G"]).reset_index(drop=True)
    optimum = pd.DataFrame(columns=list(OPTIMUM_COLUMNS))
    if not sweep.empty:
        parts = []
        for d in (endpoint_sd_definition,
                  *[x for x in ENDPOINT_SD_DEFINITIONS if x != endpoint_sd_definition]):
            part = gain_optimum(sweep[["condition", "G", ENDPOINT_SD_COLUMNS[d]]].rename(
                columns={ENDPOINT_SD_COLUMNS[d]: "sd_mm"}))
            part.insert(1, "endpoint_sd", d)
            parts.append(part)
        optimum = pd.concat(parts, ignore_index=True)
    trace = _typical_trace(endpoints, runs_store, features, models_table, structure, forgetting,
                           bands, centres)
    return endpoints, sweep, optimum, trace


def _typical_trace(endpoints: pd.DataFrame, runs_store: list, features: Mapping,
                   models_table: pd.DataFrame, structure: str, forgetting: float,
                   bands: Mapping | None = None, centres: str = CENTRES[0]) -> pd.DataFrame:
    """Fig. 16: the first motion step run of the typical participant (median off SD).

    ``runs_store`` lists (participant, condition, run) of the runs with all models; the chosen
    run is read again and cancelled again, so no run's arrays are kept while the cohort is
    walked.
    """
    lookup = model_lookup(models_table, structure, centres)
    parts = []
    if endpoints.empty:
        return pd.DataFrame(columns=list(TRACE_COLUMNS))
    off = endpoints[endpoints["cancellation"] == "off"]
    for cond, d in off.groupby("condition", sort=True):
        per_pid = d.groupby("participant_id")["sd_mm"].mean().sort_index()
        median = float(np.median(per_pid))
        pid = (per_pid - median).abs().sort_values(kind="stable").index[0]
        candidates = sorted(run for p, c, run in runs_store if p == pid and c == cond)
        if not candidates:
            continue
        r = next(x for x in features[pid] if x["task"] == "step" and x["condition"] == cond
                 and int(x["run"]) == candidates[0])
        fs = float(r["sampling_frequency"])
        band = None if bands is None else tuple(bands[cond])
        outputs = {}
        for level in MODEL_LEVELS:
            params = model_parameters(lookup, level, pid, cond, structure)
            if params is not None:
                outputs[level] = models.apply_realisation(
                    realisation_of(structure, params, fs, band), r["a"])
        osfa = model_parameters(lookup, "OSFA", pid, cond, structure)
        u_ad, _ = adaptive_cancel(r["u"], r["a"], realisation_of(structure, osfa, fs, band),
                                  forgetting)
        n = r["u"].size
        marker = np.full(n, -1)
        for a, b, j in r["windows"]:
            marker[a:b] = j + 1
        part = pd.DataFrame({
            "condition": cond, "participant_id": pid, "run": int(r["run"]),
            "time": np.arange(n) / fs, "target": r["target"], "raw": r["u"], "endpoint": marker,
        })
        for level, y in outputs.items():
            part[level] = r["u"] - y
        part[ADAPTIVE] = u_ad
        parts.append(part)
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=list(TRACE_COLUMNS))


def cross_run_tables(frf: pd.DataFrame, fits: pd.DataFrame, models_table: pd.DataFrame,
                     structure: str, conditions: Iterable[str], centres: str = CENTRES[0]
                     ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Cross-run matrices of every participant and condition, and their average.

    ``frf``/``fits``: the identification tables of all participants. Returns (long, mean):
    long has participant_id, condition, model, model_run, run, change_pct (Eq. 5.8),
    share_pct and the positions of :func:`order_positions`; mean is :func:`average_cross_run`.
    """
    lookup = model_lookup(models_table, structure, centres)
    parts = []
    for (pid, cond), f in frf.groupby(["participant_id", "condition"], sort=True):
        if cond not in conditions:
            continue
        ft = fits[(fits["participant_id"] == pid) & (fits["condition"] == cond)]
        sa = model_parameters(lookup, "SA", pid, cond, structure)
        osfa = model_parameters(lookup, "OSFA", pid, cond, structure)
        pp = model_parameters(lookup, "PP", pid, cond, structure)
        m = order_positions(cross_run_matrix(f, ft, sa, osfa, structure, pp))
        m.insert(0, "condition", cond)
        m.insert(0, "participant_id", pid)
        parts.append(m)
    if not parts:
        return pd.DataFrame(), pd.DataFrame()
    long = pd.concat(parts, ignore_index=True)
    long["row_order"] = long["model"].map(_row_key)
    long = long.sort_values(["participant_id", "condition", "row_order", "run"]).drop(
        columns="row_order").reset_index(drop=True)
    return long, average_cross_run(long)
