"""Rule recovery_check: identification estimates vs the simulator's truth, per run."""

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from bdft import io, models
from bdft.figures import identification as figs
from bdft.runtime import rule_logging

KEYS = ["participant_id", "session", "run", "condition"]

with rule_logging(snakemake) as log:
    thresholds = dict(snakemake.params.thresholds)
    truth = pd.read_csv(snakemake.input.truth, sep="\t", dtype={"participant_id": str, "session": str})
    est = pd.read_csv(snakemake.input.estimates, sep="\t", dtype={"participant_id": str, "session": str})
    params = list(models.SPEC_PARAMETERS)
    merged = est[KEYS + params].merge(truth[KEYS + params], on=KEYS, how="left",
                                      suffixes=("_estimate", "_true"))
    missing = merged[[f"{p}_true" for p in params]].isna().any(axis=1)
    if missing.any():
        raise ValueError(f"{int(missing.sum())} estimated runs have no truth row, e.g. "
                         f"{merged.loc[missing, KEYS].iloc[0].to_dict()}")
    rows = []
    for p in params:
        e, t = merged[f"{p}_estimate"], merged[f"{p}_true"]
        merged[f"{p}_error"] = e - t
        merged[f"{p}_relative_error_pct"] = 100.0 * (e - t) / t
        if p == "tau":  # the criterion for the delay is absolute, in ms
            stat, unit = float(np.median(np.abs(e - t))) * 1000.0, "ms"
        else:
            stat, unit = float(np.median(np.abs(100.0 * (e - t) / t))), "%"
        rows.append({"parameter": p, "statistic": "median |error|" if p == "tau"
                     else "median |relative error|", "median_abs_error": stat, "unit": unit,
                     "threshold": thresholds[p], "pass": bool(stat <= thresholds[p]),
                     "median_abs_relative_error_pct":
                         float(np.median(np.abs(100.0 * (e - t) / t))),
                     "n_runs": int(len(merged))})
        log.info("%s: %s = %.3g %s (limit %g) %s", p, rows[-1]["statistic"], stat, unit,
                 thresholds[p], "pass" if rows[-1]["pass"] else "FAIL")
    summary = pd.DataFrame(rows)
    merged = merged.sort_values(KEYS).reset_index(drop=True)
    io.write_tsv(merged, snakemake.output.recovery)
    io.write_tsv(summary, snakemake.output.summary)
    fig = figs.recovery_figure(merged, summary)
    fig.savefig(snakemake.output.figure, dpi=120)
    plt.close(fig)
