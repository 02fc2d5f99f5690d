"""bdft.io: reading and validating raw cohorts (spec section 2, issue 2 item 5).

Every validation case breaks a copy of one valid synthetic cohort (tests/cohort_factory.py) in
exactly one way and checks that the error names the broken file and says what is wrong.
"""

from __future__ import annotations

import gzip
import json
import shutil
from pathlib import Path

import cohort_factory as factory
import numpy as np
import pandas as pd
import pytest
from bdft import io

P = "sub-02"
PURSUIT_Y = (P, "ses-1", "pursuit", "y", 2)
NO_MOTION = (P, "ses-1", "pursuit", "none", 1)
STEP = (P, "ses-2", "step", "none", 1)


@pytest.fixture(scope="session")
def valid_cohort(tmp_path_factory) -> Path:
    return factory.write_cohort(tmp_path_factory.mktemp("valid") / "raw")


@pytest.fixture()
def cohort(valid_cohort, tmp_path) -> Path:
    """A fresh copy of the valid cohort, to be broken by one test."""
    return Path(shutil.copytree(valid_cohort, tmp_path / "raw"))


def validate(root, on_invalid="error", settings=None) -> pd.DataFrame:
    """Both stages of validation on the whole cohort: the joined run index."""
    participants, _, _ = io.scan_cohort(root)
    return pd.concat([io.validate_participant_runs(root / p, p, settings, on_invalid)
                      for p in participants["participant_id"]], ignore_index=True)


def files(root, run=PURSUIT_Y):
    return factory.run_files(root, *run)


# --------------------------------------------------------------------------------------------
# The valid cohort


def test_valid_cohort_passes_with_complete_index(cohort):
    participants, sessions, run_files = io.scan_cohort(cohort)
    assert list(participants["participant_id"]) == list(factory.PARTICIPANTS)
    assert list(participants["n_logs"]) == [len(factory.DESIGN)] * 2
    assert list(participants["sessions"]) == ["ses-1,ses-2"] * 2
    assert "handedness" in participants  # participants.tsv columns are kept
    assert set(sessions["session_id"]) == {"ses-1", "ses-2"}
    assert len(run_files) == 2 * len(factory.DESIGN)

    index = validate(cohort)
    assert list(index.columns[: len(io.RUN_INDEX_COLUMNS)]) == list(io.RUN_INDEX_COLUMNS)
    assert (index["status"] == "ok").all() and (index["reason"] == "").all()
    assert (index["n_samples"] == 9000).all()
    assert index[["participant_id", "session", "run"]].equals(
        index[["participant_id", "session", "run"]].sort_values(
            ["participant_id", "session", "run"]).reset_index(drop=True))
    by_axis = index.drop_duplicates("axis").set_index("axis")["condition"].to_dict()
    assert by_axis == {"none": "none", "y": "HOR", "z": "VER"}
    step = index[index["task"] == "step"].iloc[0]
    assert step["step_dwell"] == factory.STEP_DWELL
    assert json.loads(step["step_endpoints"]) == factory.STEP_ENDPOINTS
    assert index["step_endpoints"][index["task"] == "pursuit"].isna().all()
    assert list(index["training"]) == [d[4] for d in factory.DESIGN] * 2
    assert (index["sidecar_Apparatus"] == "SIMONA").all()  # extra sidecar keys kept
    assert (index["window_start"] == 8.08).all() and (index["window_end"] == 90.0).all()


def test_run_index_round_trip(cohort, tmp_path):
    index = validate(cohort)
    io.write_tsv(index, tmp_path / "index.tsv")
    back = io.load_run_index(tmp_path / "index.tsv")
    assert back["training"].dtype == bool
    assert len(io.analysable_runs(back, "ses-1", "pursuit")) == 4  # 2 participants x (y, z)
    window = io.measurement_window(io.read_run(back.loc[1, "log_path"]), 100.0, (8.08, 90.0))
    assert len(window) == 8192 and window["time"].iloc[0] == pytest.approx(8.08)


