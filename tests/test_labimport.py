"""bdft.labimport: a lab's own export into the raw-data contract (issue 12, spec section 5).

The export is written by tests/lab_export.py from a cohort that the project's simulator wrote
in the contract: touch events at an irregular 60-120 Hz in pixels (origin top-left, rows
downwards), acceleration in g at 250 Hz, CSV / .mat v5 / .mat v7.3 / Parquet, lift-offs and
edge clipping. Importing it and identifying it must give the contract cohort's results.
"""

from __future__ import annotations

import gzip
import shutil
import subprocess
import sys
from pathlib import Path

import lab_export
import numpy as np
import pandas as pd
import pytest
import yaml
from bdft import cli, diagnostics, identification, io, labimport, simulate

CONFIG = cli.load_config(None)
SETTINGS = identification.IdentificationSettings.from_config(CONFIG)


@pytest.fixture(scope="module")
def contract(tmp_path_factory) -> Path:
    """Two simulated participants, identification session only, two runs per condition."""
    root = tmp_path_factory.mktemp("labimport")
    simulate.simulate_cohort({"seed": 12, "n_participants": 2, "runs_per_condition": 2,
                              "evaluation_session": False}, root / "raw", root / "truth",
                             {k: CONFIG[k] for k in ("signals", "conditions", "sessions", "step")})
    return root / "raw"


@pytest.fixture(scope="module")
def export(contract, tmp_path_factory) -> Path:
    return lab_export.write_lab_export(contract, tmp_path_factory.mktemp("lab") / "lab")


