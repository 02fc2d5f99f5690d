"""Rule cancel_step: step-task endpoint SDs and the OSFA gain sweep (bdft.cancel)."""

import pandas as pd
from bdft import cancel
from bdft.runtime import rule_logging

with rule_logging(snakemake) as log:
    p = snakemake.params
    features = cancel.read_cohort_features(snakemake.input.features)
    models = pd.read_csv(snakemake.input.models, sep="\t")
    endpoints, sweep, optimum, trace = cancel.step_tables(
        features, models, p.structure, p.conditions, forgetting=p.adaptive_forgetting,
        sweep_max_factor=p.gain_sweep_max_factor, sweep_points=p.gain_sweep_points, log=log,
        endpoint_sd_definition=p.endpoint_sd,
    )
    out = snakemake.output
    for df, path in ((endpoints, out.endpoints), (sweep, out.sweep), (optimum, out.optimum),
                     (trace, out.trace)):
        df.to_csv(path, sep="\t", index=False, float_format="%.10g")
    log.info("gain optima:\n%s", optimum.to_string(index=False))
