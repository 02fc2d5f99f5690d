"""Unit tests of bdft.cancel (Eq. 1, Eq. 6, Eq. 5.8, step endpoints, gain sweep, adaptive)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from bdft import cancel, models, signals
from scipy import signal as sg

FS = 100.0
DURATION = 90.0
T_M = signals.MEASUREMENT_TIME_S
STRUCTURE = "gain_msd_delay"
TRUE = {"G": 20.0, "omega": 7.0, "zeta": 0.7, "tau": 0.045}
N = int(DURATION * FS)
TIME = np.arange(N) / FS
WINDOW = slice(int(round((DURATION - T_M) * FS)), int(round((DURATION - T_M) * FS)) + 8192)
LINES = signals.disturbance_bins()


def _lag(x, tc):
    b, a = sg.bilinear([1.0], [tc * tc, 2 * tc, 1.0], FS)
    return sg.lfilter(b, a, x)


def simulate_pursuit(params=TRUE, remnant_mm=0.0, seed=0):
    """A pursuit run: cognitive tracking of the Table 1 target + exact steady-state feedthrough
    H(j w) of ``params`` at the disturbance lines + optional band-limited remnant."""
    table = signals.disturbance_table()
    a = signals.disturbance_acceleration(TIME, table)
    H = models.frequency_response(STRUCTURE, params, table["omega"].to_numpy())
    u_fd = -signals.multisine(TIME, table["accel_amplitude"].to_numpy() * np.abs(H),
                              table["omega"].to_numpy(), table["phase"].to_numpy() + np.angle(H))
    target = signals.target_signal(TIME, "y")
    rng = np.random.default_rng(seed)
    noise = _lag(rng.standard_normal(N), 0.2)
    noise *= remnant_mm / noise.std() if remnant_mm else 0.0
    return _lag(target, 0.15) + u_fd + noise, a


def reductions(u, a, params):
    U, A = cancel.window_spectrum(u, WINDOW), cancel.window_spectrum(a, WINDOW)
    fd = cancel.pursuit_reduction_frequency_domain(U, A, LINES, 8192, FS, STRUCTURE, params)
    td = cancel.pursuit_reduction_time_domain(
        u, a, WINDOW, LINES, models.discretise(STRUCTURE, params, FS))
    return fd, td


def test_true_model_removes_the_disturbance_line_variance():
    u, a = simulate_pursuit()
    fd, td = reductions(u, a, TRUE)
    # noise-free run, true model: issue 5 item 7 asks for >= 99.9 % in both implementations
    assert fd >= 99.9
    assert td >= 99.9


def test_zero_model_gives_zero_reduction():
    u, a = simulate_pursuit(remnant_mm=2.0)
    fd, td = reductions(u, a, {**TRUE, "G": 0.0})
    assert fd == pytest.approx(0.0, abs=1e-9)
    assert td == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("model", [
    {"G": 17.0, "omega": 6.5, "zeta": 0.8, "tau": 0.035},
    {"G": 24.0, "omega": 8.0, "zeta": 0.6, "tau": 0.06},
    {"G": 20.0, "omega": 7.0, "zeta": 0.7, "tau": 0.045},
])
def test_time_and_frequency_domain_agree_on_a_realistic_run(model):
    u, a = simulate_pursuit(remnant_mm=3.0, seed=3)
    fd, td = reductions(u, a, model)
    assert 50.0 < fd < 100.0
    assert abs(fd - td) < 0.5  # percentage points (issue 5 item 1)


def test_eq_5_8_is_minus_eq_6_and_share():
    u, a = simulate_pursuit(remnant_mm=3.0)
    U, A = cancel.window_spectrum(u, WINDOW), cancel.window_spectrum(a, WINDOW)
    omega = cancel.bin_omega(8192, FS)[LINES]
    U_can = cancel.cancelled_spectrum(U[LINES], A[LINES],
                                      models.frequency_response(STRUCTURE, TRUE, omega))
    eq6 = cancel.feedthrough_variance_reduction(U[LINES], U_can)
    eq58 = cancel.feedthrough_error_variance_change(-U[LINES], -U_can)
    assert eq58 == pytest.approx(-eq6, rel=1e-12)
    # share: the line variance over the window variance, from the normalised DFT
    share = cancel.feedthrough_share(U, LINES)
    assert share == pytest.approx(100 * cancel.line_variance(U[LINES]) / np.var(u[WINDOW]),
                                  rel=1e-9)


def test_cross_run_matrix_own_model_is_best_and_positions():
    rows, fits = [], []
    for run, g in ((9, 15.0), (10, 20.0), (11, 25.0)):
        p = {**TRUE, "G": g}
        u, a = simulate_pursuit(p)
        U, A = cancel.window_spectrum(u, WINDOW), cancel.window_spectrum(a, WINDOW)
        for n in LINES:
            rows.append({"run": run, "n": n, "omega": n * 2 * np.pi / T_M, "U_re": U[n].real,
                         "U_im": U[n].imag, "A_re": A[n].real, "A_im": A[n].imag})
        fits.append({"run": run, **p, "var_e": 100.0, "var_e_fd": g / 10})
    m = cancel.cross_run_matrix(pd.DataFrame(rows), pd.DataFrame(fits), {**TRUE, "G": 20.0},
                                None, STRUCTURE)
    own = m[m["model"] == m["run"].astype(str)]
    assert (own["change_pct"] < -99.9).all()
    assert len(m) == 3 * 3 + 3  # three run models and the SA row, any number of runs works
    # a model with half the gain leaves a quarter of the variance: -75 %
    cell = m[(m["model"] == "9") & (m["run"] == 11)]["change_pct"].iloc[0]
    assert cell == pytest.approx(100 * ((25 - 15) ** 2 / 25**2 - 1), abs=0.1)
    pos = cancel.order_positions(m)
    assert pos.loc[pos["run"] == 11, "share_position"].unique().tolist() == [1]
    assert pos.loc[pos["run"] == 9, "run_position"].unique().tolist() == [1]


def _step_run(feedthrough_params=None, noise_mm=0.3, seed=0):
    """Step run: target jumps between 4 endpoints every 3 s; input follows with a lag."""
    rng = np.random.default_rng(seed)
    endpoints = np.array([[-80.0, 60.0], [80.0, 60.0], [-80.0, -60.0], [80.0, -60.0]])
    seq = np.resize(np.arange(4), 30)
    target = np.repeat(endpoints[seq], int(3 * FS), axis=0)[:N]
    a = signals.disturbance_acceleration(TIME)
    u = _lag(target[:, 0], 0.12) + noise_mm * _lag(rng.standard_normal(N), 0.05) / 0.3
    if feedthrough_params is not None:
        u = u + models.apply_realisation(models.discretise(STRUCTURE, feedthrough_params, FS), a)
    windows = cancel.endpoint_windows(target, FS, 3.0, 1.5, endpoints.tolist())
    return u, a, windows


def test_endpoint_windows_are_the_last_part_of_each_dwell():
    _, _, w = _step_run()
    assert w.shape == (30, 3)
    assert (w[:, 1] - w[:, 0] == 150).all()
    assert (w[:, 1] % 300 == 0).all()  # each ends at a jump (or the end of the run)
    assert w[:8, 2].tolist() == [0, 1, 2, 3, 0, 1, 2, 3]
    # no jumps: cut by StepDwell
    flat = np.zeros((N, 2))
    w2 = cancel.endpoint_windows(flat, FS, 3.0, 1.5, [[0.0, 0.0]])
    assert w2.shape == (30, 3)


def test_step_without_feedthrough_cancellation_only_adds_error():
    u, a, w = _step_run(feedthrough_params=None)
    off = cancel.mean_endpoint_sd(u, w)
    for params in (TRUE, {"G": 12.0, "omega": 8.0, "zeta": 0.9, "tau": 0.03}):
        y = models.apply_realisation(models.discretise(STRUCTURE, params, FS), a)
        assert cancel.mean_endpoint_sd(u - y, w) > off


def test_gain_sweep_optimum_on_a_constructed_case():
    osfa = {"G": 20.0, "omega": 7.0, "zeta": 0.7, "tau": 0.045}
    true_gain = 6.0  # the step-task feedthrough has 30 % of the OSFA gain
    u, a, w = _step_run(feedthrough_params={**osfa, "G": true_gain})
    y = models.apply_realisation(models.discretise(STRUCTURE, osfa, FS), a)
    gains = cancel.gain_sweep_grid(osfa["G"], 1.25, 51)
    sds = cancel.gain_sweep_sd(u, y, osfa["G"], gains, w)
    sweep = pd.DataFrame({"condition": "HOR", "G": gains, "sd_mm": sds})
    opt = cancel.gain_optimum(sweep).iloc[0]
    step = gains[1] - gains[0]
    assert abs(opt["G_opt"] - true_gain) <= step + 1e-9
    assert opt["change_vs_off_pct"] < -50.0
    assert sds[0] == pytest.approx(cancel.mean_endpoint_sd(u, w))


def test_adaptive_canceller_is_causal_and_improves_a_mistuned_prior():
    u, a = simulate_pursuit(remnant_mm=2.0)
    prior = {"G": 14.0, "omega": 7.5, "zeta": 0.8, "tau": 0.035}
    real = models.discretise(STRUCTURE, prior, FS)
    u_can, theta = cancel.adaptive_cancel(u, a, real, 0.999)
    U = cancel.window_spectrum(u, WINDOW)[LINES]
    adaptive = cancel.feedthrough_variance_reduction(U, cancel.window_spectrum(u_can, WINDOW)[LINES])
    fixed = cancel.pursuit_reduction_time_domain(u, a, WINDOW, LINES, real)
    assert adaptive > fixed + 2.0
    # a prior that differs only in G: the gain factor converges to the ratio of the gains
    _, theta = cancel.adaptive_cancel(u, a, models.discretise(STRUCTURE, {**TRUE, "G": 14.0}, FS),
                                      0.999)
    assert np.median(theta[WINDOW, 0]) == pytest.approx(TRUE["G"] / 14.0, rel=0.05)
    # causality: changing the future does not change the past output
    u2 = u.copy()
    u2[5000:] += 100.0
    u_can2, _ = cancel.adaptive_cancel(u2, a, real, 0.999)
    np.testing.assert_array_equal(u_can2[:5000], u_can[:5000])


def test_delay_mismatch_lowers_the_reduction():
    u, a = simulate_pursuit()
    U, A = cancel.window_spectrum(u, WINDOW), cancel.window_spectrum(a, WINDOW)
    red = [cancel.pursuit_reduction_frequency_domain(
        U, A, LINES, 8192, FS, STRUCTURE, cancel.delay_mismatched(STRUCTURE, TRUE, dm / 1000))
        for dm in (-50, -20, 0, 20, 50)]
    assert red[2] == max(red)
    assert red[0] < red[1] < red[2] > red[3] > red[4]


def test_features_round_trip_and_cohort_tables(tmp_path):
    """Hand-made evaluation logs -> npz features -> pursuit and step tables."""
    import json

    from bdft import io

    conditions = {"HOR": {"motion_axis": "y", "acceleration": "accel_y", "input": "touch_y",
                          "target": "target_y"}}
    rows = []

    def write(task, axis, run, u, a, target_yz, extra):
        df = pd.DataFrame({"time": TIME, "target_y": target_yz[:, 0], "target_z": target_yz[:, 1],
                           "accel_y": a, "accel_z": 0.0, "touch_y": u, "touch_z": 0.0,
                           "contact": 1})
        log = tmp_path / f"sub-01_ses-2_task-{task}_acq-{axis}_run-{run:02d}_beh.tsv.gz"
        side = log.with_name(log.name.replace(".tsv.gz", ".json"))
        df.to_csv(log, sep="\t", index=False, compression="gzip")
        window = [DURATION - T_M, DURATION] if task == "pursuit" else [0.0, DURATION]
        side.write_text(json.dumps({"SamplingFrequency": FS, "MeasurementWindow": window, **extra}))
        rows.append({"participant_id": "sub-01", "session": "ses-2", "task": task, "axis": axis,
                     "run": run, "condition": "HOR" if axis == "y" else "none",
                     "training": False, "log_path": str(log), "sidecar_path": str(side),
                     "sampling_frequency": FS, "window_start": window[0],
                     "window_end": window[1], "status": "ok"})

    u, a = simulate_pursuit(remnant_mm=1.0)
    target = np.column_stack([signals.target_signal(TIME, "y"), signals.target_signal(TIME, "z")])
    write("pursuit", "y", 1, u, a, target, {})
    step_u, step_a, _ = _step_run(feedthrough_params={**TRUE, "G": 5.0})
    endpoints = [[-80.0, 60.0], [80.0, 60.0], [-80.0, -60.0], [80.0, -60.0]]
    step_target = np.repeat(np.array(endpoints)[np.resize(np.arange(4), 30)], 300, axis=0)
    extra = {"StepDwell": 3.0, "StepEndpoints": endpoints}
    write("step", "y", 2, step_u, step_a, step_target, extra)
    write("step", "none", 3, step_u - models.apply_realisation(
        models.discretise(STRUCTURE, {**TRUE, "G": 5.0}, FS), step_a), 0 * step_a, step_target,
        extra)
    arrays = cancel.extract_evaluation_features(pd.DataFrame(rows), "ses-2", conditions, 3.0, 1.5,
                                                io.read_run, io.read_sidecar)
    path = tmp_path / "sub-01_evaluation.npz"
    cancel.write_evaluation_features(path, arrays)
    runs = cancel.read_evaluation_features(path)
    assert sorted((r["task"], r["kind"]) for r in runs) == [
        ("pursuit", "motion"), ("step", "motion"), ("step", "nomotion")]
    table = pd.DataFrame([
        {"level": "SA", "participant_id": "sub-01", "condition": "HOR", **TRUE},
        {"level": "OSFA", "participant_id": "all", "condition": "HOR", **TRUE, "G": 25.0},
    ])
    pursuit, delay, psd = cancel.pursuit_tables(
        {"sub-01": runs}, table, STRUCTURE, conditions, T_M, LINES, {"HOR": signals.target_bins("y")},
        0.999, [-20, 0, 20])
    sa = pursuit[pursuit["model"] == "SA"].iloc[0]
    assert sa["reduction_pct"] > 99.0  # the true model; float32 storage costs < 1 pp
    assert abs(sa["reduction_pct"] - sa["reduction_td_pct"]) < 0.5
    assert len(delay) == 2 * 3 and psd["is_target"].sum() == 3
    ep, sweep, optimum, trace = cancel.step_tables({"sub-01": runs}, table, STRUCTURE, conditions,
                                                   0.999, 1.25, 26)
    off = ep[ep["cancellation"] == "off"]["sd_mm"].mean()
    nomotion = ep[ep["cancellation"] == "nomotion"]["sd_mm"].mean()
    assert nomotion < off  # the no-motion run is the motion run without its feedthrough
    assert optimum.iloc[0]["G_opt"] == pytest.approx(5.0, abs=25.0 * 1.25 / 25 + 1e-9)
    assert set(trace["condition"]) == {"HOR"}
    # a design whose step runs have no motion (a lab's own; the cohort of tests/cohort_factory)
    # has no sweep: each table is written with the columns it has when it has rows, and reads
    # back as a table without rows (a header-less file cannot be read: the scorecard failed)
    still = [r for r in runs if r["kind"] == "nomotion"]
    tables = cancel.step_tables({"sub-01": still}, table, STRUCTURE, conditions, 0.999, 1.25, 26)
    for full, empty in zip((ep, sweep, optimum, trace), tables[:4], strict=True):
        if empty is tables[0]:
            assert len(empty) and set(empty["cancellation"]) == {"nomotion"}
            continue
        # the trace has a column per model level the cohort has (here no PP): its empty form
        # has every level's
        assert empty.empty and set(full.columns) <= set(empty.columns)
        assert empty is tables[3] or list(empty.columns) == list(full.columns)
        path = tmp_path / "empty.tsv"
        empty.to_csv(path, sep="\t", index=False)
        assert list(pd.read_csv(path, sep="\t").columns) == list(empty.columns)
    assert list(cancel.step_tables({}, table, STRUCTURE, conditions, 0.999, 1.25, 26)[0].columns
                ) == list(ep.columns)


def _rls_loop(y, phi, lam, theta0, p0):
    """Textbook per-sample RLS (Ljung 1999, Eq. 11.12), the reference for the batch form."""
    theta, P = np.array(theta0, float), np.array(p0, float)
    out = np.empty_like(phi)
    for i in range(len(y)):
        out[i] = theta
        Pf = P @ phi[i]
        k = Pf / (lam + phi[i] @ Pf)
        theta = theta + k * (y[i] - phi[i] @ theta)
        P = (P - np.outer(k, Pf)) / lam
    return out


def test_batch_rls_equals_the_per_sample_recursion():
    rng = np.random.default_rng(3)
    phi = rng.standard_normal((3000, 2)) * [1.0, 10.0]
    y = phi @ [1.3, -0.02] + 0.1 * rng.standard_normal(3000)
    p0 = np.diag([1e-3, 1e-5])
    batch = cancel.recursive_least_squares(y, phi, 0.999, np.array([1.0, 0.0]), p0)
    loop = _rls_loop(y, phi, 0.999, [1.0, 0.0], p0)
    # Same estimator, different rounding order: agreement to 1e-8 of the parameter scale.
    np.testing.assert_allclose(batch, loop, rtol=0, atol=1e-8 * np.abs(loop).max())
    assert batch[0].tolist() == [1.0, 0.0]  # causal: the first estimate is the prior


def test_endpoint_sd_pooled_and_within_window():
    """Two dwells at one location, each a constant offset plus a +-1 mm square wave: within a
    window the SD is that of the wave; pooled it also holds the offsets (+-2 mm), which no
    model can cancel."""
    wave = np.tile([1.0, -1.0], 50)  # 100 samples, SD (ddof 1) = sqrt(100/99)
    u = np.concatenate([2.0 + wave, -2.0 + wave])
    windows = np.array([[0, 100, 0], [100, 200, 0]])
    within = cancel.endpoint_sd(u, windows, "within_window")[0]
    pooled = cancel.endpoint_sd(u, windows, "pooled")[0]
    assert within == pytest.approx(np.sqrt(100 / 99))
    assert pooled == pytest.approx(np.std(u, ddof=1))
    assert pooled == pytest.approx(np.sqrt((200 * 5.0) / 199))  # var = 1 + 4 about mean 0
    # the gain sweep under both definitions agrees with endpoint_sd at G = 0
    y = np.ones_like(u)
    for d in cancel.ENDPOINT_SD_DEFINITIONS:
        sds = cancel.gain_sweep_sd(u, y, 5.0, np.array([0.0, 5.0]), windows, d)
        assert sds[0] == pytest.approx(cancel.mean_endpoint_sd(u, windows, d))
    with pytest.raises(ValueError, match="endpoint_sd"):
        cancel.endpoint_sd(u, windows, "median")


def test_model_lookup_cancels_with_the_participant_left_out():
    """cancellation.centres: with leave_one_participant_out (default) OSFA and PP of a
    participant are their OSFA_lopo and PP_lopo rows, the exported OSFA stays the
    all-participant one; with all_participants the thesis' models."""
    table = pd.DataFrame([
        {"level": "SA", "participant_id": "sub-01", "condition": "HOR", **TRUE},
        {"level": "OSFA", "participant_id": "all", "condition": "HOR", **TRUE, "G": 25.0},
        {"level": "PP", "participant_id": "sub-01", "condition": "HOR", **TRUE, "G": 21.0},
        {"level": "OSFA_lopo", "participant_id": "sub-01", "condition": "HOR", **TRUE,
         "G": 27.0},
        {"level": "PP_lopo", "participant_id": "sub-01", "condition": "HOR", **TRUE, "G": 22.0},
    ])
    lopo = cancel.model_lookup(table, STRUCTURE)
    get = cancel.model_parameters
    assert get(lopo, "OSFA", "sub-01", "HOR", STRUCTURE)["G"] == 27.0
    assert get(lopo, "PP", "sub-01", "HOR", STRUCTURE)["G"] == 22.0
    assert get(lopo, "SA", "sub-01", "HOR", STRUCTURE)["G"] == 20.0
    assert get(lopo, "OSFA", "sub-02", "HOR", STRUCTURE)["G"] == 25.0  # no lopo row: exported
    assert cancel.exported_osfa(lopo, "HOR")["G"] == 25.0
    both = cancel.model_lookup(table, STRUCTURE, "all_participants")
    assert get(both, "OSFA", "sub-01", "HOR", STRUCTURE)["G"] == 25.0
    assert get(both, "PP", "sub-01", "HOR", STRUCTURE)["G"] == 21.0
    with pytest.raises(ValueError, match="cancellation.centres"):
        cancel.model_lookup(table, STRUCTURE, "everyone")
