"""The README's results table against what the workflow writes (the tiny cohort's full run,
which builds the same files as `make all` for the default cohort: a simulated cohort with both
sessions), and the packaging files it points to."""

from __future__ import annotations

import fnmatch
import re
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"


def results_table_paths(text: str) -> list[str]:
    """The backticked paths of the first column of the table under "Where results land"."""
    section = text.split("## Where results land", 1)[1].split("\n## ", 1)[0]
    paths = []
    for line in section.splitlines():
        if not line.startswith("| `"):
            continue
        first_cell = line.split("|")[1]
        paths += re.findall(r"`([^`]+)`", first_cell)
    return paths


def _pattern(path: str) -> str:
    """A README path as an fnmatch pattern: <placeholders> and * match anything; a directory
    (trailing /) matches everything below it."""
    pattern = re.sub(r"<[^>]+>", "*", path)
    return pattern + "*" if pattern.endswith("/") else pattern


def produced_files(cohort_dir: Path) -> list[str]:
    return sorted(str(p.relative_to(cohort_dir)) for p in cohort_dir.rglob("*")
                  if p.is_file() and not p.name.startswith("."))


def test_table_parser_reads_every_cell_path():
    text = ("## Where results land\n\n| path | what |\n|---|---|\n"
            "| `a/b.tsv`, `c/` | x `not/this` |\n| `d/<x>.png` | y |\n\n## Next\n| `e` | z |\n")
    assert results_table_paths(text) == ["a/b.tsv", "c/", "d/<x>.png"]
    assert fnmatch.fnmatch("d/HOR/sub-01.png", _pattern("d/<x>.png"))
    assert fnmatch.fnmatch("c/deep/file.tsv", _pattern("c/"))
    assert not fnmatch.fnmatch("a/b.tsv.gz", _pattern("a/b.tsv"))


def test_readme_results_table_matches_the_workflow(tiny_workflow):
    cohort_dir = tiny_workflow / "results" / "tiny"
    files = produced_files(cohort_dir)
    paths = results_table_paths(README.read_text())
    assert len(paths) > 20
    # every path in the README exists in the run
    # Snakemake's own report is written by `snakemake --report` after the DAG (make all does
    # both; test_end_to_end builds it), so the DAG of the fixture need not have written it yet
    missing = [p for p in paths if not any(fnmatch.fnmatch(f, _pattern(p)) for f in files)
               and p != "snakemake-report.html"]
    assert not missing, f"README lists paths the workflow does not write: {missing}"
    # every file the run writes is in the README
    unlisted = [f for f in files if not any(fnmatch.fnmatch(f, _pattern(p)) for p in paths)]
    assert not unlisted, f"the workflow writes files the README does not list: {unlisted}"
    # and every table is named in it by its own path (not only through a directory entry),
    # except the per-participant ones under the participants/ and batches/ directories (the
    # identification batches) and the truth
    named = {p for p in paths if not p.endswith("/")}
    tables = [f for f in files if f.endswith(".tsv") and "participants/" not in f
              and "batches/" not in f
              and not f.startswith(("raw/", "truth/", "logs/", "benchmarks/"))]
    assert tables and not [t for t in tables if t not in named], (
        [t for t in tables if t not in named])


def test_license_citation_and_changelog():
    assert (REPO / "LICENSE").read_text().startswith("MIT License")
    citation = yaml.safe_load((REPO / "CITATION.cff").read_text())
    assert citation["cff-version"] == "1.2.0" and citation["license"] == "MIT"
    pyproject = (REPO / "pyproject.toml").read_text()
    version = re.search(r'^version = "([^"]+)"', pyproject, re.M).group(1)
    assert citation["version"] == version
    assert 'license = "MIT"' in pyproject and "authors = " in pyproject
    (thesis,) = [r for r in citation["references"] if r["type"] == "thesis"]
    assert thesis["url"] == ("https://repository.tudelft.nl/record/"
                             "uuid:b84fefaa-51e3-4a93-a38a-d6c44b078fd7")
    assert thesis["authors"][0]["family-names"] == "Khoshnewiszadeh"
    changelog = (REPO / "CHANGELOG.md").read_text()
    assert f"## [{version}]" in changelog


@pytest.mark.parametrize("doc", sorted(
    str(p.relative_to(REPO)) for p in [REPO / "README.md", REPO / "resources/paper/README.md",
                                       *(REPO / "docs").glob("*.md")]
    if p.name != "ARCHITECTURE.md"))
def test_docs_cite_no_issue_numbers(doc):
    """Users cannot see the project's issue tracker: no "issue 4" in what they read."""
    text = (REPO / doc).read_text()
    assert not re.findall(r"\bissues? \d+", text, re.I)