def test_surge_axis_needs_accel_x_and_maps_to_its_condition(tmp_path):
    design = (*factory.DESIGN, factory.SURGE_RUN)
    root = factory.write_cohort(tmp_path / "raw", participants=("sub-01",), design=design)
    settings = {"conditions": {
        "HOR": {"motion_axis": "y", "acceleration": "accel_y", "input": "touch_y", "target": "target_y"},
        "SURGE_VER": {"motion_axis": "x", "acceleration": "accel_x", "input": "touch_z", "target": "target_z"},
    }}
    index = io.validate_participant_runs(root / "sub-01", "sub-01", settings)
    surge = index[index["axis"] == "x"].iloc[0]
    assert surge["status"] == "ok" and surge["condition"] == "SURGE_VER"
    log, _ = factory.run_files(root, "sub-01", *factory.SURGE_RUN[:4])
    factory.edit_log(log, lambda df: df.drop(columns="accel_x"))
    with pytest.raises(io.RunError, match="missing column.*accel_x") as err:
        io.validate_participant_runs(root / "sub-01", "sub-01", settings)
    assert log.name in str(err.value)


def test_condition_is_the_first_with_the_axis():
    conditions = {"A": {"motion_axis": "z"}, "B": {"motion_axis": "y"}, "C": {"motion_axis": "y"}}
    assert io.condition_of("y", conditions) == "B"
    assert io.condition_of("none", conditions) == "none"
    assert io.condition_of("x", conditions) is None


# --------------------------------------------------------------------------------------------
# Run-level problems: one break per case. Each returns the file that the message must name.


def _delete(path):
    path.unlink()
    return path


def _sidecar(run, change):
    def breaker(root):
        _, sidecar = files(root, run)
        factory.edit_sidecar(sidecar, change)
        return sidecar
    return breaker


def _log(change, run=PURSUIT_Y):
    def breaker(root):
        log, _ = files(root, run)
        factory.edit_log(log, change)
        return log
    return breaker


def _set(column, rows, value):
    def change(df):
        df[column] = df[column].astype(object) if isinstance(value, str) else df[column]
        df.loc[rows, column] = value
        return df
    return change


def _time(change):
    def edit(df):
        df["time"] = change(df["time"].to_numpy())
        return df
    return edit


def _write_raw_log(text: bytes, gz: bool = True):
    def breaker(root):
        log, _ = files(root)
        log.write_bytes(gzip.compress(text) if gz else text)
        return log
    return breaker


def _invalid_json(root):
    _, sidecar = files(root)
    sidecar.write_text('{"SamplingFrequency": 100,,}')
    return sidecar


def _drop_key(key):
    def change(document):
        del document[key]
    return _sidecar(PURSUIT_Y, change)


RNG = np.random.default_rng(0)

