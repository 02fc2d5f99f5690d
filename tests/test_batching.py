"""Very large cohorts: the participants' analysis in batch jobs (config batching, rule
analyse_batch); the identification is in batches of every cohort (rule identify_batch).

- A batched cohort gives the same tables, and in its batch files the same rows and
  features of each participant, as the same cohort analysed one participant per job.
- A batch is fixed by the participant ids: a participant added later reruns its own batch
  only (its analysis and its identification), and the other batches stay up to date.
"""

from __future__ import annotations

import shutil
from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from bdft import cancel, io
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


def identification_rows(root: Path, kind: str) -> pd.DataFrame:
    """Every participant's rows of the identification's ``kind`` tables below ``root``
    (results/<cohort>), the batches' tables one after the other (their names depend on
    batching.size)."""
    paths = sorted((root / "identification/batches").glob(f"*_{kind}.tsv"))
    return pd.concat([pd.read_csv(p, sep="\t", dtype=str, keep_default_na=False)
                      for p in paths], ignore_index=True)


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
    # the report's gallery gets the Bode plots of the identification batches (the figures
    # are not drawn here: the tables are what is compared)
    bode = {out for j in jobs if j["rule"] == "plot_bode" for out in j["output"]}
    assert {f"results/tiny/identification/figures/bode/{c}/{b}.png"
            for c in ("HOR", "VER") for b in ("n0", "n1")} <= bode, sorted(bode)

    snakemake(work, "tables", configfile=config)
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
    # each batch's files: its participants' run indexes in one table, their evaluation
    # features in one archive, the same as the participants' own files
    for batch, participant in (("n0", "sub-01"), ("n1", "sub-02")):
        index = io.load_run_index(ours / f"batches/{batch}_index.tsv")
        alone = io.load_run_index(theirs / f"qc/participants/{participant}.tsv")
        assert set(index["participant_id"]) == {participant}
        pd.testing.assert_frame_equal(
            index.drop(columns=["log_path", "sidecar_path"]),
            alone.drop(columns=["log_path", "sidecar_path"]))
        got = cancel.read_evaluation_features(ours / f"batches/{batch}_evaluation.npz",
                                              participant)
        expected = cancel.read_evaluation_features(
            theirs / f"qc/participants/{participant}_evaluation.npz")
        assert [r["key"] for r in got] == [r["key"] for r in expected]
        for a, b in zip(got, expected, strict=True):
            for name in ("u", "a", "U", "A"):
                if name in b:
                    np.testing.assert_array_equal(a[name], b[name])
    assert not [p for p in (ours / "batches").iterdir() if p.is_dir()]
    # the identification's rows of each participant, whatever batch they are in
    for kind in ("frf", "fits", "diagnostics"):
        pd.testing.assert_frame_equal(identification_rows(ours, kind),
                                      identification_rows(theirs, kind))

    # a third participant's logs and participants.tsv row arrive: batch n1 alone reruns
    sim = sim3_raw
    shutil.copytree(sim / "sub-03", raw / "sub-03")
    table = pd.read_csv(raw / "participants.tsv", sep="\t", dtype=str, keep_default_na=False)
    row = pd.read_csv(sim / "participants.tsv", sep="\t", dtype=str, keep_default_na=False)
    pd.concat([table, row[row["participant_id"] == "sub-03"]]).to_csv(
        raw / "participants.tsv", sep="\t", index=False)
    jobs = parse_dry_run(snakemake(work, "tables", "--dry-run", configfile=config).stdout)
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
