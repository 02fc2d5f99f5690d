"""Unit tests of bdft.simulate (the default and the Mobertz-like design)."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from bdft import io, models, signals, simulate

REPO = Path(__file__).resolve().parents[1]

ANALYSIS = {
    "signals": {"measurement_time_s": 81.92, "disturbance_k6_amplitude_m": 7.568e-3},
    "sessions": {"identification": "ses-1", "evaluation": "ses-2"},
    "conditions": {
        "HOR": {"motion_axis": "y", "acceleration": "accel_y", "input": "touch_y",
                "target": "target_y"},
        "VER": {"motion_axis": "z", "acceleration": "accel_z", "input": "touch_z",
                "target": "target_z"},
    },
    "step": {"dwell_s": 3.0, "endpoint_window_s": 1.5},
}
MOBERTZ_CONDITIONS = {
    **ANALYSIS["conditions"],
    "SURGE_VER": {"motion_axis": "x", "acceleration": "accel_x", "input": "touch_z",
                  "target": "target_z"},
    "SURGE_HOR": {"motion_axis": "x", "acceleration": "accel_x", "input": "touch_y",
                  "target": "target_y"},
}
SETTINGS = {"qc": {}, "signals": ANALYSIS["signals"], "conditions": ANALYSIS["conditions"]}


def _simulate(root: Path, sim: dict, analysis: dict = ANALYSIS) -> tuple[Path, Path]:
    raw, truth = root / "raw", root / "truth"
    simulate.simulate_cohort(sim, raw, truth, analysis)
    return raw, truth


@pytest.fixture(scope="module")
def cohort(tmp_path_factory):
    root = tmp_path_factory.mktemp("sim")
    return _simulate(root, {"seed": 7, "n_participants": 2})


def _window(path: Path) -> pd.DataFrame:
    side = json.loads(Path(str(path).replace(".tsv.gz", ".json")).read_text())
    return io.measurement_window(io.read_run(path), side["SamplingFrequency"],
                                 side["MeasurementWindow"])


def _power(x: np.ndarray) -> np.ndarray:
    P = 2 * np.abs(np.fft.rfft(x)) ** 2 / x.size**2
    P[0] = 0
    return P


def test_cohort_passes_validation(cohort):
    raw, _ = cohort
    assert hasattr(io, "validate_participant_runs")
    for pid in ("sub-01", "sub-02"):
        index = io.validate_participant_runs(raw / pid, pid, SETTINGS)
        assert (index["status"] == "ok").all()
        assert len(index) == 42
    people = pd.read_csv(raw / "participants.tsv", sep="\t")
    assert list(people["participant_id"]) == ["sub-01", "sub-02"]
    for col in ("age", "sex", "height_cm", "weight_kg", "handedness", "touchscreen_years"):
        assert col in people


def test_sidecar_contents(cohort):
    raw, _ = cohort
    for js in raw.glob("sub-01/*/beh/*.json"):
        side = json.loads(js.read_text())
        assert side["SamplingFrequency"] == 100
        assert side["MeasurementWindow"] == [8.08, 90.0]
        axis = js.name.split("acq-")[1].split("_")[0]
        assert side["MotionAxis"] == (None if axis == "none" else axis)
        if side["TaskName"] == "step":
            assert side["StepDwell"] == 3.0
            assert len(side["StepEndpoints"]) == 4
    log = io.read_run(next(raw.glob("sub-01/ses-1/beh/*run-01_beh.tsv.gz")))
    assert list(log.columns) == list(io.LOG_COLUMNS)
    np.testing.assert_allclose(log["time"], np.arange(9000) / 100)
    assert len(_window(next(raw.glob("sub-01/ses-1/beh/*run-01_beh.tsv.gz")))) == 8192


def test_design_counts(cohort):
    _, truth = cohort
    design = pd.read_csv(truth / "design.tsv", sep="\t")
    for _, d in design.groupby("participant_id"):
        s1, s2 = d[d.session == "ses-1"], d[d.session == "ses-2"]
        assert len(s1) == 16 and (s1.task == "pursuit").all()
        assert s1.training.iloc[:8].all() and not s1.training.iloc[8:].any()
        assert sorted(s1[~s1.training].axis) == ["y"] * 4 + ["z"] * 4
        assert len(s2) == 26 and s2.training.iloc[:2].all() and not s2.training.iloc[2:].any()
        assert set(s2.axis.iloc[:2]) == {"none"} and list(s2.task.iloc[:2]) == ["pursuit", "step"]
        counts = s2[~s2.training].groupby(["task", "axis"]).size()
        assert len(counts) == 6 and (counts == 4).all()
    sessions = pd.read_csv(cohort[0] / "sub-01" / "sub-01_sessions.tsv", sep="\t")
    gap = np.diff(pd.to_datetime(sessions["acq_date"]).to_numpy()).astype("timedelta64[D]")
    assert 3 <= gap[0].astype(int) <= 14


def test_disturbance_and_target_only_at_their_lines(cohort):
    raw, _ = cohort
    d_bins = signals.disturbance_bins()
    for path in raw.glob("sub-01/ses-1/beh/*_beh.tsv.gz"):
        win = _window(path)
        axis = path.name.split("acq-")[1][0]
        for a in ("y", "z"):
            P = _power(win[f"accel_{a}"].to_numpy())
            if a == axis:
                others = np.delete(P, d_bins)
                assert others.max() < 1e-8 * P[d_bins].min()
            else:
                assert P.max() == 0
            Pt = _power(win[f"target_{a}"].to_numpy())
            t_bins = signals.target_bins(a)
            assert np.delete(Pt, t_bins).max() < 1e-8 * Pt[t_bins].min()


def test_truth_parameters(cohort):
    _, truth = cohort
    tp = pd.read_csv(truth / "run_parameters.tsv", sep="\t")
    for col in ("participant_id", "session", "run", "task", "axis", "condition", "G", "omega",
                "zeta", "tau", "tau_motion", "tau_bio", "tau_screen"):
        assert col in tp
    ab = simulate.appendix_b()
    hor = tp[(tp.session == "ses-1") & (tp.condition == "HOR") & (tp.axis == "y") & ~tp.training]
    got = hor[hor.participant_id == "sub-01"].sort_values("run")["G"].to_numpy()
    want = ab[(ab.subject == 1) & (ab.condition == "HOR")]["G"].to_numpy()
    np.testing.assert_allclose(got, want)
    moving = tp.dropna(subset=["tau"])
    np.testing.assert_allclose(moving.tau_motion + moving.tau_bio + moving.tau_screen, moving.tau)
    doc = json.loads((truth / "simulation.json").read_text())
    assert doc["seed"] == 7 and "options" in doc


def test_bdft_path_is_eq4_with_truth(tmp_path):
    """Without remnant and with a fine pixel grid the FRF at the lines is Eq. 4 of the truth."""
    opts = {"operator": {"remnant_rms_mm": 1e-9},
            "apparatus": {"pixel_pitch_mm": 0.001, "screen_px": [4096, 4096]}}
    raw, truth = _simulate(tmp_path, {"seed": 3, "n_participants": 1, "evaluation_session": False,
                                      "options": opts})
    tp = pd.read_csv(truth / "run_parameters.tsv", sep="\t")
    bins = signals.disturbance_bins()
    w = signals.disturbance_table()["omega"].to_numpy()
    for row in tp[(tp.condition.isin(["HOR", "VER"])) & ~tp.training].itertuples():
        path = next(raw.glob(f"sub-01/ses-1/beh/*run-{row.run:02d}_beh.tsv.gz"))
        win = _window(path)
        a = "y" if row.condition == "HOR" else "z"
        H_hat = (np.fft.rfft(win[f"touch_{a}"].to_numpy())[bins]
                 / np.fft.rfft(win[f"accel_{a}"].to_numpy())[bins])
        H = models.gain_msd_delay_response(w, row.G, row.omega, row.zeta, row.tau)
        np.testing.assert_allclose(H_hat, H, rtol=2e-3, atol=2e-3)


def test_same_seed_identical_bytes(tmp_path, cohort):
    raw2, _ = _simulate(tmp_path, {"seed": 7, "n_participants": 2})
    raw1 = cohort[0]
    files1 = sorted(p.relative_to(raw1) for p in raw1.rglob("*") if p.is_file())
    files2 = sorted(p.relative_to(raw2) for p in raw2.rglob("*") if p.is_file())
    assert files1 == files2
    for f in files1:
        assert (raw1 / f).read_bytes() == (raw2 / f).read_bytes(), f
    with gzip.open(raw1 / files1[-1]) as _:
        pass


def test_truth_not_under_raw(cohort, tmp_path):
    raw, truth = cohort
    assert raw.resolve() not in truth.resolve().parents
    with pytest.raises(ValueError, match="must not be inside"):
        simulate.simulate_cohort({"seed": 1, "n_participants": 1}, tmp_path / "raw",
                                 tmp_path / "raw" / "truth", ANALYSIS)


def test_unknown_option_is_an_error(tmp_path):
    with pytest.raises(ValueError, match="unknown simulator option 'operator.gain'"):
        simulate.resolve_options({"operator": {"gain": 1}})
    with pytest.raises(ValueError, match="unknown simulator option 'nope'"):
        simulate.simulate_cohort({"seed": 1, "options": {"nope": 1}}, tmp_path / "r",
                                 tmp_path / "t", ANALYSIS)


def test_runs_per_condition_and_no_evaluation(tmp_path):
    raw, truth = _simulate(tmp_path, {"seed": 5, "n_participants": 1, "runs_per_condition": 6,
                                      "evaluation_session": False})
    design = pd.read_csv(truth / "design.tsv", sep="\t")
    assert set(design.session) == {"ses-1"}
    assert sorted(design[~design.training].axis) == ["y"] * 6 + ["z"] * 6
    assert not (raw / "sub-01" / "ses-2").exists()
    sessions = pd.read_csv(raw / "sub-01" / "sub-01_sessions.tsv", sep="\t")
    assert list(sessions.session_id) == ["ses-1"]


def test_mobertz_design(tmp_path):
    analysis = {**ANALYSIS, "conditions": MOBERTZ_CONDITIONS}
    raw, truth = _simulate(tmp_path, {"design": "mobertz2017", "seed": 11, "n_participants": 1,
                                      "runs_per_condition": 2, "evaluation_session": False,
                                      "options": {"parameter_source": "population"}}, analysis)
    design = pd.read_csv(truth / "design.tsv", sep="\t")
    assert design.training.sum() == 2 and design.training.iloc[:2].all()
    assert sorted(design[~design.training].axis) == ["x", "x", "y", "y", "z", "z"]
    index = io.validate_participant_runs(raw / "sub-01", "sub-01",
                                         {**SETTINGS, "conditions": MOBERTZ_CONDITIONS})
    assert (index["status"] == "ok").all()
    for path in raw.glob("sub-01/ses-1/beh/*.tsv.gz"):
        assert "accel_x" in io.read_run(path).columns
    tp = pd.read_csv(truth / "run_parameters.tsv", sep="\t")
    surge = tp[tp.axis == "x"]
    assert set(surge.condition) == {"SURGE_VER", "SURGE_HOR"}
    assert json.loads(next(raw.glob("sub-01/ses-1/beh/*acq-x*.json")).read_text())[
        "MotionAxis"] == "x"


def test_population_source_and_large_cohort_draws(tmp_path):
    opts = {"parameter_source": "population",
            "population": {"between_scale": 0.0, "within_scale": 0.0}}
    stats = simulate.population_statistics()
    rows = simulate.participant_parameters(1, 0, simulate.resolve_options(opts), 0.0, stats,
                                           simulate.appendix_b())
    mean = stats[stats.condition == "HOR"].set_index("parameter")["mean"]
    np.testing.assert_allclose(rows["HOR"]["G"], mean["G"])


def test_appendix_b_imputation():
    ab = simulate.appendix_b()
    assert len(ab) == 18 * 4 * 2 and not ab[list(simulate.PARAMS)].isna().any().any()
    s8 = ab[(ab.subject == 8) & (ab.condition == "HOR")].set_index("run")
    np.testing.assert_allclose(s8.loc[1, "G"], s8.loc[[2, 3, 4], "G"].mean())
    s5 = ab[(ab.subject == 5) & (ab.condition == "VER")].set_index("run")
    assert s5.loc[2, "G"] == 15.5 and s5.loc[2, "imputed"] and s5.loc[4, "G"] == 17.5
    np.testing.assert_allclose(s5.loc[2, "omega"], s5.loc[[1, 3], "omega"].mean())
    assert not s5.loc[3, "imputed"] and s5.loc[3, "G"] == 12.54


def test_appendix_b_is_the_resources_transcription():
    """One transcription of Appendix B: the simulator's numbers (before imputation) are those
    of resources/paper/appendix_b_parameters.tsv, NA where that file has NA."""
    paper = pd.read_csv(REPO / "resources" / "paper" / "appendix_b_parameters.tsv", sep="\t")
    long = simulate.appendix_b(impute=False)
    for cond in ("HOR", "VER"):
        ours = long[long["condition"] == cond].assign(
            participant_id=lambda d: [f"sub-{s:02d}" for s in d["subject"]])
        ours = ours.set_index(["participant_id", "run"]).sort_index()
        theirs = paper.set_index(["participant_id", "run"]).sort_index()
        assert list(ours.index) == list(theirs.index)
        for p in simulate.PARAMS:
            np.testing.assert_array_equal(ours[p].to_numpy(), theirs[f"{p}_{cond}"].to_numpy(),
                                          err_msg=f"{p}_{cond}")


def test_format_table_round_trip():
    rng = np.random.default_rng(0)
    x = rng.normal(0, 300, 1000)
    q = np.rint(x * 1e4).astype(np.int64)
    text = simulate.format_table({"a": (q, 4), "b": (np.arange(1000), 2),
                                  "c": (np.zeros(1000, dtype=np.int64), 0)})
    import io as _io
    df = pd.read_csv(_io.BytesIO(text), sep="\t")
    np.testing.assert_allclose(df["a"], q / 1e4, atol=1e-12)
    np.testing.assert_allclose(df["b"], np.arange(1000) / 100)
    assert text.splitlines()[1].split(b"\t")[1] == b"0.00"


def test_session2_shrink_and_condition_scale(tmp_path):
    """Day 2 with no spread and no change: shrink 1 puts the run at the population mean,
    shrink 0 at the participant's session-1 mean (Appendix B)."""
    s2 = {"within_scale": 1.0, "within_condition_scale": {"HOR": 0.0, "VER": 0.0},
          "gain_change_mean": 0.0, "gain_change_sd": 0.0, "gain_change_override": {},
          "shrink_to_population": {"HOR": 1.0, "VER": 0.0}}
    _, truth = _simulate(tmp_path, {"seed": 3, "n_participants": 1, "runs_per_condition": 1,
                                    "options": {"session2": s2}})
    tp = pd.read_csv(truth / "run_parameters.tsv", sep="\t")
    day2 = tp[(tp.session == "ses-2") & (tp.task == "pursuit") & ~tp.training]
    stats = simulate.population_statistics().set_index(["condition", "parameter"])["mean"]
    ab = simulate.appendix_b()
    ab1 = ab[ab.subject == 1].groupby("condition")[list(simulate.PARAMS)].mean()
    for p in simulate.PARAMS:
        np.testing.assert_allclose(day2[day2.condition == "HOR"][p], stats[("HOR", p)])
        np.testing.assert_allclose(day2[day2.condition == "VER"][p], ab1.at["VER", p])
