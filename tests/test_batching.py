"""Very large cohorts: the participants' analysis in batch jobs (config batching, rule
analyse_batch); the identification is in batches of every cohort (rule identify_batch).

- A batched cohort gives the same tables, and in its batch directories the same
  per-participant files, as the same cohort analysed one participant per job.
- A batch is fixed by the participant ids: a participant added later reruns its own batch
  only (its analysis and its identification), and the other batches stay up to date.
"""

from __future__ import annotations

import shutil
from collections import Counter
from pathlib import Path

import pandas as pd
import pytest
import yaml
from conftest import snakemake
from test_incremental import base_config, parse_dry_run

SKIP = ("logs", "benchmarks", "batches")


def write_config(path: Path, cohorts: dict, batching: dict) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump({**base_config(), "cohorts": cohorts,
                                    "run_cohorts": list(cohorts), "batching": batching}))
    return path


def analysed_batches(jobs: list[dict], rule: str = "analyse_batch") -> set[str]:
    return {j["wildcards"]["batch"] for j in jobs if j["rule"] == rule}


def identification_tables(root: Path) -> dict[str, Path]:
    """The per-participant tables of the identification batches below ``root``
    (results/<cohort>), by file name (the batches' names depend on batching.size)."""
    return {p.name: p for p in (root / "identification/batches").glob("*/*.tsv")}


@pytest.mark.slow
def test_a_batched_cohort_gives_the_same_results_and_a_new_participant_reruns_its_batch(
        tiny_workflow, tmp_path, sim3_raw):
    # the tiny cohort's logs (sub-01, sub-02) as a cohort of raw logs, in batches of two
    # participant numbers: n0 = {sub-01}, n1 = {sub-02, sub-03}
    raw = tmp_path / "raw"
    shutil.copytree(tiny_workflow / "results/tiny/raw", raw)
    config = write_config(tmp_path / "batched.yaml", {"tiny": {"raw_dir": str(raw)}},
                          {"above": 0, "size": 2})
    work = tmp_path / "work"
    jobs = parse_dry_run(snakemake(work, "--dry-run", configfile=config).stdout)
    rules = Counter(j["rule"] for j in jobs)
    assert rules["analyse_participant"] == 0
    assert analysed_batches(jobs) == {"n0", "n1"}
    assert analysed_batches(jobs, "identify_batch") == {"n0", "n1"}

    snakemake(work, configfile=config)
    # every table as in the tiny run (one job per participant), its raw_dir aside
    ours, theirs = work / "results/tiny", tiny_workflow / "results/tiny"
    tables = [p.relative_to(ours) for p in ours.rglob("*.tsv") if p.relative_to(ours).parts[0]
              not in SKIP and "batches" not in p.relative_to(ours).parts]
    assert len(tables) > 25

    def same_bytes(path: Path, expected: Path) -> bool:
        text = path.read_bytes().replace(str(raw).encode(), b"results/tiny/raw")
        return text == expected.read_bytes()

    different = [str(t) for t in tables if not same_bytes(ours / t, theirs / t)]
    assert not different, f"tables that differ from the unbatched run: {different}"
    # the per-participant files, in the batch directories under their usual names
    for batch, participant in (("n0", "sub-01"), ("n1", "sub-02")):
        folder = ours / "batches" / batch
        files = sorted(p.relative_to(folder) for p in folder.rglob("*")
                       if p.is_file() and not p.name.startswith("."))
        assert files and all(participant in str(f) for f in files), files
        for f in files:
            assert same_bytes(folder / f, theirs / f), f
    # the identification's tables of each participant, in the identification batches
    ours_id, theirs_id = identification_tables(ours), identification_tables(theirs)
    assert sorted(ours_id) == sorted(theirs_id) and len(ours_id) == 6
    assert all(same_bytes(ours_id[name], theirs_id[name]) for name in ours_id)
    assert not (ours / "identification/participants").exists()
    # the report shows the batches' Bode plots
    assert "bode/HOR/sub-02.png" in (ours / "report/gallery.html").read_text()

    # a third participant's logs and participants.tsv row arrive: batch n1 alone reruns
    sim = sim3_raw
    shutil.copytree(sim / "sub-03", raw / "sub-03")
    table = pd.read_csv(raw / "participants.tsv", sep="\t", dtype=str, keep_default_na=False)
    row = pd.read_csv(sim / "participants.tsv", sep="\t", dtype=str, keep_default_na=False)
    pd.concat([table, row[row["participant_id"] == "sub-03"]]).to_csv(
        raw / "participants.tsv", sep="\t", index=False)
    jobs = parse_dry_run(snakemake(work, "--dry-run", configfile=config).stdout)
    assert analysed_batches(jobs) == {"n1"}
    assert analysed_batches(jobs, "identify_batch") == {"n1"}
    assert not any(j["rule"] == "analyse_participant" for j in jobs)


def test_below_the_threshold_every_participant_has_its_own_job(tmp_path):
    config = write_config(tmp_path / "default.yaml",
                          {"tiny": {"simulate": {"seed": 7, "n_participants": 2}}},
                          {"above": 2, "size": 10})
    jobs = parse_dry_run(snakemake(tmp_path / "work", "--dry-run", configfile=config).stdout)
    rules = Counter(j["rule"] for j in jobs)
    assert rules["analyse_participant"] == 2 and rules["analyse_batch"] == 0
    # the identification in batches all the same: sub-01 and sub-02 are batch n0
    assert rules["identify_batch"] == 1
