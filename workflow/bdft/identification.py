"""The identification pipeline: which runs, their measurement windows, FRF and fit, tables.

Per participant (rules identify_batch and analyse_participant): the identification runs of the
run index (:func:`identification_runs`), their measurement windows (:func:`identification_windows`,
:func:`run_identification_windows`), the FRF of Eq. 3 of each (:mod:`bdft.frf`), the fit of Eq. 5
of all at once (:func:`bdft.fit.fit_frfs`) and the FRF and fits tables of docs/ARCHITECTURE.md
(:func:`identify_participant`, :func:`identify_participants`). The solver numerics are
:mod:`bdft.fit`'s, the model structures :mod:`bdft.models`'.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from bdft import frf, io, signals
from bdft.fit import FitResult, FitSettings, fit_frfs
from bdft.models import frequency_response, variance_accounted_for


@dataclass(frozen=True)
class IdentificationSettings:
    """Everything the identification of a run needs from the workflow config."""

    fit: FitSettings
    conditions: dict
    session: str = "ses-1"
    remnant_bins_each_side: int = 3
    measurement_time_s: float = signals.MEASUREMENT_TIME_S
    remnant_skip_target_harmonics: bool = True
    forcing: pd.DataFrame = field(default_factory=signals.forcing_table, compare=False)
    """The design's forcing table (bdft.signals; config ``signals.forcing``)."""

    @classmethod
    def from_config(cls, config: dict) -> IdentificationSettings:
        return cls(
            fit=FitSettings.from_config(config),
            conditions=dict(config["conditions"]),
            session=config.get("sessions", {}).get("identification", "ses-1"),
            remnant_bins_each_side=int(config.get("frf", {}).get("remnant_bins_each_side", 3)),
            remnant_skip_target_harmonics=bool(
                config.get("frf", {}).get("remnant_skip_target_harmonics", True)),
            measurement_time_s=float(
                config.get("signals", {}).get("measurement_time_s", signals.MEASUREMENT_TIME_S)
            ),
            forcing=signals.forcing_from_config(config.get("signals")),
        )


def identification_runs(index: pd.DataFrame, session: str, conditions: dict) -> pd.DataFrame:
    """The runs to identify: validated, non-training pursuit runs of the identification session
    whose motion axis is that of a configured condition; one row per (run, condition).

    ``index`` is a run index (qc/participants/<id>.tsv or the like), ``conditions`` the config's
    ``conditions``; the returned table has the index's columns plus ``condition`` (the config's
    name), ``acceleration``, ``input``, ``target``.
    """
    runs = io.analysable_runs(index, session, "pursuit")
    if not conditions:
        return runs.iloc[0:0]
    # runs is sorted by participant, session and run (each once), so the rows sorted by those
    # and the condition are: each run's row position, then the condition's name
    axis = runs["axis"].to_numpy()
    matches = [(np.flatnonzero(axis == spec["motion_axis"]), name, spec)
               for name, spec in conditions.items()]
    position = np.concatenate([rows for rows, _, _ in matches])
    columns = {c: np.concatenate([np.full(rows.size, name if c == "condition" else spec[c])
                                  for rows, name, spec in matches])
               for c in ("condition", "acceleration", "input", "target")}
    order = np.lexsort((columns["condition"], position))
    out = runs.iloc[position[order]].reset_index(drop=True)
    return out.assign(**{c: values[order] for c, values in columns.items()})


def window_key(run: dict, column: str) -> str:
    """Key of one measurement-window array of an identification run (see
    :func:`identification_windows`)."""
    return f"{run['session']}_run-{int(run['run']):02d}_{run['condition']}_{column}"


WINDOW_COLUMNS = ("input", "acceleration", "target")
"""The signals of an identification run's FRF: input u [mm], acceleration a [m/s^2], target
[mm] (the target lines are excluded from the remnant estimate)."""


def _window_arrays(run: dict, log: pd.DataFrame) -> dict[str, np.ndarray]:
    fs = float(run["sampling_frequency"])
    window = io.window_slice(fs, (float(run["window_start"]), float(run["window_end"])))
    if window.stop > len(log):
        raise io.RunError(run["log_path"], "the measurement window ends after the log")
    return {window_key(run, column): log[run[column]].to_numpy(dtype=float)[window]
            for column in WINDOW_COLUMNS}


