"""BDFT model structures, SA/OSFA averaging and the discrete-time realisation a canceller runs.

Structures (``structure`` names used in config and in the exported JSON):

- ``gain_msd_delay``: Eq. 4 of Part I,
  H(s) = G * omega^2 / (s^2 + 2 zeta omega s + omega^2) * exp(-s tau),
  G [mm/(m/s^2)], omega [rad/s], zeta [-], tau [s]. Input: cabin acceleration [m/s^2];
  output: finger position on the screen [mm].
- ``mass_spring_damper_delay``: Eq. 5.3 of Chapter 5,
  H(s) = G / (m s^2 + b s + k) * exp(-s tau), with the limits of Table 5-3.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Sequence

import numpy as np
import pandas as pd

STRUCTURES: dict[str, tuple[str, ...]] = {
    "gain_msd_delay": ("G", "omega", "zeta", "tau"),
    "mass_spring_damper_delay": ("G", "m", "b", "k", "tau"),
}

UNITS = {
    "G": "mm/(m/s^2)",
    "omega": "rad/s",
    "zeta": "-",
    "tau": "s",
    "m": "kg",
    "b": "kg/s",
    "k": "kg/s^2",
}


def gain_msd_delay_response(
    omega: np.ndarray, G: float, omega_n: float, zeta: float, tau: float
) -> np.ndarray:
    """Frequency response of Eq. 4 at ``omega`` [rad/s], in mm/(m/s^2).

    H(j w) = G * omega_n^2 / ((j w)^2 + 2 zeta omega_n (j w) + omega_n^2) * exp(-j w tau).
    """
    s = 1j * np.asarray(omega, dtype=float)
    return G * omega_n**2 / (s**2 + 2.0 * zeta * omega_n * s + omega_n**2) * np.exp(-s * tau)


def mass_spring_damper_delay_response(
    omega: np.ndarray, G: float, m: float, b: float, k: float, tau: float
) -> np.ndarray:
    """Frequency response of Eq. 5.3 at ``omega`` [rad/s]: G / (m s^2 + b s + k) * exp(-s tau)."""
    s = 1j * np.asarray(omega, dtype=float)
    return G / (m * s**2 + b * s + k) * np.exp(-s * tau)


def frequency_response(structure: str, params, omega: np.ndarray) -> np.ndarray:
    """H(j omega) of ``structure`` with ``params`` (a sequence in the order of STRUCTURES, or a
    mapping by name)."""
    values = parameter_vector(structure, params)
    if structure == "gain_msd_delay":
        return gain_msd_delay_response(omega, *values)
    if structure == "mass_spring_damper_delay":
        return mass_spring_damper_delay_response(omega, *values)
    raise ValueError(f"unknown model structure {structure!r}; known: {sorted(STRUCTURES)}")


def model_jacobian(structure: str, params, omega: np.ndarray) -> np.ndarray:
    """Derivatives dH(j omega)/d theta of ``structure``, shape (len(omega), n_parameters).

    Eq. 4: with D = s^2 + 2 zeta w s + w^2 and E = exp(-s tau):
    dH/dG = w^2 E / D, dH/dw = 2 G w E (s^2 + zeta w s) / D^2, dH/dzeta = -2 G w^3 s E / D^2,
    dH/dtau = -s H. Eq. 5.3: with D = m s^2 + b s + k: dH/dG = E / D, dH/dm = -s^2 H / D,
    dH/db = -s H / D, dH/dk = -H / D, dH/dtau = -s H. Complex, in the units of H per unit of
    the parameter.
    """
    v = parameter_vector(structure, params)
    _, dH = batch_response(structure, v[None, :], np.asarray(omega, dtype=float))
    return dH[0]


def batch_response(structure: str, X: np.ndarray, omega: np.ndarray, jac: bool = True):
    """H(j omega) (S, K) and, with ``jac``, dH/d theta (S, K, P) of S parameter rows X (S, P).

    The formulas of :func:`frequency_response` and :func:`model_jacobian` broadcast over the
    rows of X, for fitting many starts at once.
    """
    s = 1j * np.asarray(omega, dtype=float)[None, :]
    cols = [X[:, i : i + 1] for i in range(X.shape[1])]
    if structure == "gain_msd_delay":
        G, w, z, tau = cols
        E = np.exp(-s * tau)
        D = s**2 + 2.0 * z * w * s + w**2
        base = w**2 * E / D
        H = G * base
        if not jac:
            return H, None
        dH = np.stack(
            [base, 2.0 * G * w * E * (s**2 + z * w * s) / D**2, -2.0 * G * w**3 * s * E / D**2,
             -s * H],
            axis=-1,
        )
        return H, dH
    if structure == "mass_spring_damper_delay":
        G, m, b, k, tau = cols
        E = np.exp(-s * tau)
        D = m * s**2 + b * s + k
        H = G * E / D
        if not jac:
            return H, None
        return H, np.stack([E / D, -(s**2) * H / D, -s * H / D, -H / D, -s * H], axis=-1)
    raise ValueError(f"unknown model structure {structure!r}; known: {sorted(STRUCTURES)}")


def variance_accounted_for(U_line: np.ndarray, A_line: np.ndarray, H_model: np.ndarray) -> float:
    """VAF [%] of the disturbance-frequency part of the input explained by a model.

    VAF = (1 - sum_k |U_k - H(j w_k) A_k|^2 / sum_k |U_k|^2) * 100 over the disturbance lines
    k, with U_k, A_k the DFT line amplitudes of input and acceleration. sum_k |U_k|^2 / 2 is
    the variance of u at the disturbance frequencies (Parseval), sum_k |U_k - H A_k|^2 / 2 the
    variance of the model's residual there; 100 % means the model reproduces that part of u.
    """
    U_line = np.asarray(U_line)
    resid = U_line - np.asarray(H_model) * np.asarray(A_line)
    return float(100.0 * (1.0 - np.sum(np.abs(resid) ** 2) / np.sum(np.abs(U_line) ** 2)))


def parameter_vector(structure: str, params) -> np.ndarray:
    """Parameters as a float vector in the order of ``STRUCTURES[structure]``."""
    names = STRUCTURES[structure]
    if hasattr(params, "keys"):
        return np.array([float(params[n]) for n in names])
    values = np.asarray(params, dtype=float)
    if values.shape != (len(names),):
        raise ValueError(f"{structure} needs parameters {names}, got {values!r}")
    return values


def rational_part(structure: str, params) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator (descending powers of s) of H(s) without the delay."""
    v = parameter_vector(structure, params)
    if structure == "gain_msd_delay":
        G, w, z, _ = v
        return np.array([G * w**2]), np.array([1.0, 2.0 * z * w, w**2])
    if structure == "mass_spring_damper_delay":
        G, m, b, k, _ = v
        return np.array([G]), np.array([m, b, k])
    raise ValueError(f"unknown model structure {structure!r}")


def delay_of(structure: str, params) -> float:
    """The model delay tau [s]."""
    return float(parameter_vector(structure, params)[-1])


def equivalent_second_order(structure: str, params) -> dict[str, float]:
    """Express any structure as G [mm/(m/s^2)] (static gain), omega, zeta, tau.

    For Eq. 5.3, G/(m s^2 + b s + k) = (G/k) * (k/m) / (s^2 + (b/m) s + k/m): static gain G/k,
    omega = sqrt(k/m), zeta = b / (2 sqrt(k m)).
    """
    v = parameter_vector(structure, params)
    if structure == "gain_msd_delay":
        return dict(zip(("G", "omega", "zeta", "tau"), map(float, v), strict=True))
    G, m, b, k, tau = v
    return {
        "G": G / k if k > 0 else math.inf,
        "omega": math.sqrt(k / m) if m > 0 else math.inf,
        "zeta": b / (2.0 * math.sqrt(k * m)) if k * m > 0 else math.inf,
        "tau": float(tau),
    }


def thiran_allpass(fractional_delay: float) -> tuple[np.ndarray, np.ndarray]:
    """First-order Thiran all-pass H(z) = (eta + z^-1) / (1 + eta z^-1) of a delay in samples.

    eta = (1 - d) / (1 + d); maximally flat group delay d at DC, stable for d > -1 and accurate
    for 0.5 <= d < 1.5 (Thiran 1971; Valimaki & Laakso 2000, Eq. 40).
    """
    d = float(fractional_delay)
    eta = (1.0 - d) / (1.0 + d)
    return np.array([eta, 1.0]), np.array([1.0, eta])


