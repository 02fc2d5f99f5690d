"""Rule analyse_participant: one participant's logs validated (spec section 2), the evaluation
features kept, the identification runs identified (FRF Eq. 3, fit Eq. 5) and drawn (Bode)."""

import time

import numpy as np
from bdft import cancel, diagnostics, fit, io, models
from bdft.runtime import rule_logging

params, output = snakemake.params, snakemake.output
participant = snakemake.wildcards.participant


def write_npz(path, arrays):
    # uncompressed: compressing float arrays of noisy signals saves half the space at ten
    # times the time, and these are intermediate files
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


with rule_logging(snakemake) as log:
    settings = fit.IdentificationSettings.from_config(params.identification)
    sessions, conditions, step = params.sessions, params.conditions, params.step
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
    qc_settings = {"qc": params.qc, "signals": params.signals, "conditions": conditions}
    index = io.validate_participant_runs(params.participant_dir, participant, qc_settings,
                                         on_invalid=params.on_invalid_run, on_valid=keep)
    for run in index[index["status"] == "excluded"].itertuples():
        log.warning("excluded %s run %02d: %s: %s", run.session, run.run, run.invalid_file,
                    run.reason)
    n_ok = int((index["status"] == "ok").sum())
    log.info("%s: %d runs validated (%d ok, %d excluded) in %.2f s", participant, len(index),
             n_ok, len(index) - n_ok, time.perf_counter() - started)
    io.write_tsv(index, output.index)
    write_npz(output.evaluation, cancel.features_archive(features, arrays))

    started = time.perf_counter()
    runs = fit.identification_runs(index, settings.session, settings.conditions)
    log.info("%d identification runs x conditions (%s), structure %s", len(runs),
             ", ".join(settings.conditions), settings.fit.structure)
    frf_table, fits = fit.identify_participant(runs, settings, log=log, windows=windows)
    # for the plausibility checks (rule diagnose_identification), which read no log
    fits = diagnostics.with_input_target_correlation(fits, windows)
    log.info("identified in %.2f s", time.perf_counter() - started)
    io.write_tsv(frf_table, output.frf)
    io.write_tsv(fits, output.fits)

    # matplotlib only now: a failed validation or fit has not paid for its import
    from bdft.figures import identification as figures
    from bdft.figures.common import save_figure

    names = models.STRUCTURES[settings.fit.structure]
    averaging = params.averaging
    sa = (models.subject_average(models.classify_fits(
        fits, names, averaging["low_vaf_pct"], averaging["include_failed"]), names)
          if len(fits) else None)
    for condition in conditions:
        points = frf_table[frf_table["condition"] == condition] if len(frf_table) else frf_table
        row = None if sa is None else sa[sa["condition"] == condition]
        sa_params = None if row is None or row.empty else {n: float(row.iloc[0][n]) for n in names}
        fig = figures.bode_figure(points, sa_params, None, settings.fit.structure, participant,
                                  condition)
        save_figure(fig, output[f"bode_{condition}"], dpi=110, svg=bool(params.svg))
    log.info("Bode plots of %s written", ", ".join(conditions))
