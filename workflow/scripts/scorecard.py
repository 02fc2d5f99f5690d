"""Rule scorecard: judge the thesis' headline claims on the cohort's result tables (a
replication of the thesis), or list a study's own results and H1-H3 decisions (any other
cohort), and write report/scorecard.tsv (thin wrapper around bdft.report.scorecard)."""

from pathlib import Path

from bdft.report import scorecard
from bdft.report.context import load_tables
from bdft.report.paper import load_paper_files
from bdft.runtime import rule_logging

with rule_logging(snakemake) as log:
    p = snakemake.params
    base = Path("results") / p.cohort
    tables = load_tables({str(Path(t).relative_to(base).with_suffix("")): t
                          for t in snakemake.input.tables})
    log.info("tables: %s", ", ".join(sorted(tables)) or "none")
    paper = load_paper_files(snakemake.input.paper)
    log.info("thesis tables: %s", ", ".join(sorted(paper)) or "none")
    decision = p.replication  # bdft.report.replication.replication_summary
    log.info("replication of the thesis' design: %s%s", decision["replication"],
             "" if decision["replication"] else " (" + "; ".join(decision["differences"]) + ")")
    rows = scorecard.compute_scorecard(tables, paper, p.conditions, p.has_evaluation, p.cohort,
                                       replication=decision["replication"],
                                       hypotheses=dict(p.hypotheses))
    for r in rows:
        log.info("%s: %s (%s)", r["id"], r["outcome"], r["reason"])
    scorecard.write_scorecard(rows, snakemake.output.scorecard)
    log.info("wrote %s (%d claims)", snakemake.output.scorecard, len(rows))
