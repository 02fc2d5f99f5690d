"""The `bdft identify` between-sessions command on a simulated participant."""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml
from bdft import cli, simulate

REPO = Path(__file__).resolve().parents[1]
BDFT = str(Path(sys.executable).with_name("bdft"))


@pytest.fixture(scope="module")
def cohort(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli")
    config = yaml.safe_load((REPO / "config.yaml").read_text())
    simulate.simulate_cohort({"seed": 3, "n_participants": 1, "evaluation_session": False},
                             root / "raw", root / "truth", config)
    return root


def test_identify_writes_sa_models(cohort, tmp_path):
    out = tmp_path / "out"
    started = time.perf_counter()
    cpu_before = resource.getrusage(resource.RUSAGE_CHILDREN)
    proc = subprocess.run([BDFT, "identify", str(cohort / "raw"), "sub-01", "--out", str(out),
                           "--config", str(REPO / "config.yaml")],
                          capture_output=True, text=True)
    wall = time.perf_counter() - started
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (usage.ru_utime - cpu_before.ru_utime) + (usage.ru_stime - cpu_before.ru_stime)
    assert proc.returncode == 0, proc.stderr
    models = pd.read_csv(out / "models.tsv", sep="\t")
    assert sorted(models["condition"]) == ["HOR", "VER"]
    runs = pd.read_csv(out / "runs.tsv", sep="\t")
    truth = pd.read_csv(cohort / "truth" / "run_parameters.tsv", sep="\t")
    ident = truth[(truth["session"] == "ses-1") & ~truth["training"].astype(bool)
                  & truth["condition"].isin(["HOR", "VER"])]
    assert sorted(zip(runs["run"], runs["condition"], strict=True)) == sorted(
        zip(ident["run"], ident["condition"], strict=True))
    for cond in ("HOR", "VER"):
        doc = json.loads((out / f"SA_sub-01_{cond}.json").read_text())
        assert doc["level"] == "SA" and doc["condition"] == cond
        assert doc["discrete"]["sampling_frequency_hz"] == 100.0
        sa = models[models["condition"] == cond].iloc[0]
        assert doc["parameters"]["G"] == pytest.approx(sa["G"])
        # the SA model is the mean of the run fits
        assert sa["G"] == pytest.approx(runs[runs["condition"] == cond]["G"].mean())
    # the budget is 2 s of wall time after start-up (measured on an idle machine:
    # ~1.0-1.3 s after start-up, ~1.5 s for the whole command). Wall time on a shared test
    # machine says little, so the check is on the command's CPU time (interpreter, imports,
    # reading 8 logs, 8 fits), with headroom.
    assert cpu < 4.0, (cpu, wall)
    assert "runs identified" in proc.stdout


def test_config_defaults_are_the_thesis_values():
    config = cli.load_config(None)
    assert config["model"]["structures"]["gain_msd_delay"]["upper"] == [35.0, 15.0, 2.0, 2.0]
    assert config["frf"]["remnant_bins_each_side"] == 3
    assert list(config["conditions"]) == ["HOR", "VER"]


def test_parser_has_subcommands():
    parser = cli.build_parser()
    args = parser.parse_args(["identify", "raw", "sub-01"])
    assert args.func is cli.cmd_identify and args.out is None
    with pytest.raises(SystemExit):
        parser.parse_args([])


def test_unknown_participant_fails(cohort, tmp_path):
    proc = subprocess.run([BDFT, "identify", str(cohort / "raw"), "sub-99", "--out",
                           str(tmp_path / "x")], capture_output=True, text=True)
    assert proc.returncode != 0


def test_simulate_command_writes_a_cohort_that_identify_reads(tmp_path):
    """`bdft simulate` then `bdft identify`: a planner's cohort is analysable as is."""
    from bdft import cli

    raw, truth = tmp_path / "raw", tmp_path / "truth"
    assert cli.main(["simulate", str(raw), str(truth), "--n-participants", "1", "--seed", "5",
                     "--no-evaluation-session"]) == 0
    logs = sorted(raw.glob("sub-01/ses-*/beh/*_beh.tsv.gz"))
    # Session 1 of Section III.E: 8 training + 4 sway + 4 heave pursuit runs, no session 2.
    assert len(logs) == 16 and not list(raw.glob("sub-01/ses-2"))
    assert (truth / "run_parameters.tsv").exists()
    assert cli.main(["identify", str(raw), "sub-01", "--out", str(tmp_path / "m")]) == 0
    assert sorted(p.name for p in (tmp_path / "m").glob("SA_*.json")) == [
        "SA_sub-01_HOR.json", "SA_sub-01_VER.json"]
