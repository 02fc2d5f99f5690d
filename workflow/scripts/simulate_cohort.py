"""Rule simulate_cohort: write a simulated cohort (spec section 2) and its truth."""

import time
from pathlib import Path

from bdft.runtime import check_declared, clear_folder, rule_logging
from bdft.simulate import simulate_cohort

with rule_logging(snakemake) as log:
    sim = dict(snakemake.params.simulate)
    options = dict(sim.get("options") or {})
    options.setdefault("n_jobs", snakemake.threads)
    sim["options"] = options
    log.info("simulating cohort %s: %s", snakemake.wildcards.cohort, sim)
    start = time.perf_counter()
    raw, truth_dir = snakemake.params.raw_dir, Path(snakemake.output.truth[0]).parent
    # raw/ is this job's alone: a log of an earlier design is not left beside the new ones
    clear_folder(raw)
    try:
        simulate_cohort(sim, raw, truth_dir, dict(snakemake.params.analysis))
        check_declared(raw, snakemake.output.raw)
    except Exception:
        clear_folder(raw)  # no part of the cohort is left behind
        raise
    log.info("wrote %d files to %s and the truth to %s in %.1f s", len(snakemake.output.raw),
             raw, truth_dir, time.perf_counter() - start)
