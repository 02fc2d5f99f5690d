"""Rule identify_participant: FRF (Eq. 3) and Eq. 5 fit of one participant's identification runs."""

import time

from bdft import fit, io
from bdft.runtime import rule_logging

with rule_logging(snakemake) as log:
    settings = fit.IdentificationSettings.from_config(snakemake.config)
    index = io.load_run_index(snakemake.input.index)
    runs = fit.identification_runs(index, settings)
    log.info("%s: %d identification runs x conditions (%s), structure %s",
             snakemake.wildcards.participant, len(runs), ", ".join(settings.conditions),
             settings.fit.structure)
    started = time.perf_counter()
    frf_table, fits = fit.identify_participant(runs, settings, log=log)
    log.info("identified in %.2f s", time.perf_counter() - started)
    io.write_tsv(frf_table, snakemake.output.frf)
    io.write_tsv(fits, snakemake.output.fits)
