"""Forcing functions of the experiment: the design as data (Eq. 2 and Table 1 of Part I).

All signals are quasi-random sums of sines whose frequencies are integer multiples n of the
base frequency omega_m = 2*pi/T_m, so that a DFT over exactly one measurement window of T_m
seconds puts every sine on bin n (no leakage). The lines are a table (a *forcing* table, one
row per sine) read from the TSV that the config's ``signals.forcing`` names; the default is the
thesis' Table 1 (T_m = 81.92 s) in ``resources/design/table1_forcing.tsv``, whose README
documents the k = 6 amplitude correction. No design value is a constant here.

Forcing table columns: ``signal`` (``disturbance`` for every motion axis, or
``disturbance_x|y|z`` for one; ``target_y``, ``target_z``), ``n`` (integer multiple of omega_m),
``amplitude`` (disturbance: position [m]; targets: [mm]), ``phase`` [rad].

Units: time in s, frequencies in rad/s, disturbance position in m, disturbance acceleration
in m/s^2, target in mm (screen frame, origin at screen centre, y right, z up).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd

MEASUREMENT_TIME_S = 81.92
"""T_m [s] of the thesis' design: the default of ``signals.measurement_time_s``, the
measurement window of a pursuit run and the period of every multisine."""

FORCING_COLUMNS = ("signal", "n", "amplitude", "phase")
DISTURBANCE_SIGNALS = ("disturbance", "disturbance_x", "disturbance_y", "disturbance_z")
TARGET_SIGNALS = ("target_y", "target_z")
SIGNALS = DISTURBANCE_SIGNALS + TARGET_SIGNALS

# Mirroring between consecutive runs (Section III.A.1): four realisations of the same pair
# of multisines, (sign of f_t_y, sign of f_t_z).
MIRROR_SIGNS = ((1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0))


class DesignError(ValueError):
    """A forcing design that cannot be used (a bad forcing file, a design without a line a
    stage needs): a user's mistake, reported in one line."""


def thesis_forcing_path() -> Path:
    """The thesis' Table 1 as a forcing TSV (``resources/design/table1_forcing.tsv``)."""
    return Path(__file__).resolve().parents[2] / "resources" / "design" / "table1_forcing.tsv"


def check_forcing(table: pd.DataFrame, source: str = "forcing table") -> pd.DataFrame:
    """A forcing table, checked: the columns ``signal, n, amplitude, phase`` (others dropped),
    known signal names, whole positive ``n`` unique per signal, finite positive amplitudes,
    finite phases, at least one disturbance line, and no bin shared between a disturbance and
    a target (they would share a DFT bin in every run). Raises ``ValueError`` naming
    ``source`` and the problem."""
    missing = [c for c in FORCING_COLUMNS if c not in table.columns]
    if missing:
        raise DesignError(f"{source}: missing column(s) {', '.join(missing)} "
                         f"(a forcing table has {', '.join(FORCING_COLUMNS)})")
    out = table.loc[:, list(FORCING_COLUMNS)].reset_index(drop=True)
    out["signal"] = out["signal"].astype(str).str.strip()
    unknown = sorted(set(out["signal"]) - set(SIGNALS))
    if unknown:
        raise DesignError(f"{source}: unknown signal(s) {unknown} (known: {', '.join(SIGNALS)})")
    n = pd.to_numeric(out["n"], errors="coerce").to_numpy(dtype=float)
    bad = ~np.isfinite(n) | (n < 1) | (n != np.round(n))
    if bad.any():
        raise DesignError(f"{source}: n must be a whole number >= 1 (the multiple of 2*pi/T_m); "
                         f"row(s) {(np.flatnonzero(bad) + 2).tolist()} are not")
    out["n"] = n.astype(int)
    for column, positive in (("amplitude", True), ("phase", False)):
        values = pd.to_numeric(out[column], errors="coerce").to_numpy(dtype=float)
        bad = ~np.isfinite(values) | ((values <= 0) if positive else False)
        if bad.any():
            what = "finite and > 0" if positive else "finite"
            raise DesignError(f"{source}: {column} must be {what}; row(s) "
                             f"{(np.flatnonzero(bad) + 2).tolist()} are not")
        out[column] = values
    repeated = out[out.duplicated(["signal", "n"], keep=False)]
    if len(repeated):
        first = repeated.iloc[0]
        raise DesignError(f"{source}: {first.signal} lists n = {first.n} twice")
    if not out["signal"].isin(DISTURBANCE_SIGNALS).any():
        raise DesignError(f"{source}: no disturbance line (signal 'disturbance' or "
                         "'disturbance_x|y|z')")
    for axis in ("x", "y", "z"):
        lines = _disturbance_rows(out, axis)
        for target in TARGET_SIGNALS:
            shared = np.intersect1d(lines["n"], out.loc[out["signal"] == target, "n"])
            if shared.size and len(lines):
                raise DesignError(f"{source}: the disturbance of axis {axis} and {target} share "
                                 f"bin(s) n = {shared.tolist()}")
    out.attrs["checked"] = True  # forcing_table passes it on without checking it again
    return out