@pytest.fixture(scope="module")
def imported(export, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("imported") / "raw"
    labimport.import_cohort(export, export.parent / "format.yaml", out)
    return out


def identify(raw: Path) -> pd.DataFrame:
    """Validation (tolerant QC) and identification of every participant, as the workflow does."""
    fits = []
    for pid in sorted(p.name for p in raw.glob("sub-*")):
        windows: dict = {}
        index = io.validate_participant_runs(
            raw / pid, pid, {k: CONFIG[k] for k in ("qc", "signals", "conditions")},
            on_valid=lambda row, table, w=windows: w.update(identification.run_identification_windows(
                row, table, SETTINGS.session, SETTINGS.conditions)))
        runs = identification.identification_runs(index, SETTINGS.session, SETTINGS.conditions)
        fits.append(identification.identify_participant(runs, SETTINGS, windows=windows)[1].assign(
            n_liftoffs=runs["n_liftoffs"].to_numpy()))
    return pd.concat(fits, ignore_index=True)


# --------------------------------------------------------------------------------------------
# Units, frame, clocks: known answers


def test_screen_corners_map_to_the_contract_frame():
    screen = {"size_px": [1024, 768], "pixel_pitch_mm": 0.297, "origin": "top-left",
              "y_direction": "right", "z_direction": "down"}
    px = np.array([0.0, 1024.0, 512.0])
    rows = np.array([0.0, 768.0, 384.0])
    y, z = labimport.screen_to_contract(labimport.position_to_mm(px, "px", 0.297),
                                        labimport.position_to_mm(rows, "px", 0.297), screen)
    # top-left corner, bottom-right corner, centre; 1024 x 0.297 = 304.128 mm
    np.testing.assert_allclose(y, [-152.064, 152.064, 0.0], atol=1e-12)
    np.testing.assert_allclose(z, [114.048, -114.048, 0.0], atol=1e-12)
    centre = dict(screen, origin="centre", z_direction="up", y_direction="left")
    y, z = labimport.screen_to_contract(np.array([10.0]), np.array([5.0]), centre)
    assert (y[0], z[0]) == (-10.0, 5.0)
    np.testing.assert_allclose(labimport.position_to_mm(np.array([0.25]), "m", 0.297), [250.0])


def test_hold_delay_is_the_mean_age_of_the_last_event():
    # constant interval d: a poll at a random phase sees an event d/2 old
    assert labimport.hold_delay(np.arange(0, 10, 0.01)) == pytest.approx(0.005, rel=1e-9)
    # intervals uniform in [a, b]: E[d^2] / (2 E[d]) = (a^2 + ab + b^2) / (3 (a + b))
    rng = np.random.default_rng(0)
    a, b = 1 / 120, 1 / 60
    t = np.cumsum(rng.uniform(a, b, 200_000))
    expected = (a * a + a * b + b * b) / (3 * (a + b))  # 6.48 ms
    assert labimport.hold_delay(t) == pytest.approx(expected, rel=5e-3)  # 200k intervals


def test_held_touch_lags_by_the_hold_delay_unless_corrected(tmp_path):
    """A touch moving at constant speed v, reported at irregular 60-120 Hz events: held, it
    lags v x hold delay behind the truth; with correct_hold_delay it does not (on average)."""
    rng = np.random.default_rng(1)
    t_ev = np.cumsum(rng.uniform(1 / 120, 1 / 60, 9000))
    t_ev = t_ev[t_ev < 90.0]
    v = 100.0  # mm/s
    touch = pd.DataFrame({"t": t_ev, "y": v * t_ev, "z": 0.0 * t_ev,
                          "event": ["down"] + ["move"] * (t_ev.size - 1)})
    touch.to_csv(tmp_path / "touch.csv", index=False)
    t_m = np.arange(0, 90.0, 1 / 250)
    pd.DataFrame({"tm": t_m, "a": 0 * t_m}).to_csv(tmp_path / "motion.csv", index=False)
    fmt = {"reader": {"type": "csv"}, "output_rate_hz": 100,
           "screen": {"size_px": [1024, 768], "pixel_pitch_mm": 0.297},
           "streams": {
               "touch": {"file": "touch", "time": {"column": "t", "unit": "s"},
                         "resample": "hold",
                         "columns": {"touch_y": {"column": "y", "unit": "mm"},
                                     "touch_z": {"column": "z", "unit": "mm"}},
                         "contact": {"column": "event",
                                     "events": {"down": ["down"], "move": ["move"], "up": ["up"]}}},
               "motion": {"file": "motion", "time": {"column": "tm", "unit": "s"},
                          "resample": "bandlimited",
                          "columns": {"accel_y": {"column": "a", "unit": "g"},
                                      "accel_z": {"constant": 0},
                                      "target_y": {"constant": 0}, "target_z": {"constant": 0}}}}}
    row = {"participant_id": "sub-01", "session": "ses-1", "task": "pursuit", "axis": "y",
           "run": 1, "training": False, "path": str(tmp_path / "touch.csv"),
           "path_touch": str(tmp_path / "touch.csv"), "path_motion": str(tmp_path / "motion.csv")}
    delay = labimport.hold_delay(t_ev)
    for correct, expected_lag in ((False, delay), (True, 0.0)):
        fmt["streams"]["touch"]["correct_hold_delay"] = correct
        log, sidecar = labimport.import_run(row, fmt)
        lag = np.mean(v * log["time"].to_numpy()[100:] - log["touch_y"].to_numpy()[100:]) / v
        # the lag of 8900 polls averages the event phase; 0.3 ms is 5 % of the 6.5 ms delay
        assert lag == pytest.approx(expected_lag, abs=3e-4)
        assert sidecar["TouchHoldDelay"] == pytest.approx(delay, abs=1e-6)
        assert sidecar["TouchHoldDelayCorrected"] is correct


def test_bandlimited_resampling_of_a_sine():
    """250 Hz -> 100 Hz with a clock offset of 1.7 ms: a 2 Hz sine sampled exactly."""
    fs_in, t0 = 250.0, -0.0017
    t = t0 + np.arange(int(60 * fs_in)) / fs_in
    x = np.sin(2 * np.pi * 2.0 * t)
    grid = np.arange(0, 59.0, 0.01)
    y = labimport.bandlimited_resample(x, t0, fs_in, grid)
    inner = (grid > 1.0) & (grid < 58.0)  # away from the filter's edge transients
    # the Kaiser (beta 10) anti-alias filter passes 2 Hz within 1e-6; the cubic spline of the
    # 100 Hz sequence at 2 Hz errs by about (2 pi 2 / 100)^4 / 384 = 1.0e-6
    np.testing.assert_allclose(y[inner], np.sin(2 * np.pi * 2.0 * grid[inner]), atol=1e-5)


# --------------------------------------------------------------------------------------------
# The lab-style export


def test_export_has_what_a_lab_logs(export):
    sheet = labimport.read_run_sheet(export)
    kinds = {Path(p).suffix for p in sheet["path"]}
    assert kinds == {".csv", ".mat", ".parquet"}
    mats = [p for p in sheet["path"] if p.endswith(".mat")]
    versions = {labimport._mat_version(Path(p)) for p in mats}
    assert versions == {"5", "7.3"}
    touch = pd.read_csv(sheet.loc[sheet["path"].str.endswith(".csv"), "path_touch"].iloc[0])
    rate = 1000.0 / np.diff(touch["t_touch_ms"])
    # event times are rounded to 1 us: a 16.667 ms interval is 1e-4 off at most
    assert rate.min() >= 60 * (1 - 2e-4) and rate.max() <= 120 * (1 + 2e-4)
    assert rate.min() < 61 and rate.max() > 119  # the whole 60-120 Hz range occurs
    assert touch["touch_x_px"].min() >= 0 and (touch["touch_x_px"] % 1 == 0).all()
    assert set(touch["event"]) <= {"down", "move", "up"}


def test_every_reader_gives_the_same_run(contract, tmp_path):
    """One run exported as CSV, .mat v5, .mat v7.3 and Parquet imports to the same log."""
    logs = []
    for kind in lab_export.KINDS:
        sub = tmp_path / kind
        shutil.copytree(contract, sub / "raw")
        for pdir in (sub / "raw").glob("sub-*"):  # keep one participant's first two runs
            if pdir.name != "sub-01":
                shutil.rmtree(pdir)
        sheet = lab_export.write_lab_export(sub / "raw", sub / "lab", kinds=(kind,),
                                            liftoff_runs=0, edge_runs=0)
        rows = labimport.read_run_sheet(sheet)
        fmt = labimport.read_format(sheet.parent / "format.yaml")
        logs.append(labimport.import_run(rows.iloc[1].to_dict(), fmt)[0])
    for other in logs[1:]:
        # the same values through every reader (CSV holds the 250 Hz log to 15+ digits)
        pd.testing.assert_frame_equal(logs[0], other, check_exact=False, atol=1e-9, rtol=0)


def test_import_writes_the_contract(contract, imported, export):
    participants, sessions, files = io.scan_cohort(imported)
    assert list(participants["participant_id"]) == ["sub-01", "sub-02"]
    original = io.scan_cohort(contract)[2]
    assert len(files) == len(original)
    for run in files.to_dict("records"):
        new = io.read_run(run["log_path"])
        old = io.read_run(run["log_path"].replace(str(imported), str(contract)))
        assert list(new.columns) == list(old.columns)
        assert len(new) == len(old)
        np.testing.assert_array_equal(new["time"], old["time"])
        side = io.read_sidecar(run["sidecar_path"])
        old_side = io.read_sidecar(run["sidecar_path"].replace(str(imported), str(contract)))
        assert side["MeasurementWindow"] == old_side["MeasurementWindow"]
        assert side["Training"] == old_side["Training"]
        # acceleration: band-limited from 250 Hz; < 0.3 % of its 2.1 m/s^2 peak in the window
        w = io.window_slice(100.0, side["MeasurementWindow"])
        for a in ("accel_y", "accel_z"):
            assert np.max(np.abs(new[a][w] - old[a][w])) < 6e-3
        for t in ("target_y", "target_z"):  # from 250 Hz, 0.0001 px: well below 0.1 mm
            assert np.max(np.abs(new[t][w] - old[t][w])) < 0.1
    assert sessions["acq_date"].tolist() == io.scan_cohort(contract)[1]["acq_date"].tolist()


def test_import_is_byte_identical_on_a_rerun(export, imported, tmp_path):
    labimport.import_cohort(export, export.parent / "format.yaml", tmp_path / "again")
    for path in imported.rglob("*"):
        if path.is_file():
            assert path.read_bytes() == (tmp_path / "again" / path.relative_to(imported)).read_bytes()


def test_importer_writes_with_bdft_io_and_does_not_import_the_simulator():
    """The raw-log writer is bdft.io's (issue 24): importing bdft.labimport loads no simulator."""
    code = "import sys, bdft.labimport; print('bdft.simulate' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False"]


