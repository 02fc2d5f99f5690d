"""Between-subject variability (Table 4, Appendix C): thin wrapper around bdft.stats."""

import pandas as pd
from bdft import stats
from bdft.runtime import participant_files, rule_logging


def read_tsv(path):
    return pd.read_csv(path, sep="\t", dtype={"participant_id": str, "session": str})


with rule_logging(snakemake) as log:
    p = snakemake.params
    people = stats.read_participants(p.raw_dir)
    sessions = stats.read_sessions(p.raw_dir, people["participant_id"])
    fits = pd.concat([read_tsv(f) for f in participant_files(snakemake.input.fits, "fits")], ignore_index=True)
    pursuit = read_tsv(snakemake.input.pursuit) if "pursuit" in snakemake.input.keys() else None
    log.info("%d participants, %d identification runs, evaluation data: %s",
             len(people), len(fits), pursuit is not None)
    between, correlations, change = stats.between_subject_analysis(
        people, sessions, read_tsv(snakemake.input.models), fits, pursuit, p.conditions,
        p.sessions["identification"], p.sessions["evaluation"], p.alpha,
        n_bootstrap=p.n_bootstrap, seed=p.seed,
    )
    for _, row in correlations[correlations["reason"] != ""].iterrows():
        log.warning("%s %s %s-%s: %s", row["analysis"], row["condition"], row["x"], row["y"],
                    row["reason"])
    for table, path in ((between, snakemake.output.between),
                        (correlations, snakemake.output.correlations),
                        (change, snakemake.output.session_change)):
        table.to_csv(path, sep="\t", index=False, float_format="%.10g")
    log.info("wrote %d correlations", len(correlations))
