"""Forcing functions of the experiment: Table 1 and Eq. 2 of Part I.

All signals are quasi-random sums of sines whose frequencies are integer multiples of the
base frequency omega_m = 2*pi/T_m (T_m = 81.92 s), so that a DFT over exactly one
measurement window of T_m seconds puts every sine on one bin (no leakage).

Units: time in s, frequencies in rad/s, disturbance position in m, disturbance acceleration
in m/s^2, target in mm (screen frame, origin at screen centre, y right, z up).

Table 1 prints the k = 6 disturbance position amplitude as 7.568e-2 m. Every neighbour follows
the low-pass amplitude shape, and 7.568e-3 m continues it (k = 5: 1.246e-2, k = 7: 4.735e-3);
7.568e-2 would make line 6 ten times stronger in acceleration than any other line. The value
is configurable (``signals.disturbance_k6_amplitude_m``) and defaults to the corrected 7.568e-3.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

MEASUREMENT_TIME_S = 81.92
"""T_m [s]: the measurement window of a pursuit run, the period of every multisine."""

K6_AMPLITUDE_PRINTED_M = 7.568e-2
K6_AMPLITUDE_CORRECTED_M = 7.568e-3

# Table 1, disturbance f_d^pos (sway or heave): integer multiples n_d, position amplitude [m],
# phase [rad].
_DISTURBANCE_N = (5, 11, 23, 37, 51, 71, 101, 137, 171, 226)
_DISTURBANCE_AMPLITUDE_M = (
    1.067e-1, 8.069e-2, 4.019e-2, 2.048e-2, 1.246e-2,
    K6_AMPLITUDE_CORRECTED_M, 4.735e-3, 3.424e-3, 2.856e-3, 2.416e-3,
)
_DISTURBANCE_PHASE = (-0.269, 4.016, -0.806, 4.938, 5.442, 2.274, 1.636, 2.973, 3.429, 3.486)

# Table 1, pursuit targets f_t_y (horizontal) and f_t_z (vertical): n_t, amplitude [mm], phase.
_TARGET = {
    "y": ((3, 7, 19), (32.767, 39.777, 71.354), (1.445, 0.000, -1.825)),
    "z": ((2, 13, 17), (22.771, 39.775, 47.511), (0.308, -0.431, -1.591)),
}

# Mirroring between consecutive runs (Section III.A.1): four realisations of the same pair
# of multisines, (sign of f_t_y, sign of f_t_z).
MIRROR_SIGNS = ((1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0))


def base_frequency(measurement_time_s: float = MEASUREMENT_TIME_S) -> float:
    """Base frequency omega_m = 2*pi/T_m [rad/s] (Section III.A.1; 0.0767 rad/s)."""
    return 2.0 * np.pi / measurement_time_s


def disturbance_table(
    k6_amplitude_m: float = K6_AMPLITUDE_CORRECTED_M,
    measurement_time_s: float = MEASUREMENT_TIME_S,
) -> pd.DataFrame:
    """Table 1, disturbance: one row per sine k = 1..10.

    Columns: ``k``, ``n`` (integer multiple of omega_m), ``omega`` [rad/s],
    ``amplitude_m`` (position amplitude A_d [m]), ``phase`` (phi_d [rad], position),
    ``accel_amplitude`` (omega^2 * A_d [m/s^2], the amplitude of the second derivative).
    """
    amplitude = np.array(_DISTURBANCE_AMPLITUDE_M, dtype=float)
    amplitude[5] = k6_amplitude_m
    n = np.array(_DISTURBANCE_N, dtype=int)
    omega = n * base_frequency(measurement_time_s)
    return pd.DataFrame(
        {
            "k": np.arange(1, 11),
            "n": n,
            "omega": omega,
            "amplitude_m": amplitude,
            "phase": np.array(_DISTURBANCE_PHASE, dtype=float),
            "accel_amplitude": omega**2 * amplitude,
        }
    )


def target_table(axis: str, measurement_time_s: float = MEASUREMENT_TIME_S) -> pd.DataFrame:
    """Table 1, pursuit target for screen axis ``"y"`` or ``"z"``: three sines.

    Columns: ``k``, ``n``, ``omega`` [rad/s], ``amplitude_mm`` [mm], ``phase`` [rad].
    """
    if axis not in _TARGET:
        raise ValueError(f"target axis must be 'y' or 'z', got {axis!r}")
    n, amplitude, phase = _TARGET[axis]
    n = np.array(n, dtype=int)
    return pd.DataFrame(
        {
            "k": np.arange(1, len(n) + 1),
            "n": n,
            "omega": n * base_frequency(measurement_time_s),
            "amplitude_mm": np.array(amplitude, dtype=float),
            "phase": np.array(phase, dtype=float),
        }
    )


def multisine(
    t: np.ndarray, amplitude: np.ndarray, omega: np.ndarray, phase: np.ndarray
) -> np.ndarray:
    """Sum of sines, Eq. 2: f(t) = sum_k A[k] sin(omega[k] t + phi[k]).

    ``t`` [s] of any shape; ``amplitude``, ``omega`` [rad/s], ``phase`` [rad] of length N.
    Returns an array shaped like ``t`` in the unit of ``amplitude``.
    """
    t = np.asarray(t, dtype=float)
    arg = np.multiply.outer(t, np.asarray(omega, dtype=float)) + np.asarray(phase, dtype=float)
    return np.sin(arg) @ np.asarray(amplitude, dtype=float)


def disturbance_position(t: np.ndarray, table: pd.DataFrame | None = None) -> np.ndarray:
    """Disturbance position f_d^pos(t) [m] of Table 1 (Eq. 2)."""
    table = disturbance_table() if table is None else table
    return multisine(t, table["amplitude_m"], table["omega"], table["phase"])


def disturbance_acceleration(t: np.ndarray, table: pd.DataFrame | None = None) -> np.ndarray:
    """Disturbance acceleration f_d(t) = d^2/dt^2 f_d^pos(t) [m/s^2] (Section III.A.1).

    The second derivative of A sin(omega t + phi) is -omega^2 A sin(omega t + phi).
    """
    table = disturbance_table() if table is None else table
    return -multisine(t, table["accel_amplitude"], table["omega"], table["phase"])


def target_signal(t: np.ndarray, axis: str, realisation: int = 0) -> np.ndarray:
    """Pursuit target f_t_y or f_t_z [mm] (Eq. 2, Table 1) for mirror realisation 0..3.

    Consecutive pursuit runs use consecutive realisations, so the target path is mirrored
    horizontally, vertically or both between runs (Section III.A.1).
    """
    table = target_table(axis)
    sign = MIRROR_SIGNS[realisation % 4][0 if axis == "y" else 1]
    return sign * multisine(t, table["amplitude_mm"], table["omega"], table["phase"])


def disturbance_bins(measurement_time_s: float = MEASUREMENT_TIME_S) -> np.ndarray:
    """DFT bin indices n_d of the ten disturbance lines in a window of T_m seconds (the same
    bins for every T_m: the lines are defined as multiples of the base frequency 1/T_m)."""
    return np.array(_DISTURBANCE_N, dtype=int)


def target_bins(axis: str | None = None) -> np.ndarray:
    """DFT bin indices of the target lines of one screen axis, or of both when ``axis=None``."""
    axes = ("y", "z") if axis is None else (axis,)
    for a in axes:
        if a not in _TARGET:
            raise ValueError(f"target axis must be 'y' or 'z', got {a!r}")
    # from Table 1's bins directly: this is called per run, building target_table costs more
    return np.unique(np.concatenate([np.array(_TARGET[a][0], dtype=int) for a in axes]))


def check_frequency_grid(
    omegas: dict[str, np.ndarray], measurement_time_s: float = MEASUREMENT_TIME_S,
    rtol: float = 1e-9,
) -> dict[str, np.ndarray]:
    """Check that every excited frequency sits on the DFT grid and that signals never share a bin.

    ``omegas`` maps a signal name (e.g. ``"disturbance"``, ``"target_y"``) to its frequencies
    [rad/s]. Returns the bin index of every frequency. Raises ``ValueError`` when a frequency
    is not an integer multiple of omega_m = 2*pi/T_m, or when two signals use the same bin.
    """
    omega_m = base_frequency(measurement_time_s)
    bins: dict[str, np.ndarray] = {}
    for name, omega in omegas.items():
        ratio = np.asarray(omega, dtype=float) / omega_m
        nearest = np.rint(ratio)
        off = np.abs(ratio - nearest) > rtol * np.maximum(1.0, np.abs(ratio))
        if off.any():
            raise ValueError(
                f"{name}: frequencies {np.asarray(omega)[off]} rad/s are not integer multiples "
                f"of omega_m = {omega_m:.6f} rad/s"
            )
        bins[name] = nearest.astype(int)
    names = list(bins)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            shared = np.intersect1d(bins[a], bins[b])
            if shared.size:
                raise ValueError(f"{a} and {b} share DFT bins {shared.tolist()}")
    return bins


def thesis_frequency_grid(measurement_time_s: float = MEASUREMENT_TIME_S) -> dict[str, np.ndarray]:
    """Bins of the thesis' disturbance and both targets, checked by :func:`check_frequency_grid`."""
    return check_frequency_grid(
        {
            "disturbance": disturbance_table(measurement_time_s=measurement_time_s)["omega"],
            "target_y": target_table("y", measurement_time_s)["omega"],
            "target_z": target_table("z", measurement_time_s)["omega"],
        },
        measurement_time_s,
    )
