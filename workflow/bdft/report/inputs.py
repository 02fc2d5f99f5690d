"""The files the report's rules read (standard library only: the rules import this module in
the Snakemake process, without pandas or numpy)."""

from __future__ import annotations

#: The tables rule ``scorecard`` reads (bdft.report.scorecard.scorecard_rows), relative to
#: ``results/<cohort>/``.
SCORECARD_TABLES = (
    "stats/hypotheses.tsv",
    "identification/model_vaf.tsv",
    "identification/relative_spread.tsv",
    "stats/correlations.tsv",
    "stats/decision_rules.tsv",
    "stats/margin_sensitivity.tsv",
)
#: ... and, for a cohort with an evaluation session, these.
SCORECARD_EVALUATION_TABLES = (
    "cancellation/pursuit.tsv",
    "cancellation/step_endpoints.tsv",
    "cancellation/gain_optimum.tsv",
    "cancellation/gain_sweep.tsv",
)
#: The thesis tables (``resources/paper/<name>.tsv``) the scorecard compares against.
SCORECARD_PAPER = (
    "reported_values",
    "hypotheses_verdicts",
    "table3_relative_spread",
    "table4_correlations",
)
