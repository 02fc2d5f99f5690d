"""Rule cancel_pursuit: Eq. 6 for every evaluation pursuit run and model (bdft.cancel)."""

import pandas as pd
from bdft import cancel, signals
from bdft.runtime import rule_logging

with rule_logging(snakemake) as log:
    p = snakemake.params
    features = cancel.read_cohort_features(snakemake.input.features)
    models = pd.read_csv(snakemake.input.models, sep="\t")
    line_n = signals.disturbance_bins(p.measurement_time_s)
    target_n = {c: signals.target_bins(v["input"].split("_")[-1]) for c, v in p.conditions.items()}
    pursuit, delay, psd = cancel.pursuit_tables(
        features, models, p.structure, p.conditions, p.measurement_time_s, line_n, target_n,
        forgetting=p.adaptive_forgetting, delay_mismatch_ms=p.delay_mismatch_ms, log=log,
    )
    fits = pd.concat([pd.read_csv(f, sep="\t") for f in snakemake.input.fits], ignore_index=True)
    sessions = cancel.bdft_sessions(pursuit, fits)
    for df, path in ((pursuit, snakemake.output.pursuit), (delay, snakemake.output.delay),
                     (psd, snakemake.output.psd), (sessions, snakemake.output.sessions)):
        df.to_csv(path, sep="\t", index=False, float_format="%.10g")
    for (cond, model), d in pursuit.groupby(["condition", "model"]):
        log.info("%s %s: median reduction %.1f %%", cond, model, d["reduction_pct"].median())
