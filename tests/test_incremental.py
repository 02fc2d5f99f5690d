"""Issue 7, item 6: incremental reruns and cohorts of other shapes, end to end.

- Adding a participant's logs to an analysed raw_dir cohort schedules (``snakemake --dry-run``)
  only that participant's per-participant jobs plus the cohort-level aggregates; running it
  leaves every other participant's outputs untouched (the same change removes another
  participant: test_never_stale checks the aggregates without it).
- A cohort with 8 identification runs per condition, and one without an evaluation session,
  run through the whole DAG.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pandas as pd
import pytest
import yaml
from conftest import ARRIVES, LEAVES, STAYS, TINY_CONFIG, snakemake
from shared_runs import write_participants_table

PARTICIPANT = re.compile(r"sub-[A-Za-z0-9]+")
RULE_LINE = re.compile(r"^(?:local)?rule (\w+):$")


def parse_dry_run(stdout: str) -> list[dict]:
    """Jobs of a ``snakemake --dry-run`` listing: rule, wildcards, outputs, reason."""
    jobs: list[dict] = []
    job = None
    for line in stdout.splitlines():
        m = RULE_LINE.match(line.strip()) if not line.startswith("    ") else None
        if m:
            job = {"rule": m.group(1), "wildcards": {}, "output": [], "reason": ""}
            jobs.append(job)
            continue
        if job is None or not line.startswith("    "):
            if not line.startswith("    "):
                job = None
            continue
        key, _, value = line.strip().partition(": ")
        if key == "wildcards":
            job["wildcards"] = dict(kv.split("=", 1) for kv in value.split(", "))
        elif key == "output":
            job["output"] = value.split(", ")
        elif key == "reason":
            job["reason"] = value
    return jobs


def job_participant(job: dict) -> str | None:
    """The participant a job is about: its wildcard, else the participant its outputs name."""
    if "participant" in job["wildcards"]:
        return job["wildcards"]["participant"]
    named = {p for out in job["output"] for p in PARTICIPANT.findall(out)}
    return named.pop() if len(named) == 1 else None


def base_config() -> dict:
    """The analysis settings of the tiny test cohort (small bootstrap and sweep)."""
    cfg = yaml.safe_load(TINY_CONFIG.read_text())
    cfg.pop("cohorts")
    cfg.pop("run_cohorts")
    return cfg


def write_config(path: Path, cohorts: dict) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump({**base_config(), "cohorts": cohorts,
                                    "run_cohorts": list(cohorts)}))
    return path


def copy_participants(source: Path, dest: Path, keep: list[str]) -> None:
    """A raw dir holding only ``keep`` of ``source``'s participants (logs and table rows)."""
    dest.mkdir(parents=True, exist_ok=True)
    for p in keep:
        shutil.copytree(source / p, dest / p)
    write_participants_table(source, dest, keep)


def outputs_by_participant(workdir: Path, cohort: str) -> dict[str, dict[Path, int]]:
    """mtime (ns) of every file under results/<cohort>/ whose path names one participant."""
    found: dict[str, dict[Path, int]] = {}
    for path in (workdir / "results" / cohort).rglob("*"):
        names = set(PARTICIPANT.findall(str(path.relative_to(workdir / "results" / cohort))))
        if path.is_file() and len(names) == 1:
            found.setdefault(names.pop(), {})[path] = path.stat().st_mtime_ns
    return found


def test_parse_dry_run():
    listing = """Building DAG of jobs...
[Sun Dec 13 13:25:29 2026]
rule identify_participant:
    input: results/c/qc/participants/sub-03.tsv
    output: results/c/identification/participants/sub-03_frf.tsv, results/c/x/sub-03_fits.tsv
    jobid: 2
    reason: Missing output files: results/c/identification/participants/sub-03_fits.tsv
    wildcards: cohort=c, participant=sub-03
    resources: tmpdir=/tmp, mem_mb=500, mem=500 MB, mem_mib=477
[Sun Dec 13 13:25:29 2026]
localrule build_models:
    output: results/c/identification/models.tsv
    jobid: 4
    reason: Input files updated by another job: results/c/x/sub-03_fits.tsv
    wildcards: cohort=c
Job stats:
job      count
"""
    jobs = parse_dry_run(listing)
    assert [j["rule"] for j in jobs] == ["identify_participant", "build_models"]
    assert jobs[0]["wildcards"] == {"cohort": "c", "participant": "sub-03"}
    assert job_participant(jobs[0]) == "sub-03"
    assert job_participant(jobs[1]) is None