RUN_CASES = {
    "log without sidecar": (lambda r: (_delete(files(r)[1]), files(r)[0])[1], "log without sidecar"),
    "sidecar without log": (lambda r: (_delete(files(r)[0]), files(r)[1])[1], "sidecar without log"),
    "invalid JSON": (_invalid_json, "invalid JSON"),
    "JSON not an object": (_sidecar(PURSUIT_Y, lambda d: [1, 2]), "not an object"),
    **{f"missing key {key}": (_drop_key(key), f"missing sidecar key(s) {key}")
       for key in io.SIDECAR_KEYS},
    "sampling frequency not a number": (
        _sidecar(PURSUIT_Y, lambda d: d.update(SamplingFrequency="100 Hz")), "not a positive number"),
    "training not boolean": (_sidecar(PURSUIT_Y, lambda d: d.update(Training="no")),
                             "Training 'no' is not true or false"),
    "window not a pair": (_sidecar(PURSUIT_Y, lambda d: d.update(MeasurementWindow=[8.08])),
                          "is not [start_s, end_s]"),
    "window reversed": (_sidecar(PURSUIT_Y, lambda d: d.update(MeasurementWindow=[90.0, 8.08])),
                        "ends before it starts"),
    "step endpoints malformed": (_sidecar(STEP, lambda d: d.update(StepEndpoints=[[1.0], [2, 3]])),
                                 "StepEndpoints is not a list of [y, z]"),
    "step dwell negative": (_sidecar(STEP, lambda d: d.update(StepDwell=-3)), "StepDwell -3"),
    "task name contradicts file": (_sidecar(PURSUIT_Y, lambda d: d.update(TaskName="step")),
                                   "TaskName 'step' contradicts the file name (task-pursuit)"),
    "motion axis contradicts acq-y": (_sidecar(PURSUIT_Y, lambda d: d.update(MotionAxis="z")),
                                      'MotionAxis "z" contradicts the file name (acq-y'),
    "acq-y with null motion axis": (_sidecar(PURSUIT_Y, lambda d: d.update(MotionAxis=None)),
                                    "MotionAxis null contradicts the file name"),
    "acq-none with a motion axis": (_sidecar(NO_MOTION, lambda d: d.update(MotionAxis="y")),
                                    'acq-none means MotionAxis null'),
    **{f"missing column {c}": (_log(lambda df, c=c: df.drop(columns=c)), f"missing column(s) {c}")
       for c in ("time", "target_z", "accel_y", "touch_y", "contact")},
    "non-numeric column": (_log(_set("touch_z", [40], "1,5")), "column touch_z is not numeric"),
    "NaN values": (_log(_set("touch_y", [1234, 1300, 1400], np.nan)),
                   "column touch_y has 3 NaN value(s) (first at time 12.34 s)"),
    "inf value": (_log(_set("accel_y", [2000], np.inf)), "column accel_y has 1 inf value(s)"),
    "NaN in time": (_log(_set("time", [10], np.nan)), "column time has 1 NaN value(s) (first in data row 11)"),
    "time at another rate": (lambda r: (_sidecar(PURSUIT_Y, lambda d: d.update(SamplingFrequency=200.0))(r),
                                        files(r)[0])[1],
                             "sampled at 100 Hz, not at the sidecar's SamplingFrequency of 200 Hz"),
    "time not uniform": (_log(_time(lambda t: t + RNG.uniform(-2e-3, 2e-3, len(t)) * (t > 0))),
                         "time is not uniform"),
    "time not from 0": (_log(_time(lambda t: t + 0.5)), "time starts at 0.5 s, not at 0"),
    "time going back": (_log(lambda df: df.iloc[np.r_[0:500, 501, 500, 502:len(df)]]),
                        "time is not increasing"),
    "duplicated samples": (_log(lambda df: pd.concat([df.iloc[:3001], df.iloc[3000:]])),
                           "1 duplicated sample(s) (first at time 30 s)"),
    "missing samples": (_log(lambda df: df.drop(index=range(2000, 2005))),
                        "missing samples: 5 sample(s) missing in 1 gap(s) (first after time 19.99 s)"),
    "run shorter than window": (_log(lambda df: df.iloc[:8500]),
                                "run is shorter than its measurement window"),
    "window outside run": (_sidecar(PURSUIT_Y, lambda d: d.update(MeasurementWindow=[95.0, 176.92])),
                           "lies outside the run"),
    "pursuit window not 81.92 s": (_sidecar(PURSUIT_Y, lambda d: d.update(MeasurementWindow=[10.0, 90.0])),
                                   "lasts 80 s, but pursuit runs are analysed over 81.92 s"),
    "touch_y off the screen": (_log(_set("touch_y", [100], 152.5)), "column touch_y is off the screen"),
    "touch_z off the screen": (_log(_set("touch_z", [100], -114.1)), "column touch_z is off the screen"),
    "target off the screen": (_log(_set("target_y", [100], 400.0)), "column target_y is off the screen"),
    "contact not 0/1": (_log(_set("contact", [50, 51], 2)), "column contact has 2 value(s) other than 0 or 1"),
    "acceleration implausible": (_log(_set("accel_y", [4000], 51.0)),
                                 "column accel_y exceeds 50 m/s^2 (qc.max_abs_accel) for 1 sample(s)"),
    # a lift-off longer than qc.max_liftoff_s (0.25 s) is not bridged
    "finger off inside window": (_log(_set("contact", list(range(5000, 5030)), 0)),
                                 "finger off the screen (contact = 0) for 0.3 s (30 samples, first at time 50 s), longer than qc.max_liftoff_s = 0.25 s"),
    # four bridgeable 0.24 s lift-offs: 0.96 s, more than 1 % of the 81.92 s window
    "lift-offs over 1 % of the window": (
        _log(_set("contact", [i for s in (2000, 3000, 4000, 5000) for i in range(s, s + 24)], 0)),
        "in 4 lift-off(s) totalling 0.96 s, more than qc.max_liftoff_fraction = 0.01"),
    # 2 % of the window is 164 samples; 200 samples held at the right edge
    "touch clipped at the edge": (_log(_set("touch_y", list(range(3000, 3200)), 152.064)),
                                  "touch at the screen edge (clipped) for 2.44 % of the measurement window, more than qc.max_edge_fraction = 2 %"),
    "finger off in step run": (_log(_set("contact", [8999], 0), run=STEP), "finger off the screen"),
    "not gzip": (_write_raw_log(b"time\tcontact\n0\t1\n", gz=False), "cannot read the log"),
    "empty log": (_write_raw_log(b""), "the log is empty"),
    "header only": (_write_raw_log("\t".join(io.LOG_COLUMNS).encode() + b"\n"), "no samples"),
}


