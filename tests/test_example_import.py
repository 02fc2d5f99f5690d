"""MATLAB matrices and the lab's participants table (issue 22 items 5 and 6): ``log.motion(:,2)``
columns of .mat v5 and v7.3 files and Simulink structures with time, the format file's
participants mapping, and ``bdft example-import`` (bdft.labexample) imported and validated."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from bdft import cli, io, labexample, labimport, simulate
from shared_runs import bdft

CONFIG = cli.load_config(None)
CHECKS = {k: CONFIG[k] for k in ("qc", "signals", "conditions")}
VERSIONS = ["5", pytest.param("7.3", marks=pytest.mark.skipif(
    __import__("importlib").util.find_spec("h5py") is None, reason="h5py is not installed"))]


# --------------------------------------------------------------------------------------------
# Matrix columns, MATLAB style


N = 7  # rows: not 5, so that a transposed N x 5 matrix cannot pass for the right one
MOTION = np.arange(N * 5, dtype=float).reshape(N, 5) + 0.5  # motion[i, j] = 5 i + j + 0.5
VALUES = -np.arange(N * 3, dtype=float).reshape(N, 3)


def _mat(tmp_path, version) -> Path:
    path = tmp_path / f"log{version}.mat"
    labexample.write_mat(path, {
        "log": {"motion": MOTION},
        # a Simulink "structure with time" (To Workspace block)
        "sim": {"time": np.arange(N) / 100.0, "signals": {"values": VALUES, "dimensions": 3.0}},
    }, version)
    return path


@pytest.mark.parametrize("version", VERSIONS)
def test_matrix_columns_are_selected_matlab_style(tmp_path, version):
    path = _mat(tmp_path, version)
    assert labimport._mat_version(path) == version
    if version == "7.3":  # MATLAB's column-major storage: the N x 5 matrix is a 5 x N dataset
        import h5py

        with h5py.File(path) as fh:
            assert fh["log/motion"].shape == (5, N)
    data = labimport.read_source(path, {"type": "auto"})
    assert data["log.motion"].shape == (N, 5)
    assert data["sim.signals.values"].shape == (N, 3)
    np.testing.assert_array_equal(labimport._column(path, data, "log.motion(:,2)", "accel_y"),
                                  MOTION[:, 1])
    np.testing.assert_array_equal(labimport._column(path, data, "log.motion(:, 5)", "x"),
                                  MOTION[:, 4])
    np.testing.assert_array_equal(labimport._column(path, data, "log.motion(3,:)", "x"),
                                  MOTION[2])
    np.testing.assert_array_equal(labimport._column(path, data, "sim.signals.values(:,3)", "x"),
                                  VALUES[:, 2])
    np.testing.assert_array_equal(labimport._column(path, data, "sim.time", "time"),
                                  np.arange(N) / 100.0)
    # a vector is an N x 1 column: (:,1) is the vector itself
    np.testing.assert_array_equal(labimport._column(path, data, "sim.time(:,1)", "time"),
                                  np.arange(N) / 100.0)


def test_simulink_struct_array_signals_are_numbered(tmp_path):
    """A "structure with time" of several signals holds a 1 x 2 struct array (v5)."""
    import scipy.io

    signals = np.zeros((1, 2), dtype=[("values", object), ("label", object)])
    signals[0, 0] = (VALUES, "accel")
    signals[0, 1] = (MOTION, "target")
    scipy.io.savemat(tmp_path / "sim.mat", {"sim": {"time": np.arange(N) / 100.0,
                                                     "signals": signals}})
    data = labimport.read_source(tmp_path / "sim.mat", {"type": "mat"})
    np.testing.assert_array_equal(
        labimport._column(tmp_path / "sim.mat", data, "sim.signals(2).values(:,4)", "x"),
        MOTION[:, 3])


@pytest.mark.parametrize("version", VERSIONS)
def test_matrix_without_a_column_or_out_of_range_is_a_one_line_error(tmp_path, version):
    path = _mat(tmp_path, version)
    data = labimport.read_source(path, {"type": "auto"})
    cases = {
        "log.motion": f"accel_y: variable log.motion is a {N} x 5 matrix; select one column "
                      f"as log.motion(:,k), k = 1..5",
        "log.motion(:,6)": f"accel_y: log.motion(:,6) is out of range: log.motion is a {N} x 5 "
                           f"matrix (columns 1..5)",
        f"log.motion({N + 1},:)": f"is out of range: log.motion is a {N} x 5 matrix (rows 1..{N})",
        "sim.time(:,2)": f"sim.time(:,2) is out of range: sim.time is a vector of {N} values",
        "log.motio(:,2)": "no column or variable 'log.motio'",
    }
    for name, message in cases.items():
        with pytest.raises(io.RawDataError) as err:
            labimport._column(path, data, name, "accel_y")
        text = str(err.value)
        assert str(path) in text and message in text and "\n" not in text, text


@pytest.mark.parametrize("touch", ["csv", "mat"])
def test_commented_format_file_is_the_format_document(touch):
    import yaml

    document = labexample.format_document(touch, {"StepDwell": 3.0})
    text = labexample.format_text(document)
    assert yaml.safe_load(text) == document and text.count("\n# ") >= 5


def test_bad_selection_in_the_format_file_names_the_format_file(tmp_path):
    sheet = labexample.format_document("mat")
    sheet["streams"]["motion"]["columns"]["accel_y"]["column"] = "log.motion(:,0)"
    path = tmp_path / "format.yaml"
    path.write_text(labexample.format_text(sheet))
    with pytest.raises(io.RawDataError, match=r"streams/motion/accel_y: 'log.motion\(:,0\)': "
                                              r"MATLAB indices start at 1") as err:
        labimport.read_format(path)
    assert str(path) in str(err.value)


def test_a_matrix_is_never_flattened_into_a_stream(example, tmp_path):
    """A format naming the N x 5 matrix itself (the old reader flattened it to 5 N values) is
    refused when the run is imported."""
    text = (example / "format.yaml").read_text()
    (tmp_path / "format.yaml").write_text(text.replace("'log.motion(:,2)'", "log.motion"))
    row = labimport.read_run_sheet(example / "runs.tsv").iloc[0].to_dict()
    with pytest.raises(io.RawDataError, match=r"accel_y: variable log.motion is a 22500 x 5 "
                                              r"matrix; select one column"):
        labimport.import_run(row, labimport.read_format(tmp_path / "format.yaml"))


# --------------------------------------------------------------------------------------------
# The example export: .mat with log.motion (N x 5) and log.touch (M x 4)


@pytest.fixture(scope="module")
def simulated(tmp_path_factory) -> Path:
    """The cohort the example export is written from (the same seed and design)."""
    root = tmp_path_factory.mktemp("example_sim")
    simulate.simulate_cohort({"seed": labexample.SEED, "n_participants": 1,
                              "runs_per_condition": 1, "evaluation_session": False},
                             root / "raw", root / "truth",
                             {k: CONFIG[k] for k in ("signals", "conditions", "sessions", "step")})
    return root / "raw"


@pytest.mark.parametrize("version", VERSIONS)
def test_mat_export_with_motion_and_touch_matrices_imports_and_validates(tmp_path, simulated,
                                                                         version):
    sheet = labexample.write_example_export(tmp_path / "lab", CONFIG, n_participants=1,
                                            touch="mat", mat_version=version)
    fmt = labimport.read_format(tmp_path / "lab" / "format.yaml")
    assert fmt["streams"]["motion"]["columns"]["accel_y"]["column"] == "log.motion(:,2)"
    assert fmt["streams"]["touch"]["contact"]["column"] == "log.touch(:,4)"
    first = labimport.read_source(labimport.read_run_sheet(sheet)["path"].iloc[0],
                                  fmt["reader"])
    assert first["log.motion"].shape == (22500, 5)  # 90 s at 250 Hz
    m = first["log.touch"].shape
    assert m[1] == 4 and 60 * 90 < m[0] < 120 * 90  # events at 60-120 Hz
    labimport.import_cohort(sheet, tmp_path / "lab" / "format.yaml", tmp_path / "raw",
                            participants="participants.csv")
    result = io.judge_cohort(tmp_path / "raw", CHECKS, ("ses-1",))
    assert result["summary"]["errors"] == 0 and result["summary"]["runs"] > 0
    assert result["summary"]["runs_ok"] == result["summary"]["runs"]
    # the imported runs are the simulated ones: the same clock; within the window the
    # acceleration and target to the 100 -> 250 -> 100 Hz band-limited round trip (whose edge
    # transient reaches the window's last 0.2 s) and the target's 1e-4 px rounding, the touch
    # to its 60-120 Hz events rounded to a pixel (0.297 mm) and held
    worst: dict = {}
    for run in io.scan_cohort(tmp_path / "raw")[2].to_dict("records"):
        new = io.read_run(run["log_path"])
        old = io.read_run(run["log_path"].replace(str(tmp_path / "raw"), str(simulated)))
        np.testing.assert_array_equal(new["time"], old["time"])
        window = io.window_slice(100.0, io.read_sidecar(run["sidecar_path"])["MeasurementWindow"])
        for c in ("accel_y", "accel_z", "target_y", "target_z", "touch_y", "touch_z"):
            d = np.abs(new[c][window] - old[c][window]).to_numpy()
            for key, value in (("max", d.max()), ("inner", d[:-20].max()), ("mean", d.mean())):
                worst[c[:-2], key] = max(worst.get((c[:-2], key), 0.0), value)
    # measured: accel 2.7e-6 (1.0e-3 with the end) m/s^2 of a 2.1 m/s^2 peak; target 4e-4
    # (0.027 with the end) mm; touch 0.43 mm on average
    assert worst["accel", "inner"] < 2e-5 and worst["accel", "max"] < 5e-3
    assert worst["target", "inner"] < 2e-3 and worst["target", "max"] < 0.1
    assert worst["touch", "mean"] < 0.6


# --------------------------------------------------------------------------------------------
# bdft example-import, and the participants mapping


@pytest.fixture(scope="module")
def example(tmp_path_factory) -> Path:
    """``bdft example-import DIR``, run as a user runs it."""
    out = tmp_path_factory.mktemp("example") / "lab"
    proc = bdft("example-import", out)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith(f"wrote a lab-style export of 2 participants (20 runs) to {out}")
    return out


def test_example_command_output_imports_and_validates(example, tmp_path):
    assert sorted(p.name for p in example.iterdir()) == ["files", "format.yaml",
                                                         "participants.csv", "runs.tsv"]
    kinds = sorted({p.suffix for p in (example / "files").iterdir()})
    assert kinds == [".csv", ".mat"]
    proc = bdft("import", example / "runs.tsv", example / "format.yaml", tmp_path / "raw",
                "--participants", "participants.csv")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("imported 2 participants, 20 runs into")
    proc = bdft("validate", tmp_path / "raw")
    assert proc.returncode == 0, proc.stdout
    assert proc.stdout.splitlines()[-1].startswith(
        f"{tmp_path / 'raw'}: 2 participants, 20 runs (20 valid), 0 error(s)")
    # the participants table: the lab's columns and values mapped onto the contract's
    lab = pd.read_csv(example / "participants.csv", dtype=str)
    mapped = io.read_participants(tmp_path / "raw")
    assert list(mapped.columns) == ["participant_id", "sex", "age", "height_cm", "weight_kg",
                                    "handedness", "touchscreen_years"]
    assert mapped["participant_id"].tolist() == ["sub-" + i for i in lab["ID"]] == \
        ["sub-01", "sub-02"]
    assert mapped["sex"].tolist() == lab["gender"].map({"male": "M", "female": "F"}).tolist()
    assert mapped["handedness"].tolist() == lab["hand"].map({"right": "R", "left": "L"}).tolist()
    assert mapped["height_cm"].tolist() == lab["height"].tolist()
    # a second run refuses the non-empty directory (one line, exit 2)
    proc = bdft("example-import", example)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1
    assert "is not empty; give --force" in proc.stderr


def test_example_command_help_is_for_users():
    sub = cli.build_parser()._subparsers._group_actions[0].choices["example-import"]
    text = " ".join(sub.format_help().split())
    assert "_add_" not in text and "cmd_" not in text and "log.motion" in text
    for action in sub._actions:
        assert action.help, action.dest
        if action.option_strings and action.default not in (None, False, "==SUPPRESS=="):
            assert f"(default: {action.default})" in text, action.dest


def test_unmapped_participant_value_is_a_one_line_error(example, tmp_path):
    lab = pd.read_csv(example / "participants.csv", dtype=str)
    lab.loc[1, "gender"] = "diverse"
    shutil.copy(example / "runs.tsv", tmp_path / "runs.tsv")
    lab.to_csv(tmp_path / "participants.csv", index=False)
    mapping = labimport.read_format(example / "format.yaml")["participants"]
    with pytest.raises(io.RawDataError) as err:
        labimport.write_participants_table(tmp_path / "runs.tsv", tmp_path / "raw",
                                           "participants.csv", mapping=mapping)
    assert str(err.value) == (f"{tmp_path / 'participants.csv'}: column gender: value "
                              f"'diverse' is not in the format file's value map (male, female)")
    # the command line: one line on stderr, exit 2
    proc = bdft("import", tmp_path / "runs.tsv", example / "format.yaml", tmp_path / "raw",
                "--participants", "participants.csv")
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1
    assert "column gender: value 'diverse' is not in the format file's value map" in proc.stderr


def test_participants_mapping_errors_name_the_table(example, tmp_path):
    mapping = labimport.read_format(example / "format.yaml")["participants"]
    lab = pd.read_csv(example / "participants.csv", dtype=str)
    source = tmp_path / "participants.csv"
    lab.drop(columns="height").to_csv(source, index=False)
    with pytest.raises(io.RawDataError, match="maps column height, which the participants "
                                              "table lacks"):
        labimport.read_lab_participants(source, mapping)
    # without the mapping the lab's table lacks the contract's columns
    lab.to_csv(source, index=False)
    with pytest.raises(io.RawDataError, match="lacks the column.s. participant_id, sex"):
        labimport.read_lab_participants(source)
    # a table already in the contract passes unchanged without a mapping (the default)
    mapped = labimport.read_lab_participants(source, mapping)
    mapped.to_csv(tmp_path / "participants.tsv", sep="\t", index=False)
    again = labimport.read_lab_participants(tmp_path / "participants.tsv",
                                            labimport.read_format(
                                                example / "format.yaml")["participants"] | {
                                                "columns": {}, "values": {}, "id_prefix": ""})
    pd.testing.assert_frame_equal(again, mapped)
