"""Rule build_models: the cohort's plausibility checks joined and its diagnosed participants,
SA and OSFA models (III.B.3), PP models (issue 15), spec tables, one JSON per model."""


import pandas as pd
from bdft import diagnostics, io, models
from bdft.runtime import participant_files, rule_logging


def read_all(paths):
    tables = [pd.read_csv(p, sep="\t", dtype={"participant_id": str, "session": str}) for p in paths]
    tables = [t for t in tables if len(t)]
    return pd.concat(tables, ignore_index=True) if tables else pd.DataFrame()


with rule_logging(snakemake) as log:
    structure = snakemake.params.structure
    conditions = snakemake.params.conditions
    frf = read_all(participant_files(snakemake.input.frf, "frf"))
    fits = read_all(participant_files(snakemake.input.fits, "fits"))
    if fits.empty:
        raise ValueError("no identification run in the cohort: nothing to model")
    bounds = snakemake.params.bounds

    # the participants' plausibility checks (rule identify_batch) as one table, in the
    # order of the participant ids (each participant's rows in the order of its runs), and the
    # participants and conditions flagged in half or more of their runs
    checks = [pd.read_csv(p, sep="\t", dtype=str, keep_default_na=False)
              for p in participant_files(snakemake.input.diagnostics, "diagnostics")]
    checks = pd.concat(checks, ignore_index=True).sort_values("participant_id", kind="stable")
    checks.to_csv(snakemake.output.diagnostics, sep="\t", index=False)
    checks = pd.read_csv(snakemake.output.diagnostics, sep="\t",
                         dtype={"participant_id": str, "session": str})
    flagged = diagnostics.diagnosed(checks, models.with_spec_parameters(fits, structure))
    io.write_tsv(flagged, snakemake.output.diagnosed)
    log.info("%d runs checked, %d diagnostics, %d participant-conditions diagnosed",
             len(fits), len(checks), len(flagged))
    for row in flagged.itertuples():
        log.warning("%s %s: %d of %d runs: %s", row.participant_id, row.condition,
                    row.n_runs_diagnosed, row.n_runs, row.likely_cause)
    diagnosed = pd.read_csv(snakemake.output.diagnosed, sep="\t", dtype=str,
                            keep_default_na=False)
    out = models.build_models(frf, fits, structure, low_vaf_pct=snakemake.params.low_vaf_pct,
                              include_failed=snakemake.params.include_failed,
                              pp_min_participants=snakemake.params.pp_min_participants,
                              bounds=(bounds["lower"], bounds["upper"]),
                              bound_tolerance=snakemake.params.bound_tolerance,
                              diagnosed=diagnosed,
                              osfa_exclude_diagnosed=snakemake.params.osfa_exclude_diagnosed,
                              interval_confidence=snakemake.params.interval_confidence,
                              pp_target=snakemake.params.pp_target,
                              pp_change_factors=snakemake.params.pp_change_factors,
                              n_bootstrap=snakemake.params.n_bootstrap,
                              seed=snakemake.params.seed)
    for row in diagnosed.itertuples():
        log.warning("%s %s diagnosed (%s): %s", row.participant_id, row.condition, row.checks,
                    "left out of the OSFA" if snakemake.params.osfa_exclude_diagnosed
                    else "averaged into the OSFA")
    for name in ("run_parameters", "models", "model_vaf", "relative_spread", "left_out",
                 "pp_components"):
        io.write_tsv(out[name], snakemake.output[name])
        log.info("%s: %d rows", name, len(out[name]))
    documents = {}
    # each condition's disturbance lines [rad/s] (config signals.forcing): where the discrete
    # realisation of a model document must be exact
    design = snakemake.params.signals
    lines = {cond: models.disturbance_lines(design["forcing"], design["measurement_time_s"],
                                            spec["motion_axis"])
             for cond, spec in conditions.items()}
    rates = fits.groupby("participant_id")["sampling_frequency"].unique()
    all_rates = sorted(set(fits["sampling_frequency"]))
    for level, table in (("SA", out["sa"]), ("OSFA", out["osfa"]), ("PP", out["pp"])):
        for row in table.to_dict("records"):
            pid, cond = row["participant_id"], row["condition"]
            fs = all_rates if level == "OSFA" else rates[pid]
            if len(fs) != 1:
                raise ValueError(f"{level} {pid} {cond}: runs logged at different rates {list(fs)}")
            doc = models.model_document(level, pid, cond, structure, row, float(fs[0]),
                                        conditions[cond]["acceleration"], conditions[cond]["input"],
                                        lines=lines[cond])
            doc["n_runs"] = int(row["n_runs"])
            if level == "PP":
                names = models.STRUCTURES[structure]
                doc["pp_method"] = row["pp_method"]
                doc["standard_errors"] = {n: float(row[f"se_{n}"]) for n in names}
                doc["own_runs_weight"] = {n: float(row[f"weight_{n}"]) for n in names}
            documents[f"{level}_{pid}_{cond}"] = doc
    # every model's document in one declared file, keyed <level>_<participant>_<condition>
    models.write_model_document(documents, snakemake.output.documents)
    for row in out["left_out"].itertuples():
        log.info("failed fit %s run %d %s (%s): %s", row.participant_id, row.run, row.condition,
                 "averaged" if row.in_average else "left out of the averages", row.failure)
    log.info("wrote %d SA, %d OSFA and %d PP model documents", len(out["sa"]), len(out["osfa"]),
             len(out["pp"]))
    for row in out["pp_components"].itertuples():
        log.info("PP %s %s (%s scale): %s, between %.3g, within %.3g", row.condition,
                 row.parameter, row.scale, row.method, row.between_var, row.within_var)
    for row in out["relative_spread"].itertuples():
        log.info("Table 3 %s %s: %.2f %%", row.condition, row.parameter, row.relative_spread_pct)
