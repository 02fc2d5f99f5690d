"""Rule html_report alone on the tiny workflow's tables: sections, inlined images, determinism."""

from __future__ import annotations

import re

import pytest
from bdft import report

TARGET = "results/tiny/report/index.html"
SECTION_IDS = ("provenance", *report.SECTION_IDS)


@pytest.mark.slow
def test_html_report_rule(run_rule, tiny_workflow):
    workdir = run_rule("html_report", [TARGET])
    page = (workdir / TARGET).read_text(encoding="utf-8")

    for sid in SECTION_IDS:
        assert f'<section id="{sid}">' in page, f"section {sid} missing"
    # every image is inlined; nothing is fetched from elsewhere
    sources = re.findall(r'<img[^>]*\ssrc="([^"]*)"', page)
    assert sources, "no figure in the report"
    assert all(s.startswith("data:image/png;base64,") for s in sources)
    assert not re.search(r'<(?:link|script)\b', page)
    assert not re.search(r'\s(?:src|href)="(?:https?:)?//', page)
    # every figure the stages wrote is in the report
    figures = [p for p in (workdir / "results/tiny").glob("*/figures/**/*.png")]
    assert len(sources) == len(figures)
    # provenance: the simulator seed of the tiny config, the config digest, the versions
    assert "simulator seed" in page and ">7<" in page
    assert re.search(r"[0-9a-f]{64}", page)
    for name in ("numpy", "scipy", "pandas", "statsmodels", "snakemake", "bdft"):
        assert f">{name}<" in page
    # thesis values are labelled, the simulator check is present and labelled as such
    assert report.PAPER_LABEL in page
    assert "Simulator check" in page
    # the rule wrote its log, which ends with the memory of the worker that ran it
    log = (workdir / "results/tiny/logs/html_report/html_report.log").read_text()
    assert re.search(r"peak memory of this process so far: [0-9]+ MB\n$", log)


@pytest.mark.slow
def test_html_report_is_deterministic(run_rule, tiny_workflow):
    """Same inputs give the same page: run_rule copies the inputs with their mtimes, and the
    date comes from SOURCE_DATE_EPOCH or the newest input."""
    workdir = run_rule("html_report", [TARGET])
    again = (workdir / TARGET).read_text(encoding="utf-8")
    assert again == (tiny_workflow / TARGET).read_text(encoding="utf-8")
