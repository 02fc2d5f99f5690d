"""Rules scorecard and html_report alone on the tiny workflow's tables: the scorecard's
verdicts as data, sections, inlined images, the gallery page, the script's settings from params
only, and determinism with and without SOURCE_DATE_EPOCH."""

from __future__ import annotations

import datetime as dt
import hashlib
import os
import re
import shutil
import subprocess
import time
from pathlib import Path

import pandas as pd
import pytest
from bdft import report
from bdft.report import inputs, scorecard
from conftest import REPO, TINY_CONFIG
from shared_runs import ENV, snakemake_in_process

TARGET = "results/tiny/report/index.html"
GALLERY = "results/tiny/report/gallery.html"
SCORECARD = "results/tiny/report/scorecard.tsv"
SECTION_IDS = ("scorecard", "provenance", *report.SECTION_IDS)


@pytest.mark.slow
def test_scorecard_rule(run_rule, tiny_workflow):
    """The verdicts of the tiny cohort's tables against the repository's thesis values: one row
    per claim with its reason, the same as bdft computes from the tables, and index.html shows
    exactly these verdicts."""
    workdir = run_rule("scorecard", [SCORECARD])
    table = pd.read_csv(workdir / SCORECARD, sep="\t", dtype=str, keep_default_na=False)
    assert list(table.columns) == list(scorecard.SCORECARD_COLUMNS)
    assert table["id"].tolist() == [
        "H1", "H2", "H3", "fig11_vaf_SA", "fig11_vaf_OSFA", "table3_spread", "table4_share_G",
        "fig14_pursuit_SA", "fig14_pursuit_OSFA", "fig17_sd_off", "fig17_sd_on", "fig17_ratio",
        "fig18_gain", "fig18_decrease"]
    assert set(table["verdict"]) <= {"yes", "partly", "no", "n/a", "not tested"}
    assert (table["reason"] != "").all() and (table["thesis_value"] != "").all()
    # the thesis' verdicts and values come from resources/paper
    h = table.set_index("id")
    assert h.at["H2", "thesis_value"] == "partially accepted"
    assert h.at["table4_share_G", "thesis_value"] == "HOR r = 0.77, VER r = 0.67"
    assert h.at["fig17_ratio", "note"].startswith("the thesis contradicts itself")
    # the same verdicts bdft computes from the tables the rule read
    base = workdir / "results/tiny"
    names = [*inputs.SCORECARD_TABLES, *inputs.SCORECARD_EVALUATION_TABLES]
    tables = report.load_tables({n.removesuffix(".tsv"): base / n for n in names})
    paper = report.load_paper_files(REPO / "resources/paper" / f"{n}.tsv"
                                    for n in inputs.SCORECARD_PAPER)
    expected = scorecard.compute_scorecard(tables, paper, ["HOR", "VER"], True, "tiny")
    assert scorecard.read_scorecard(workdir / SCORECARD) == expected
    # the rule's log names every verdict; Snakemake wrote its benchmark
    log = (base / "logs/scorecard/scorecard.log").read_text()
    assert "H1: " in log and re.search(r"wrote results/tiny/report/scorecard.tsv \(14 claims\)", log)
    assert (base / "benchmarks/scorecard.tsv").exists()
    # the page renders the file: the same outcome in the same order
    page = (tiny_workflow / TARGET).read_text(encoding="utf-8")
    shown = re.findall(r'<td class="outcome [a-z]+"(?: title="[^"]*")?>([^<]+)</td>', page)
    # the headline's H2b row (an extension, not a claim of the thesis) has no scorecard row
    assert [s for s in shown if s != "extension"] == table["verdict"].tolist()


@pytest.mark.slow
def test_html_report_rule(run_rule, tiny_workflow):
    workdir = run_rule("html_report", [TARGET, GALLERY])
    page = (workdir / TARGET).read_text(encoding="utf-8")

    for sid in SECTION_IDS:
        assert f'<section id="{sid}">' in page, f"section {sid} missing"
    # the figures of index.html are inlined; nothing is fetched from elsewhere
    sources = re.findall(r'<img[^>]*\ssrc="([^"]*)"', page)
    assert sources, "no figure in the report"
    assert all(s.startswith("data:image/png;base64,") for s in sources)
    assert not re.search(r'<(?:link|script)\b', page)
    assert not re.search(r'\s(?:src|href)="(?:https?:)?//', page)
    # every figure the stages wrote is on index.html (inlined) or on the gallery (linked)
    figures = sorted(f for f in (workdir / "results/tiny").glob("*/figures/**/*.png")
                     if not f.relative_to(workdir / "results/tiny").parts[0] == "report")
    per_participant = [f for f in figures if "/bode/" in f.as_posix()]
    assert len(per_participant) == 2  # 1 identification batch x 2 conditions
    assert len(sources) == len(figures) - len(per_participant)
    # the gallery links copies inside report/ (the folder works alone), the same bytes
    gallery = (workdir / GALLERY).read_text(encoding="utf-8")
    linked = re.findall(r'<img[^>]*\ssrc="([^"]*)"', gallery)
    page_dir = (workdir / TARGET).parent
    copies = sorted((page_dir / s).resolve() for s in linked)
    assert all(page_dir.resolve() in c.parents for c in copies), copies
    assert sorted(c.read_bytes() for c in copies) == sorted(
        p.read_bytes() for p in per_participant)
    assert "gallery.html#identification-bode" in page
    # provenance: the simulator seed of the tiny config, the config digest, commit, versions
    assert "simulator seed" in page and ">7<" in page
    assert re.search(r"[0-9a-f]{64}", page)
    commit = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    if commit:
        assert commit in page
    for name in ("numpy", "scipy", "pandas", "statsmodels", "snakemake", "bdft", "matplotlib",
                 "seaborn", "jinja2"):
        assert f">{name}<" in page
    # thesis values are labelled, the simulator check is present and labelled as such
    assert report.PAPER_LABEL in page
    assert "Simulator check" in page
    # the rule wrote its log and Snakemake its benchmark (the job's own memory and time)
    log = (workdir / "results/tiny/logs/html_report/html_report.log").read_text()
    assert re.search(r"wrote results/tiny/report/index.html \([0-9]+ bytes\)", log)
    assert re.search(r"wrote results/tiny/report/gallery.html \([0-9]+ bytes\)\n$", log)
    bench = (workdir / "results/tiny/benchmarks/html_report.tsv").read_text().splitlines()
    assert bench[0].split("\t")[:3] == ["s", "h:m:s", "max_rss"] and len(bench) == 2
    # the provenance names the exact software: the digest of requirements.lock
    lock_digest = hashlib.sha256((REPO / "requirements.lock").read_bytes()).hexdigest()
    assert lock_digest in page