def read_forcing(path: str | Path) -> pd.DataFrame:
    """The forcing table of the TSV at ``path``, checked (:func:`check_forcing`); lines that
    begin with ``#`` are comments."""
    path = Path(path)
    if not path.is_file():
        raise DesignError(f"{path}: forcing file not found (signals.forcing)")
    try:
        table = pd.read_csv(path, sep="\t", comment="#")
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise DesignError(f"{path}: not a forcing TSV ({exc})") from None
    return check_forcing(table, str(path))


@functools.lru_cache(maxsize=8)
def _read_cached(path: str) -> pd.DataFrame:
    return read_forcing(path)


@functools.lru_cache(maxsize=8)
def _rows_cached(rows: tuple) -> pd.DataFrame:
    return check_forcing(pd.DataFrame([dict(r) for r in rows]), "signals.forcing")


def forcing_table(forcing=None) -> pd.DataFrame:
    """The forcing table that ``forcing`` designates: a DataFrame (checked unless this module
    checked it), a list of row mappings (a rule's params), a path to a forcing TSV, or
    ``None`` for the thesis' Table 1. A table read or checked once is kept (the stages ask for
    the lines of every run), so callers must not modify what they get."""
    if forcing is None:
        return _read_cached(str(thesis_forcing_path()))
    if isinstance(forcing, str | Path):
        return _read_cached(str(Path(forcing).resolve()))
    if isinstance(forcing, pd.DataFrame):
        return forcing if forcing.attrs.get("checked") else check_forcing(forcing)
    rows = tuple(tuple(sorted(dict(r).items())) for r in forcing)
    return _rows_cached(rows)


def forcing_records(forcing=None) -> list[dict]:
    """The forcing table as a list of plain row dicts (JSON-able: a rule's params, so that a
    changed design file reruns what reads it)."""
    table = forcing_table(forcing)
    return [{"signal": str(r.signal), "n": int(r.n), "amplitude": float(r.amplitude),
             "phase": float(r.phase)} for r in table.itertuples(index=False)]


def forcing_from_config(signals_config: Mapping | None) -> pd.DataFrame:
    """The forcing table of a config's ``signals`` section (``forcing``: path, rows or null)."""
    return forcing_table((signals_config or {}).get("forcing"))


def base_frequency(measurement_time_s: float = MEASUREMENT_TIME_S) -> float:
    """Base frequency omega_m = 2*pi/T_m [rad/s] (Section III.A.1; 0.0767 rad/s for 81.92 s)."""
    return 2.0 * np.pi / measurement_time_s


def _disturbance_rows(forcing: pd.DataFrame, axis: str | None) -> pd.DataFrame:
    if axis is not None:
        own = forcing[forcing["signal"] == f"disturbance_{axis}"]
        if len(own):
            return own
    return forcing[forcing["signal"] == "disturbance"]


def disturbance_table(forcing=None, measurement_time_s: float = MEASUREMENT_TIME_S,
                      axis: str | None = None) -> pd.DataFrame:
    """The disturbance f_d^pos of motion axis ``axis`` (Eq. 2; Table 1 by default): one row
    per sine, in the design's order.

    The rows of ``disturbance_<axis>`` when the design has them, else those of
    ``disturbance``. Columns: ``k`` (1..K), ``n`` (integer multiple of omega_m), ``omega``
    [rad/s], ``amplitude_m`` (position amplitude A_d [m]), ``phase`` (phi_d [rad], position),
    ``accel_amplitude`` (omega^2 * A_d [m/s^2], the amplitude of the second derivative).
    """
    rows = _disturbance_rows(forcing_table(forcing), axis)
    if rows.empty:
        raise DesignError(f"the forcing design has no disturbance for motion axis {axis!r} "
                         "(signal 'disturbance' or 'disturbance_<axis>')")
    n = rows["n"].to_numpy(dtype=int)
    omega = n * base_frequency(measurement_time_s)
    amplitude = rows["amplitude"].to_numpy(dtype=float)
    return pd.DataFrame({
        "k": np.arange(1, n.size + 1), "n": n, "omega": omega, "amplitude_m": amplitude,
        "phase": rows["phase"].to_numpy(dtype=float), "accel_amplitude": omega**2 * amplitude,
    })


