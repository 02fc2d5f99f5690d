"""Rule cancel_evaluation: Eq. 1 on the evaluation session (bdft.cancel): Eq. 6 for every
pursuit run and model, the step-task endpoint SDs and the OSFA gain sweep."""

import pandas as pd
from bdft import cancel, signals
from bdft.runtime import participant_files, rule_logging


def write(df, path):
    df.to_csv(path, sep="\t", index=False, float_format="%.10g")


with rule_logging(snakemake) as log:
    p, out = snakemake.params, snakemake.output
    features = cancel.read_cohort_features(
        participant_files(snakemake.input.features, "evaluation"))
    models = pd.read_csv(snakemake.input.models, sep="\t")

    # pursuit task: Eq. 6 per run and model, delay mismatch, PSD, BDFT share per session
    # the design's lines of each condition (config signals.forcing)
    design, tm = p.signals["forcing"], p.signals["measurement_time_s"]
    line_n = signals.condition_bins(design, p.conditions, "disturbance")
    target_n = signals.condition_bins(design, p.conditions, "target")
    bands = signals.condition_bands(design, p.conditions, tm)
    pursuit, delay, psd = cancel.pursuit_tables(
        features, models, p.structure, p.conditions, tm, line_n, target_n,
        forgetting=p.adaptive_forgetting, delay_mismatch_ms=p.delay_mismatch_ms, log=log,
        bands=bands, centres=p.centres,
    )
    fits = pd.concat([pd.read_csv(f, sep="\t") for f in participant_files(snakemake.input.fits, "fits")], ignore_index=True)
    sessions = cancel.bdft_sessions(pursuit, fits)
    for df, path in ((pursuit, out.pursuit), (delay, out.delay), (psd, out.psd),
                     (sessions, out.sessions)):
        write(df, path)
    for (cond, model), d in pursuit.groupby(["condition", "model"]):
        log.info("%s %s: median reduction %.1f %%", cond, model, d["reduction_pct"].median())

    # step task: endpoint SDs per cancellation, the OSFA gain sweep and its optimum
    endpoints, sweep, optimum, trace = cancel.step_tables(
        features, models, p.structure, p.conditions, forgetting=p.adaptive_forgetting,
        sweep_max_factor=p.gain_sweep_max_factor, sweep_points=p.gain_sweep_points, log=log,
        endpoint_sd_definition=p.endpoint_sd, bands=bands, centres=p.centres,
    )
    for df, path in ((endpoints, out.endpoints), (sweep, out.sweep), (optimum, out.optimum),
                     (trace, out.trace)):
        write(df, path)
    log.info("gain optima:\n%s", optimum.to_string(index=False))
