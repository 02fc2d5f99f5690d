"""Rule simulate_power_pool: the pool of simulated participants of a power analysis, its raw
logs as one archive (pool/raw.tar)."""

import tempfile
from pathlib import Path

from bdft import io, power, simulate
from bdft.runtime import rule_logging

with rule_logging(snakemake) as log:
    sim = power.simulator_config(snakemake.params.power)
    sim["options"] = {**sim["options"], "n_jobs": snakemake.threads}
    log.info("pool: %s", sim)
    archive = Path(snakemake.output.raw)
    # the logs are written to a temporary folder of this job's own, then packed: thousands of
    # files become one declared output, and a failed or killed job leaves none under results/
    with tempfile.TemporaryDirectory(prefix="bdft-pool-") as folder:
        simulate.simulate_cohort(sim, folder, snakemake.params.truth_dir,
                                 snakemake.params.analysis)
        io.write_folder_archive(folder, archive)
    log.info("wrote %d participants to %s", sim["n_participants"], archive)
