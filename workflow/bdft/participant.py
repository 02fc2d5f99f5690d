"""A participant's analysis as the workflow runs it, in two stages:

- :func:`identify_batch` (rule identify_batch): the identification of a batch of participants:
  each one's identification-session logs validated (spec section 2), its runs' FRFs (Eq. 3),
  the fits of all runs of the batch in one vectorised call (Eq. 5), and the plausibility
  checks of every run. Reads those logs only, draws nothing.
- :func:`analyse_participant` (rules analyse_participant and analyse_batch): every log of the
  participant validated (its run index) and the evaluation features kept. The Bode plots
  are drawn from the identification's tables (rule plot_bode), so each run is fitted once.
"""

from __future__ import annotations

import os
import time

import numpy as np
import pandas as pd

from bdft import diagnostics, identification, io, models
from bdft.runtime import IDENTIFICATION_KINDS


def batch_table(parts: list[pd.DataFrame]) -> pd.DataFrame:
    """The tables of a batch's participants one after the other (their columns united in
    order of appearance); the header of the first when every part is empty."""
    filled = [p for p in parts if len(p)]
    if not filled:
        return parts[0] if parts else pd.DataFrame()
    return pd.concat(filled, ignore_index=True)


def write_npz(path, arrays) -> None:
    """``arrays`` as an uncompressed .npz: compressing float arrays of noisy signals saves half
    the space at ten times the time, and these are intermediate files."""
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def identification_log_selector(session: str, conditions: dict):
    """``select(run)`` for :func:`bdft.io.validate_participant_runs`: whether a run (a row of
    :func:`bdft.io.list_participant_runs`) is a log the identification reads: a pursuit run of
    ``session`` on a condition's motion axis, not a training run (its sidecar says; a sidecar
    that cannot be read is checked, so that the check names the problem)."""
    axes = {spec["motion_axis"] for spec in conditions.values()}

    def identification_log(run) -> bool:
        if run["session"] != session or run["task"] != "pursuit" or run["axis"] not in axes:
            return False
        try:
            return not bool(io.read_sidecar(run["sidecar_path"]).get("Training"))
        except Exception:  # noqa: BLE001 - any problem is the validation's to report
            return True

    return identification_log


def read_identification_logs(participant_dir, participant: str, qc_settings: dict,
                             settings: identification.IdentificationSettings,
                             on_invalid: str) -> tuple[pd.DataFrame, dict]:
    """(run index, measurement windows) of the logs one participant's identification reads.

    Each log the identification reads (:func:`identification_log_selector`) is checked as the
    validation checks it (:func:`bdft.io.validate_participant_runs`; ``qc_settings``: the
    config sections qc, signals and conditions; ``on_invalid``: config ``on_invalid_run``, a
    faulty run raises :class:`bdft.io.RunError` or is excluded), and of each valid one the
    windows of :func:`bdft.identification.run_identification_windows` are kept, so each log is
    read once. Rule identify_batch and ``bdft identify``.
    """
    conditions = qc_settings["conditions"]
    windows: dict = {}

    def keep(row, run_log):
        windows.update(identification.run_identification_windows(row, run_log, settings.session,
                                                                 conditions))

    index = io.validate_participant_runs(
        participant_dir, participant, qc_settings, on_invalid=on_invalid, on_valid=keep,
        select=identification_log_selector(settings.session, conditions))
    return index, windows


def as_written(table: pd.DataFrame) -> pd.DataFrame:
    """``table`` as the workflow's TSV holds it (:func:`bdft.io.write_tsv`: 10 significant
    digits) and reads it back (participant_id and session as text)."""
    from io import StringIO

    text = StringIO()
    io.write_tsv(table, text)
    text.seek(0)
    return pd.read_csv(text, sep="\t", dtype={"participant_id": str, "session": str})


def plausibility_checks(frf_table: pd.DataFrame, fits: pd.DataFrame, reference: pd.DataFrame,
                        settings: dict, conditions: dict, structure: str,
                        written: bool = False) -> pd.DataFrame:
    """The plausibility checks (:func:`bdft.diagnostics.plausibility_diagnostics`) of one
    participant's identified runs, on the tables as written (10 significant digits), as the
    cohort's tables hold them: one row per fired check (diagnostics.tsv).

    ``frf_table``, ``fits``: of :func:`bdft.identification.identify_participant`, the fits
    with ``input_target_correlation`` (:func:`bdft.diagnostics.with_input_target_correlation`);
    ``reference``: the thesis' Appendix B; ``settings``: config ``diagnostics``;
    ``conditions``: config ``conditions``; ``structure``: the model structure; ``written``:
    the two tables are already as written (:func:`as_written`).
    """
    if not (len(fits) and len(frf_table)):
        return pd.DataFrame(columns=list(diagnostics.DIAGNOSTIC_COLUMNS))
    if not written:
        fits, frf_table = as_written(fits), as_written(frf_table)
    return diagnostics.plausibility_diagnostics(
        models.with_spec_parameters(fits, structure), frf_table, None,
        reference, dict(settings), dict(conditions))


