"""`bdft identify` runs the workflow's checks (issue 22, item 4): the validation, the fit
classification and the plausibility checks on one participant's runs; a diagnosed condition
gets its JSON with "diagnosed": true and exit status 3; a user error is one line, exit status 2,
and leaves nothing behind.

One simulated participant with two identification runs per condition (HOR runs 10 and 12, VER
runs 9 and 11), copied and broken one way at a time, as a logger would break it.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from bdft import cli, diagnostics, simulate
from cohort_factory import edit_log, edit_sidecar, write_log

REPO = Path(__file__).resolve().parents[1]
G0 = 9.80665
HOR_RUNS, VER_RUNS = (10, 12), (9, 11)


@pytest.fixture(scope="module")
def clean_raw(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("identify_checks")
    config = yaml.safe_load((REPO / "config.yaml").read_text())
    simulate.simulate_cohort({"seed": 3, "n_participants": 1, "evaluation_session": False,
                              "runs_per_condition": 2}, root / "raw", root / "truth", config)
    truth = pd.read_csv(root / "truth" / "run_parameters.tsv", sep="\t")
    ident = truth[~truth["training"].astype(bool) & truth["condition"].isin(["HOR", "VER"])]
    for condition, runs in (("HOR", HOR_RUNS), ("VER", VER_RUNS)):
        assert tuple(sorted(ident.loc[ident["condition"] == condition, "run"])) == runs
    return root / "raw"


def _copy(clean_raw: Path, tmp_path: Path) -> Path:
    raw = tmp_path / "raw"
    shutil.copytree(clean_raw, raw)
    return raw


def _run_file(raw: Path, axis: str, run: int, suffix: str) -> Path:
    return raw / "sub-01" / "ses-1" / "beh" / f"sub-01_ses-1_task-pursuit_acq-{axis}_run-{run:02d}_beh.{suffix}"


def _identify(raw: Path, out: Path, capsys, *extra: str) -> tuple[int, str, str]:
    status = cli.main(["identify", str(raw), "sub-01", "--out", str(out), *extra])
    said = capsys.readouterr()
    return status, said.out, said.err


def _document(out: Path, condition: str) -> dict:
    return json.loads((out / f"SA_sub-01_{condition}.json").read_text())


def test_clean_participant_exits_0_undiagnosed(clean_raw, tmp_path, capsys):
    out = tmp_path / "models" / "sub-01"
    status, said, err = _identify(clean_raw, out, capsys)
    assert status == 0, err
    for condition in ("HOR", "VER"):
        doc = _document(out, condition)
        assert doc["diagnosed"] is False and doc["causes"] == []
        assert doc["n_runs"] == 2
    assert "diagnosed" not in err and "fit failed" not in err
    models = pd.read_csv(out / "models.tsv", sep="\t")
    assert not models["diagnosed"].any()
    runs = pd.read_csv(out / "runs.tsv", sep="\t")
    # the touch follows the target in every run (the flip check's statistic, written as is)
    assert (runs["input_target_correlation"] > 0.5).all()
    # the staging directory is gone
    assert sorted(p.name for p in out.parent.iterdir()) == ["sub-01"]


def test_flipped_touch_axis_exits_3_and_names_the_flip(clean_raw, tmp_path, capsys):
    raw = _copy(clean_raw, tmp_path)
    for run in VER_RUNS:  # the logger's vertical touch axis points the other way
        edit_log(_run_file(raw, "z", run, "tsv.gz"), lambda t: t.assign(touch_z=-t["touch_z"]))
    out = tmp_path / "out"
    status, said, err = _identify(raw, out, capsys)
    assert status == cli.EXIT_DIAGNOSED == 3
    for run in VER_RUNS:
        line = next(x for x in err.splitlines() if f"run {run:02d} VER: touch_opposite_target" in x)
        assert "flipped touch axis: touch_z moves opposite to target_z" in line
    assert "sub-01 VER: diagnosed (frf_phase_lowest_lines,touch_opposite_target in 2 of 2" in err
    ver, hor = _document(out, "VER"), _document(out, "HOR")
    assert ver["diagnosed"] is True and hor["diagnosed"] is False and hor["causes"] == []
    assert any(c.startswith("flipped touch axis: touch_z moves opposite") for c in ver["causes"])
    assert "DIAGNOSED, not fit for a canceller" in said.splitlines()[1]  # VER's line
    runs = pd.read_csv(out / "runs.tsv", sep="\t")
    assert (runs.loc[runs["condition"] == "VER", "input_target_correlation"] < -0.9).all()


def test_acceleration_flipped_and_logged_in_g(clean_raw, tmp_path, capsys):
    """The issue's participant: one run's acceleration sign flipped, another logged in g (exit
    0 before): both diagnosed, each warning names its run and cause, the failed fits are left
    out and said to be."""
    raw = _copy(clean_raw, tmp_path)
    edit_log(_run_file(raw, "y", 10, "tsv.gz"), lambda t: t.assign(accel_y=-t["accel_y"]))
    edit_log(_run_file(raw, "z", 11, "tsv.gz"), lambda t: t.assign(accel_z=t["accel_z"] / G0))
    out = tmp_path / "out"
    status, said, err = _identify(raw, out, capsys)
    assert status == 3
    lines = err.splitlines()
    flip = [x for x in lines if "run 10 HOR: frf_phase_lowest_lines" in x]
    assert len(flip) == 1 and "flipped acceleration axis" in flip[0] and "accel_y" in flip[0]
    unit = [x for x in lines if "run 11 VER: gain_low_frequency" in x]
    assert len(unit) == 1 and "acceleration logged in g but read as m/s^2" in unit[0]
    # no finding for the sound runs
    assert not [x for x in lines if "run 12 HOR" in x or "run 09 VER" in x]
    for doc, cause in ((_document(out, "HOR"), "flipped acceleration axis"),
                       (_document(out, "VER"), "unit error: acceleration logged in g")):
        assert doc["diagnosed"] is True and len(doc["causes"]) == 1
        assert doc["causes"][0].startswith(cause)
    # the broken runs' fits failed: left out of the SA model, and the output says so
    runs = pd.read_csv(out / "runs.tsv", sep="\t").set_index(["run", "condition"])
    for key in ((10, "HOR"), (11, "VER")):
        assert runs.loc[key, "failed"] and not runs.loc[key, "in_average"]
        assert any(f"run {key[0]:02d} {key[1]}: fit failed: " in x
                   and x.endswith("left out of the SA model") for x in lines)
    models = pd.read_csv(out / "models.tsv", sep="\t").set_index("condition")
    assert models["n_runs"].to_dict() == {"HOR": 1, "VER": 1}
    assert models.loc["HOR", "G"] == pytest.approx(runs.loc[(12, "HOR"), "G"], rel=1e-9)
    assert "SA of 1 runs (1 failed fit(s) left out)" in said


def test_fit_at_a_bound_is_named_and_failed_fits_left_out(clean_raw, tmp_path, capsys):
    """A G bound between the two HOR runs' gains (true G 29.0 and 33.9): run 12 is at it.
    With fit.low_vaf_pct 0 it is kept and named; with 100 it fails and is left out."""
    out = tmp_path / "out"
    structure = cli.load_config(None)["model"]["structures"]["gain_msd_delay"]
    assert structure["upper"] == [35.0, 15.0, 2.0, 2.0]
    config = {"model": {"structures": {"gain_msd_delay": {**structure,
                                                          "upper": [31.0, 15.0, 2.0, 2.0]}}},
              "fit": {"low_vaf_pct": 0.0}}
    (tmp_path / "kept.yaml").write_text(yaml.safe_dump(config))
    status, said, err = _identify(clean_raw, out, capsys, "--config", str(tmp_path / "kept.yaml"))
    assert status == 0, err
    at_bound = [x for x in err.splitlines() if "at a bound of the fit" in x]
    assert len(at_bound) == 1 and "run 12 HOR: G at a bound" in at_bound[0]
    assert "kept in the SA model" in at_bound[0]
    config["fit"]["low_vaf_pct"] = 100.0
    (tmp_path / "left.yaml").write_text(yaml.safe_dump(config))
    status, said, err = _identify(clean_raw, out, capsys, "--config", str(tmp_path / "left.yaml"))
    assert status == 0, err
    left = [x for x in err.splitlines() if "run 12 HOR: fit failed: G at a bound" in x]
    assert len(left) == 1 and left[0].endswith("left out of the SA model")
    runs = pd.read_csv(out / "runs.tsv", sep="\t").set_index(["run", "condition"])
    models = pd.read_csv(out / "models.tsv", sep="\t").set_index("condition")
    assert models.loc["HOR", "n_runs"] == 1 and models.loc["HOR", "n_runs_left_out"] == 1
    assert models.loc["HOR", "G"] == pytest.approx(runs.loc[(10, "HOR"), "G"], rel=1e-9)


def _rate_contradicts(raw):
    edit_sidecar(_run_file(raw, "y", 12, "json"), lambda d: d.update(SamplingFrequency=50.0))


def _window_not_t_m(raw):
    edit_sidecar(_run_file(raw, "y", 12, "json"), lambda d: d.update(MeasurementWindow=[8.08, 80.0]))


def _log_missing(raw):
    _run_file(raw, "z", 9, "tsv.gz").unlink()


def _other_rate(raw):
    """Run 12 logged at 50 Hz (every other sample, the sidecar saying so): valid, but HOR's
    runs are then at two rates and its model cannot be realised at one."""
    path = _run_file(raw, "y", 12, "tsv.gz")
    write_log(path, pd.read_csv(path, sep="\t").iloc[::2].reset_index(drop=True))
    edit_sidecar(_run_file(raw, "y", 12, "json"), lambda d: d.update(SamplingFrequency=50.0))


@pytest.mark.parametrize("corrupt, message", [
    (_rate_contradicts, "run-12_beh.tsv.gz: time is sampled at 100 Hz, not at the sidecar's "
                        "SamplingFrequency of 50 Hz"),
    (_window_not_t_m, "run-12_beh.json: measurement window [8.08, 80] s lasts 71.92 s, but "
                      "pursuit runs are analysed over 81.92 s (signals.measurement_time_s)"),
    (_log_missing, "run-09_beh.json: sidecar without log"),
    (_other_rate, "sub-01 HOR: runs logged at different rates 50, 100 Hz"),
])
def test_user_error_is_one_line_exit_2_and_leaves_nothing(clean_raw, tmp_path, capsys, corrupt,
                                                          message):
    raw = _copy(clean_raw, tmp_path)
    corrupt(raw)
    out = tmp_path / "models" / "sub-01"
    status, said, err = _identify(raw, out, capsys)
    assert status == 2
    assert len(err.splitlines()) == 1 and err.startswith("bdft identify: error: ")
    assert message in err and "Traceback" not in err
    assert said == ""
    assert not (tmp_path / "models").exists()  # no JSON, models.tsv, runs.tsv, nor directory


def test_error_keeps_earlier_outputs_as_they_were(clean_raw, tmp_path, capsys):
    out = tmp_path / "out"
    assert _identify(clean_raw, out, capsys)[0] == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    raw = _copy(clean_raw, tmp_path)
    _rate_contradicts(raw)
    assert _identify(raw, out, capsys)[0] == 2
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "raw"]


def test_causes_one_per_check_most_runs_first():
    table = pd.DataFrame({
        "participant_id": ["sub-01"] * 4, "session": ["ses-1"] * 4, "run": [1, 2, 2, 3],
        "condition": ["VER"] * 4, "check": ["delay", "gain_low_frequency", "delay", "delay"],
        "value": np.zeros(4), "likely_cause": ["clock a", "unit", "clock b", "clock b"]})
    assert diagnostics.causes(table) == {("sub-01", "VER"): ["clock b", "unit"]}
    assert diagnostics.causes(table.iloc[0:0]) == {}


def test_help_documents_the_exit_status(capsys):
    with pytest.raises(SystemExit):
        cli.main(["identify", "--help"])
    text = capsys.readouterr().out
    assert "exit status:" in text
    for status in ("0  the models are written", "2  a user error", "3  the models are written"):
        assert status in text


def test_excluded_run_is_named_with_its_reason(clean_raw, tmp_path, capsys):
    """With on_invalid_run: exclude, a run the validation refuses is left out, as the
    workflow leaves it out, and the warning names it and why."""
    raw = _copy(clean_raw, tmp_path)
    _rate_contradicts(raw)
    (tmp_path / "exclude.yaml").write_text("on_invalid_run: exclude\n")
    out = tmp_path / "out"
    status, said, err = _identify(raw, out, capsys, "--config", str(tmp_path / "exclude.yaml"))
    assert status == 0, err
    excluded = [x for x in err.splitlines() if "excluded" in x]
    assert len(excluded) == 1 and "run 12 HOR: excluded (on_invalid_run: exclude): " in excluded[0]
    assert excluded[0].endswith("not at the sidecar's SamplingFrequency of 50 Hz")
    runs = pd.read_csv(out / "runs.tsv", sep="\t")
    assert sorted(runs.loc[runs["condition"] == "HOR", "run"]) == [10]
    assert _document(out, "HOR")["n_runs"] == 1