def identification_windows(runs: pd.DataFrame, read=io.read_run) -> dict[str, np.ndarray]:
    """The measurement windows that the identification of ``runs`` needs, as float arrays.

    ``runs``: from :func:`identification_runs`; ``read(log_path)`` returns a run's samples
    (spec section 2). Keys from :func:`window_key`; each log is read once even when it serves
    two conditions.
    """
    windows: dict[str, np.ndarray] = {}
    cache: dict[str, pd.DataFrame] = {}
    for run in runs.to_dict("records"):
        path = run["log_path"]
        if path not in cache:
            cache = {path: read(path)}
        windows.update(_window_arrays(run, cache[path]))
    return windows


def run_identification_windows(row: dict, log: pd.DataFrame, session: str,
                               conditions: dict) -> dict[str, np.ndarray]:
    """The windows of :func:`identification_windows` for one validated run (its run-index
    ``row`` and ``log``): empty unless it is an identification run. What
    rule identify_batch keeps of each log it checks, so the identification reads each log
    once."""
    if (row["status"] != "ok" or bool(row["training"]) or row["session"] != session
            or row["task"] != "pursuit"):
        return {}
    windows: dict[str, np.ndarray] = {}
    for name, spec in conditions.items():
        if spec["motion_axis"] == row["axis"]:
            run = {**row, "condition": name, **{c: spec[c] for c in WINDOW_COLUMNS}}
            windows.update(_window_arrays(run, log))
    return windows


def remnant_dof(lines: pd.DataFrame) -> np.ndarray:
    """Degrees of freedom of each line's FRF SD (H_sd): 2 per remnant bin (real and imaginary
    part of each neighbouring free bin, Eq. 3's remnant; column n_remnant_bins)."""
    return 2.0 * lines["n_remnant_bins"].to_numpy(dtype=float)


def _complex_column(lines: pd.DataFrame, name: str) -> np.ndarray:
    """``<name>_re + j <name>_im`` of a per-line FRF table (U, A or H)."""
    return lines[f"{name}_re"].to_numpy() + 1j * lines[f"{name}_im"].to_numpy()