@pytest.mark.parametrize("case", list(RUN_CASES))
def test_run_problem_names_file_and_problem(cohort, case):
    breaker, phrase = RUN_CASES[case]
    broken = breaker(cohort)
    with pytest.raises(io.RunError) as err:
        validate(cohort)
    message = str(err.value)
    assert broken.name in message
    assert phrase in message


@pytest.mark.parametrize("case", ["NaN values", "sidecar without log", "invalid JSON",
                                  "finger off inside window", "missing samples"])
def test_exclude_mode_records_the_run_and_its_reason(cohort, case):
    breaker, phrase = RUN_CASES[case]
    broken = breaker(cohort)
    index = validate(cohort, on_invalid="exclude")
    assert len(index) == 2 * len(factory.DESIGN)
    excluded = index[index["status"] == "excluded"]
    assert len(excluded) == 1
    row = excluded.iloc[0]
    assert (row["participant_id"], row["session"], row["run"]) == (P, "ses-1", 2)
    assert phrase in row["reason"] and row["invalid_file"] == broken.name
    table = io.excluded_runs(index)
    assert list(table.columns) == list(io.EXCLUDED_COLUMNS)
    assert table.iloc[0]["file"] == broken.name and phrase in table.iloc[0]["reason"]


def test_excluded_runs_table_is_empty_with_header_when_all_ok(cohort):
    table = io.excluded_runs(validate(cohort))
    assert table.empty and list(table.columns) == list(io.EXCLUDED_COLUMNS)


def test_unknown_on_invalid_is_rejected(cohort):
    with pytest.raises(ValueError, match="on_invalid"):
        io.validate_participant_runs(cohort / P, P, None, on_invalid="skip")


def test_time_tolerance_accepts_time_stamps_written_with_ten_digits():
    time = np.arange(200_000) / 120.0  # 1667 s at 120 Hz, written as float_format="%.10g"
    rounded = np.array([float(f"{t:.10g}") for t in time])
    io.check_time("x.tsv.gz", rounded, 120.0, 1e-6)
    with pytest.raises(io.RunError, match="sampled at 120.01 Hz"):
        io.check_time("x.tsv.gz", np.arange(1000) / 120.01, 120.0, 1e-6)


# --------------------------------------------------------------------------------------------
# Cohort-level problems: always raised, also with on_invalid == "exclude".


def _rename(run, new_name):
    def breaker(root):
        log, _ = files(root, run)
        target = log.with_name(new_name)
        log.rename(target)
        return target
    return breaker


def _table(relative, change):
    def breaker(root):
        path = root / relative
        factory.edit_table(path, change)
        return path
    return breaker


def _rename_participant(new):
    def breaker(root):
        (root / P).rename(root / new)
        return root / new
    return breaker


def _move_log_out_of_beh(root):
    log, _ = files(root)
    target = log.parent.parent / log.name
    log.rename(target)
    return target


def _stray_file(root):
    path = files(root)[0].parent / "notes.txt"
    path.write_text("run 2 was fine\n")
    return path


def _duplicate_run_number(root):
    log, sidecar = files(root)
    stem = factory.run_stem(P, "ses-1", "pursuit", "z", 2)
    shutil.copy(log, log.with_name(stem + ".tsv.gz"))
    shutil.copy(sidecar, sidecar.with_name(stem + ".json"))
    return log.with_name(stem + ".json")


def _remove_session(root):
    shutil.rmtree(root / P / "ses-1")
    factory.edit_table(root / P / f"{P}_sessions.tsv", lambda t: t[t["session_id"] != "ses-1"])
    return root / P


