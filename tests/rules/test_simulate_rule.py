"""Rule simulate_cohort: run alone via snakemake on the tiny config and check what it wrote."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from conftest import REPO, snakemake


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    """The tiny config's simulate_cohort run alone once, in an empty directory; both tests of
    what it wrote read it."""
    directory = tmp_path_factory.mktemp("simulate_cohort")
    snakemake(directory, "results/tiny/truth/simulation.json", "--allowed-rules",
              "simulate_cohort")
    return directory


def test_simulate_cohort_rule(simulated):
    raw = simulated / "results" / "tiny" / "raw"
    truth = simulated / "results" / "tiny" / "truth"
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
    assert (simulated / "results/tiny/logs/simulate_cohort/simulate_cohort.log").exists()
    assert (simulated / "results/tiny/benchmarks/simulate_cohort.tsv").exists()
    assert not any(p.name == "truth" for p in raw.rglob("*"))


def test_simulate_cohort_writes_true_dynamics(simulated):
    truth = simulated / "results" / "tiny" / "truth"
    frf = pd.read_csv(truth / "true_frf.tsv", sep="\t")
    assert list(frf.columns) == ["participant_id", "session", "run", "condition", "input", "k",
                                 "omega", "H_re", "H_im", "H_registered_re", "H_registered_im"]
    tp = pd.read_csv(truth / "run_parameters.tsv", sep="\t")
    moving = tp[tp["condition"] != "none"]
    assert len(frf) == 10 * len(moving)           # ten lines per run and screen input
    assert (moving["projection_eq5_cost"] > 0).all()  # the default dynamics are not Eq. 4
    # pursuit identification runs: the speed-dependent registration shortens the delay
    # (bdft.simulate.registration_delay_shift, -1 to -4 ms); elsewhere 0
    pursuit = moving[moving["task"] == "pursuit"]
    assert pursuit["registration_delay_shift_s"].between(-0.004, -0.001).all()
    assert (moving.loc[moving["task"] != "pursuit", "registration_delay_shift_s"] == 0).all()
    H = frf["H_re"] + 1j * frf["H_im"]
    H_reg = frf["H_registered_re"] + 1j * frf["H_registered_im"]
    # a pure delay change (1e-8: the TSV holds 10 significant digits)
    np.testing.assert_allclose(np.abs(H_reg), np.abs(H), rtol=1e-8)
    assert "Eq. 5" in (truth / "README.md").read_text()


def test_calibration_check_rule(run_rule):
    """calibration_check on the tiny run: one row per band, reached = what the tables say."""
    workdir = run_rule("calibration_check", ["results/tiny/validation/calibration.tsv",
                                             "results/tiny/validation/built_in.md"])
    base = workdir / "results" / "tiny"
    table = pd.read_csv(base / "validation" / "calibration.tsv", sep="\t")
    targets = pd.read_csv(REPO / "resources" / "paper" / "calibration_targets.tsv", sep="\t")
    assert len(table) >= len(targets)
    vaf = pd.read_csv(base / "identification" / "model_vaf.tsv", sep="\t")
    want = vaf[(vaf.condition == "HOR") & (vaf.model == "SA")]["vaf"].median()
    row = table[(table.measure == "fig11_vaf_median") & (table.condition == "HOR")
                & (table.model == "SA")].iloc[0]
    # reached mixes numbers and verdict strings, so the column is read as text
    assert float(row.reached) == pytest.approx(want, rel=1e-9)
    assert str(row.in_band) == str(88 <= want <= 97)
    verdicts = table[table.measure == "verdict"]
    assert set(verdicts.condition) == {"H1", "H2", "H3"} and verdicts.reached.notna().all()
    assert "not* independent evidence" in (base / "validation" / "built_in.md").read_text()
    assert (base / "logs" / "calibration_check" / "calibration_check.log").exists()
