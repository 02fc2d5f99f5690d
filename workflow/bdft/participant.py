"""One participant's analysis as the workflow runs it (rules analyse_participant and
analyse_batch): every log validated (spec section 2), the evaluation features kept, the
identification runs identified (FRF Eq. 3, fit Eq. 5), checked for plausibility, and a Bode
plot per condition. Reads that participant's logs only; writes to the paths it is given."""

from __future__ import annotations

import time

import numpy as np
import pandas as pd

from bdft import cancel, diagnostics, fit, io, models


def write_npz(path, arrays) -> None:
    """``arrays`` as an uncompressed .npz: compressing float arrays of noisy signals saves half
    the space at ten times the time, and these are intermediate files."""
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def analyse_participant(participant: str, params, outputs, appendix_b: str, log) -> None:
    """The analysis of ``participant`` (e.g. ``sub-01``).

    ``params``: the rule's params (keys participant_dir, on_invalid_run, qc, signals,
    conditions, sessions, step, identification, averaging, diagnostics, svg); ``outputs``: the
    paths to write (keys index, evaluation, frf, fits, diagnostics and bode_<condition>);
    ``appendix_b``: the thesis' per-run parameters (the plausibility checks' reference);
    ``log``: a logger.
    """
    settings = fit.IdentificationSettings.from_config(params["identification"])
    sessions, conditions, step = params["sessions"], params["conditions"], params["step"]
    windows, features, arrays = {}, [], {}

    def keep(row, run_log):
        """What the analysis needs of a valid log; computed in full before anything is kept,
        so that a run which raises here is excluded (or stops the job) like any faulty run."""
        run_windows = fit.run_identification_windows(
            row, run_log, sessions["identification"], conditions)
        rows, run_arrays = [], {}
        if cancel.is_evaluation_run(row, sessions["evaluation"], conditions):
            rows, run_arrays = cancel.evaluation_run_features(
                row, run_log, conditions, step["dwell_s"], step["endpoint_window_s"],
                io.read_sidecar)
        windows.update(run_windows)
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
    io.write_tsv(index, outputs["index"])
    write_npz(outputs["evaluation"], cancel.features_archive(features, arrays))

    started = time.perf_counter()
    runs = fit.identification_runs(index, settings.session, settings.conditions)
    log.info("%d identification runs x conditions (%s), structure %s", len(runs),
             ", ".join(settings.conditions), settings.fit.structure)
    frf_table, fits = fit.identify_participant(runs, settings, log=log, windows=windows)
    # for the plausibility checks (below), which read no log
    fits = diagnostics.with_input_target_correlation(fits, windows)
    log.info("identified in %.2f s", time.perf_counter() - started)
    io.write_tsv(frf_table, outputs["frf"])
    io.write_tsv(fits, outputs["fits"])

    # plausibility checks of every run (flipped axis, unit error, clock offset), on the tables
    # as written (10 significant digits), as the cohort's tables hold them
    checks = pd.DataFrame(columns=list(diagnostics.DIAGNOSTIC_COLUMNS))
    if len(fits) and len(frf_table):
        dtypes = {"participant_id": str, "session": str}
        checked, lines = (pd.read_csv(path, sep="\t", dtype=dtypes)
                          for path in (outputs["fits"], outputs["frf"]))
        checks = diagnostics.plausibility_diagnostics(
            models.with_spec_parameters(checked, settings.fit.structure), lines, None,
            pd.read_csv(appendix_b, sep="\t"), dict(params["diagnostics"]),
            dict(conditions))
    io.write_tsv(checks, outputs["diagnostics"])
    log.info("plausibility: %d checks fired on %d runs", len(checks), len(fits))

    # matplotlib only now: a failed validation or fit has not paid for its import
    from bdft.figures import identification as figures
    from bdft.figures.common import save_figure

    names = models.STRUCTURES[settings.fit.structure]
    averaging = params["averaging"]
    sa = (models.subject_average(models.classify_fits(
        fits, names, averaging["low_vaf_pct"], averaging["include_failed"]), names)
          if len(fits) else None)
    for condition in conditions:
        points = frf_table[frf_table["condition"] == condition] if len(frf_table) else frf_table
        row = None if sa is None else sa[sa["condition"] == condition]
        sa_params = None if row is None or row.empty else {n: float(row.iloc[0][n]) for n in names}
        fig = figures.bode_figure(points, sa_params, None, settings.fit.structure, participant,
                                  condition)
        save_figure(fig, outputs[f"bode_{condition}"], dpi=110, svg=bool(params["svg"]))
    log.info("Bode plots of %s written", ", ".join(conditions))
