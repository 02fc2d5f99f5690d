"""`bdft validate` and `bdft import` (issue 12), run as a user runs them."""

from __future__ import annotations

import json
from pathlib import Path

import cohort_factory as factory
import lab_export
import numpy as np
import yaml
from bdft import io, simulate
from shared_runs import bdft

REPO = Path(__file__).resolve().parents[1]


def test_validate_valid_cohort_exits_0_with_a_summary(tmp_path):
    raw = factory.write_cohort(tmp_path / "raw")
    proc = bdft("validate", raw)
    assert proc.returncode == 0, proc.stderr
    n = len(factory.DESIGN) * len(factory.PARTICIPANTS)
    assert proc.stdout.strip().splitlines()[-1] == (
        f"{raw}: 2 participants, {n} runs ({n} valid), 0 error(s), 0 warning(s)")


def test_validate_lists_every_error_and_exits_1(tmp_path):
    raw = factory.write_cohort(tmp_path / "raw")
    log = factory.run_files(raw, "sub-01", "ses-1", "pursuit", "y", 2)[0]
    factory.edit_log(log, lambda df: df.drop(columns="touch_y"))
    sidecar = factory.run_files(raw, "sub-02", "ses-2", "pursuit", "y", 2)[1]
    sidecar.write_text("{")
    lifted = factory.run_files(raw, "sub-02", "ses-1", "pursuit", "z", 3)[0]
    factory.edit_log(lifted, lambda df: df.assign(contact=np.where(
        (df["time"] >= 40) & (df["time"] < 40.2), 0, df["contact"])))
    proc = bdft("validate", raw)
    assert proc.returncode == 1
    lines = proc.stdout.strip().splitlines()
    errors = [line for line in lines if line.startswith("ERROR ")]
    assert len(errors) == 2
    assert any(str(log) in e and "missing column(s) touch_y" in e for e in errors)
    assert any(str(sidecar) in e and "invalid JSON" in e for e in errors)
    # the warnings summarised per kind (how many, the worst, the limit), --verbose lists them
    warnings = [line for line in lines if line.startswith("WARNING ")]
    assert len(warnings) == 1 and warnings[0].startswith(
        "WARNING 1 run(s) with bridged lift-offs: worst 0.2 s (limit ")
    assert lines[-1].endswith("2 error(s), 1 warning(s)")
    verbose = bdft("validate", raw, "--verbose").stdout.strip().splitlines()
    assert [line for line in verbose if line.startswith("WARNING ")] == [
        f"WARNING {lifted}: 1 lift-off(s) totalling 0.2 s bridged in the measurement window"]

    proc = bdft("validate", raw, "--json")
    assert proc.returncode == 1
    result = json.loads(proc.stdout)
    assert result["summary"]["errors"] == 2 and result["summary"]["warnings"] == 1
    assert {e["file"] for e in result["errors"]} == {str(log), str(sidecar)}


def test_validate_with_a_stricter_config(tmp_path):
    raw = factory.write_cohort(tmp_path / "raw")
    lifted = factory.run_files(raw, "sub-02", "ses-1", "pursuit", "z", 3)[0]
    factory.edit_log(lifted, lambda df: df.assign(contact=np.where(
        (df["time"] >= 40) & (df["time"] < 40.2), 0, df["contact"])))
    config = tmp_path / "strict.yaml"
    config.write_text(yaml.safe_dump({"cohorts": {"x": {"raw_dir": str(raw)}},
                                      "qc": {"max_liftoff_s": 0.1}}))
    proc = bdft("validate", raw, "--config", config)
    assert proc.returncode == 1
    assert f"ERROR {lifted}: finger off the screen (contact = 0) for 0.2 s" in proc.stdout


def test_validate_structural_error(tmp_path):
    raw = factory.write_cohort(tmp_path / "raw")
    (raw / "participants.tsv").unlink()
    proc = bdft("validate", raw)
    assert proc.returncode == 1
    assert f"ERROR {raw / 'participants.tsv'}: participants.tsv is missing" in proc.stdout


def test_import_command_writes_a_valid_cohort(tmp_path):
    config = yaml.safe_load((REPO / "config.yaml").read_text())
    simulate.simulate_cohort({"seed": 4, "n_participants": 1, "runs_per_condition": 1,
                              "evaluation_session": False}, tmp_path / "sim", tmp_path / "truth",
                             config)
    sheet = lab_export.write_lab_export(tmp_path / "sim", tmp_path / "lab")
    proc = bdft("import", sheet, sheet.parent / "format.yaml", tmp_path / "raw")
    assert proc.returncode == 0, proc.stderr
    n_runs = len(io.scan_cohort(tmp_path / "sim")[2])
    assert proc.stdout.startswith(f"imported 1 participants, {n_runs} runs into")
    proc = bdft("validate", tmp_path / "raw")
    assert proc.returncode == 0, proc.stdout
    assert "0 error(s)" in proc.stdout
    # the export's lift-offs are bridged, its edge clip counted: both reported as warnings
    assert "run(s) with bridged lift-offs" in proc.stdout
    assert "run(s) with touch at the screen edge" in proc.stdout


def test_import_command_names_a_corrupt_file(tmp_path):
    config = yaml.safe_load((REPO / "config.yaml").read_text())
    simulate.simulate_cohort({"seed": 4, "n_participants": 1, "runs_per_condition": 1,
                              "evaluation_session": False}, tmp_path / "sim", tmp_path / "truth",
                             config)
    sheet = lab_export.write_lab_export(tmp_path / "sim", tmp_path / "lab", kinds=("mat73",))
    victim = sorted((tmp_path / "lab" / "files").glob("*.mat"))[0]
    victim.write_bytes(victim.read_bytes()[:1000])
    proc = bdft("import", sheet, sheet.parent / "format.yaml", tmp_path / "raw")
    assert proc.returncode != 0
    assert str(victim) in proc.stderr
