"""A forcing design proposed from a cohort's logs, for a lab whose design file is lost.

The design of an experiment is a forcing table (bdft.signals): the sines of Eq. 2 on integer
multiples n of omega_m = 2*pi/T_m. Logs that carry such a multisine have, over one period of
T_m seconds, nearly all their power on a few DFT bins, each far above the noise between them.
:func:`line_estimates` finds those bins in one signal of many runs and estimates each line's
amplitude and phase; :func:`propose_forcing` walks a cohort (spec section 2) and returns the
forcing table to write with :func:`write_forcing`. Time in s, frequencies in rad/s,
acceleration in m/s^2, position in m, target in mm.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from bdft import io, signals


def period_spectrum(x: np.ndarray, start_s: float, fs: float, measurement_time_s: float,
                    ) -> np.ndarray:
    """Complex line amplitudes c_n of one period of ``x`` that starts at ``start_s`` s of the run:
    x(t) = sum_n |c_n| sin(n omega_m t + arg c_n) for the sines of Eq. 2 (t from the run's
    start, so that periods taken at different times give the same c_n). Index n = 0..N/2."""
    n = x.size
    X = np.fft.rfft(np.asarray(x, dtype=float) - np.mean(x)) * 2.0 / n
    k = np.arange(X.size)
    omega = k * signals.base_frequency(measurement_time_s)
    # sin(w t + phi) has DFT phase phi - pi/2; a period starting at t0 adds w t0
    return np.abs(X) * np.exp(1j * (np.angle(X) + np.pi / 2 - omega * start_s))


def line_estimates(spectra: list[np.ndarray], min_snr: float = 100.0,
                   mirrored: bool = False, min_relative_power: float = 1e-5) -> pd.DataFrame:
    """The lines that ``spectra`` (of :func:`period_spectrum`, one per run, equal length) carry.

    A bin is a line where its mean power over the runs exceeds ``min_snr`` times the median
    bin power (the noise floor between the lines) and ``min_relative_power`` times the
    strongest bin's (so that the rounding of a logged signal whose floor is far below any
    line's power does not count: Table 1's weakest acceleration line has 5e-4 of the
    strongest's power). Amplitude: the mean over runs of |c_n|;
    phase: of the runs' mean phasor, after aligning each run's sign to the first run's when
    ``mirrored`` (pursuit targets are mirrored between runs, Section III.A.1). Columns ``n``,
    ``amplitude``, ``phase`` [rad, in (-pi, pi]], ``power_share`` (of all bins >= 1)."""
    C = np.vstack(spectra)[:, 1:]
    power = np.mean(np.abs(C) ** 2, axis=0)
    floor = float(np.median(power))
    lines = np.flatnonzero((power > min_snr * max(floor, np.finfo(float).tiny))
                           & (power > min_relative_power * power.max()))
    if mirrored and lines.size:
        ref = C[0, lines]
        signs = np.sign(np.real(np.sum(np.conj(ref) * C[:, lines], axis=1)))
        C = C * np.where(signs == 0, 1.0, signs)[:, None]
    mean = C[:, lines].mean(axis=0)
    total = float(power.sum())
    return pd.DataFrame({
        "n": lines + 1, "amplitude": np.abs(C[:, lines]).mean(axis=0),
        "phase": np.angle(mean), "power_share": power[lines] / total if total > 0 else 0.0,
    })


def _periods(raw_dir, measurement_time_s: float):
    """(participant, task, axis, log, fs, start of the last period in the window) of every
    run whose measurement window holds one period of T_m."""
    for pid in io.participant_dirs(raw_dir):
        runs = io.list_participant_runs(Path(raw_dir) / pid, pid)
        for run in runs.to_dict("records"):
            if not run["log_path"] or not run["sidecar_path"]:
                continue
            sidecar = io.read_sidecar(run["sidecar_path"])
            fs = float(sidecar["SamplingFrequency"])
            window = io.window_slice(fs, tuple(sidecar["MeasurementWindow"]))
            n = int(round(measurement_time_s * fs))
            if window.stop - window.start < n - 1 or window.stop < n:
                continue
            log = io.read_run(run["log_path"])
            if window.stop > len(log):
                continue
            segment = slice(window.stop - n, window.stop)
            yield run, log.iloc[segment], fs, segment.start / fs


def propose_forcing(raw_dir, measurement_time_s: float, min_snr: float = 100.0) -> pd.DataFrame:
    """A forcing table (bdft.signals columns, plus ``power_share``) from a cohort's logs.

    Disturbance: the acceleration of every motion run along its axis, each axis on its own;
    when every axis carries the same lines they are one ``disturbance``, else
    ``disturbance_<axis>``. The position amplitude is the acceleration's over omega^2, the
    phase that of the position (a = -omega^2 A sin(omega t + phi)). Targets: target_y and
    target_z of the pursuit runs (mirrored between runs). Raises when no run
    holds a period of T_m, or a signal has runs of different lengths
    (:class:`bdft.signals.DesignError`)."""
    spectra: dict[str, list[np.ndarray]] = {}
    for run, log, fs, start in _periods(raw_dir, measurement_time_s):
        axis = run["axis"]
        if axis != "none" and f"accel_{axis}" in log:
            spectra.setdefault(f"disturbance_{axis}", []).append(
                period_spectrum(log[f"accel_{axis}"].to_numpy(), start, fs, measurement_time_s))
        if run["task"] == "pursuit":
            for a in ("y", "z"):
                if f"target_{a}" in log:
                    spectra.setdefault(f"target_{a}", []).append(
                        period_spectrum(log[f"target_{a}"].to_numpy(), start, fs,
                                        measurement_time_s))
    if not spectra:
        raise signals.DesignError(f"{raw_dir}: no run whose measurement window holds one period of "
                         f"T_m = {measurement_time_s:g} s (signals.measurement_time_s)")
    omega_m = signals.base_frequency(measurement_time_s)
    parts = {}
    for name, runs in sorted(spectra.items()):
        if len({s.size for s in runs}) != 1:
            raise signals.DesignError(f"{raw_dir}: the runs of {name} are logged at different rates; "
                             "propose the design from runs of one rate")
        lines = line_estimates(runs, min_snr, mirrored=name.startswith("target"))
        if name.startswith("disturbance"):
            # acceleration lines -omega^2 A sin(omega t + phi): position amplitude and phase
            omega = lines["n"] * omega_m
            lines["amplitude"] = lines["amplitude"] / omega**2
            lines["phase"] = np.angle(np.exp(1j * (lines["phase"] - np.pi)))
        parts[name] = lines
    disturbances = [k for k in parts if k.startswith("disturbance_")]
    same = len(disturbances) > 1 and all(
        parts[k]["n"].tolist() == parts[disturbances[0]]["n"].tolist() for k in disturbances)
    if same:  # one disturbance for every axis: the first axis' estimates
        parts = {"disturbance": parts[disturbances[0]],
                 **{k: v for k, v in parts.items() if not k.startswith("disturbance_")}}
    table = pd.concat([p.assign(signal=k) for k, p in parts.items()], ignore_index=True)
    return table[["signal", "n", "amplitude", "phase", "power_share"]]


def write_forcing(table: pd.DataFrame, path, comment: str = "") -> None:
    """Write a forcing table as TSV (amplitude and phase to 4 significant digits), with an
    optional ``#`` comment line first; bdft.signals.read_forcing reads it back."""
    text = "".join(f"# {line}\n" for line in comment.splitlines() if line)
    text += table.to_csv(sep="\t", index=False, float_format="%.4g", lineterminator="\n")
    Path(path).write_text(text)
