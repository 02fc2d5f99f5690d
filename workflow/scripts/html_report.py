"""Rule html_report: read the cohort's tables and figures, render index.html and gallery.html."""

import os
from pathlib import Path

from bdft import report
from bdft.runtime import participant_files, rule_logging

with rule_logging(snakemake) as log:
    cohort = snakemake.params.cohort
    base = Path("results") / cohort
    tables = {}
    for path in snakemake.input.tables:
        key = str(Path(path).relative_to(base).with_suffix(""))
        tables[key] = path
    tables["identification/fits"] = participant_files(snakemake.input.fits, "fits")
    loaded = report.load_tables(tables)
    log.info("tables: %s", ", ".join(sorted(loaded)))
    # the verdicts come from rule scorecard; the page only renders them
    scorecard = report.read_scorecard(snakemake.input.scorecard)
    log.info("scorecard: %d claims", len(scorecard))
    page_dir = Path(snakemake.output.html).parent
    # the files the pages link (the gallery's PNGs, every figure's SVG/PDF) are in the
    # report's folder (input files: rules report_files_*), so that it works copied alone
    files_dir = Path(snakemake.params.files_dir)
    figures = report.load_figures(snakemake.input.figures, page_dir, files_dir, place=False)
    # a file of an earlier run that no page links any more (a participant removed): not kept
    linked = {Path(f).resolve() for f in snakemake.input.files}
    stale = [p for p in files_dir.rglob("*") if p.is_file() and p.resolve() not in linked] \
        if files_dir.is_dir() else []
    for path in stale:
        path.unlink()
    if stale:
        log.info("removed %d file(s) of report/figures that no page links", len(stale))
    log.info("figures: %s", {k: len(v) for k, v in sorted(figures.items())})
    paper_dirs = {os.path.dirname(p) for p in snakemake.input.paper}
    paper = {}
    for d in sorted(paper_dirs):
        paper.update(report.load_paper(d))
    log.info("thesis tables: %s", ", ".join(sorted(paper)) or "none")

    context = report.ReportContext(
        cohort=cohort,
        config=dict(snakemake.params.settings),
        tables=loaded,
        figures=figures,
        paper=paper,
        has_evaluation=bool(snakemake.params.has_evaluation),
        versions=report.software_versions(),
        generated=report.report_date(inputs=list(snakemake.input)),
        config_digest=snakemake.params.config_digest,
        git_commit=report.git_commit(snakemake.params.workflow_root),
        lock_digest=report.file_digest(snakemake.input.lock),
        scorecard=scorecard,
        replication=bool(snakemake.params.replication["replication"]),
        design_differences=list(snakemake.params.replication["differences"]),
    )
    log.info("git commit: %s", context.git_commit or "unknown (not a git checkout)")
    size = report.write_report(context, snakemake.output.html)
    log.info("wrote %s (%d bytes)", snakemake.output.html, size)
    gallery = report.render_gallery(context)
    Path(snakemake.output.gallery).write_text(gallery, encoding="utf-8")
    log.info("wrote %s (%d bytes)", snakemake.output.gallery, len(gallery))