def _delete_file(relative):
    return lambda root: _delete(root / relative)


SESSIONS = f"{P}/{P}_sessions.tsv"
COHORT_CASES = {
    "file name pattern": (_rename(PURSUIT_Y, f"{P}_ses-1_task-pursuit_acq-y_beh.tsv.gz"),
                          "file name does not match the pattern"),
    "run number not two digits": (_rename(PURSUIT_Y, f"{P}_ses-1_task-pursuit_acq-y_run-2_beh.tsv.gz"),
                                  "run number '2' is not two or more digits"),
    "run 00": (_rename(PURSUIT_Y, f"{P}_ses-1_task-pursuit_acq-y_run-00_beh.tsv.gz"),
               "run numbers start at 01"),
    "stray file in beh": (_stray_file, "file name does not match the pattern"),
    "unknown task": (_rename(PURSUIT_Y, f"{P}_ses-1_task-tracking_acq-y_run-02_beh.tsv.gz"),
                     "task 'tracking' in the file name is not one of pursuit, step"),
    "unknown axis": (_rename(PURSUIT_Y, f"{P}_ses-1_task-pursuit_acq-roll_run-02_beh.tsv.gz"),
                     "acq 'roll' in the file name is not a motion axis"),
    "task identifier with a dash": (_rename(PURSUIT_Y, f"{P}_ses-1_task-pur-suit_acq-y_run-02_beh.tsv.gz"),
                                    "task identifier 'pur-suit' is not plain letters and digits"),
    "participant in name differs from directory": (
        _rename(PURSUIT_Y, "sub-01_ses-1_task-pursuit_acq-y_run-02_beh.tsv.gz"),
        "file name says sub-01 but the file is in the directory of sub-02"),
    "session in name differs from directory": (
        _rename(PURSUIT_Y, f"{P}_ses-2_task-pursuit_acq-y_run-07_beh.tsv.gz"),
        "file name says ses-2 but the file is in the directory of ses-1"),
    "run file outside beh": (_move_log_out_of_beh, "run file is not in sub-02/ses-<S>/beh/"),
    "run number twice in a session": (_duplicate_run_number, "run 02 of ses-1 appears twice"),
    "participant identifier not alphanumeric": (_rename_participant("sub-0_2"),
                                                "participant identifier '0_2' is not plain letters and digits"),
    "session directory identifier": (lambda r: ((r / P / "ses-1").rename(r / P / "ses-1.b"), r / P / "ses-1.b")[1],
                                     "session identifier '1.b' is not plain letters and digits"),
    "participant with logs not listed": (_table("participants.tsv", lambda t: t[t["participant_id"] != P]),
                                         "participant sub-02 has logs but is not listed"),
    "participant listed without logs": (
        _table("participants.tsv", lambda t: pd.concat([t, t.iloc[[0]].assign(participant_id="sub-03")])),
        "participant sub-03 is listed but has no directory"),
    "participant listed twice": (_table("participants.tsv", lambda t: pd.concat([t, t.iloc[[1]]])),
                                 "participant_id 'sub-02' is listed more than once"),
    "participant id not plain": (_table("participants.tsv", lambda t: t.replace({"participant_id": {P: "sub-02 "}})),
                                 "participant identifier '02 ' is not plain letters and digits"),
    "participants.tsv missing": (_delete_file("participants.tsv"), "participants.tsv is missing"),
    **{f"participants.tsv lacks {c}": (_table("participants.tsv", lambda t, c=c: t.drop(columns=c)),
                                       f"lacks the required column(s) {c}")
       for c in ("participant_id", "age", "handedness", "touchscreen_years")},
    "sessions file missing": (_delete_file(SESSIONS), "the sessions file is missing"),
    **{f"sessions file lacks {c}": (_table(SESSIONS, lambda t, c=c: t.drop(columns=c)),
                                    f"lacks the required column(s) {c}")
       for c in io.SESSION_COLUMNS},
    "session with logs not listed": (_table(SESSIONS, lambda t: t[t["session_id"] != "ses-2"]),
                                     "session ses-2 has logs but is not listed in sub-02_sessions.tsv"),
    "session listed without logs": (
        _table(SESSIONS, lambda t: pd.concat([t, pd.DataFrame({"session_id": ["ses-3"], "acq_date": ["n/a"]})])),
        "session ses-3 is listed but has no logs"),
    "session id not plain": (_table(SESSIONS, lambda t: t.replace({"session_id": {"ses-2": "ses-2_b"}})),
                             "session identifier '2_b' is not plain letters and digits"),
    "bad acquisition date": (_table(SESSIONS, lambda t: t.replace({"acq_date": {"2020-02-11": "11/02/2020"}})),
                             "acq_date '11/02/2020' is not a date"),
    "required session missing": (_remove_session, "has no logs of the required session ses-1"),
}


