"""Rule build_models: SA and OSFA models (III.B.3), spec tables, one JSON per model."""

import os

import pandas as pd
from bdft import io, models
from bdft.runtime import rule_logging


def read_all(paths):
    tables = [pd.read_csv(p, sep="\t", dtype={"participant_id": str, "session": str}) for p in paths]
    tables = [t for t in tables if len(t)]
    return pd.concat(tables, ignore_index=True) if tables else pd.DataFrame()


with rule_logging(snakemake) as log:
    structure = snakemake.params.structure
    conditions = snakemake.params.conditions
    frf = read_all(snakemake.input.frf)
    fits = read_all(snakemake.input.fits)
    if fits.empty:
        raise ValueError("no identification run in the cohort: nothing to model")
    out = models.build_models(frf, fits, structure, low_vaf_pct=snakemake.params.low_vaf_pct,
                              include_failed=snakemake.params.include_failed)
    for name in ("run_parameters", "models", "model_vaf", "relative_spread", "left_out"):
        io.write_tsv(out[name], snakemake.output[name])
        log.info("%s: %d rows", name, len(out[name]))
    os.makedirs(snakemake.output.json_dir, exist_ok=True)
    rates = fits.groupby("participant_id")["sampling_frequency"].unique()
    all_rates = sorted(set(fits["sampling_frequency"]))
    for level, table in (("SA", out["sa"]), ("OSFA", out["osfa"])):
        for row in table.to_dict("records"):
            pid, cond = row["participant_id"], row["condition"]
            fs = rates[pid] if level == "SA" else all_rates
            if len(fs) != 1:
                raise ValueError(f"{level} {pid} {cond}: runs logged at different rates {list(fs)}")
            doc = models.model_document(level, pid, cond, structure, row, float(fs[0]),
                                        conditions[cond]["acceleration"], conditions[cond]["input"])
            doc["n_runs"] = int(row["n_runs"])
            path = os.path.join(snakemake.output.json_dir, f"{level}_{pid}_{cond}.json")
            models.write_model_document(doc, path)
    for row in out["left_out"].itertuples():
        log.info("failed fit %s run %d %s (%s): %s", row.participant_id, row.run, row.condition,
                 "averaged" if row.in_average else "left out of the averages", row.failure)
    log.info("wrote %d SA and %d OSFA model documents", len(out["sa"]), len(out["osfa"]))
    for row in out["relative_spread"].itertuples():
        log.info("Table 3 %s %s: %.2f %%", row.condition, row.parameter, row.relative_spread_pct)
