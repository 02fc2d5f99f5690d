"""Rule extract_evaluation: one participant's evaluation-session features (bdft.cancel)."""

from bdft import cancel, io
from bdft.runtime import rule_logging

with rule_logging(snakemake) as log:
    index = io.load_run_index(snakemake.input.index)
    step = snakemake.params.step
    arrays = cancel.extract_evaluation_features(
        index, snakemake.params.session, snakemake.params.conditions,
        dwell_s=step["dwell_s"], endpoint_window_s=step["endpoint_window_s"],
        read_run=io.read_run, read_sidecar=io.read_sidecar, log=log,
    )
    cancel.write_evaluation_features(snakemake.output.features, arrays)
    log.info("wrote %d arrays to %s", len(arrays), snakemake.output.features)