@pytest.mark.parametrize("case", list(COHORT_CASES))
def test_cohort_problem_names_file_and_problem_in_both_modes(cohort, case):
    breaker, phrase = COHORT_CASES[case]
    broken = breaker(cohort)
    for mode in ("error", "exclude"):
        with pytest.raises(io.CohortError) as err:
            validate(cohort, on_invalid=mode)
        message = str(err.value)
        assert broken.name in message, message
        assert phrase in message, message


@pytest.mark.parametrize("case", ["file name pattern", "stray file in beh", "unknown task",
                                  "run number twice in a session", "run file outside beh"])
def test_structural_problems_stop_participant_validation_in_exclude_mode(cohort, case):
    breaker, phrase = COHORT_CASES[case]
    broken = breaker(cohort)
    with pytest.raises(io.CohortError) as err:
        io.validate_participant_runs(cohort / P, P, None, on_invalid="exclude")
    assert broken.name in str(err.value) and phrase in str(err.value)


def test_hidden_and_unrelated_files_are_ignored(cohort):
    (cohort / "README").write_text("a cohort\n")
    (cohort / "dataset_description.json").write_text("{}")
    (files(cohort)[0].parent / ".DS_Store").write_bytes(b"\0")
    (cohort / P / "ses-1" / "notes").mkdir()
    (cohort / P / "ses-1" / "notes" / "operator.txt").write_text("ok\n")
    assert (validate(cohort)["status"] == "ok").all()


def test_combine_run_indexes_checks_participants(cohort):
    indexes = [io.validate_participant_runs(cohort / p, p) for p in factory.PARTICIPANTS]
    combined = io.combine_run_indexes(indexes[::-1], list(factory.PARTICIPANTS))
    assert list(combined["participant_id"].unique()) == list(factory.PARTICIPANTS)
    with pytest.raises(io.CohortError, match="differ from the cohort"):
        io.combine_run_indexes(indexes[:1], list(factory.PARTICIPANTS))


# --------------------------------------------------------------------------------------------
# Tolerant QC (issue 12): brief lift-offs bridged, edge clipping counted


def _kept_tables(root, settings=None):
    """Run index and the logs as validation hands them on (after any repair)."""
    kept = {}
    participants, _, _ = io.scan_cohort(root)
    index = pd.concat([io.validate_participant_runs(
        root / p, p, settings, on_valid=lambda row, table: kept.update({row["log_path"]: table}))
        for p in participants["participant_id"]], ignore_index=True)
    return index, kept


def test_brief_liftoffs_are_bridged_by_interpolation_and_recorded(cohort):
    log, _ = files(cohort)
    original = io.read_run(log)
    gaps = [range(5000, 5010), range(6000, 6015)]  # 0.10 s and 0.15 s at 100 Hz
    _log(_set("contact", [i for g in gaps for i in g], 0))(cohort)
    index, kept = _kept_tables(cohort)
    row = index[index["log_path"] == str(log)].iloc[0]
    assert row["status"] == "ok"
    assert row["n_liftoffs"] == 2
    assert row["liftoff_s"] == pytest.approx(0.25, abs=1e-12)
    others = index[index["log_path"] != str(log)]
    assert (others["n_liftoffs"] == 0).all() and (others["liftoff_s"] == 0).all()
    bridged = kept[str(log)]
    for gap in gaps:
        a, b = gap.start - 1, gap.stop  # the contact samples on either side
        for column in ("touch_y", "touch_z"):
            expected = np.interp(np.arange(gap.start, gap.stop), [a, b],
                                 original[column].to_numpy()[[a, b]])
            # exact up to float rounding: linear interpolation between the two samples
            np.testing.assert_allclose(bridged[column].to_numpy()[gap.start:gap.stop], expected,
                                       rtol=0, atol=1e-9)
    outside = np.ones(len(original), dtype=bool)
    outside[[i for g in gaps for i in g]] = False
    np.testing.assert_array_equal(bridged["touch_y"].to_numpy()[outside],
                                  original["touch_y"].to_numpy()[outside])