def identify_batch(participants: list[str], params, outputs, appendix_b: str, log) -> None:
    """The identification of ``participants`` (e.g. ``["sub-01", "sub-02"]``): the batch's
    FRF lines, fits and plausibility checks, one table each (``outputs``: paths under the keys
    of :data:`bdft.runtime.IDENTIFICATION_KINDS`, frf, fits and diagnostics), the
    participants' rows one after the other (column participant_id).

    ``params``: the rule's params (keys raw_dir, on_invalid_run, qc, signals, conditions,
    identification, diagnostics); ``appendix_b``: the thesis' per-run parameters (the
    plausibility checks' reference); ``log``: a logger. Of each participant only the logs of
    the identified runs are read (pursuit, identification session, a condition's motion axis,
    not training), each checked as the validation checks it
    (:func:`bdft.io.validate_participant_runs`, the same per-log checks); a faulty run stops
    the job or, with on_invalid_run: exclude, is left out (the participant's run index, rule
    analyse_participant, lists it with its reason).
    """
    settings = identification.IdentificationSettings.from_config(params["identification"])
    conditions = params["conditions"]
    qc_settings = {"qc": params["qc"], "signals": params["signals"], "conditions": conditions}

    started = time.perf_counter()
    prepared = []
    for participant in participants:
        index, windows = read_identification_logs(
            os.path.join(params["raw_dir"], participant), participant, qc_settings, settings,
            params["on_invalid_run"])
        excluded = index["status"] == "excluded"
        for run in index[excluded].itertuples() if excluded.any() else ():
            log.warning("%s: excluded %s run %02d: %s: %s", participant, run.session, run.run,
                        run.invalid_file, run.reason)
        runs = identification.identification_runs(index, settings.session, settings.conditions)
        prepared.append((runs, windows))
    n_runs = sum(len(runs) for runs, _ in prepared)
    log.info("%d participants: %d identification runs x conditions (%s) read and checked in "
             "%.2f s", len(participants), n_runs, ", ".join(settings.conditions),
             time.perf_counter() - started)

    started = time.perf_counter()
    identified = identification.identify_participants(prepared, settings, log=log)
    log.info("identified in %.2f s (structure %s, one batch)", time.perf_counter() - started,
             settings.fit.structure)

    reference = pd.read_csv(appendix_b, sep="\t")
    tables: dict[str, list[pd.DataFrame]] = {k: [] for k in IDENTIFICATION_KINDS}
    for participant, (_, windows), (frf_table, fits) in zip(participants, prepared, identified,
                                                            strict=True):
        # for the plausibility checks (below), which read no log
        fits = diagnostics.with_input_target_correlation(fits, windows)
        # the tables as the batch's files hold them, taken once: the plausibility checks of
        # every run (flipped axis, unit error, clock offset) read them as the cohort's do
        frf_table, fits = (as_written(t) if len(t) else t for t in (frf_table, fits))
        checks = plausibility_checks(frf_table, fits, reference, params["diagnostics"],
                                     conditions, settings.fit.structure, written=True)
        for kind, table in (("frf", frf_table), ("fits", fits), ("diagnostics", checks)):
            tables[kind].append(table if kind != "diagnostics" or not len(table)
                                else as_written(table))
        log.info("%s: %d runs identified, %d plausibility checks fired", participant, len(fits),
                 len(checks))
    for kind, parts in tables.items():
        io.write_tsv(batch_table(parts), outputs[kind])


def analyse_participant(participant: str, params, outputs, log) -> None:
    """:func:`validate_participant`, written to ``outputs`` (keys index and evaluation)."""
    index, archive = validate_participant(participant, params, log)
    io.write_tsv(index, outputs["index"])
    write_npz(outputs["evaluation"], archive)


def validate_participant(participant: str, params, log) -> tuple[pd.DataFrame, dict]:
    """The validation of ``participant`` (e.g. ``sub-01``): (its run index, the npz content of
    the features of its evaluation runs, :func:`bdft.cancel.features_archive`).

    ``params``: the rule's params (keys participant_dir, on_invalid_run, qc, signals,
    conditions, sessions, step, identification and cohort_entry: the participant's entry of
    participants.tsv, checked by :func:`bdft.io.check_participant_entry`, or None for a cohort
    the workflow wrote itself); ``log``: a logger. Raises before anything is returned when
    the participant's checks fail.
    """
    if params.get("cohort_entry") is not None:
        io.check_participant_entry(os.path.dirname(os.path.normpath(params["participant_dir"])),
                                   participant, params["cohort_entry"])
    # the evaluation features' module only here: bdft identify, which reads and checks the
    # identification logs with this module, does not pay its import
    from bdft import cancel

    sessions, conditions, step = params["sessions"], params["conditions"], params["step"]
    features, arrays = [], {}

    def keep(row, run_log):
        """What the analysis needs of a valid log; computed in full before anything is kept,
        so that a run which raises here is excluded (or stops the job) like any faulty run."""
        rows, run_arrays = [], {}
        if cancel.is_evaluation_run(row, sessions["evaluation"], conditions):
            rows, run_arrays = cancel.evaluation_run_features(
                row, run_log, conditions, step["dwell_s"], step["endpoint_window_s"],
                io.read_sidecar)
        features.extend(rows)
        arrays.update(run_arrays)

    started = time.perf_counter()
    qc_settings = {"qc": params["qc"], "signals": params["signals"], "conditions": conditions}
    index = io.validate_participant_runs(params["participant_dir"], participant, qc_settings,
                                         on_invalid=params["on_invalid_run"], on_valid=keep)
    for run in index[index["status"] == "excluded"].itertuples():
        log.warning("excluded %s run %02d: %s: %s", run.session, run.run, run.invalid_file,
                    run.reason)
    n_ok = int((index["status"] == "ok").sum())
    log.info("%s: %d runs validated (%d ok, %d excluded) in %.2f s", participant, len(index),
             n_ok, len(index) - n_ok, time.perf_counter() - started)
    return index, cancel.features_archive(features, arrays)
