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
    # the logs are written to a folder of this job's own beside the archive, then packed:
    # thousands of files become one declared output, and a failed job leaves neither
    with tempfile.TemporaryDirectory(dir=archive.parent, prefix=".raw-") as folder:
        simulate.simulate_cohort(sim, folder, snakemake.params.truth_dir,
                                 snakemake.params.analysis)
        io.write_folder_archive(folder, archive)
    log.info("wrote %d participants to %s", sim["n_participants"], archive)