def test_liftoff_tolerance_zero_is_the_strict_check(cohort):
    log, _ = files(cohort)
    _log(_set("contact", list(range(5000, 5010)), 0))(cohort)
    with pytest.raises(io.RunError, match="for 10 sample\\(s\\) inside the measurement window"):
        validate(cohort, settings={"qc": {"max_liftoff_s": 0.0}})


def test_edge_fraction_recorded(cohort):
    log, _ = files(cohort)
    _log(_set("touch_y", list(range(3000, 3050)), -152.064))(cohort)  # 50 samples at the left edge
    index = validate(cohort)
    row = index[index["log_path"] == str(log)].iloc[0]
    assert row["status"] == "ok"
    assert row["edge_fraction"] == pytest.approx(50 / 8192, abs=1e-12)
    assert (index[index["log_path"] != str(log)]["edge_fraction"] == 0).all()


def test_judge_cohort_lists_every_problem_with_its_file(cohort):
    run_z = (P, "ses-1", "pursuit", "z", 3)
    log_y, _ = files(cohort)
    _log(_set("contact", list(range(5000, 5010)), 0))(cohort)  # bridged: a warning
    log_z = _log(_set("touch_z", [1234], np.nan), run=run_z)(cohort)  # an error
    sidecar = factory.run_files(cohort, "sub-01" if P == "sub-02" else "sub-02", *run_z[1:])[1]
    sidecar.write_text("{not json")  # an error in another participant
    result = io.judge_cohort(cohort)
    errors = sorted((Path(e["file"]).name, e["problem"].split(" (")[0]) for e in result["errors"])
    assert errors == sorted([(log_z.name, "column touch_z has 1 NaN value(s)"),
                             (sidecar.name, "invalid JSON")])
    assert [(Path(w["file"]).name, w["problem"]) for w in result["warnings"]] == [
        (log_y.name, "1 lift-off(s) totalling 0.1 s bridged in the measurement window")]
    kinds = result["summary"].pop("warning_kinds")
    assert result["summary"] == {"raw_dir": str(cohort), "participants": 2,
                                 "runs": 2 * len(factory.DESIGN),
                                 "runs_ok": 2 * len(factory.DESIGN) - 2, "errors": 2,
                                 "warnings": 1}
    # the warnings by kind: how many, the worst, the limit (bdft validate prints these)
    assert [(k["kind"], k["n"], k["unit"]) for k in kinds] == [("bridged lift-offs", 1, "s")]
    assert kinds[0]["worst"] == pytest.approx(0.1, abs=0.01)


# --------------------------------------------------------------------------------------------
# The raw-log writer (bdft.io.write_run_log and its parts)


def _python_text(q: int, decimals: int) -> str:
    """Python's own text of the fixed-point value q / 10^decimals."""
    whole, frac = divmod(abs(q), 10**decimals)
    return ("-" if q < 0 else "") + str(whole) + (f".{frac:0{decimals}d}" if decimals else "")


def test_fixed_point_text_is_pythons_formatting():
    """Known values and their exact text; then 2000 random integers of 1-19 digits at every
    number of decimals 0-9 against Python's own formatting."""
    known = {(0, 3): "0.000", (5, 3): "0.005", (-5, 3): "-0.005", (-1000, 3): "-1.000",
             (139203, 3): "139.203", (-2004025, 6): "-2.004025", (8999, 2): "89.99",
             (1, 0): "1", (-7, 0): "-7", (123456789012, 4): "12345678.9012",
             (2**62, 0): str(2**62), (-(10**12), 2): "-10000000000.00"}
    text = io.format_table({f"c{i}": (np.array([q]), d) for i, (q, d) in enumerate(known)})
    assert text.decode().split("\n")[1].split("\t") == list(known.values())
    rng = np.random.default_rng(24)
    q = rng.integers(-(10 ** rng.integers(1, 19, 2000)), 10 ** rng.integers(1, 19, 2000))
    q[:4] = [0, -1, 10**18, -(10**18)]
    for decimals in range(10):
        lines = io.format_table({"a": (q, decimals), "b": (q[::-1], 2)}).decode().split("\n")
        assert lines[0] == "a\tb" and lines[-1] == ""
        assert lines[1:-1] == [f"{_python_text(int(x), decimals)}\t{_python_text(int(y), 2)}"
                               for x, y in zip(q, q[::-1], strict=True)]