def test_identification_round_trip(contract, imported):
    """Importing the lab export and identifying it gives the contract cohort's parameters."""
    keys = ["participant_id", "session", "run", "condition"]
    direct = identify(contract)
    via_import = identify(imported)
    assert via_import["n_liftoffs"].max() == 2  # the export's lift-offs were bridged
    m = direct.merge(via_import, on=keys, suffixes=("_c", "_i"))
    assert len(m) == len(direct) == len(via_import) > 0
    rel = {p: np.abs(m[f"{p}_i"] / m[f"{p}_c"] - 1) for p in ("G", "omega", "zeta")}
    # Tolerances: the touch passes through 60-120 Hz events rounded to a pixel (0.3 mm) and a
    # hold (amplitude loss < 0.5 % up to the highest line) and two lift-offs are bridged in one
    # run; measured worst cases were G 1.0 %, omega 0.7 %, zeta 1.2 %, tau 0.7 ms, VAF 0.05.
    assert rel["G"].max() < 0.02
    assert rel["omega"].max() < 0.015
    assert rel["zeta"].max() < 0.025
    assert np.abs(m["tau_i"] - m["tau_c"]).max() < 1.5e-3
    assert np.abs(m["vaf_i"] - m["vaf_c"]).max() < 0.5


def test_uncorrected_hold_adds_its_delay_to_tau(contract, export, tmp_path):
    fmt = yaml.safe_load((export.parent / "format.yaml").read_text())
    fmt["streams"]["touch"]["correct_hold_delay"] = False
    (export.parent / "format_uncorrected.yaml").write_text(yaml.safe_dump(fmt))
    labimport.import_cohort(export, export.parent / "format_uncorrected.yaml", tmp_path / "raw")
    keys = ["participant_id", "session", "run", "condition"]
    m = identify(contract).merge(identify(tmp_path / "raw"), on=keys, suffixes=("_c", "_i"))
    extra = (m["tau_i"] - m["tau_c"]).median()
    # E[d^2]/(2E[d]) for intervals uniform in [1/120, 1/60] s: 6.48 ms
    assert extra == pytest.approx(0.00648, abs=1.5e-3)


