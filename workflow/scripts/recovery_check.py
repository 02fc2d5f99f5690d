"""Rule recovery_check: identification estimates vs the simulator's truth (bdft.validation)."""

import pandas as pd
from bdft import io, validation
from bdft.figures import identification as figs
from bdft.figures.common import save_figure
from bdft.runtime import rule_logging

with rule_logging(snakemake) as log:
    p = snakemake.params
    dtypes = {"participant_id": str, "session": str}
    truth = pd.read_csv(snakemake.input.truth, sep="\t", dtype=dtypes)
    est = pd.read_csv(snakemake.input.estimates, sep="\t", dtype=dtypes)
    # the SEs against the value of the cost the estimates were fitted with
    cost = str(est["cost_function"].iloc[0]) if len(est) else "eq5"
    pseudo = validation.pseudo_truth_of(
        pd.read_csv(snakemake.input.pseudo_truth, sep="\t", dtype=dtypes), cost)
    recovery = validation.recovery_table(est, truth, p.confidence, pseudo)
    recovery["gross_failure"] = validation.gross_failures(recovery, p.gross_error, p.gross_z)
    summary = validation.recovery_summary(recovery, p.p95_limits, p.gross_error,
                                          tuple(p.coverage_band), p.median_limits, p.gross_z,
                                          p.confidence)
    io.write_tsv(recovery, snakemake.output.recovery)
    io.write_tsv(summary, snakemake.output.summary)
    for row in summary.to_dict("records"):
        log.info("%s: p95 |error| %s %s, coverage %s (of the truth %s), median |z| %s, gross "
                 "%s (%s in an average): %s", row["parameter"], row["p95_abs_error"],
                 row["unit"], row["coverage"], row["coverage_of_truth"], row["median_abs_z"],
                 row["n_gross"],
                 row["n_gross_in_average"], "pass" if row["pass"] else "FAIL")
    save_figure(figs.recovery_figure(recovery, summary), snakemake.output.figure, dpi=120,
                settings=p.figures)
    bad = recovery[(recovery["gross_failure"] != "") & recovery["in_average"]]
    if len(bad) and p.stop_on_gross_failure:
        raise ValueError(
            f"{len(bad)} gross failure(s) entered the SA/OSFA averages (validation.gross_error), "
            f"e.g. {bad.iloc[0][validation.KEYS].to_dict()}: {bad.iloc[0]['gross_failure']}; "
            f"see {snakemake.output.recovery} (validation.stop_on_gross_failure)")
    for row in bad.to_dict("records"):
        log.warning("gross failure in an average: %s %s run %s %s: %s", row["participant_id"],
                    row["session"], row["run"], row["condition"], row["gross_failure"])
