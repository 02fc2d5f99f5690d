"""Rule simulate_cohort: write a simulated cohort (spec section 2) and its truth."""

import time
from pathlib import Path

from bdft.runtime import rule_logging
from bdft.simulate import simulate_cohort

with rule_logging(snakemake) as log:
    sim = dict(snakemake.params.simulate)
    options = dict(sim.get("options") or {})
    options.setdefault("n_jobs", snakemake.threads)
    sim["options"] = options
    log.info("simulating cohort %s: %s", snakemake.wildcards.cohort, sim)
    start = time.perf_counter()
    truth_dir = Path(snakemake.output.truth[0]).parent
    simulate_cohort(sim, snakemake.output.raw, truth_dir, dict(snakemake.params.analysis))
    log.info("wrote %s and %s in %.1f s", snakemake.output.raw, truth_dir,
             time.perf_counter() - start)