def test_html_report_script_reads_no_config():
    """Issue 11: every setting comes through params (report.smk: report_settings)."""
    script = (REPO / "workflow/scripts/html_report.py").read_text()
    assert "snakemake.config" not in script
    assert "snakemake.params.settings" in script


def _run_report(workdir: Path, epoch: str | None) -> subprocess.CompletedProcess:
    """html_report alone in ``workdir``, with SOURCE_DATE_EPOCH=``epoch`` or without it."""
    args = ["--snakefile", str(REPO / "Snakefile"), "--directory", str(workdir),
            "--configfile", str(TINY_CONFIG), "--cores", "1", "--nolock", TARGET, GALLERY,
            "--allowed-rules", "html_report", "--rerun-triggers", "mtime"]
    proc = (snakemake_in_process(args, environ={"SOURCE_DATE_EPOCH": epoch}) if epoch
            else snakemake_in_process(args, unset=("SOURCE_DATE_EPOCH",)))
    assert proc.returncode == 0, proc.stderr[-6000:]
    return proc


GENERATED = re.compile(r"<dt>generated</dt><dd>([^<]+)</dd>")


@pytest.mark.slow
@pytest.mark.parametrize("epoch", ["1700000000", None], ids=["SOURCE_DATE_EPOCH", "newest-input"])
def test_html_report_is_deterministic(tiny_workflow, tmp_path, epoch):
    """Same inputs give the same page in a fresh copy as in the shared tiny run (made with
    SOURCE_DATE_EPOCH=1700000000, tests/shared_runs.py); without SOURCE_DATE_EPOCH the date
    is the newest input's modification time (copy2 keeps the mtimes), not the time of the
    run, and the rest of the page is the same."""
    assert ENV["SOURCE_DATE_EPOCH"] == "1700000000"
    # every copied file is moved back by a day (order kept), and a figure (a leaf input: only
    # the report reads it) made the newest of them: the date of the page then differs from the
    # time of the run, unless the checkout's own inputs are newer still
    day = 86400
    files = [p for p in (tiny_workflow / "results").rglob("*") if p.is_file()]
    newest = int(max(p.stat().st_mtime for p in files)) + 1 - day
    # inputs from the checkout itself: the thesis tables and the software lock
    paper = max(p.stat().st_mtime for p in [*(REPO / "resources/paper").glob("*.tsv"),
                                            REPO / "requirements.lock"])
    workdir = tmp_path / "fresh"
    shutil.copytree(tiny_workflow / "results", workdir / "results", copy_function=shutil.copy2)
    for t in (TARGET, GALLERY):
        (workdir / t).unlink()
    for f in (workdir / "results").rglob("*"):
        if f.is_file():
            t = f.stat().st_mtime - day
            os.utime(f, (t, t))
    os.utime(workdir / "results/tiny/identification/figures/vaf.png", (newest, newest))
    _run_report(workdir, epoch)
    page, gallery = ((workdir / t).read_text(encoding="utf-8") for t in (TARGET, GALLERY))
    shared = [(tiny_workflow / t).read_text(encoding="utf-8") for t in (TARGET, GALLERY)]
    generated = GENERATED.search(page).group(1)
    if epoch:
        assert [page, gallery] == shared
    else:  # only the date differs (in the pages' provenance and footers)
        date = GENERATED.search(shared[0]).group(1)
        assert [page.replace(generated, ""), gallery.replace(generated, "")] == [
            text.replace(date, "") for text in shared]
    expected = dt.datetime.fromtimestamp(int(epoch) if epoch else max(newest, paper), tz=dt.UTC)
    assert generated == expected.strftime("%Y-%m-%d %H:%M UTC")
    if not epoch and time.time() - max(newest, paper) > 120:
        now = dt.datetime.now(tz=dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
        assert generated != now  # not the time of the run