def test_format_table_takes_precomputed_records():
    """A column given as its records (with its end character) is written as from (q, d)."""
    q = np.arange(-50, 50) * 37
    records = io._fixed_point_chars(q, 3, "\t")
    assert records.dtype == np.uint8 and records.shape[1] % 4 == 0
    assert io.format_table({"a": records, "b": (q, 0)}) == io.format_table({"a": (q, 3),
                                                                             "b": (q, 0)})
    assert io.format_table({"a": (q[:0], 3)}) == b"a\n"


def test_write_run_log_round_trip_and_identical_bytes(tmp_path):
    """write_run_log -> bdft.io's reader gives q / 10^d exactly (to the float of the text);
    a rerun gives identical bytes; the gzip header has mtime 0 and no file name."""
    n = 9000
    t = np.arange(n)
    columns = {"time": (t, 2),
               "target_y": (np.rint(70e3 * np.sin(t / 50)).astype(np.int64), 3),
               "accel_y": (np.rint(-2e6 * np.cos(t / 7)).astype(np.int64), 6),
               "touch_y": (297 * np.rint(230 * np.sin(t / 50)).astype(np.int64), 3),
               "contact": (np.ones(n, dtype=np.int64), 0)}
    sidecar = {"SamplingFrequency": 100, "TaskName": "pursuit", "MeasurementWindow": [8.08, 90.0]}
    log = io.write_run_log(tmp_path / "a", "sub-01_ses-1_task-pursuit_acq-y_run-01_beh",
                           columns, sidecar)
    again = io.write_run_log(tmp_path / "b", log.name[:-len(".tsv.gz")], columns, sidecar)
    assert log.read_bytes() == again.read_bytes()
    head = log.read_bytes()[:10]
    assert head[:3] == b"\x1f\x8b\x08" and head[3] == 0 and head[4:8] == b"\0\0\0\0"
    run = io.read_run(log)
    assert list(run.columns) == list(columns)
    for name, (q, decimals) in columns.items():
        np.testing.assert_array_equal(run[name].to_numpy(dtype=float), q / 10**decimals)
    assert io.read_sidecar(log.with_name(log.name.replace(".tsv.gz", ".json"))) == sidecar
    assert gzip.decompress(log.read_bytes()) == io.format_table(columns)


def test_folder_archive_is_deterministic_and_extracts_to_the_same_files(tmp_path):
    folder = tmp_path / "raw"
    (folder / "sub-01" / "ses-1").mkdir(parents=True)
    (folder / "participants.tsv").write_text("participant_id\nsub-01\n")
    (folder / "sub-01" / "ses-1" / "run-01_beh.tsv.gz").write_bytes(b"\x1f\x8b payload")
    first, second = tmp_path / "a.tar", tmp_path / "b.tar"
    io.write_folder_archive(folder, first)
    import os

    os.utime(folder / "participants.tsv", (1, 1))  # another mtime: the same bytes
    io.write_folder_archive(folder, second)
    assert first.read_bytes() == second.read_bytes()
    assert not list(tmp_path.glob("*.partial"))
    out = io.extract_folder_archive(first, tmp_path / "out")
    files = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    assert files == ["participants.tsv", "sub-01/ses-1/run-01_beh.tsv.gz"]
    assert (out / "sub-01/ses-1/run-01_beh.tsv.gz").read_bytes() == b"\x1f\x8b payload"


def test_folder_archive_refuses_a_member_outside_its_folder(tmp_path):
    import tarfile
    from io import BytesIO

    bad = tmp_path / "bad.tar"
    with tarfile.open(bad, "w") as tar:
        info = tarfile.TarInfo("../escape.txt")
        info.size = 1
        tar.addfile(info, BytesIO(b"x"))
    with pytest.raises(io.RawDataError, match="bad.tar.*unsafe member"):
        io.extract_folder_archive(bad, tmp_path / "out")
    assert not (tmp_path / "escape.txt").exists()