def target_table(axis: str, forcing=None,
                 measurement_time_s: float = MEASUREMENT_TIME_S) -> pd.DataFrame:
    """The pursuit target of screen axis ``"y"`` or ``"z"`` (Eq. 2; Table 1 by default).

    Columns: ``k``, ``n``, ``omega`` [rad/s], ``amplitude_mm`` [mm], ``phase`` [rad]; no rows
    when the design has no target on that axis.
    """
    if axis not in ("y", "z"):
        raise ValueError(f"target axis must be 'y' or 'z', got {axis!r}")
    table = forcing_table(forcing)
    rows = table[table["signal"] == f"target_{axis}"]
    n = rows["n"].to_numpy(dtype=int)
    return pd.DataFrame({
        "k": np.arange(1, n.size + 1), "n": n, "omega": n * base_frequency(measurement_time_s),
        "amplitude_mm": rows["amplitude"].to_numpy(dtype=float),
        "phase": rows["phase"].to_numpy(dtype=float),
    })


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
    """Disturbance position f_d^pos(t) [m] of a :func:`disturbance_table` (Eq. 2)."""
    table = disturbance_table() if table is None else table
    return multisine(t, table["amplitude_m"], table["omega"], table["phase"])


def disturbance_acceleration(t: np.ndarray, table: pd.DataFrame | None = None) -> np.ndarray:
    """Disturbance acceleration f_d(t) = d^2/dt^2 f_d^pos(t) [m/s^2] (Section III.A.1).

    The second derivative of A sin(omega t + phi) is -omega^2 A sin(omega t + phi).
    """
    table = disturbance_table() if table is None else table
    return -multisine(t, table["accel_amplitude"], table["omega"], table["phase"])


def target_signal(t: np.ndarray, axis: str, realisation: int = 0, forcing=None,
                  measurement_time_s: float = MEASUREMENT_TIME_S) -> np.ndarray:
    """Pursuit target f_t_y or f_t_z [mm] (Eq. 2) for mirror realisation 0..3.

    Consecutive pursuit runs use consecutive realisations, so the target path is mirrored
    horizontally, vertically or both between runs (Section III.A.1).
    """
    table = target_table(axis, forcing, measurement_time_s)
    sign = MIRROR_SIGNS[realisation % 4][0 if axis == "y" else 1]
    return sign * multisine(t, table["amplitude_mm"], table["omega"], table["phase"])


def disturbance_bins(forcing=None, axis: str | None = None) -> np.ndarray:
    """DFT bins n_d of the disturbance lines of motion axis ``axis`` in a window of T_m
    seconds (the same bins for every T_m: the lines are multiples of 1/T_m)."""
    rows = _disturbance_rows(forcing_table(forcing), axis)
    return rows["n"].to_numpy(dtype=int)


def target_bins(axis: str | None = None, forcing=None) -> np.ndarray:
    """DFT bins of the target lines of one screen axis, or of both when ``axis=None``."""
    axes = ("y", "z") if axis is None else (axis,)
    for a in axes:
        if a not in ("y", "z"):
            raise ValueError(f"target axis must be 'y' or 'z', got {a!r}")
    table = forcing_table(forcing)
    return np.unique(table.loc[table["signal"].isin([f"target_{a}" for a in axes]), "n"]
                     .to_numpy(dtype=int))


def excited_bins(forcing=None, axis: str | None = None) -> np.ndarray:
    """Bins of every forcing line of a run with motion axis ``axis``: its disturbance and the
    targets of both screen axes (what the remnant estimate leaves out)."""
    return np.union1d(disturbance_bins(forcing, axis), target_bins(None, forcing))


def condition_bins(forcing, conditions: Mapping, kind: str) -> dict[str, np.ndarray]:
    """Per condition of the config (``motion_axis``, ``input``): the bins of its disturbance
    (``kind="disturbance"``) or of the target on its input's screen axis (``kind="target"``)."""
    if kind == "disturbance":
        return {name: disturbance_bins(forcing, spec["motion_axis"])
                for name, spec in conditions.items()}
    if kind == "target":
        return {name: target_bins(str(spec["input"]).split("_")[-1], forcing)
                for name, spec in conditions.items()}
    raise ValueError(f"kind must be 'disturbance' or 'target', got {kind!r}")


def condition_bands(forcing, conditions: Mapping,
                    measurement_time_s: float = MEASUREMENT_TIME_S) -> dict[str, tuple]:
    """Per condition: the band [rad/s] from its lowest to its highest disturbance line (where a
    discrete realisation of a model must be exact, :func:`bdft.models.discretise`)."""
    omega_m = base_frequency(measurement_time_s)
    return {name: (float(bins.min() * omega_m), float(bins.max() * omega_m))
            for name, bins in condition_bins(forcing, conditions, "disturbance").items()}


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


def frequency_grid(forcing=None, measurement_time_s: float = MEASUREMENT_TIME_S,
                   axis: str | None = None) -> dict[str, np.ndarray]:
    """Bins of a design's disturbance (of motion axis ``axis``) and both targets, each target
    checked against the disturbance by :func:`check_frequency_grid` (the two targets may share
    bins: neither is an input of the FRF)."""
    disturbance = disturbance_table(forcing, measurement_time_s, axis)["omega"]
    grid = {}
    for target in ("y", "z"):
        grid.update(check_frequency_grid(
            {"disturbance": disturbance,
             f"target_{target}": target_table(target, forcing, measurement_time_s)["omega"]},
            measurement_time_s))
    return grid
