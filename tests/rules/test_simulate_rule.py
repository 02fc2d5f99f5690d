"""Rule simulate_cohort: run alone via snakemake on the tiny config and check what it wrote."""

from __future__ import annotations

import json

import pandas as pd
from conftest import snakemake


def test_simulate_cohort_rule(tmp_path):
    snakemake(tmp_path, "results/tiny/raw", "--allowed-rules", "simulate_cohort")
    raw = tmp_path / "results" / "tiny" / "raw"
    truth = tmp_path / "results" / "tiny" / "truth"
    people = pd.read_csv(raw / "participants.tsv", sep="\t")
    assert list(people["participant_id"]) == ["sub-01", "sub-02"]
    for pid in ("sub-01", "sub-02"):
        logs = sorted((raw / pid).glob("ses-*/beh/*_beh.tsv.gz"))
        assert len(logs) == 42
        assert all(p.with_name(p.name.replace(".tsv.gz", ".json")).exists() for p in logs)
    tp = pd.read_csv(truth / "run_parameters.tsv", sep="\t")
    assert {"HOR", "VER"} <= set(tp["condition"])
    doc = json.loads((truth / "simulation.json").read_text())
    assert doc["seed"] == 7 and doc["n_participants"] == 2
    assert (tmp_path / "results/tiny/logs/simulate_cohort/simulate_cohort.log").exists()
    assert (tmp_path / "results/tiny/benchmarks/simulate_cohort.tsv").exists()
    assert not any(p.name == "truth" for p in raw.rglob("*"))
