"""The light jobs of the workflow, run inside the Snakemake process (``run:`` rules).

A job of a ``script:`` rule starts a fresh Python, which spends about 0.7 s importing numpy,
pandas and scipy and unpickling Snakemake's job object; the per-participant jobs below do
0.1-0.3 s of work, so as scripts most of their time would be start-up, and a cohort of hundreds
of participants would mean hundreds of such starts. As ``run:`` jobs they execute in a worker
thread of the Snakemake process (which imports the package once), see ``common.smk``.

Each job is thin like a script: read its inputs, call the stage's functions, write its
outputs. Arguments are plain dicts (the rule's named ``input``, ``output``, ``params`` and
``wildcards``) and the path of the rule's log file; nothing here holds state between jobs.
"""

from __future__ import annotations

import time

import numpy as np
import pandas as pd

from bdft import cancel, fit, io
from bdft.runtime import job_logging


def _write_npz(path: str, arrays: dict) -> None:
    # uncompressed: compressing float arrays of noisy signals saves half the space at ten
    # times the time, and these are intermediate files
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def validate_cohort(input: dict, output: dict, params: dict, wildcards: dict, log: str) -> None:
    """qc/cohort.tsv: the structural checks of a whole cohort (:func:`bdft.io.scan_cohort`)."""
    with job_logging(log, f"validate_cohort.{wildcards['cohort']}") as logger:
        required = [params["sessions"]["identification"]]
        logger.info("validating the structure of cohort %s (required sessions: %s)",
                    params["raw_dir"], required)
        participants, sessions, files = io.scan_cohort(params["raw_dir"], sessions_required=required)
        logger.info("%d participants, %d sessions, %d runs", len(participants), len(sessions),
                    len(files))
        io.write_tsv(participants, output["cohort"])


def validate_participant(input: dict, output: dict, params: dict, wildcards: dict,
                         log: str) -> None:
    """One participant's run index, and the signals the analysis needs from their logs.

    Every log is read once and checked (:func:`bdft.io.validate_participant_runs`). Of each
    valid log the job keeps what the later stages use, so that no stage reads a raw log again:
    the measurement windows of an identification run (:func:`bdft.fit.run_identification_windows`)
    and the features of an evaluation run (:func:`bdft.cancel.evaluation_run_features`). A run
    whose features cannot be computed (a step run without endpoint windows) is a faulty run like
    any other: it stops the workflow or, with on_invalid_run: exclude, is excluded.
    """
    participant = wildcards["participant"]
    with job_logging(log, f"validate_participant.{wildcards['cohort']}.{participant}") as logger:
        settings = {key: params[key] for key in ("qc", "signals", "conditions")}
        sessions, conditions, step = params["sessions"], params["conditions"], params["step"]
        windows: dict[str, np.ndarray] = {}
        table: list[dict] = []
        arrays: dict[str, np.ndarray] = {}

        def keep(row, run_log):
            # computed in full before anything is kept: a run that raises here is excluded
            run_windows = fit.run_identification_windows(
                row, run_log, sessions["identification"], conditions)
            rows, run_arrays = [], {}
            if cancel.is_evaluation_run(row, sessions["evaluation"], conditions):
                rows, run_arrays = cancel.evaluation_run_features(
                    row, run_log, conditions, step["dwell_s"], step["endpoint_window_s"],
                    io.read_sidecar)
            windows.update(run_windows)
            table.extend(rows)
            arrays.update(run_arrays)

        started = time.perf_counter()
        index = io.validate_participant_runs(params["participant_dir"], participant, settings,
                                             on_invalid=params["on_invalid_run"], on_valid=keep)
        for run in index[index["status"] == "excluded"].itertuples():
            logger.warning("excluded %s run %02d: %s: %s", run.session, run.run, run.invalid_file,
                           run.reason)
        n_ok = int((index["status"] == "ok").sum())
        logger.info("%s: %d runs validated (%d ok, %d excluded) in %.2f s", participant,
                    len(index), n_ok, len(index) - n_ok, time.perf_counter() - started)
        logger.info("kept the windows of %d identification runs x conditions and %d evaluation "
                    "entries", len(windows) // len(fit.WINDOW_COLUMNS), len(table))
        io.write_tsv(index, output["index"])
        _write_npz(output["identification"], windows)
        _write_npz(output["evaluation"], cancel.features_archive(table, arrays))


def validation_complete(input: dict, output: dict, params: dict, wildcards: dict,
                        log: str) -> None:
    """The cohort passed validation: run index, excluded runs, and the flag analysis waits for."""
    with job_logging(log, f"validation_complete.{wildcards['cohort']}") as logger:
        cohort = pd.read_csv(input["cohort"], sep="\t", dtype={"participant_id": str})
        indexes = [io.load_run_index(path) for path in input["participants"]]
        run_index = io.combine_run_indexes(indexes, list(cohort["participant_id"]))
        excluded = io.excluded_runs(run_index)
        for row in excluded.itertuples():
            logger.warning("excluded %s %s run %02d (%s): %s", row.participant_id, row.session,
                           row.run, row.file, row.reason)
        io.write_tsv(run_index, output["run_index"])
        io.write_tsv(excluded, output["excluded"])
        summary = (f"participants\t{len(cohort)}\nruns\t{len(run_index)}\n"
                   f"ok\t{int((run_index['status'] == 'ok').sum())}\nexcluded\t{len(excluded)}\n")
        with open(output["flag"], "w") as fh:
            fh.write(summary)
        logger.info("cohort validated: %s", summary.replace("\n", "; ").replace("\t", " "))


def identify_participant(input: dict, output: dict, params: dict, wildcards: dict, log: str,
                         config: dict) -> None:
    """FRF (Eq. 3) and Eq. 5 fit of one participant's identification runs, from the windows
    that validation kept (qc/participants/<id>_identification.npz)."""
    participant = wildcards["participant"]
    with job_logging(log, f"identify_participant.{wildcards['cohort']}.{participant}") as logger:
        settings = fit.IdentificationSettings.from_config(config)
        index = io.load_run_index(input["index"])
        runs = fit.identification_runs(index, settings.session, settings.conditions)
        logger.info("%s: %d identification runs x conditions (%s), structure %s", participant,
                    len(runs), ", ".join(settings.conditions), settings.fit.structure)
        started = time.perf_counter()
        with np.load(input["windows"], allow_pickle=False) as windows:
            frf_table, fits = fit.identify_participant(runs, settings, log=logger,
                                                       windows=windows)
        logger.info("identified in %.2f s", time.perf_counter() - started)
        io.write_tsv(frf_table, output["frf"])
        io.write_tsv(fits, output["fits"])