@pytest.mark.slow
@pytest.mark.xdist_group("never_stale")  # the worker that builds arrival_and_departure
def test_adding_a_participant_reruns_only_its_jobs_and_the_aggregates(arrival_and_departure):
    # the shared raw cohort: sub-01 and sub-02 of the simulated sim3, analysed to its tables
    # (`snakemake tables`: no figure is checked here); sim3's sub-03 arrives later, in the
    # same change as sub-02 leaves (conftest.arrival_and_departure)
    lab = arrival_and_departure
    old, new = [STAYS, LEAVES], ARRIVES
    assert lab["participants"] == old
    assert lab["per_participant_rules"], "no per-participant jobs in the DAG"
    assert lab["up_to_date"], "the analysed cohort is not up to date"

    scheduled = {(j["rule"], job_participant(j)) for j in lab["jobs"]}
    others = sorted(f"{rule} {p}" for rule, p in scheduled if p in old)
    assert not others, f"jobs of the participants already analysed were scheduled: {others}"
    new_rules = {rule for rule, p in scheduled if p == new}
    assert new_rules == lab["per_participant_rules"], (
        f"the new participant's jobs {sorted(new_rules)} differ from the per-participant "
        f"rules {sorted(lab['per_participant_rules'])}")
    aggregates = {rule for rule, p in scheduled if p is None}
    assert aggregates, "no cohort-level aggregate was scheduled"

    work = lab["work"]
    changed = sorted(str(f.relative_to(work)) for f, t in lab["before"].items()
                     if f.stat().st_mtime_ns != t)
    assert not changed, f"outputs of the other participants' jobs were rewritten: {changed}"
    assert outputs_by_participant(work, "lab").get(new), "nothing written for the new participant"
    assert not lab["left"]


@pytest.mark.slow
def test_cohort_with_eight_runs_per_condition(tmp_path):
    config = write_config(tmp_path / "eight.yaml", {
        "eight": {"simulate": {"seed": 8, "n_participants": 1, "runs_per_condition": 8}}})
    # the tables only (`snakemake tables`): no figure is checked here; one participant, as
    # eight runs are a participant's (two participants are the tiny cohort's shape)
    snakemake(tmp_path, "tables", configfile=config)
    base = tmp_path / "results" / "eight"
    runs = pd.read_csv(base / "identification" / "run_parameters.tsv", sep="\t")
    per_cell = runs.groupby(["participant_id", "condition"]).size()
    assert set(per_cell) == {8}, per_cell.to_dict()
    assert set(runs["participant_id"]) == {"sub-01"}
    assert (base / "cancellation" / "pursuit.tsv").exists()
    # the scorecard is what the report renders of the verdicts
    scorecard = pd.read_csv(base / "report" / "scorecard.tsv", sep="\t", keep_default_na=False)
    assert len(scorecard) and set(scorecard["verdict"]) <= {
        "yes", "partly", "no", "not tested", "n/a"}


@pytest.mark.slow
def test_cohort_without_evaluation_session(tmp_path):
    config = write_config(tmp_path / "idonly.yaml", {
        "idonly": {"simulate": {"seed": 9, "n_participants": 1, "evaluation_session": False,
                                "runs_per_condition": 2}}})
    snakemake(tmp_path, configfile=config)
    base = tmp_path / "results" / "idonly"
    assert not list((base / "raw").glob("sub-*/ses-2")), "the simulator wrote an evaluation day"
    runs = pd.read_csv(base / "identification" / "run_parameters.tsv", sep="\t")
    assert set(runs["participant_id"]) == {"sub-01"}
    # the evaluation stages are skipped (cross-run matrices use identification runs only)
    evaluation = [t for t in ("pursuit", "step_endpoints", "gain_sweep")
                  if (base / "cancellation" / f"{t}.tsv").exists()]
    assert not evaluation, f"evaluation stages ran without a session: {evaluation}"
    hypotheses = pd.read_csv(base / "stats" / "hypotheses.tsv", sep="\t")
    assert {"H1", "H2", "H3"} <= set(hypotheses["hypothesis"])
    report = (base / "report" / "index.html").read_text()
    assert re.search(r"evaluation session", report, re.IGNORECASE), \
        "the report does not say that the evaluation session is missing"