# --------------------------------------------------------------------------------------------
# Bad input


def test_corrupt_source_file_is_refused_with_its_name(export, tmp_path):
    sheet = labimport.read_run_sheet(export)
    fmt = labimport.read_format(export.parent / "format.yaml")
    for suffix, data in ((".mat", b"MATLAB 5.0 MAT-file garbage" + bytes(200)),
                         (".parquet", b"PAR1 not really"),
                         (".csv", gzip.compress(b"nothing,like\n1,2\n"))):
        row = sheet[sheet["path"].str.endswith(suffix)].iloc[0].to_dict()
        bad = tmp_path / f"corrupt{suffix}"
        bad.write_bytes(data)
        row.update(path=str(bad), path_touch=str(bad), path_motion=str(bad))
        with pytest.raises(io.RawDataError) as err:
            labimport.import_run(row, fmt)
        assert str(bad) in str(err.value)


def test_truncated_touch_log_is_refused(export, tmp_path):
    """A CSV cut short still parses; the touch events then stop long before the motion log."""
    sheet = labimport.read_run_sheet(export)
    fmt = labimport.read_format(export.parent / "format.yaml")
    row = sheet[sheet["path"].str.endswith(".csv")].iloc[0].to_dict()
    text = Path(row["path_touch"]).read_bytes()
    bad = tmp_path / "touch.csv"
    bad.write_bytes(text[: len(text) // 3])
    row["path_touch"] = str(bad)
    with pytest.raises(io.RawDataError, match="s before the other streams") as err:
        labimport.import_run(row, fmt)
    assert str(bad) in str(err.value)


def test_bad_sheet_and_format_name_file_and_place(export, tmp_path):
    text = export.read_text().splitlines()
    header = text[0].split("\t")
    row = text[2].split("\t")
    row[header.index("session")] = "day1"
    bad = tmp_path / "runs.tsv"
    bad.write_text("\n".join([text[0], text[1], "\t".join(row)]) + "\n")
    with pytest.raises(io.RawDataError, match="row 3 of the run sheet is not valid at session"):
        labimport.read_run_sheet(bad)
    fmt = yaml.safe_load((export.parent / "format.yaml").read_text())
    fmt["streams"]["motion"]["columns"]["accel_y"]["unit"] = "furlong"
    (tmp_path / "format.yaml").write_text(yaml.safe_dump(fmt))
    with pytest.raises(io.RawDataError) as err:
        labimport.read_format(tmp_path / "format.yaml")
    assert str(tmp_path / "format.yaml") in str(err.value)
    assert "streams/motion/columns/accel_y" in str(err.value)


def test_missing_variable_is_named(export, tmp_path):
    fmt = yaml.safe_load((export.parent / "format.yaml").read_text())
    fmt["streams"]["motion"]["columns"]["accel_y"]["column"] = "acc_lateral"
    (tmp_path / "format.yaml").write_text(yaml.safe_dump(fmt))
    row = labimport.read_run_sheet(export).iloc[1].to_dict()
    with pytest.raises(io.RawDataError, match="no column or variable 'acc_lateral'"):
        labimport.import_run(row, labimport.read_format(tmp_path / "format.yaml"))


# --------------------------------------------------------------------------------------------
# Plausibility diagnostics on faulty exports


def _diagnose(raw: Path) -> pd.DataFrame:
    fits = identify(raw)
    frf_tables, correlations = [], {}
    for pid in sorted(p.name for p in raw.glob("sub-*")):
        windows: dict = {}
        index = io.validate_participant_runs(
            raw / pid, pid, on_valid=lambda row, table, w=windows: w.update(
                identification.run_identification_windows(row, table, SETTINGS.session, SETTINGS.conditions)))
        runs = identification.identification_runs(index, SETTINGS.session, SETTINGS.conditions)
        frf_tables.append(identification.identify_participant(runs, SETTINGS, windows=windows)[0])
        for run in runs.to_dict("records"):
            correlations[(pid, run["session"], run["run"], run["condition"])] = \
                diagnostics.input_target_correlation(windows[identification.window_key(run, "input")],
                                                     windows[identification.window_key(run, "target")])
    appendix_b = pd.read_csv(Path(__file__).parents[1] / "resources/paper/appendix_b_parameters.tsv",
                             sep="\t")
    table = diagnostics.plausibility_diagnostics(fits, pd.concat(frf_tables), correlations,
                                                 appendix_b, CONFIG["diagnostics"],
                                                 CONFIG["conditions"])
    return table, diagnostics.diagnosed(table, fits)


def test_clean_import_has_no_diagnostics(imported):
    table, flagged = _diagnose(imported)
    assert table.empty and flagged.empty


@pytest.mark.parametrize("fault, check, cause", [
    ({"flip_touch_z": True}, "touch_opposite_target", "flipped touch axis: touch_z moves opposite"),
    ({"accel_unit_scale": 9.80665}, "gain_low_frequency",
     "acceleration logged in m/s^2 but read as g"),
])
def test_faulty_export_gets_the_diagnostic_naming_the_cause(contract, tmp_path, fault, check,
                                                             cause):
    sheet = lab_export.write_lab_export(contract, tmp_path / "lab", kinds=("mat5",),
                                        faulty=["sub-02"], **fault)
    labimport.import_cohort(sheet, sheet.parent / "format.yaml", tmp_path / "raw")
    table, flagged = _diagnose(tmp_path / "raw")
    assert set(table["participant_id"]) == {"sub-02"}  # sub-01's logs are right
    mine = table[table["check"] == check]
    assert len(mine) > 0 and mine["likely_cause"].str.contains(cause, regex=False).all()
    if check == "touch_opposite_target":
        assert set(mine["condition"]) == {"VER"}  # only the vertical axis is flipped
        assert (mine["value"] < -0.9).all()
    assert set(flagged["participant_id"]) == {"sub-02"}
    assert flagged["likely_cause"].str.contains(cause, regex=False).all()