def bilinear_transform(num, den, sampling_frequency_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Tustin map of H(s) = num(s)/den(s) (descending powers) to H(z), s = 2 fs (z-1)/(z+1).

    Same result as ``scipy.signal.cont2discrete(..., method="bilinear")`` (tested), written out
    so that the between-sessions command does not pay scipy.signal's import time. Returns
    (b, a) in descending powers of z (ascending powers of z^-1), not normalised.
    """
    num = np.atleast_1d(np.asarray(num, dtype=float))
    den = np.atleast_1d(np.asarray(den, dtype=float))
    order = max(num.size, den.size) - 1
    c = 2.0 * float(sampling_frequency_hz)
    zm1 = np.array([1.0, -1.0])
    zp1 = np.array([1.0, 1.0])

    def mapped(poly):
        out = np.zeros(order + 1)
        deg = poly.size - 1
        for i, coef in enumerate(poly):
            p = deg - i  # power of s
            term = coef * c**p * np.polynomial.polynomial.polypow(zm1[::-1], p)[::-1]
            term = np.convolve(term, np.polynomial.polynomial.polypow(zp1, order - p)[::-1])
            out += term
        return out

    return mapped(num), mapped(den)


EXPORT_METHOD = ("matched poles z = exp(p / fs), integer delay, numerator fitted over the band "
                 "(weighted linear least squares of the relative error)")
"""How :func:`discretise` realises a model (recorded in the JSON, docs/model_export.md)."""
NUMERATOR_TAPS = 4
"""Taps b_0..b_3 of the fitted numerator: the rational part's two zeros' worth plus up to two
samples of fractional delay."""


@functools.lru_cache(maxsize=1)
def _default_lines() -> tuple[float, ...]:
    from bdft import signals

    return tuple(float(w) for w in signals.disturbance_table()["omega"])


def disturbance_lines(forcing=None, measurement_time_s: float | None = None,
                      axis: str | None = None) -> tuple[float, ...]:
    """The disturbance lines [rad/s] of a design (bdft.signals; the thesis' Table 1 when
    ``forcing`` is None) for motion axis ``axis``."""
    from bdft import signals

    if forcing is None and measurement_time_s is None and axis is None:
        return _default_lines()
    tm = signals.MEASUREMENT_TIME_S if measurement_time_s is None else measurement_time_s
    return tuple(float(w) for w in signals.disturbance_table(forcing, tm, axis)["omega"])


def default_band() -> tuple[float, float]:
    """The band [rad/s] a realisation must match when none is given: the lowest to the highest
    disturbance line of the thesis' design."""
    lines = disturbance_lines()
    return min(lines), max(lines)


def _band_grid(band: tuple[float, float], lines=None) -> np.ndarray:
    low, high = band
    grid = np.geomspace(low, high, 200)
    if lines is not None:
        grid = np.union1d(grid, np.asarray(lines, dtype=float))
    return grid


def realisation_error(realisation: dict, structure: str, params, omega) -> tuple[float, float]:
    """Worst magnitude error [%] and phase error [deg] of a realisation against the continuous
    model (Eq. 4 / 5.3) at ``omega`` [rad/s]: max |(|H_d| / |H| - 1)| * 100 and
    max |angle(H_d / H)|."""
    Hc = frequency_response(structure, params, omega)
    Hd = discrete_frequency_response(realisation, omega)
    zero = np.abs(Hc) == 0  # a zero model (G = 0): exact when the realisation is zero too
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(zero, np.where(np.abs(Hd) == 0, 1.0, np.inf), Hd / np.where(zero, 1, Hc))
    return (float(np.max(np.abs(np.abs(ratio) - 1.0)) * 100.0),
            float(np.max(np.abs(np.degrees(np.angle(ratio))))))


def discretise(structure: str, params, sampling_frequency_hz: float,
               band: tuple[float, float] | None = None, lines=None) -> dict:
    """Discrete-time realisation at the logging rate that a real-time canceller runs.

    H_d(z) = z^-D B(z^-1) / A(z^-1), y[n] = sum_i b[i] x[n - D - i] - sum_{i>0} a[i] y[n - i]
    (a[0] = 1; docs/model_export.md):

    - A: the poles p of the rational part mapped exactly, z = exp(p / fs) (stable whenever the
      continuous model is);
    - D = ``delay_samples``: the delay tau * fs rounded down, less one sample (at least 0), so
      that between 1 and 2 samples of delay remain for the numerator;
    - B: ``NUMERATOR_TAPS`` taps fitted by linear least squares to the rest of Eq. 4 /
      Eq. 5.3 (rational part and remaining delay) on a grid over ``band`` [rad/s] (default the
      disturbance lines' band, :func:`default_band`) plus the ``lines``, each point weighted by
      the inverse of the target's magnitude, i.e. minimising the relative complex error. With
      ``lines`` and no ``band``, the band is the lines' (the design's disturbance).

    Bilinear (Tustin) mapping, even prewarped, is exact at one frequency only (2 % magnitude
    error at the top line at 50 Hz); the fitted numerator keeps the error over the whole band
    below 0.05 % and 0.05 deg for 50-1000 Hz (tests/test_models.py). The JSON records the
    worst error at the lines and over the band.
    """
    fs = float(sampling_frequency_hz)
    if band is None:
        band = (min(lines), max(lines)) if lines is not None and len(lines) else default_band()
    band = (float(band[0]), float(band[1]))
    num, den = rational_part(structure, params)
    poles = np.roots(den)
    a = np.real(np.poly(np.exp(poles / fs)))
    a = a / a[0]
    total_delay = delay_of(structure, params) * fs
    integer = max(int(math.floor(total_delay)) - 1, 0)
    grid = _band_grid(band, lines)
    target = frequency_response(structure, params, grid) * np.exp(1j * grid * integer / fs)
    zinv = np.exp(-1j * np.outer(grid / fs, np.arange(max(NUMERATOR_TAPS, a.size))))
    A_on_grid = zinv[:, : a.size] @ a
    rhs = target * A_on_grid
    weight = 1.0 / np.maximum(np.abs(rhs), 1e-300) if np.any(np.abs(rhs) > 0) \
        else np.ones(rhs.size)
    M = zinv[:, :NUMERATOR_TAPS] * weight[:, None]
    y = rhs * weight
    b, *_ = np.linalg.lstsq(np.vstack([M.real, M.imag]), np.concatenate([y.real, y.imag]),
                            rcond=None)
    realisation = {
        "sampling_frequency_hz": fs,
        "method": EXPORT_METHOD,
        "b": [float(x) for x in b],
        "a": [float(x) for x in a],
        "delay_samples": integer,
        "band_rad_s": [band[0], band[1]],
    }
    mag, phase = realisation_error(realisation, structure, params, grid)
    realisation["max_magnitude_error_pct"] = mag
    realisation["max_phase_error_deg"] = phase
    if lines is not None:
        mag, phase = realisation_error(realisation, structure, params, np.asarray(lines, float))
        realisation["lines_rad_s"] = [float(x) for x in np.asarray(lines, float)]
        realisation["max_magnitude_error_lines_pct"] = mag
        realisation["max_phase_error_lines_deg"] = phase
    return realisation


def _freqz(b, a, w: np.ndarray) -> np.ndarray:
    """B(e^{jw}) / A(e^{jw}) at ``w`` [rad/sample] for taps ``b``, ``a`` in ascending powers of
    z^-1: ``scipy.signal.freqz(b, a, worN=w)[1]`` bit for bit (the same Horner evaluation in
    z^-1 and scaling of w; tested), written out so that the between-sessions command does not
    pay scipy.signal's import time (half its run)."""
    w = 2 * np.pi * np.atleast_1d(np.asarray(w, dtype=np.result_type(b, a))) / (2 * np.pi)
    zm1 = np.exp(-1j * w)

    def horner(c):
        c = np.atleast_1d(np.asarray(c))
        c0 = np.broadcast_to(np.asarray(c[-1], dtype=np.result_type(c, zm1)), zm1.shape)
        for i in range(2, c.shape[0] + 1):
            c0 = c[-i] + c0 * zm1
        return c0

    return horner(b) / horner(a)


def discrete_frequency_response(realisation: dict, omega: np.ndarray) -> np.ndarray:
    """Frequency response of a realisation from :func:`discretise` at ``omega`` [rad/s]."""
    fs = realisation["sampling_frequency_hz"]
    w = np.asarray(omega, dtype=float) / fs
    h = _freqz(np.asarray(realisation["b"]), np.asarray(realisation["a"]), w)
    return h * np.exp(-1j * w * realisation["delay_samples"])


def apply_realisation(realisation: dict, x: np.ndarray) -> np.ndarray:
    """Run a realisation causally over ``x`` (zero initial state): what the canceller outputs."""
    from scipy import signal

    x = np.asarray(x, dtype=float)
    d = int(realisation["delay_samples"])
    delayed = np.concatenate([np.zeros(d), x[: x.size - d]]) if d else x
    return signal.lfilter(realisation["b"], realisation["a"], delayed)


SPEC_PARAMETERS = ("G", "omega", "zeta", "tau")
"""Parameters every spec table carries (for Eq. 5.3 via :func:`equivalent_second_order`)."""

KEYS = ("participant_id", "session", "run", "condition")


def native_columns(structure: str) -> dict[str, str]:
    """Column names of a structure's own parameters in the spec tables.

    Eq. 4's parameters are the spec columns themselves. Eq. 5.3's ``G`` (a force-like gain,
    not the static gain) would clash with the spec's G [mm/(m/s^2)], so its own parameters are
    written as ``msd_G, msd_m, msd_b, msd_k, msd_tau`` next to the equivalent G, omega, zeta, tau.
    """
    names = STRUCTURES[structure]
    if structure == "gain_msd_delay":
        return {n: n for n in names}
    return {n: f"msd_{n}" for n in names}


def with_spec_parameters(table: pd.DataFrame, structure: str) -> pd.DataFrame:
    """``table`` (one row per model with the structure's own parameter columns) with the spec
    columns G, omega, zeta, tau added (Eq. 5.3: equivalent second-order values) and the own
    parameters renamed by :func:`native_columns`."""
    out = table.copy()
    names = STRUCTURES[structure]
    if structure == "gain_msd_delay":
        return out
    eq = [equivalent_second_order(structure, row) for row in out[list(names)].to_dict("records")]
    out = out.rename(columns=native_columns(structure))
    for p in SPEC_PARAMETERS:
        out[p] = [e[p] for e in eq]
    return out


FAILURE_COLUMNS = ("failed", "failure", "in_average")
"""Columns :func:`classify_fits` adds to the run table (run_parameters.tsv)."""


def classify_fits(fits: pd.DataFrame, parameters: tuple[str, ...], low_vaf_pct: float,
                  include_failed: bool = False) -> pd.DataFrame:
    """``fits`` with the columns ``failed``, ``failure`` (why, "" if sound) and ``in_average``.

    A run's fit has failed when it is degenerate (``degenerate``, :func:`bdft.fit.degenerate_fit`)
    or when a parameter is at a bound (``at_bound_<p>``) and its own-model VAF [%] is below
    ``low_vaf_pct`` (config ``fit.low_vaf_pct``). ``in_average``: whether the run enters its
    participant's SA model (and so the OSFA model): sound runs, and failed runs too with
    ``include_failed`` (config ``fit.include_failed_in_averages``). A participant and condition
    whose every run failed keeps all of them (there is no other estimate); their SA row says so.
    """
    out = fits.copy()
    n = len(out)
    degenerate = (out["degenerate"].astype(str).str.lower() == "true").to_numpy() \
        if "degenerate" in out else np.zeros(n, dtype=bool)
    bound_names = [p for p in parameters if f"at_bound_{p}" in out]
    at_bound = {p: (out[f"at_bound_{p}"].astype(str).str.lower() == "true").to_numpy()
                for p in bound_names}
    vaf = out["vaf"].to_numpy(dtype=float) if "vaf" in out else np.full(n, np.nan)
    reasons = []
    for i in range(n):
        why = []
        if degenerate[i]:
            why.append("degenerate (one line fitted, the others not: fit.degenerate_median_error)")
        bound = [p for p in bound_names if at_bound[p][i]]
        if bound and vaf[i] < low_vaf_pct:
            why.append(f"{', '.join(bound)} at a bound with VAF {vaf[i]:.1f} % < "
                       f"{low_vaf_pct:g} % (fit.low_vaf_pct)")
        reasons.append("; ".join(why))
    out["failure"] = reasons
    out["failed"] = out["failure"] != ""
    out["in_average"] = True if include_failed else ~out["failed"]
    if not include_failed and n:
        keys = ["participant_id", "condition"]
        none_left = ~out.groupby(keys)["in_average"].transform("any")
        out.loc[none_left, "in_average"] = True
    return out


def subject_average(run_parameters: pd.DataFrame, parameters: tuple[str, ...],
                    include: pd.Series | np.ndarray | None = None) -> pd.DataFrame:
    """SA models (Section III.B.3): mean of a participant's run parameters per condition.

    ``include``: which rows enter the mean (bool per row; default the column ``in_average`` of
    :func:`classify_fits` when present, else every row). Columns: level, participant_id,
    condition, the parameters, ``n_runs`` (runs averaged), ``n_runs_left_out`` (runs of the
    participant and condition not averaged) and ``includes_failed`` (a failed run was averaged).
    """
    table = run_parameters
    if include is None:
        include = table["in_average"] if "in_average" in table else np.ones(len(table), bool)
    include = np.asarray(include, dtype=bool)
    failed = (table["failed"].to_numpy(dtype=bool) if "failed" in table
              else np.zeros(len(table), bool))
    keys = ["participant_id", "condition"]
    used = table[include]
    grouped = used.groupby(keys, sort=True)
    sa = grouped[list(parameters)].mean().reset_index()
    counts = table.groupby(keys, sort=True).size()
    n_used = grouped.size()
    sa["n_runs"] = n_used.to_numpy()
    idx = pd.MultiIndex.from_frame(sa[keys])
    sa["n_runs_left_out"] = (counts.reindex(idx) - n_used.reindex(idx)).to_numpy().astype(int)
    failed_in = pd.Series(failed & include, index=table.index).groupby(
        [table["participant_id"], table["condition"]]).any()
    sa["includes_failed"] = failed_in.reindex(idx).fillna(False).to_numpy(dtype=bool)
    sa.insert(0, "level", "SA")
    return sa


def sa_intervals(run_parameters: pd.DataFrame, include=None,
                 parameters: Sequence[str] = SPEC_PARAMETERS,
                 confidence: float = 0.95) -> pd.DataFrame:
    """Standard errors and CIs of the SA models from their runs (issue 25).

    Per participant and condition, over the runs that enter the SA average (``include``,
    default ``in_average``): se_<p> = SD(run estimates) / sqrt(n) (ddof 1; the scatter between
    runs, estimation noise and the participant's run-to-run change together) and the Student t
    interval mean +- t_{n-1, (1 + confidence) / 2} se_<p> (``ci_low_<p>``, ``ci_high_<p>``). It
    covers the mean over those runs of what the estimator converges to; under model mismatch
    that is the pseudo-true value, not the truth (docs/statistics.md). NaN with one run.
    """
    # scipy.special's t quantile (what scipy.stats.t.ppf computes): scipy.stats' import is
    # half a second of every build_models job
    from scipy.special import stdtrit

    names = list(parameters)
    table = run_parameters
    if include is None:
        include = table["in_average"] if "in_average" in table else np.ones(len(table), bool)
    used = table[np.asarray(include, dtype=bool)]
    grouped = used.groupby(["participant_id", "condition"], sort=True)
    n = grouped.size()
    sd = grouped[names].std(ddof=1)
    mean = grouped[names].mean()
    se = sd.div(np.sqrt(n), axis=0)
    with np.errstate(invalid="ignore"):
        q = pd.Series(stdtrit(n.to_numpy() - 1.0, 0.5 + confidence / 2), index=n.index)
    out = pd.DataFrame(index=n.index)
    for p in names:
        out[f"se_{p}"] = se[p].where(n > 1)
        out[f"ci_low_{p}"] = (mean[p] - q * se[p]).where(n > 1)
        out[f"ci_high_{p}"] = (mean[p] + q * se[p]).where(n > 1)
    return out.reset_index()


def normal_intervals(table: pd.DataFrame, parameters: Sequence[str] = SPEC_PARAMETERS,
                     confidence: float = 0.95) -> pd.DataFrame:
    """``table`` with ``ci_low_<p>``, ``ci_high_<p>`` = p -+ z se_<p> (the PP rows: their
    prediction-error SE, :func:`shrink`); NaN where se_<p> is."""
    from scipy.special import ndtri  # scipy.stats.norm.ppf without scipy.stats' import

    out = table.copy()
    z = float(ndtri(0.5 + confidence / 2))
    for p in parameters:
        se = out[f"se_{p}"] if f"se_{p}" in out else np.nan
        out[f"ci_low_{p}"] = out[p] - z * se
        out[f"ci_high_{p}"] = out[p] + z * se
    return out


def left_out_runs(run_parameters: pd.DataFrame, sa: pd.DataFrame, osfa: pd.DataFrame,
                  parameters: tuple[str, ...]) -> pd.DataFrame:
    """The failed runs and the models they would have entered (identification/excluded_fits.tsv).

    One row per failed run (``failed`` of :func:`classify_fits`): its keys, ``failure``,
    ``vaf``, ``in_average``, its parameters, the SA and OSFA models it belongs to
    (``sa_model``, ``osfa_model``), and for each parameter p the SA value used (``SA_<p>``)
    and the SA value had the run been included or left out (``SA_<p>_other``).
    """
    keys = [*KEYS]
    cols = [*keys, "failure", "vaf", "in_average", *parameters, "sa_model", "osfa_model",
            *[f"SA_{p}" for p in parameters], *[f"SA_{p}_other" for p in parameters]]
    if "failed" not in run_parameters or not run_parameters["failed"].any():
        return pd.DataFrame(columns=cols)
    sa_idx = sa.set_index(["participant_id", "condition"])
    rows = []
    for _, r in run_parameters[run_parameters["failed"]].iterrows():
        pid, cond = r["participant_id"], r["condition"]
        group = run_parameters[(run_parameters["participant_id"] == pid)
                               & (run_parameters["condition"] == cond)]
        other = group["in_average"].to_numpy(bool).copy()
        other[group.index.get_loc(r.name)] = not bool(r["in_average"])
        alt = group[other][list(parameters)].mean() if other.any() else None
        row = {k: r[k] for k in keys}
        row.update(failure=r["failure"], vaf=r.get("vaf", np.nan), in_average=bool(r["in_average"]),
                   sa_model=f"SA {pid} {cond}", osfa_model=f"OSFA {cond}")
        for p in parameters:
            row[p] = r[p]
            row[f"SA_{p}"] = float(sa_idx.loc[(pid, cond), p])
            row[f"SA_{p}_other"] = float(alt[p]) if alt is not None else np.nan
        rows.append(row)
    return pd.DataFrame(rows, columns=cols)


def one_size_fits_all(sa: pd.DataFrame, parameters: tuple[str, ...]) -> pd.DataFrame:
    """OSFA models (Section III.B.3): mean of the participants' SA parameters per condition
    (each participant weighs the same, whatever their number of runs)."""
    grouped = sa.groupby("condition", sort=True)
    osfa = grouped[list(parameters)].mean().reset_index()
    osfa["n_participants"] = grouped.size().to_numpy()
    if "n_runs_left_out" in sa:
        osfa["n_runs_left_out"] = grouped["n_runs_left_out"].sum().to_numpy()
        osfa["includes_failed"] = grouped["includes_failed"].any().to_numpy()
    osfa["n_runs"] = grouped["n_runs"].sum().to_numpy() if "n_runs" in sa else np.nan
    osfa.insert(0, "participant_id", "all")
    osfa.insert(0, "level", "OSFA")
    return osfa


def relative_spread(sa: pd.DataFrame, parameters=SPEC_PARAMETERS, n_bootstrap: int = 0,
                    seed: int = 1, confidence: float = 0.95) -> pd.DataFrame:
    """Table 3: relative spread of the SA parameters across participants per condition [%].

    relative_spread_pct = 100 * SD / mean of the participants' SA values, with the sample SD
    (ddof = 1; the thesis does not say which SD it used). Also returns mean, sd,
    n_participants. With the SA rows' ``se_<p>`` (:func:`sa_intervals`): ``within_share_pct``,
    the share of the SA variance that is the SA's own run scatter (100 mean(se^2) / SD^2),
    and ``relative_spread_between_pct`` = 100 sqrt(max(0, SD^2 - mean(se^2))) / mean, the
    spread between participants only. With ``n_bootstrap`` > 0: percentile bootstrap CIs over
    participants (``ci_low_pct``, ``ci_high_pct``; ``between_ci_low_pct``,
    ``between_ci_high_pct``), numpy, seeded by ``seed``.
    """
    columns = ["condition", "parameter", "relative_spread_pct", "ci_low_pct", "ci_high_pct",
               "relative_spread_between_pct", "between_ci_low_pct", "between_ci_high_pct",
               "within_share_pct", "mean", "sd", "n_participants"]
    rows = []
    a = 100 * (1 - confidence) / 2
    for c_i, (condition, grp) in enumerate(sa.groupby("condition", sort=True)):
        for p_i, p in enumerate(parameters):
            values = grp[p].to_numpy(dtype=float)
            se2 = (grp[f"se_{p}"].to_numpy(float) ** 2 if f"se_{p}" in grp
                   else np.full(values.size, np.nan))
            mean = float(np.mean(values))
            sd = float(np.std(values, ddof=1)) if values.size > 1 else float("nan")
            row = {"condition": condition, "parameter": p,
                   "relative_spread_pct": 100.0 * sd / mean if mean else float("nan"),
                   "mean": mean, "sd": sd, "n_participants": int(values.size)}
            between = _between_spread(values[None, :], se2[None, :])[0]
            row["relative_spread_between_pct"] = float(between)
            row["within_share_pct"] = (float(100 * np.nanmean(se2) / sd ** 2)
                                       if sd and np.isfinite(se2).any() else np.nan)
            row.update(ci_low_pct=np.nan, ci_high_pct=np.nan, between_ci_low_pct=np.nan,
                       between_ci_high_pct=np.nan)
            if n_bootstrap > 0 and values.size > 2:
                rng = np.random.default_rng([seed, c_i, p_i])
                idx = rng.integers(0, values.size, (n_bootstrap, values.size))
                x = values[idx]
                total = 100 * np.std(x, axis=1, ddof=1) / np.mean(x, axis=1)
                row["ci_low_pct"], row["ci_high_pct"] = map(float, np.percentile(total,
                                                                                 [a, 100 - a]))
                if np.isfinite(se2).all():
                    b = _between_spread(x, se2[idx])
                    row["between_ci_low_pct"], row["between_ci_high_pct"] = map(
                        float, np.percentile(b, [a, 100 - a]))
            rows.append(row)
    return pd.DataFrame(rows, columns=columns)


def _between_spread(values: np.ndarray, se2: np.ndarray) -> np.ndarray:
    """100 sqrt(max(0, var - mean se^2)) / mean per row of (B, N) samples [%]: the relative
    spread between participants once the SA's own run scatter is taken out."""
    import warnings

    with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # no se: "mean of empty slice", NaN
        var = np.var(values, axis=-1, ddof=1) - np.nanmean(se2, axis=-1)
        return 100 * np.sqrt(np.maximum(var, 0.0)) / np.mean(values, axis=-1)


# --------------------------------------------------------------------------------------------
# Partially pooled (PP) models: one-way random effects per parameter (issue 15)
# --------------------------------------------------------------------------------------------

PP_MIXEDLM = "MixedLM REML"
PP_MOMENTS = "method of moments"
PP_NO_REPLICATE = "no within-participant replicate (PP = SA)"
PP_ONE_PARTICIPANT = "one participant (PP = SA)"

PP_MIN_PARTICIPANTS = 5
"""Fewest participants for which the REML fit of MixedLM is attempted; below it the
between-participant variance rests on too few groups for an iterative likelihood fit and the
closed-form moment estimator is used (a deterministic choice, recorded per condition)."""

LINEAR_PARAMETERS = ("tau",)
"""Parameters pooled on their own scale (a delay can be 0); the others on the log scale."""


def pooling_scale(structure: str) -> tuple[str, ...]:
    """Per parameter of ``structure`` the scale of the random-effects model: ``log`` for the
    positive parameters (G, omega, zeta; m, b, k), ``linear`` for the delay tau."""
    return tuple("linear" if n in LINEAR_PARAMETERS else "log" for n in STRUCTURES[structure])


def to_pooling_scale(structure: str, X: np.ndarray) -> np.ndarray:
    """Parameters (..., P) on the scale of :func:`pooling_scale` (log of the positive ones)."""
    X = np.asarray(X, dtype=float)
    logs = np.array([s == "log" for s in pooling_scale(structure)])
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(logs, np.log(np.where(logs, X, 1.0)), X)


def from_pooling_scale(structure: str, Z: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_pooling_scale`."""
    Z = np.asarray(Z, dtype=float)
    logs = np.array([s == "log" for s in pooling_scale(structure)])
    return np.where(logs, np.exp(np.where(logs, Z, 0.0)), Z)


def moment_variance_components(values, groups) -> tuple[float, float, float]:
    """One-way random effects y_ij = mu + b_i + e_ij by the method of moments (ANOVA).

    Returns (mu, sigma2_between, sigma2_within): sigma2_within = SSW / (N - k) (mean square
    within), sigma2_between = max(0, (MSB - MSW) / n0) with MSB = SSB / (k - 1) and
    n0 = (N - sum n_i^2 / N) / (k - 1) (Searle, Casella & McCulloch 1992, Sec. 3.6; n0 = n in
    a balanced design), mu the run-weighted grand mean. NaN where a component has no degrees of
    freedom (k < 2 or N = k). Units: those of ``values`` squared.
    """
    y = np.asarray(values, dtype=float)
    g = pd.factorize(pd.Series(list(groups)), sort=True)[0]
    k, N = int(g.max()) + 1 if g.size else 0, y.size
    counts = np.bincount(g, minlength=k).astype(float)
    sums = np.bincount(g, weights=y, minlength=k)
    means = sums / counts
    mu = float(y.mean()) if N else np.nan
    ssw = float(np.sum((y - means[g]) ** 2))
    ssb = float(np.sum(counts * (means - mu) ** 2))
    within = ssw / (N - k) if N > k else np.nan
    if k < 2 or np.isnan(within):
        return mu, np.nan, within
    n0 = (N - np.sum(counts**2) / N) / (k - 1)
    return mu, max(0.0, (ssb / (k - 1) - within) / n0), within


def mixedlm_variance_components(values, groups) -> tuple[float, float, float, bool]:
    """The same model fitted by REML with ``statsmodels`` MixedLM (random intercept per group).

    Returns (mu, sigma2_between, sigma2_within, converged). Raises what MixedLM raises.
    """
    import warnings

    # the class itself, not statsmodels.api (which imports every model of statsmodels)
    from statsmodels.regression.mixed_linear_model import MixedLM

    y = np.asarray(values, dtype=float)
    model = MixedLM(y, np.ones((y.size, 1)), groups=np.asarray(list(groups)))
    with warnings.catch_warnings():
        # "MLE may be on the boundary": a between variance of 0 is a legitimate answer here
        warnings.simplefilter("ignore")
        try:
            result = model.fit(reml=True, method=["bfgs", "lbfgs"])
        except np.linalg.LinAlgError:
            # the gradient's inner inverse can be singular along the quasi-Newton path;
            # the derivative-free Powell search does not need it
            result = model.fit(reml=True, method=["powell"])
    return (float(result.fe_params[0]), float(np.asarray(result.cov_re)[0, 0]),
            float(result.scale), bool(result.converged))


def shrink(group_means, counts, sigma2_between: float, sigma2_within: float,
           sigma2_change: float = 0.0) -> dict[str, np.ndarray | float]:
    """Empirical-Bayes (BLUP) estimates of the group means of a one-way random-effects model.

    With the variance components given: weight of a group's own mean
    lambda_i = s_b^2 / (s_b^2 + s_w^2 / n_i); the centre is the GLS mean
    mu = sum w_i ybar_i / sum w_i, w_i = 1 / (s_b^2 + s_w^2 / n_i); the estimate
    theta_i = mu + lambda_i (ybar_i - mu). Its prediction-error variance (Henderson; the
    variance components treated as known) is
    PEV_i = lambda_i s_w^2 / n_i + (1 - lambda_i)^2 / sum w_i.
    Limits: s_b^2 >> s_w^2 / n_i gives lambda_i -> 1 (the group's own mean, SA);
    s_b^2 = 0 gives lambda_i = 0 and every theta_i = the run-weighted grand mean (OSFA).
    Returns weight, estimate, se (sqrt PEV) per group and the centre ``mu``.

    ``sigma2_change`` s_c^2: the variance of a participant's change to the session the model
    is for (issue 25: PP aims at the next session). The own-mean weight becomes
    lambda_i = s_b^2 / (s_b^2 + s_w^2 / n_i + s_c^2) and the PEV of the next session's value
    lambda_i (s_w^2 / n_i + s_c^2) + (1 - lambda_i)^2 / sum w_i; s_c^2 = 0 is the model above.
    """
    ybar = np.asarray(group_means, dtype=float)
    n = np.asarray(counts, dtype=float)
    sb, sw, sc = float(sigma2_between), float(sigma2_within), float(sigma2_change)
    if sb == 0.0 and sw == 0.0 and sc == 0.0:
        lam = np.ones_like(ybar)
        return {"weight": lam, "estimate": ybar.copy(), "se": np.zeros_like(ybar),
                "mu": float(np.mean(ybar))}
    total = sb + sw / n + sc
    w = 1.0 / total
    mu = float(np.sum(w * ybar) / np.sum(w))
    lam = sb / total
    est = mu + lam * (ybar - mu)
    pev = lam * (sw / n + sc) + (1.0 - lam) ** 2 / np.sum(w)
    return {"weight": lam, "estimate": est, "se": np.sqrt(pev), "mu": mu}


def lopo_prediction_se(counts, sigma2_between: float, sigma2_within: float,
                       sigma2_change: float = 0.0) -> np.ndarray:
    """Prediction SE of PP_lopo (:func:`pp_estimate` with ``leave_one_out``) per group, on the
    pooling scale, the components treated as known (issue 25).

    PP_lopo_i = lambda_i ybar_i + (1 - lambda_i) m_-i, m_-i the unweighted mean of the *other*
    groups' means, which is independent of group i's data. Its prediction-error variance is
    that of :func:`shrink` with the centre known, lambda_i (s_w^2 / n_i + s_c^2), plus
    (1 - lambda_i)^2 Var(m_-i), Var(m_-i) = sum_{j != i} (s_b^2 + s_w^2 / n_j + s_c^2) / (N - 1)^2
    (the GLS centre of PP instead adds (1 - lambda_i)^2 / sum w). Larger than PP's SE: the
    centre averages N - 1 groups with equal weights. NaN for a group alone.
    """
    n = np.asarray(counts, dtype=float)
    sb, sw, sc = float(sigma2_between), float(sigma2_within), float(sigma2_change)
    total = sb + sw / n + sc
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.where(total > 0, sb / total, 1.0)
        others = (np.sum(total) - total) / (n.size - 1) ** 2
        pev = lam * (sw / n + sc) + (1.0 - lam) ** 2 * others
    return np.where(n.size > 1, np.sqrt(pev), np.nan)


def pooled_components(values, groups, min_participants: int = PP_MIN_PARTICIPANTS
                      ) -> dict:
    """Variance components of one parameter, estimator chosen deterministically.

    MixedLM (REML) when there are at least ``min_participants`` groups and some group has a
    replicate, and the fit converges; otherwise the method of moments
    (:func:`moment_variance_components`). Without any replicate (every group one value) the
    within variance is unknown and PP falls back to SA (weight 1); with one group to SA too.
    Returns mu, between, within, method, reason.
    """
    y = np.asarray(values, dtype=float)
    groups = list(groups)
    k, N = len(set(groups)), y.size
    mu, between, within = moment_variance_components(y, groups)
    if k < 2:
        return {"mu": mu, "between": np.nan, "within": within, "method": PP_ONE_PARTICIPANT,
                "reason": "one participant"}
    if N <= k:
        return {"mu": mu, "between": between, "within": np.nan, "method": PP_NO_REPLICATE,
                "reason": "one run per participant: within-participant variance unknown"}
    if k < min_participants:
        return {"mu": mu, "between": between, "within": within, "method": PP_MOMENTS,
                "reason": f"{k} participants < {min_participants}: MixedLM not attempted"}
    try:
        m_mu, m_between, m_within, converged = mixedlm_variance_components(y, groups)
    except (np.linalg.LinAlgError, ValueError) as exc:
        return {"mu": mu, "between": between, "within": within, "method": PP_MOMENTS,
                "reason": f"MixedLM failed: {exc}"}
    if not converged or not np.isfinite([m_between, m_within]).all():
        return {"mu": mu, "between": between, "within": within, "method": PP_MOMENTS,
                "reason": "MixedLM did not converge"}
    return {"mu": m_mu, "between": max(0.0, m_between), "within": m_within,
            "method": PP_MIXEDLM, "reason": ""}


PP_COMPONENT_COLUMNS = ["condition", "parameter", "scale", "method", "mu", "between_var",
                        "within_var", "change_var", "change_factor", "target",
                        "n_participants", "n_runs", "n_runs_left_out", "reason"]


def pp_usable_runs(fits: pd.DataFrame, structure: str, lower=None, upper=None,
                   bound_tolerance: float = 0.001) -> np.ndarray:
    """Runs whose parameters have a value on the pooling scale: every log-scale parameter
    positive and, with ``lower``/``upper`` (the fit bounds, in the order of STRUCTURES), not
    within ``bound_tolerance`` of the range from a lower bound of 0 (a fit that drove a gain or
    damping to 0 has no logarithm in the population; e.g. the degenerate Eq. 5 minimum with
    G, zeta -> 0). Boolean mask over ``fits``."""
    names = list(STRUCTURES[structure])
    X = fits[names].to_numpy(float)
    ok = np.isfinite(to_pooling_scale(structure, X)).all(axis=1)
    if lower is not None and upper is not None:
        lo, hi = np.asarray(lower, float), np.asarray(upper, float)
        logs = np.array([s == "log" for s in pooling_scale(structure)])
        floor = lo + bound_tolerance * (hi - lo)
        ok &= ~np.any(logs & (lo == 0) & (X <= floor), axis=1)
    return ok


def leave_one_out_mean(values) -> np.ndarray:
    """Per participant (axis -2 of ``values`` (..., N, P)) the mean of the *other*
    participants' values, NaN ignored: (sum_j x_j - x_i) / (n - 1). A participant without a
    value gets the mean of all; one alone gets NaN. The centre of OSFA_lopo and PP_lopo."""
    x = np.asarray(values, dtype=float)
    finite = np.isfinite(x)
    total = np.where(finite, x, 0.0).sum(axis=-2, keepdims=True)
    count = finite.sum(axis=-2, keepdims=True)
    own = np.where(finite, x, 0.0)
    others = count - finite
    with np.errstate(invalid="ignore", divide="ignore"):
        out = (total - own) / others
    return np.where(others > 0, out, np.nan)


def pp_estimate(sa, weights, leave_one_out: bool = False) -> np.ndarray:
    """PP parameters (..., N, P) from the participants' SA parameters ``sa`` (..., N, P) and
    their own-run weights ``weights`` (lambda, same shape): lambda SA_i + (1 - lambda) OSFA,
    OSFA the mean of the N participants' SA (axis -2), as :func:`one_size_fits_all`; with
    ``leave_one_out`` the mean of the other participants' (:func:`leave_one_out_mean`: PP_lopo,
    whose centre does not contain the participant it is applied to)."""
    sa = np.asarray(sa, dtype=float)
    lam = np.asarray(weights, dtype=float)
    osfa = leave_one_out_mean(sa) if leave_one_out else np.nanmean(sa, axis=-2, keepdims=True)
    return lam * sa + (1.0 - lam) * osfa


def leave_one_participant_out(sa: pd.DataFrame, parameters: Sequence[str],
                              pool: pd.Series | np.ndarray | None = None) -> pd.DataFrame:
    """OSFA_lopo models: per participant and condition, the mean of the *other* participants'
    SA parameters (the OSFA average of Section III.B.3 without the participant it is applied
    to, so that its cancellation is an out-of-sample prediction). ``pool``: which SA rows enter
    the averages (default all; e.g. the undiagnosed ones, as the OSFA model). Columns: level
    ``OSFA_lopo``, participant_id, condition, the parameters, n_participants (in its mean)."""
    names = list(parameters)
    pool = np.ones(len(sa), bool) if pool is None else np.asarray(pool, bool)
    rows = []
    for condition, grp in sa.groupby("condition", sort=True):
        members = pool[sa.index.get_indexer(grp.index)]
        X = grp[names].to_numpy(float)
        total, count = X[members].sum(axis=0), int(members.sum())
        for i, (pid, x) in enumerate(zip(grp["participant_id"], X, strict=True)):
            n = count - int(members[i])
            if n == 0:
                continue
            mean = (total - x * members[i]) / n
            rows.append({"level": "OSFA_lopo", "participant_id": pid, "condition": condition,
                         **dict(zip(names, map(float, mean), strict=True)),
                         "n_participants": n})
    return pd.DataFrame(rows, columns=["level", "participant_id", "condition", *names,
                                       "n_participants"])


def pp_weights(counts, between, within, change=0.0) -> np.ndarray:
    """Own-run weights lambda = s_b^2 / (s_b^2 + s_w^2 / n + s_c^2) of :func:`shrink`,
    broadcast over ``counts`` (runs per participant) and the variance components (``change``
    s_c^2, default 0); 1 where the within variance is unknown (NaN: no replicate, PP = SA) or
    every component is 0."""
    n = np.asarray(counts, dtype=float)
    sb, sw = np.asarray(between, dtype=float), np.asarray(within, dtype=float)
    sc = np.asarray(change, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = sb / (sb + sw / n + sc)
    return np.where(np.isnan(sw) | np.isnan(sb) | ~np.isfinite(lam), 1.0, lam)


#: ``model.pp_target``: what PP's weights are for. ``next_session`` (default): a session-change
#: variance s_c^2 = f s_b^2 in the weights, f chosen by cross-validation over participants
#: (:func:`change_factor_by_cv`); ``identification_session``: s_c^2 = 0 (the within-session
#: scatter alone, issue 15).
PP_TARGETS = ("next_session", "identification_session")
#: Default grid of the factor f of s_c^2 = f s_b^2 (config ``model.pp_change_factors``).
PP_CHANGE_FACTORS = tuple(round(0.1 * i, 1) for i in range(31))


def _eq6(U, A, H) -> np.ndarray:
    """Eq. 6 [%] over the last axis (lines): 100 (1 - sum |U - H A|^2 / sum |U|^2)."""
    return 100.0 * (1.0 - np.sum(np.abs(U - H * A) ** 2, axis=-1)
                    / np.sum(np.abs(U) ** 2, axis=-1))


def change_factor_by_cv(fits: pd.DataFrame, frf: pd.DataFrame, structure: str,
                        between, within, factors=PP_CHANGE_FACTORS) -> tuple[float, pd.DataFrame]:
    """The factor f of PP's session-change variance s_c^2 = f s_b^2 (per parameter), chosen by
    cross-validation over participants on the identification session (issue 25).

    Each participant's runs (of one condition, in run order) are split into a first and a
    second half. PP is built from the first halves (:func:`pp_estimate`, centre the mean of the
    *other* participants' first halves, weights :func:`pp_weights` with the pooled ``between``
    and ``within`` variances per parameter on the pooling scale and s_c^2 = f s_b^2) and scored
    by Eq. 6 on the participant's second-half runs (their FRF lines in ``frf``): the mean over
    participants of their mean reduction. The f of the highest score is chosen (the smallest
    on a tie). Participants with fewer than two runs are left out. Returns (f, scores: factor,
    score_pct); f = 0 and no scores without two such participants.
    """
    names = list(STRUCTURES[structure])
    parts = []
    for pid, g in fits.sort_values(["session", "run"]).groupby("participant_id", sort=True):
        if len(g) < 2:
            continue
        half = len(g) // 2
        first, second = g.iloc[:half], g.iloc[half:]
        lines = []
        for r in second.itertuples():
            f = frf[(frf["participant_id"] == pid) & (frf["session"] == r.session)
                    & (frf["run"] == r.run)].sort_values("omega")
            if len(f):
                lines.append(f)
        if not lines:
            continue
        parts.append((first[names].to_numpy(float).mean(axis=0), half, lines))
    columns = ["factor", "score_pct"]
    if len(parts) < 2:
        return 0.0, pd.DataFrame(columns=columns)
    sa = np.stack([p[0] for p in parts])  # (N, P)
    counts = np.array([p[1] for p in parts], float)[:, None]
    omega = parts[0][2][0]["omega"].to_numpy(float)
    sb, sw = np.asarray(between, float)[None, :], np.asarray(within, float)[None, :]
    spectra = [(np.stack([f["U_re"].to_numpy() + 1j * f["U_im"].to_numpy() for f in lines]),
                np.stack([f["A_re"].to_numpy() + 1j * f["A_im"].to_numpy() for f in lines]))
               for _, _, lines in parts]
    fs = np.asarray(list(factors), float)
    lam = pp_weights(counts[None], sb[None], sw[None], fs[:, None, None] * sb[None])
    theta = pp_estimate(np.broadcast_to(sa, lam.shape), lam, leave_one_out=True)  # (F, N, P)
    H = batch_response(structure, theta.reshape(-1, sa.shape[1]), omega, jac=False)[0]
    H = H.reshape(fs.size, len(parts), omega.size)
    per_pid = np.stack([np.mean(_eq6(U[None], A[None], H[:, i, None, :]), axis=-1)
                        for i, (U, A) in enumerate(spectra)], axis=1)  # (F, N)
    table = pd.DataFrame({"factor": fs, "score_pct": per_pid.mean(axis=1)}, columns=columns)
    best = float(table.loc[table["score_pct"].idxmax(), "factor"])
    return best, table


def partial_pooling(fits: pd.DataFrame, structure: str, included=None,
                    min_participants: int = PP_MIN_PARTICIPANTS, usable=None,
                    with_lopo: bool = False, frf: pd.DataFrame | None = None,
                    target: str = "identification_session",
                    change_factors=PP_CHANGE_FACTORS) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Partially pooled (PP) models per participant and condition (issue 15).

    Per condition and parameter a one-way random-effects model of the run parameters on the
    scale of :func:`pooling_scale` (log G, log omega, log zeta, tau for Eq. 4; each parameter
    on its own, so their correlation is not used), variance components from
    :func:`pooled_components`, gives each participant the weight of their own runs
    lambda_i = s_b^2 / (s_b^2 + s_w^2 / n_i) (:func:`shrink`). The PP parameter is
    :func:`pp_estimate`, lambda_i SA_i + (1 - lambda_i) OSFA, with SA and OSFA the thesis'
    arithmetic means of the same runs: PP is exactly SA when lambda = 1 (between-participant
    variance dominant) and exactly OSFA when lambda = 0 (no between-participant variance). The
    variance ratio is unitless, and to first order (delta method) the same on the log and the
    natural scale; it is estimated on the log scale, where run parameters are roughly normal.
    ``se_<name>``: the square root of the prediction-error variance of :func:`shrink` on the
    pooling scale, times the PP value for a log-scale parameter (delta method).
    ``included``: boolean mask over ``fits`` rows of the runs that may enter the averages
    (default all); runs outside ``usable`` (default: :func:`pp_usable_runs` without bounds, a
    non-positive log-scale parameter) are left out as well and counted in ``n_runs_left_out``.

    ``target`` (:data:`PP_TARGETS`) ``next_session`` with the identification FRFs ``frf``:
    the weights include a session-change variance s_c^2 = f s_b^2, f of ``change_factors``
    chosen per condition by :func:`change_factor_by_cv` (components ``change_var``,
    ``change_factor``); else s_c^2 = 0.
    ``with_lopo``: also the rows of level ``PP_lopo``, the same weights with the centre the
    mean of the other participants' SA (:func:`pp_estimate` with ``leave_one_out``; their
    ``se_<name>`` of their own, :func:`lopo_prediction_se`).

    Returns (pp, components): pp has level ``PP``, participant_id, condition, the structure's
    parameters, se_<name>, weight_<name> (lambda_i: 1 = own runs only, 0 = population only),
    n_runs, pp_method (the estimators used, per parameter when they differ); components has
    :data:`PP_COMPONENT_COLUMNS`.
    """
    names = list(STRUCTURES[structure])
    mask = np.ones(len(fits), dtype=bool) if included is None else np.asarray(included, bool)
    if mask.shape != (len(fits),):
        raise ValueError(f"included has {mask.size} entries for {len(fits)} fits")
    Z_all = to_pooling_scale(structure, fits[names].to_numpy(float))
    extra = np.ones(len(fits), bool) if usable is None else np.asarray(usable, bool)
    usable = mask & np.isfinite(Z_all).all(axis=1) & extra
    rows, comp_rows = [], []
    for condition in sorted(set(fits["condition"])):
        in_cond = (fits["condition"] == condition).to_numpy()
        sel = in_cond & usable
        left_out = int(np.sum(in_cond & mask & ~usable))
        pids = fits["participant_id"].to_numpy()[sel]
        Z = Z_all[sel]
        ids, g = np.unique(pids, return_inverse=True)
        counts = np.bincount(g, minlength=ids.size).astype(float)
        X = fits[names].to_numpy(float)[sel]
        sa = np.stack([np.bincount(g, weights=X[:, j], minlength=ids.size) / counts
                       for j in range(len(names))], axis=1) if ids.size else X[:0]
        part: dict[str, dict] = {}
        methods = []
        comps = [pooled_components(Z[:, j], pids, min_participants) for j in range(len(names))
                 ] if ids.size else []
        pooled = [c for c in comps if c["method"] not in (PP_NO_REPLICATE, PP_ONE_PARTICIPANT)]
        factor = 0.0
        if target == "next_session" and frf is not None and len(pooled) == len(names) and comps:
            factor, _ = change_factor_by_cv(
                fits[sel], frf[frf["condition"] == condition], structure,
                [c["between"] for c in comps], [c["within"] for c in comps], change_factors)
        for j, name in enumerate(names):
            if not ids.size:
                continue
            comp = comps[j]
            ybar = np.bincount(g, weights=Z[:, j], minlength=ids.size) / counts
            change = factor * comp["between"] if comp in pooled else np.nan
            if comp["method"] in (PP_NO_REPLICATE, PP_ONE_PARTICIPANT):
                res = {"weight": np.ones(ids.size), "estimate": ybar,
                       "se": np.full(ids.size, np.nan), "mu": comp["mu"],
                       "se_lopo": np.full(ids.size, np.nan)}
            else:
                res = shrink(ybar, counts, comp["between"], comp["within"], change)
                res["se_lopo"] = lopo_prediction_se(counts, comp["between"], comp["within"],
                                                    change)
            part[name] = res
            methods.append(comp["method"])
            comp_rows.append({"condition": condition, "parameter": name,
                              "scale": pooling_scale(structure)[j], "method": comp["method"],
                              "mu": comp["mu"], "between_var": comp["between"],
                              "within_var": comp["within"], "change_var": change,
                              "change_factor": factor if comp in pooled else np.nan,
                              "target": target, "n_participants": int(ids.size),
                              "n_runs": int(Z.shape[0]), "n_runs_left_out": left_out,
                              "reason": comp["reason"]})
        if not ids.size:
            continue
        method = methods[0] if len(set(methods)) == 1 else "; ".join(
            f"{n}: {m}" for n, m in zip(names, methods, strict=True))
        weights = np.column_stack([part[n]["weight"] for n in names])
        levels = {"PP": pp_estimate(sa, weights)}
        if with_lopo and ids.size > 1:
            levels["PP_lopo"] = pp_estimate(sa, weights, leave_one_out=True)
        for level, theta in levels.items():
            for i, pid in enumerate(ids):
                row = {"level": level, "participant_id": pid, "condition": condition}
                for j, n in enumerate(names):
                    row[n] = float(theta[i, j])
                for j, (n, scale) in enumerate(zip(names, pooling_scale(structure),
                                                   strict=True)):
                    se = float(part[n]["se" if level == "PP" else "se_lopo"][i])
                    row[f"se_{n}"] = se * float(theta[i, j]) if scale == "log" else se
                for n in names:
                    row[f"weight_{n}"] = float(part[n]["weight"][i])
                row["n_runs"] = int(counts[i])
                row["pp_method"] = method
                rows.append(row)
    cols = ["level", "participant_id", "condition", *names, *[f"se_{n}" for n in names],
            *[f"weight_{n}" for n in names], "n_runs", "pp_method"]
    return (pd.DataFrame(rows, columns=cols),
            pd.DataFrame(comp_rows, columns=PP_COMPONENT_COLUMNS))


def mark_diagnosed(sa: pd.DataFrame, diagnosed: pd.DataFrame | None, parameters,
                   exclude: bool) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(SA with ``diagnosed`` and ``likely_cause`` columns, OSFA) for a diagnosed table of
    participant_id, condition, likely_cause. With ``exclude`` the OSFA of a condition averages
    only its undiagnosed participants (``excluded_participants`` names the others); otherwise
    every participant is in and the OSFA row lists the diagnosed ones as ``diagnosed_in``."""
    sa = sa.copy()
    pairs = {} if diagnosed is None or diagnosed.empty else {
        (r["participant_id"], r["condition"]): r["likely_cause"]
        for r in diagnosed.to_dict("records")}
    keys = list(zip(sa["participant_id"], sa["condition"], strict=True))
    sa["diagnosed"] = [k in pairs for k in keys]
    sa["likely_cause"] = [pairs.get(k, "") for k in keys]
    if not pairs:
        return sa, one_size_fits_all(sa.drop(columns=["diagnosed", "likely_cause"]), parameters)
    kept = sa[~sa["diagnosed"]] if exclude else sa
    osfa = one_size_fits_all(kept.drop(columns=["diagnosed", "likely_cause"]), parameters)
    listed = sa[sa["diagnosed"]].groupby("condition")["participant_id"].agg(",".join)
    column = "excluded_participants" if exclude else "diagnosed_in"
    osfa[column] = osfa["condition"].map(listed).fillna("")
    missing = sorted(set(sa["condition"]) - set(osfa["condition"]))
    if missing:
        raise ValueError(f"every participant of condition(s) {', '.join(missing)} is diagnosed: "
                         f"no OSFA model is left (see identification/diagnostics.tsv; "
                         f"models.osfa_exclude_diagnosed: false averages them in)")
    return sa, osfa


def build_models(frf: pd.DataFrame, fits: pd.DataFrame, structure: str,
                 low_vaf_pct: float = 70.0, include_failed: bool = False, included=None,
                 pp_min_participants: int = PP_MIN_PARTICIPANTS, bounds=None,
                 bound_tolerance: float = 0.001, diagnosed: pd.DataFrame | None = None,
                 osfa_exclude_diagnosed: bool = True, interval_confidence: float = 0.95,
                 pp_target: str = "next_session", pp_change_factors=PP_CHANGE_FACTORS,
                 n_bootstrap: int = 0, seed: int = 1) -> dict[str, pd.DataFrame]:
    """Run, SA, OSFA and PP models of a cohort and the VAF of each on every identification run.

    Failed fits (:func:`classify_fits` with ``low_vaf_pct`` and ``include_failed``) are kept out
    of the SA and OSFA averages by default; ``left_out`` lists them with the models they would
    have entered (:func:`left_out_runs`).

    ``frf``, ``fits``: the concatenated per-participant tables of ``identify_participant``
    (docs/ARCHITECTURE.md). ``included``: boolean mask over ``fits`` of the runs that enter
    the averages (default: ``in_average`` of :func:`classify_fits`; SA, OSFA and PP use the
    same runs); ``bounds``: (lower, upper) of the fit, for :func:`pp_usable_runs`. Returns the
    spec section 4 tables ``run_parameters``, ``models``, ``model_vaf``, ``relative_spread``,
    ``left_out``, the PP variance components ``pp_components``, plus ``sa``, ``osfa`` and
    ``pp`` in the structure's own
    parameters (for the JSON documents). VAF: :func:`variance_accounted_for` on the
    run's disturbance lines, in sample (models ``run``, ``SA``, ``OSFA``, ``PP``), with the
    participant left out of the centre (``OSFA_lopo``, ``PP_lopo``:
    :func:`leave_one_participant_out`, :func:`pp_estimate`) and
    leave-one-run-out (``SA_loro``, ``OSFA_loro``, ``PP_loro``: :func:`leave_one_run_out`).
    ``diagnosed``: participants and conditions with a plausibility diagnostic
    (:func:`bdft.diagnostics.diagnosed`), flagged beside their SA models and, with
    ``osfa_exclude_diagnosed``, left out of that condition's (in-sample) OSFA average
    (:func:`mark_diagnosed`). The SA rows of ``models`` carry ``se_<p>`` and the
    ``interval_confidence`` CIs ``ci_low_<p>``, ``ci_high_<p>`` from their runs
    (:func:`sa_intervals`); the PP rows their prediction SE and normal CIs
    (:func:`normal_intervals`). ``pp_target``, ``pp_change_factors``: PP's weights
    (:func:`partial_pooling`: for the next session by default). ``n_bootstrap``, ``seed``:
    the bootstrap CIs over participants of Table 3 (:func:`relative_spread`).
    """
    names = STRUCTURES[structure]
    if len(fits) and set(fits["structure"]) != {structure}:
        raise ValueError(f"fits of structures {sorted(set(fits['structure']))}, "
                         f"expected {structure}; rerun identify_participant")
    if included is not None:
        fits = fits.assign(_included=np.asarray(included, dtype=bool))
    fits = fits.sort_values(list(KEYS)).reset_index(drop=True)
    mask = fits.pop("_included").to_numpy() if "_included" in fits else None
    fits = classify_fits(fits, names, low_vaf_pct, include_failed)
    if mask is None:
        mask = fits["in_average"].to_numpy(bool)
    else:
        fits["in_average"] = mask
    run_parameters = with_spec_parameters(fits, structure)
    lead = [*KEYS, *SPEC_PARAMETERS, "vaf"]
    run_parameters = run_parameters[lead + [c for c in run_parameters.columns if c not in lead]]

    sa = subject_average(fits, names)
    sa, osfa = mark_diagnosed(sa, diagnosed, names, osfa_exclude_diagnosed)
    lower, upper = bounds if bounds is not None else (None, None)
    usable = pp_usable_runs(fits, structure, lower, upper, bound_tolerance)
    pp_both, pp_components = partial_pooling(fits, structure, mask, pp_min_participants,
                                             usable, with_lopo=True, frf=frf, target=pp_target,
                                             change_factors=pp_change_factors)
    pp = pp_both[pp_both["level"] == "PP"].reset_index(drop=True)
    pp_lopo = pp_both[pp_both["level"] == "PP_lopo"].reset_index(drop=True)
    pool = ~sa["diagnosed"].to_numpy(bool) if osfa_exclude_diagnosed else None
    osfa_lopo = leave_one_participant_out(sa, names, pool)
    sa_spec = with_spec_parameters(sa, structure).merge(
        sa_intervals(run_parameters, mask, SPEC_PARAMETERS, interval_confidence),
        on=["participant_id", "condition"], how="left")
    pp_spec = [with_spec_parameters(t, structure) for t in (pp, pp_lopo)]
    if structure == "gain_msd_delay":  # PP's SE are of its own (here the spec) parameters
        pp_spec = [normal_intervals(t, SPEC_PARAMETERS, interval_confidence) for t in pp_spec]
    models = pd.concat([sa_spec, with_spec_parameters(osfa, structure), pp_spec[0],
                        with_spec_parameters(osfa_lopo, structure), pp_spec[1]],
                       ignore_index=True)
    lead = ["level", "participant_id", "condition", *SPEC_PARAMETERS]
    models = models[lead + [c for c in models.columns if c not in lead]]
    models = models.sort_values(["level", "condition", "participant_id"],
                                key=lambda c: c.map(MODEL_LEVEL_ORDER) if c.name == "level"
                                else c).reset_index(drop=True)

    sa_idx = sa.set_index(["participant_id", "condition"])
    osfa_idx = osfa.set_index("condition")
    pp_idx = pp.set_index(["participant_id", "condition"])
    lopo_idx = {"OSFA_lopo": osfa_lopo.set_index(["participant_id", "condition"]),
                "PP_lopo": pp_lopo.set_index(["participant_id", "condition"])}
    # the variance components just estimated (a second estimate would refit every MixedLM)
    loro = leave_one_run_out(fits, structure, mask, pp_min_participants, usable, pp_components)
    vaf_rows = []
    for key, lines in frf.groupby(list(KEYS), sort=True):
        ids = dict(zip(KEYS, key, strict=True))
        omega = lines["omega"].to_numpy(dtype=float)
        U = lines["U_re"].to_numpy() + 1j * lines["U_im"].to_numpy()
        A = lines["A_re"].to_numpy() + 1j * lines["A_im"].to_numpy()
        own = fits[(fits["participant_id"] == ids["participant_id"])
                   & (fits["session"] == ids["session"]) & (fits["run"] == ids["run"])
                   & (fits["condition"] == ids["condition"])]
        candidates = {
            "run": own.iloc[0][list(names)] if len(own) else None,
            "SA": sa_idx.loc[(ids["participant_id"], ids["condition"])][list(names)],
            "OSFA": osfa_idx.loc[ids["condition"]][list(names)],
            "PP": (pp_idx.loc[(ids["participant_id"], ids["condition"])][list(names)]
                   if (ids["participant_id"], ids["condition"]) in pp_idx.index else None),
        }
        for level, idx in lopo_idx.items():
            pair = (ids["participant_id"], ids["condition"])
            candidates[level] = idx.loc[pair][list(names)] if pair in idx.index else None
        for level in LORO_LEVELS:
            key = (ids["participant_id"], ids["session"], ids["run"], ids["condition"], level)
            candidates[f"{level}_loro"] = loro.get(key)
        for level, params in candidates.items():
            if params is None:
                continue
            H = frequency_response(structure, dict(params), omega)
            vaf_rows.append({**ids, "model": level, "vaf": variance_accounted_for(U, A, H)})
    model_vaf = pd.DataFrame(vaf_rows, columns=[*KEYS, "model", "vaf"])
    order = {"run": 0, "SA": 1, "OSFA": 2, "PP": 3, "OSFA_lopo": 4, "PP_lopo": 5, "SA_loro": 6,
             "OSFA_loro": 7, "PP_loro": 8}
    model_vaf = model_vaf.sort_values(
        [*KEYS, "model"], key=lambda c: c.map(order) if c.name == "model" else c
    ).reset_index(drop=True)
    return {
        "run_parameters": run_parameters,
        "models": models,
        "model_vaf": model_vaf,
        "relative_spread": relative_spread(sa_spec, SPEC_PARAMETERS, n_bootstrap, seed,
                                           interval_confidence),
        "pp_components": pp_components,
        "left_out": left_out_runs(fits, sa, osfa, names),
        "sa": sa,
        "osfa": osfa,
        "pp": pp,
        "osfa_lopo": osfa_lopo,
        "pp_lopo": pp_lopo,
    }


LORO_LEVELS = ("SA", "OSFA", "PP")
#: The levels of ``identification/models.tsv`` in their order: the thesis' SA and OSFA, the
#: partially pooled PP (issue 15), and OSFA and PP with centres that leave the participant out
#: (issue 25: one row per participant and condition, the models the cancellation applies).
MODEL_LEVEL_ORDER = {"SA": 0, "OSFA": 1, "PP": 2, "OSFA_lopo": 3, "PP_lopo": 4}


def leave_one_run_out(fits: pd.DataFrame, structure: str, included=None,
                      pp_min_participants: int = PP_MIN_PARTICIPANTS, usable=None,
                      components: pd.DataFrame | None = None) -> dict:
    """SA, OSFA and PP models of every run fitted without that run (Fig. 11, out of sample).

    Only the runs of ``included`` enter the averages (a run left out is still evaluated).
    For a run r of participant i: SA_-r is the mean of i's other runs; OSFA_-r the mean of the
    participants' SA with i's SA replaced by SA_-r; PP_-r the shrinkage estimate of
    :func:`shrink` from i's other runs, the population centre recomputed without r, and the
    condition's variance components of all runs held fixed (one run of N moves them by
    O(1/N); refitting MixedLM per run would cost a fit per run and parameter). A participant
    with a single run has no SA_-r or PP_-r (its OSFA_-r leaves the participant out).
    ``components``: those variance components when the caller has them (the second return
    value of :func:`partial_pooling` with the same runs and settings), else computed here.
    Returns {(participant_id, session, run, condition, level): {parameter: value}}.
    """
    names = list(STRUCTURES[structure])
    fits = fits.reset_index(drop=True)
    mask = np.ones(len(fits), dtype=bool) if included is None else np.asarray(included, bool)
    out: dict = {}
    usable = np.ones(len(fits), bool) if usable is None else np.asarray(usable, bool)
    comp = components
    if comp is None:
        _, comp = partial_pooling(fits, structure, mask, pp_min_participants, usable)
    comp = comp.set_index(["condition", "parameter"])
    for condition, grp in fits.groupby("condition", sort=True):
        X = grp[names].to_numpy(float)
        Z = to_pooling_scale(structure, X)
        pids = grp["participant_id"].to_numpy()
        averaged = mask[grp.index.to_numpy()]
        ok = (mask & usable)[grp.index.to_numpy()] & np.isfinite(Z).all(axis=1)
        ids = sorted(set(pids[averaged]))
        sa = {p: X[(pids == p) & averaged].mean(axis=0) for p in ids}
        for pos, (_, row) in enumerate(grp.iterrows()):
            pid = row["participant_id"]
            key = (pid, row["session"], int(row["run"]), condition)
            others = (pids == pid) & (np.arange(len(grp)) != pos) & averaged
            sa_i = X[others].mean(axis=0) if others.any() else None
            if sa_i is not None:
                out[(*key, "SA")] = dict(zip(names, map(float, sa_i), strict=True))
            members = [sa[p] for p in ids if p != pid] + ([sa_i] if sa_i is not None else [])
            if members:
                out[(*key, "OSFA")] = dict(zip(names, map(float, np.mean(members, axis=0)),
                                               strict=True))
            keep = ok & (np.arange(len(grp)) != pos)
            if not (keep & (pids == pid)).any():
                continue
            k_ids, g = np.unique(pids[keep], return_inverse=True)
            counts = np.bincount(g).astype(float)
            sa_k = np.stack([np.bincount(g, weights=X[keep, j]) / counts
                             for j in range(len(names))], axis=1)
            c = comp.loc[condition].loc[names]
            change = (c["change_var"].fillna(0.0).to_numpy()[None, :] if "change_var" in c
                      else 0.0)
            lam = pp_weights(counts[:, None], c["between_var"].to_numpy()[None, :],
                             c["within_var"].to_numpy()[None, :], change)
            me = int(np.searchsorted(k_ids, pid))
            theta = pp_estimate(sa_k, lam)[me]
            out[(*key, "PP")] = dict(zip(names, map(float, theta), strict=True))
    return out


def model_document(
    level: str,
    participant_id: str,
    condition: str,
    structure: str,
    params,
    sampling_frequency_hz: float,
    input_column: str,
    output_column: str,
    lines=None,
) -> dict:
    """The JSON document of one model that a real-time canceller loads; its discrete
    realisation matches the model over ``lines`` [rad/s] (the condition's disturbance lines;
    the thesis' when None)."""
    names = STRUCTURES[structure]
    values = parameter_vector(structure, params)
    return {
        "level": level,
        "participant_id": participant_id,
        "condition": condition,
        "structure": structure,
        "input": input_column,
        "output": output_column,
        "parameters": {n: float(v) for n, v in zip(names, values, strict=True)},
        "units": {n: UNITS[n] for n in names},
        "discrete": discretise(structure, values, sampling_frequency_hz,
                               lines=disturbance_lines() if lines is None else tuple(lines)),
    }


def write_model_document(doc: dict, path: str) -> None:
    with open(path, "w") as fh:
        json.dump(doc, fh, indent=2, sort_keys=True)
        fh.write("\n")


def moment_variance_components_batch(Z: np.ndarray, mask: np.ndarray
                                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`moment_variance_components` for many data sets at once.

    ``Z`` (..., N, R, P): values of N groups with up to R replicates and P parameters;
    ``mask`` (..., N, R): which replicates exist. Groups without a replicate are left out.
    Returns (counts (..., N), between (..., P), within (..., P)), NaN where a component has no
    degrees of freedom.
    """
    m = np.asarray(mask, dtype=bool)
    Z = np.where(m[..., None], np.asarray(Z, dtype=float), 0.0)
    n = m.sum(axis=-1).astype(float)  # (..., N)
    has = n > 0
    k = has.sum(axis=-1).astype(float)  # (...)
    N = n.sum(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ybar = Z.sum(axis=-2) / n[..., None]  # (..., N, P)
        ybar = np.where(has[..., None], ybar, 0.0)
        mu = (n[..., None] * ybar).sum(axis=-2) / N[..., None]  # (..., P)
        ssw = (np.where(m[..., None], (Z - ybar[..., None, :]) ** 2, 0.0)).sum(axis=(-3, -2))
        ssb = (n[..., None] * (ybar - mu[..., None, :]) ** 2).sum(axis=-2)
        within = np.where((N > k)[..., None], ssw / (N - k)[..., None], np.nan)
        n0 = (N - (n**2).sum(axis=-1) / N) / (k - 1)
        between = np.maximum(0.0, (ssb / (k - 1)[..., None] - within) / n0[..., None])
        between = np.where((k >= 2)[..., None] & np.isfinite(within), between, np.nan)
    return n, between, within