def identify_participant(
    runs: pd.DataFrame, settings: IdentificationSettings, read=io.read_run, log=None,
    windows=None,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Identify every row of ``runs`` (from :func:`identification_runs`): FRF (Eq. 3) and fit.

    ``windows``: the runs' measurement windows (:func:`identification_windows`, e.g. an open
    npz); read from the logs with ``read`` when None. The runs' FRFs are computed one by one and
    fitted together (:func:`fit_frfs`: one vectorised batch per window length). Returns (FRF
    table, fits table) in the formats of docs/ARCHITECTURE.md, rows sorted.
    """
    if windows is None:
        windows = identification_windows(runs, read)
    return identify_participants([(runs, windows)], settings, log=log)[0]


def identify_participants(
    participants: list[tuple[pd.DataFrame, dict]], settings: IdentificationSettings, log=None,
) -> list[tuple[pd.DataFrame, pd.DataFrame]]:
    """:func:`identify_participant` of several participants at once (rule identify_batch).

    ``participants``: (runs, windows) of each participant (:func:`identification_runs`,
    :func:`identification_windows`). Every run's FRF is computed on its own; the runs of all
    participants are then fitted in one :func:`fit_frfs` call per window length, polished
    participant by participant (its ``groups``), so each participant's fits are those of its
    own :func:`identify_participant` call, bit for bit, whoever shares the batch. Returns
    (FRF table, fits table) per participant, in the given order.
    """
    prepared = [_run_frfs(runs, windows, settings) for runs, windows in participants]
    flat = [(p, i) for p, (records, _, _) in enumerate(prepared) for i in range(len(records))]
    results: dict[tuple[int, int], FitResult] = {}
    lengths = np.array([prepared[p][2][i]["n_samples"] / prepared[p][2][i]["sampling_frequency"]
                        for p, i in flat])
    for duration in np.unique(lengths):
        members = [flat[j] for j in np.flatnonzero(lengths == duration)]
        omega = prepared[members[0][0]][1][members[0][1]]["omega"].to_numpy()
        H_hat = np.array([_complex_column(prepared[p][1][i], "H") for p, i in members])
        H_sd = np.array([prepared[p][1][i]["H_sd"].to_numpy() for p, i in members])
        H_dof = np.array([remnant_dof(prepared[p][1][i]) for p, i in members])
        groups = np.array([p for p, _ in members])
        fitted = fit_frfs(omega, H_hat, H_sd, settings.fit, H_dof, groups=groups)
        results.update(zip(members, fitted, strict=True))
    return [_identification_tables(records, frf_parts, summaries,
                                   [results[(p, i)] for i in range(len(records))], settings, log)
            for p, (records, frf_parts, summaries) in enumerate(prepared)]


def check_window_duration(run: dict, duration: float, fs: float, measurement_time_s: float) -> None:
    """A run's measurement window of ``duration`` s (its samples at ``fs`` Hz) lasts the
    forcing functions' period T_m (``measurement_time_s``) to half a sample; else a
    :class:`bdft.io.RunError` naming the log (a user's mistake, reported in one line)."""
    if abs(duration - measurement_time_s) > 0.5 / fs:
        raise io.RunError(run.get("log_path", "run"),
                          f"measurement window of {duration:g} s, but the forcing functions "
                          f"have period {measurement_time_s:g} s (signals.measurement_time_s)")


def _run_frfs(runs: pd.DataFrame, windows, settings: IdentificationSettings):
    """The FRF of each row of ``runs`` from its windows: (records, per-line tables, summaries)."""
    design = settings.forcing
    line_bins: dict[tuple[str, str], tuple[np.ndarray, np.ndarray]] = {}
    records = runs.to_dict("records")
    frf_parts, summaries = [], []
    for run in records:
        u, a, target = (np.asarray(windows[window_key(run, c)], dtype=float)
                        for c in WINDOW_COLUMNS)
        fs = float(run["sampling_frequency"])
        duration = u.size / fs
        check_window_duration(run, duration, fs, settings.measurement_time_s)
        # the lines of the run's motion axis (a design may give each axis its own disturbance)
        key = (str(run["axis"]), str(run["target"])[-1])  # target_y / target_z
        if key not in line_bins:
            excluded = signals.excited_bins(design, key[0])
            if settings.remnant_skip_target_harmonics:
                excluded = frf.remnant_excluded_bins(excluded,
                                                     signals.target_bins(key[1], design))
            line_bins[key] = (signals.disturbance_bins(design, key[0]), excluded)
        bins, excluded = line_bins[key]
        lines, summary = frf.analyse_window(u, a, target, bins, excluded,
                                            settings.remnant_bins_each_side)
        lines.insert(0, "omega", bins * 2.0 * np.pi / duration)
        frf_parts.append(lines)
        summaries.append({**summary, "sampling_frequency": fs, "n_samples": u.size})
    return records, frf_parts, summaries


def _identification_tables(records, frf_parts, summaries, results, settings, log):
    """(FRF table, fits table) of one participant's fitted runs, rows sorted."""
    keys = ["participant_id", "session", "run", "condition"]
    fit_rows = []
    for run, lines, summary, result in zip(records, frf_parts, summaries, results, strict=True):
        H_model = frequency_response(settings.fit.structure, result.params,
                                     lines["omega"].to_numpy())
        ids = {k: run[k] for k in keys}
        row = {**ids, "structure": settings.fit.structure, **result.as_dict(),
               "vaf": variance_accounted_for(_complex_column(lines, "U"),
                                             _complex_column(lines, "A"), H_model),
               **summary}
        if log is not None:
            log.info(
                "%s %s run %d %s: J = %.4f, VAF = %.1f %%, %s, %d/%d starts at the optimum",
                row["participant_id"], row["session"], row["run"], row["condition"],
                row["cost"], row["vaf"],
                ", ".join(f"{n} = {row[n]:.4g}" for n in settings.fit.names),
                row["n_starts_converged"], row["n_starts"],
            )
        fit_rows.append(row)
    if frf_parts:
        # one table of all runs' lines with the run's keys in front (built once: a per-run
        # assign and column reorder cost more than the FRFs themselves)
        lines = pd.concat(frf_parts, ignore_index=True)
        n_lines = [len(part) for part in frf_parts]
        ids = {k: np.repeat([run[k] for run in records], n_lines) for k in keys}
        rest = [c for c in lines.columns if c not in ("k", "n", "omega")]
        frf_table = pd.concat([pd.DataFrame(ids),
                               lines[["k", "n", "omega", *rest]]], axis=1)
        frf_table = frf_table.sort_values([*keys, "k"])
    else:
        frf_table = pd.DataFrame(columns=[*keys, "k", "n", "omega"])
    fits = pd.DataFrame(fit_rows, columns=None if fit_rows else keys)
    if fit_rows:
        fits = fits.sort_values(keys)
    return frf_table.reset_index(drop=True), fits.reset_index(drop=True)
