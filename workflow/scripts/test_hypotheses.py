"""Hypotheses H1-H3 (Part I, III.G): thin wrapper around bdft.stats.evaluate_hypotheses."""

import pandas as pd
from bdft import stats
from bdft.runtime import rule_logging


def read_tsv(path):
    return pd.read_csv(path, sep="\t", dtype={"participant_id": str, "session": str})


with rule_logging(snakemake) as log:
    p = snakemake.params
    names = snakemake.input.keys()
    pursuit = read_tsv(snakemake.input.pursuit) if "pursuit" in names else None
    steps = read_tsv(snakemake.input.steps) if "steps" in names else None
    log.info("evaluation data: %s", pursuit is not None and steps is not None)
    h = p.hypotheses  # the thresholds and margins of the decisions (config hypotheses)
    log.info("hypotheses settings: %s", h)
    hypotheses, mixed = stats.evaluate_hypotheses(
        pursuit, steps, p.conditions, expected_pct=h["h1_expected_reduction_pct"],
        alpha=p.stats["alpha"], n_bootstrap=p.stats["n_bootstrap"], seed=p.stats["seed"],
        margin_pp=h["h1_margin_pp"], h2b_margin_pp=h["h2b_margin_pp"],
        min_n=h["min_participants"],
        h2_margin_pp=h["h2_margin_pp"], h3_margin_pp=h["h3_margin_pp"],
    )
    margins = dict(expected_pct=h["h1_expected_reduction_pct"], alpha=p.stats["alpha"],
                   min_n=h["min_participants"])
    rules = stats.decision_characteristics(
        pursuit, steps, p.conditions, n_cohorts=h["decision_cohorts"], seed=p.stats["seed"],
        margin_pp=h["h1_margin_pp"], h2_margin_pp=h["h2_margin_pp"],
        h3_margin_pp=h["h3_margin_pp"], **margins)
    sensitivity = stats.margin_sensitivity(pursuit, steps, p.conditions,
                                           h["margin_sensitivity_pp"], **margins)
    for _, row in hypotheses.iterrows():
        log.info("%s %s %s: %s (previous rule: %s; estimate %s, p %s)", row["hypothesis"],
                 row["condition"], row["model"], row["verdict"], row["verdict_previous_rule"],
                 row["estimate"], row["p_value"])
    hypotheses.to_csv(snakemake.output.hypotheses, sep="\t", index=False, float_format="%.10g")
    mixed.to_csv(snakemake.output.mixed_model, sep="\t", index=False, float_format="%.10g")
    for _, row in rules.iterrows():
        log.info("decision rule %s %s: %s %.4f of %d cohorts", row["hypothesis"],
                 row["scenario"], row["outcome"], row["share"], row["n_cohorts"])
    rules.to_csv(snakemake.output.decision_rules, sep="\t", index=False, float_format="%.10g")
    sensitivity.to_csv(snakemake.output.margin_sensitivity, sep="\t", index=False,
                       float_format="%.10g")
