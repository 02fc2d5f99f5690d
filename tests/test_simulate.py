"""Unit tests of bdft.simulate (the default and the Mobertz-like design)."""

from __future__ import annotations

import gzip
import json
from io import BytesIO
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from bdft import io, models, signals, simulate

REPO = Path(__file__).resolve().parents[1]

ANALYSIS = {
    "signals": {"measurement_time_s": 81.92, "forcing": None},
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


def _line_frfs(raw: Path, tp: pd.DataFrame) -> dict[int, np.ndarray]:
    bins = signals.disturbance_bins()
    out = {}
    for row in tp[(tp.condition.isin(["HOR", "VER"])) & ~tp.training
                  & (tp.session == "ses-1")].itertuples():
        path = next(raw.glob(f"sub-01/ses-1/beh/*run-{row.run:02d}_beh.tsv.gz"))
        win = _window(path)
        a = "y" if row.condition == "HOR" else "z"
        out[row.run] = (np.fft.rfft(win[f"touch_{a}"].to_numpy())[bins]
                        / np.fft.rfft(win[f"accel_{a}"].to_numpy())[bins])
    return out


ONE_SESSION = {"n_participants": 1, "evaluation_session": False, "runs_per_condition": 2}
"""One participant, session 1 only, two measurement runs per condition (and the 8 training)."""
EXACT = {"operator": {"remnant_rms_mm": 1e-9, "pursuit_latency_nonlinear": False},
         "apparatus": {"pixel_pitch_mm": 0.001, "screen_px": [4096, 4096]}}


def test_bdft_path_is_eq4_with_truth(tmp_path):
    """Without remnant, mismatch and latency nonlinearity and with a fine pixel grid the FRF
    at the lines is Eq. 4 of the truth (tolerance 2e-3: the 1 um grid and 1e-6 m/s^2 log)."""
    opts = {**EXACT, "mismatch": {"arm_mode_gain": 0.0}}
    raw, truth = _simulate(tmp_path, {**ONE_SESSION, "seed": 3, "options": opts})
    tp = pd.read_csv(truth / "run_parameters.tsv", sep="\t")
    w = signals.disturbance_table()["omega"].to_numpy()
    frfs = _line_frfs(raw, tp)
    assert len(frfs) == 4  # runs_per_condition 2: two sway and two heave runs
    for row in tp[tp.run.isin(frfs) & tp.condition.isin(["HOR", "VER"])].itertuples():
        H = models.gain_msd_delay_response(w, row.G, row.omega, row.zeta, row.tau)
        np.testing.assert_allclose(frfs[row.run], H, rtol=2e-3, atol=2e-3)
        assert row.projection_eq5_cost < 1e-8


def test_mismatch_truth_is_projection_and_true_frf(tmp_path):
    """With the arm mode the FRF at the lines is true_frf.tsv (not Eq. 4 of the truth), the
    truth of session-1 runs is still Appendix B (the Eq. 5 projection of the true dynamics),
    and the projection is closer under Eq. 5 than the Eq. 4 part it was built from."""
    opts = {**EXACT, "mismatch": {"arm_mode_gain": 0.8, "arm_mode_gain_cv": 0.0}}
    raw, truth = _simulate(tmp_path, {**ONE_SESSION, "seed": 3, "options": opts})
    tp = pd.read_csv(truth / "run_parameters.tsv", sep="\t")
    frf = pd.read_csv(truth / "true_frf.tsv", sep="\t")
    assert "Eq. 5" in (truth / "README.md").read_text()
    assert "Eq. 5" in json.loads((truth / "simulation.json").read_text())["truth_definition"]
    w = signals.disturbance_table()["omega"].to_numpy()
    ab = simulate.appendix_b()
    frfs = _line_frfs(raw, tp)
    sel = tp[tp.run.isin(frfs) & tp.condition.isin(["HOR", "VER"])].sort_values("run")
    for cond in ("HOR", "VER"):
        got = sel[sel.condition == cond][list(simulate.PARAMS)].to_numpy()
        want = ab[(ab.subject == 1) & (ab.condition == cond)][list(simulate.PARAMS)].to_numpy()
        want = want[:len(got)]  # Appendix B runs 1-2 (runs_per_condition 2)
        assert len(got) == 2
        # the chord solve stops at a relative residual of 1e-7 (or after 8 steps)
        np.testing.assert_allclose(got, want, rtol=1e-6)
    for row in sel.itertuples():
        lines = frf[(frf.run == row.run) & (frf.condition == row.condition)]
        H_true = lines.H_re.to_numpy() + 1j * lines.H_im.to_numpy()
        np.testing.assert_allclose(frfs[row.run], H_true, rtol=2e-3, atol=2e-3)
        H_eq4 = models.gain_msd_delay_response(w, row.G, row.omega, row.zeta, row.tau)
        assert np.max(np.abs(H_eq4 - H_true) / np.abs(H_true)) > 0.02  # really not Eq. 4
        part = models.gain_msd_delay_response(
            w, row.eq4_part_G, row.eq4_part_omega, row.eq4_part_zeta, row.eq4_part_tau)
        cost = simulate.eq5_cost(H_true, H_eq4)
        assert cost == pytest.approx(row.projection_eq5_cost, rel=1e-6)
        assert cost < simulate.eq5_cost(H_true, part)


def test_arm_mode_and_projection_exact_answers():
    w = np.array([0.0, 1.0, 14.0, 1e4])
    M = simulate.arm_mode_response(w, 0.5, 14.0, 0.15)
    np.testing.assert_allclose(np.abs(M[[0, 3]]), 1.0, atol=1e-3)  # 1 at DC and high frequency
    np.testing.assert_allclose(M[2], 1.5)                           # peak 1 + a at w_a, real
    wd = signals.disturbance_table()["omega"].to_numpy()
    x = {"G": 21.0, "omega": 6.0, "zeta": 0.8, "tau": 0.07}
    H = models.gain_msd_delay_response(wd, *x.values())
    proj = simulate.eq4_projection(wd, H, {"G": 25.0, "omega": 7.0, "zeta": 0.6, "tau": 0.1})
    for p in simulate.PARAMS:
        assert proj[p] == pytest.approx(x[p], rel=1e-6)
    assert proj["eq5_cost"] < 1e-6


def _scipy_projection(omega, H_true, start, iterations=12):
    """The scalar projection of simulate.py before issue 24: scipy's least_squares (TRF, Table 2
    bounds) for each weighted problem of the same IRLS, one run at a time. The reference."""
    from scipy.optimize import least_squares

    lo, hi = simulate.EQ4_LOWER, simulate.EQ4_UPPER
    x = np.clip(start, lo + 1e-9, hi - 1e-9)

    def rel(x):
        return (H_true - models.gain_msd_delay_response(omega, *x)) / H_true

    weight = np.ones(omega.size)
    best, best_cost = x, np.inf
    for _ in range(iterations):
        def resid(x, wt=weight):
            e = rel(x) * wt
            return np.concatenate([e.real, e.imag])

        def jac(x, wt=weight):
            d = -models.model_jacobian("gain_msd_delay", x, omega) / H_true[:, None] * wt[:, None]
            return np.concatenate([d.real, d.imag])
        x = least_squares(resid, x, jac=jac, bounds=(lo, hi), x_scale=np.abs(x) + 1e-3,
                          xtol=1e-10, ftol=1e-10).x
        e = np.abs(rel(x))
        cost = float(e.sum())
        improved = cost < best_cost * (1.0 - 1e-7)
        if cost < best_cost:
            best, best_cost = x, cost
        if not improved or cost < 1e-9:
            break
        weight = 1.0 / np.sqrt(np.maximum(e, 1e-8))
    return best, best_cost


KNOWN = np.array([[21.0, 6.0, 0.8, 0.07], [35.0, 7.34, 0.78, 0.11], [12.6, 10.52, 0.61, 0.11],
                  [9.16, 8.94, 0.99, 0.08], [24.3, 4.6, 1.38, 0.05]])
"""Eq. 4 sets (G, omega, zeta, tau) of Appendix B's range: G at its Table 2 limit of 35, a high
omega, a light and a heavy damping."""


def test_batched_projection_matches_the_scalar_scipy_solution():
    """eq4_projections (all rows in one numpy batch) against the former scalar scipy solution.

    Exact Eq. 4 responses return their own parameters from a start 20 % off (rtol 1e-8: the
    first, unweighted problem has zero residual, so Levenberg-Marquardt converges
    quadratically to the 1e-12 step tolerance; 1e-8 leaves room for the conditioning) at a
    cost below 1e-9. With an arm mode (a = 0.3 and 0.8) the Eq. 5 cost is no higher than
    scipy's, up to 1e-7 relative (both stop the IRLS when J improves by less than 1e-7), and
    the parameters agree to 1e-5 relative (scipy's inner solves stop at ftol 1e-10, and the
    IRLS stop rule turns such differences into at most ~1e-6 in the flattest direction; on
    the default cohort the largest was 8e-7). A row's result is bit for bit the same alone as
    in a batch."""
    w = signals.disturbance_table()["omega"].to_numpy()
    starts = KNOWN * np.array([1.2, 0.85, 1.2, 1.3])
    H = np.array([models.gain_msd_delay_response(w, *x) for x in KNOWN])
    X, cost = simulate.eq4_projections(w, H, starts)
    np.testing.assert_allclose(X, KNOWN, rtol=1e-8)
    assert (cost < 1e-9).all()
    for a in (0.3, 0.8):
        mode = {"gain": a, "omega": 14.0, "zeta": 0.15}
        H = np.array([simulate.true_response(w, dict(zip(simulate.PARAMS, x, strict=True)), mode)
                      for x in KNOWN])
        X, cost = simulate.eq4_projections(w, H, KNOWN)
        for i, x in enumerate(KNOWN):
            ref, ref_cost = _scipy_projection(w, H[i], x)
            assert cost[i] <= ref_cost * (1 + 1e-7)
            assert cost[i] == pytest.approx(simulate.eq5_cost(
                H[i], models.gain_msd_delay_response(w, *X[i])), rel=1e-12)
            np.testing.assert_allclose(X[i], ref, rtol=1e-5)
            alone, alone_cost = simulate.eq4_projections(w, H[i:i + 1], KNOWN[i:i + 1])
            assert np.array_equal(alone[0], X[i]) and alone_cost[0] == cost[i]
        assert 0.01 < cost.min() and X[1, 0] == pytest.approx(35.0)  # G held at its limit


def test_batched_chord_solve_projects_onto_its_targets():
    """eq4_parts_for_projection: the projection of each solved Eq. 4 part (times its arm mode)
    is its target to the solve's tolerance (1e-7 relative residual; 2e-7 allowed for the
    independent re-projection, which starts elsewhere), except a parameter the projection
    holds at a Table 2 limit; the returned projection and cost are those of the part."""
    w = signals.disturbance_table()["omega"].to_numpy()
    modes = np.array([[0.3, 13.0, 0.15], [0.5, 14.5, 0.15], [0.3, 12.9, 0.15],
                      [0.2, 15.0, 0.15], [0.4, 14.0, 0.15]])
    x, proj, cost = simulate.eq4_parts_for_projection(w, KNOWN, modes)
    np.testing.assert_allclose(proj, KNOWN, rtol=2e-7)
    assert not np.allclose(x, KNOWN, rtol=1e-3)  # the parts are not the targets
    H = simulate.true_responses(w, x, modes)
    again, again_cost = simulate.eq4_projections(w, H, KNOWN)
    np.testing.assert_allclose(again, KNOWN, rtol=2e-7)
    np.testing.assert_allclose(again_cost, cost, rtol=1e-6)
    one = simulate.eq4_part_for_projection(
        w, dict(zip(simulate.PARAMS, KNOWN[2], strict=True)),
        {"gain": 0.3, "omega": 12.9, "zeta": 0.15})
    np.testing.assert_array_equal([one[p] for p in simulate.PARAMS], x[2])


def test_speed_dependent_pursuit_latency_leaks_into_the_lines(tmp_path):
    """The drag latency L(v) (Fig. 9) is the only nonlinearity: it moves power into the
    disturbance lines of a no-motion pursuit run (which has no BDFT at all)."""
    app = simulate.DEFAULTS["apparatus"]
    t = np.arange(9000) / 100
    y = 70 * np.sin(1.457 * t)
    jitter = simulate.drag_latency_jitter(y, 0 * y, 100.0, app)
    assert abs(jitter.mean()) < 1e-12
    assert jitter.max() - jitter.min() == pytest.approx(
        app["drag_latency_rest_s"] - simulate.drag_latency(np.array([70 * 1.457]), app)[0], rel=5e-2)
    bins = signals.disturbance_bins()
    shares = {}
    for flag in (False, True):
        opts = {"operator": {"remnant_rms_mm": 1e-9, "pursuit_latency_nonlinear": flag},
                "apparatus": {"pixel_pitch_mm": 0.001, "screen_px": [4096, 4096]}}
        raw, _ = _simulate(tmp_path / str(flag), {"seed": 3, "n_participants": 1,
                                                  "runs_per_condition": 1, "options": opts})
        path = next(raw.glob("sub-01/ses-2/beh/*task-pursuit_acq-none_run-0[3-9]_beh.tsv.gz"))
        P = _power(_window(path)["touch_y"].to_numpy())
        shares[flag] = P[bins].sum() / P.sum()
    assert shares[False] < 1e-9          # linear: nothing but quantisation at the lines
    assert 1e-7 < shares[True] < 1e-2    # nonlinear: a small leak


def test_registration_delay_shift_exact_answer_and_small_signal_phase():
    """kappa of a 1-D sine path below the saturation speed is L' mean|u'| = L' (2/pi) A w
    exactly; and a small sine added to a large path and registered at t - d(t) (what the
    simulator does) comes out with the phase exp(-j w kappa) that the first-order derivation
    predicts (tolerance 3 % of the predicted phase shift: second-order terms and the
    interpolation)."""
    app = simulate.DEFAULTS["apparatus"]
    fs = 100.0
    t = np.arange(2**14) / fs
    big_w, A = 2 * np.pi * 8 / (len(t) / fs) * 7, 15.0     # on a bin; speed A w < 250 mm/s
    y = A * np.sin(big_w * t)
    kappa = simulate.registration_delay_shift(y, 0 * y, fs, app, "y")
    slope = -(app["drag_latency_rest_s"] - app["drag_latency_fast_s"]) / app["drag_latency_speed_mm_s"]
    assert kappa == pytest.approx(slope * 2 / np.pi * A * big_w, rel=2e-3)
    assert simulate.registration_delay_shift(y, 0 * y, fs, app, "z") == 0.0
    # small component at 2*pi*301/T rad/s (not a harmonic of the path's line 56)
    k_small = 301
    w_small = 2 * np.pi * k_small / (len(t) / fs)
    small = 0.01 * np.cos(w_small * t)
    u = y + small
    d = simulate.drag_latency_jitter(u, 0 * u, fs, app)
    registered = np.interp(t - d, t, u)
    ratio = np.fft.rfft(registered)[k_small] / np.fft.rfft(small)[k_small]
    predicted = simulate.registered_response(np.array([w_small]), np.array([1.0]), kappa)[0]
    assert np.angle(ratio) == pytest.approx(np.angle(predicted), rel=0.03)
    assert np.angle(predicted) > 0.005                     # a lead (about 0.5 degrees here)


def test_noise_free_frf_is_the_registered_true_dynamics(tmp_path):
    """With the speed-dependent latency and no remnant, the FRF at the lines is true_frf.tsv's
    H_registered (the true dynamics e^{-j w kappa}), not the unregistered H. Measured at lines
    3-10 (the two lowest carry products of the target lines, a leak no linear model has):
    the phase of FRF / H leads by 0.5-2.5 degrees, growing with frequency; FRF / H_registered
    is within 0.6 degrees, and its mean over the runs and lines is 5x closer to zero."""
    opts = {**EXACT, "operator": {**EXACT["operator"], "pursuit_latency_nonlinear": True}}
    raw, truth = _simulate(tmp_path, {**ONE_SESSION, "seed": 3, "options": opts})
    tp = pd.read_csv(truth / "run_parameters.tsv", sep="\t")
    frf = pd.read_csv(truth / "true_frf.tsv", sep="\t")
    frfs = _line_frfs(raw, tp)
    sel = tp[tp.run.isin(frfs) & tp.condition.isin(["HOR", "VER"])]
    assert (sel.registration_delay_shift_s < -5e-4).all()
    phase, phase_registered = [], []
    for row in sel.itertuples():
        lines = frf[(frf.run == row.run) & (frf.condition == row.condition)]
        H = lines.H_re.to_numpy() + 1j * lines.H_im.to_numpy()
        H_reg = lines.H_registered_re.to_numpy() + 1j * lines.H_registered_im.to_numpy()
        phase.append(np.degrees(np.angle(frfs[row.run] / H))[2:])
        phase_registered.append(np.degrees(np.angle(frfs[row.run] / H_reg))[2:])
    phase, phase_registered = np.array(phase), np.array(phase_registered)
    assert phase.mean() > 0.5
    assert np.abs(phase_registered).max() < 0.6
    assert abs(phase_registered.mean()) < phase.mean() / 5


def test_same_seed_identical_bytes(tmp_path, cohort):
    # the rerun in two processes: the same bytes whatever n_jobs
    raw2, _ = _simulate(tmp_path, {"seed": 7, "n_participants": 2, "options": {"n_jobs": 2}})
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
    text = io.format_table({"a": (q, 4), "b": (np.arange(1000), 2),
                            "c": (np.zeros(1000, dtype=np.int64), 0)})
    df = pd.read_csv(BytesIO(text), sep="\t")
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
                                    "options": {"session2": s2,
                                                # exactly Eq. 4: the truth is the drawn set
                                                "mismatch": {"arm_mode_gain": 0.0}}})
    tp = pd.read_csv(truth / "run_parameters.tsv", sep="\t")
    day2 = tp[(tp.session == "ses-2") & (tp.task == "pursuit") & ~tp.training]
    stats = simulate.population_statistics().set_index(["condition", "parameter"])["mean"]
    ab = simulate.appendix_b()
    ab1 = ab[ab.subject == 1].groupby("condition")[list(simulate.PARAMS)].mean()
    for p in simulate.PARAMS:
        np.testing.assert_allclose(day2[day2.condition == "HOR"][p], stats[("HOR", p)])
        np.testing.assert_allclose(day2[day2.condition == "VER"][p], ab1.at["VER", p])


def test_raw_files_names_every_file_the_simulator_writes(cohort, tmp_path):
    """bdft.simulate.raw_files (the simulation rule's declared outputs, from the design alone)
    is exactly what simulate_cohort writes into raw/, for the default design and for the
    Mobertz-like one (another run order, surge runs, no evaluation session)."""
    raw, _ = cohort
    written = sorted(str(p.relative_to(raw)) for p in raw.rglob("*") if p.is_file())
    declared = simulate.raw_files({"seed": 7, "n_participants": 2}, ANALYSIS)
    assert sorted(declared) == written
    assert len(declared) == 1 + 2 * (1 + 2 * 42)
    # another seed draws another run order: other file names
    assert set(simulate.raw_files({"seed": 8, "n_participants": 2}, ANALYSIS)) != set(declared)
    sim = {"seed": 3, "n_participants": 1, "design": "mobertz2017", "runs_per_condition": 1,
           "evaluation_session": False}
    analysis = {**ANALYSIS, "conditions": MOBERTZ_CONDITIONS}
    raw2, _ = _simulate(tmp_path, sim, analysis)
    assert sorted(simulate.raw_files(sim, analysis)) == sorted(
        str(p.relative_to(raw2)) for p in raw2.rglob("*") if p.is_file())
