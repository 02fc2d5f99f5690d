"""A cohort this pipeline did not simulate, analysed as a real one (issue 4 and 5 "done when").

The logs are written here with an independent generator: the Table 1 multisines typed in again,
the BDFT path simulated in the time domain at 1 kHz (the first-order-hold discretisation that
``scipy.signal.lsim`` uses; transients run out over 40 s before the run starts, the delay
applied by interpolation), white remnant through
a first-order filter, touch quantised to the 0.297 mm pixel pitch. Nothing of ``bdft.simulate``
or ``bdft.signals`` is used, and no truth is written beside the raw directory.

Checks:
- identification recovers the true parameters about as well as a plain port of the thesis'
  method (FRF U/A at the ten lines, Eq. 5 minimised once from the Table 2 initial values with a
  bounded trust-region method, like fmincon's single start);
- ``cancellation/pursuit.tsv`` equals an independent recomputation of Eq. 6 from the raw logs
  and ``models.tsv`` within 1 percentage point.
"""

from __future__ import annotations

import functools
import gzip
import json

import numpy as np
import pandas as pd
import pytest
from conftest import snakemake
from scipy import optimize, signal

FS = 100.0
T_M = 81.92
N_WIN = 8192
RUN_S = 90.0
W0 = 2 * np.pi / T_M
# Table 1 (Part I): disturbance position amplitudes [m] (k = 6 corrected to 7.568e-3), phases.
DIST_N = np.array([5, 11, 23, 37, 51, 71, 101, 137, 171, 226])
DIST_A = np.array([1.067e-1, 8.069e-2, 4.019e-2, 2.048e-2, 1.246e-2, 7.568e-3, 4.735e-3,
                   3.424e-3, 2.856e-3, 2.416e-3])
DIST_P = np.array([-0.269, 4.016, -0.806, 4.938, 5.442, 2.274, 1.636, 2.973, 3.429, 3.486])
TARGET = {"y": ([3, 7, 19], [32.767, 39.777, 71.354], [1.445, 0.0, -1.825]),
          "z": ([2, 13, 17], [22.771, 39.775, 47.511], [0.308, -0.431, -1.591])}
TRUTH = {  # participant -> condition -> (G, omega, zeta, tau) of every run
    "sub-A1": {"y": (24.0, 6.5, 0.65, 0.10), "z": (18.0, 7.2, 0.95, 0.07)},
    "sub-B2": {"y": (30.0, 5.8, 0.75, 0.11), "z": (14.0, 8.0, 1.10, 0.08)},
}
RUN_SPREAD = 0.08  # relative run-to-run variation of G and omega


def acceleration(t):
    w = DIST_N * W0
    return -(np.sin(np.outer(t, w) + DIST_P) @ (w**2 * DIST_A))


def target(t, axis, sign):
    n, a, p = TARGET[axis]
    return sign * (np.sin(np.outer(t, np.array(n) * W0) + p) @ np.array(a))


def bdft_response(accel_fine, t_fine, G, w, z, tau):
    """The mass-spring-damper's response to ``accel_fine`` from rest, by the exact discretisation
    for a piecewise-linear input (first-order hold), which is what ``scipy.signal.lsim``
    simulates; as a recursive filter it takes 3 ms instead of lsim's 0.7 s per run, and after
    the 40 s run-in the two agree to 1e-10 mm. The delay is applied by interpolation."""
    num, den, _ = signal.cont2discrete(([G * w**2], [1.0, 2 * z * w, w**2]),
                                       t_fine[1] - t_fine[0], method="foh")
    y = signal.lfilter(np.ravel(num), den, accel_fine)
    return np.interp(t_fine - tau, t_fine, y)


# the 1 kHz time base of a run, from 40 s before it starts (the transients' run-in)
T_FINE = np.arange(-40.0, RUN_S, 1e-3)


@functools.cache
def fine_acceleration() -> np.ndarray:
    """The cabin acceleration on :data:`T_FINE`, the same for every run with motion (computed
    once: 25 ms a run, 180 runs)."""
    return acceleration(T_FINE)


def run_log(rng, axis, params, run):
    """One 90 s pursuit run at 100 Hz; motion along ``axis`` ('y', 'z') or none."""
    t = np.arange(int(RUN_S * FS)) / FS
    accel = {"y": np.zeros(t.size), "z": np.zeros(t.size)}
    sign = (1, -1)[run % 2], (1, -1)[(run // 2) % 2]
    touch = {"y": target(t - 0.25, "y", sign[0]), "z": target(t - 0.25, "z", sign[1])}
    if axis in accel:
        a_fine = fine_acceleration()
        fd = bdft_response(a_fine, T_FINE, *params)
        pick = np.searchsorted(T_FINE, t - 1e-9)
        accel[axis] = np.round(a_fine[pick], 6)
        touch[axis] = touch[axis] + fd[pick]
    for ax in ("y", "z"):
        remnant = signal.lfilter([0.05], [1, -0.95], rng.standard_normal(t.size)) * 12.5  # ~2 mm rms
        half_screen = {"y": 512 * 0.297, "z": 384 * 0.297}[ax]  # a touch stays on the glass
        touch[ax] = np.clip(np.round((touch[ax] + remnant) / 0.297) * 0.297,
                            -half_screen, half_screen)
    return pd.DataFrame({
        "time": t, "target_y": target(t, "y", sign[0]), "target_z": target(t, "z", sign[1]),
        "accel_y": accel["y"], "accel_z": accel["z"], "touch_y": touch["y"],
        "touch_z": touch["z"], "contact": 1})


def write_run(beh, pid, session, axis, run, df, training=False):
    stem = f"{pid}_{session}_task-pursuit_acq-{axis}_run-{run:02d}_beh"
    with gzip.open(beh / f"{stem}.tsv.gz", "wt", compresslevel=1) as fh:
        df.to_csv(fh, sep="\t", index=False, float_format="%.6f")
    sidecar = {"SamplingFrequency": FS, "TaskName": "pursuit",
               "MotionAxis": None if axis == "none" else axis, "Training": training,
               "MeasurementWindow": [RUN_S - T_M, RUN_S]}
    (beh / f"{stem}.json").write_text(json.dumps(sidecar))


def write_cohort(root):
    """Two participants: ses-1 3 sway + 3 heave runs; ses-2 2 sway + 2 heave pursuit runs."""
    rng = np.random.default_rng(20201)
    truth = []
    root.mkdir(parents=True)
    people = pd.DataFrame({"participant_id": list(TRUTH), "age": [25, 31], "sex": ["M", "F"],
                           "height_cm": [181, 168], "weight_kg": [80, 61], "handedness": ["R", "R"],
                           "touchscreen_years": [9, 10]})
    people.to_csv(root / "participants.tsv", sep="\t", index=False)
    for pid, conds in TRUTH.items():
        (root / pid).mkdir()
        pd.DataFrame({"session_id": ["ses-1", "ses-2"],
                      "acq_date": ["2020-03-02", "2020-03-09"]}).to_csv(
            root / pid / f"{pid}_sessions.tsv", sep="\t", index=False)
        for session, n_runs in (("ses-1", 3), ("ses-2", 2)):
            beh = root / pid / session / "beh"
            beh.mkdir(parents=True)
            run = 0
            for axis in ("y", "z"):
                for _ in range(n_runs):
                    run += 1
                    G, w, z, tau = conds[axis]
                    G *= 1 + RUN_SPREAD * rng.standard_normal()
                    w *= 1 + RUN_SPREAD * rng.standard_normal()
                    params = (G, w, z, tau)
                    write_run(beh, pid, session, axis, run, run_log(rng, axis, params, run))
                    truth.append({"participant_id": pid, "session": session, "run": run,
                                  "condition": {"y": "HOR", "z": "VER"}[axis], "G": G,
                                  "omega": w, "zeta": z, "tau": tau})
    return pd.DataFrame(truth)


def eq4(omega, G, w, z, tau):
    s = 1j * omega
    return G * w**2 / (s**2 + 2 * z * w * s + w**2) * np.exp(-s * tau)


def plain_port_fit(log_path):
    """The thesis' method, ported plainly: U/A at the lines, Eq. 5, one start at Table 2."""
    df = pd.read_csv(log_path, sep="\t")
    window = slice(len(df) - N_WIN, len(df))
    axis = "y" if np.any(df["accel_y"] != 0) else "z"
    U = np.fft.rfft(df[f"touch_{axis}"].to_numpy()[window])[DIST_N]
    A = np.fft.rfft(df[f"accel_{axis}"].to_numpy()[window])[DIST_N]
    H_hat = U / A
    omega = DIST_N * W0

    def cost(theta):
        return np.sum(np.abs((H_hat - eq4(omega, *theta)) / H_hat))

    fit = optimize.minimize(cost, x0=[20.0, 6.0, 0.6, 0.1], method="trust-constr",
                            bounds=optimize.Bounds([0, 0, 0, 0], [35, 15, 2, 2]))
    return fit.x, U, A


@pytest.fixture(scope="module")
def independent(tmp_path_factory):
    work = tmp_path_factory.mktemp("independent")
    raw = work / "elsewhere" / "raw"
    truth = write_cohort(raw)
    config = work / "cohort.yaml"
    config.write_text(f"cohorts:\n  lab:\n    raw_dir: {raw}\nrun_cohorts: [lab]\n")
    snakemake(work, "results/lab/identification/run_parameters.tsv",
              "results/lab/identification/models.tsv", "results/lab/cancellation/pursuit.tsv",
              configfile=config)
    return work, raw, truth


def test_identification_recovers_the_truth_about_as_well_as_a_plain_port(independent):
    work, raw, truth = independent
    assert not list(raw.parent.glob("truth*")), "an independent cohort has no truth beside it"
    est = pd.read_csv(work / "results/lab/identification/run_parameters.tsv", sep="\t")
    both = est.merge(truth, on=["participant_id", "session", "run", "condition"],
                     suffixes=("", "_true"))
    assert len(both) == 12
    plain = []
    for row in both.itertuples():
        log = next(raw.glob(f"{row.participant_id}/ses-1/beh/*run-{row.run:02d}_beh.tsv.gz"))
        plain.append(plain_port_fit(log)[0])
    plain = np.array(plain)
    for i, name in enumerate(("G", "omega", "zeta")):
        true = both[f"{name}_true"].to_numpy()
        err_pipeline = np.median(np.abs(both[name] / true - 1))
        err_plain = np.median(np.abs(plain[:, i] / true - 1))
        # "About as well": within 1.5 times the plain port's error, or 1 % absolute, whichever
        # is larger (with 12 runs the medians themselves scatter by about a third).
        assert err_pipeline <= max(1.5 * err_plain, 0.01), (name, err_pipeline, err_plain)
        assert err_pipeline < 0.10, (name, err_pipeline)
    tau_err_ms = np.median(np.abs(both["tau"] - both["tau_true"])) * 1000
    assert tau_err_ms < 5.0


def test_pursuit_reduction_equals_an_independent_recomputation(independent):
    work, raw, _ = independent
    pursuit = pd.read_csv(work / "results/lab/cancellation/pursuit.tsv", sep="\t")
    models = pd.read_csv(work / "results/lab/identification/models.tsv", sep="\t")
    pursuit = pursuit[pursuit["model"].isin(["SA", "OSFA"])]
    assert len(pursuit) == 2 * 4 * 2  # participants x ses-2 motion runs x models
    omega = DIST_N * W0
    for row in pursuit.itertuples():
        log = next(raw.glob(f"{row.participant_id}/ses-2/beh/*run-{row.run:02d}_beh.tsv.gz"))
        df = pd.read_csv(log, sep="\t")
        axis = {"HOR": "y", "VER": "z"}[row.condition]
        U = np.fft.rfft(df[f"touch_{axis}"].to_numpy()[-N_WIN:])[DIST_N]
        A = np.fft.rfft(df[f"accel_{axis}"].to_numpy()[-N_WIN:])[DIST_N]
        # the OSFA a participant is cancelled with leaves that participant out (the default
        # cancellation.centres)
        level = "SA" if row.model == "SA" else "OSFA_lopo"
        m = models[(models["level"] == level) & (models["participant_id"] == row.participant_id)
                   & (models["condition"] == row.condition)].iloc[0]
        residual = U - eq4(omega, m.G, m.omega, m.zeta, m.tau) * A
        expected = (1 - np.sum(np.abs(residual) ** 2) / np.sum(np.abs(U) ** 2)) * 100  # Eq. 6
        assert row.reduction_pct == pytest.approx(expected, abs=1.0)


@pytest.mark.slow
def test_standard_errors_are_calibrated_on_the_independent_generator():
    """Coverage of the nominal 95 % intervals on 160 runs of this file's generator (not
    bdft.simulate), analysed with the pipeline's FRF (bdft.frf) and fit (bdft.fit.fit_frfs).
    Measured with 400 runs (seed 2026): G 0.952, omega 0.957, zeta 0.967, tau 0.967
    (docs/statistics.md, section 4). With 160 runs a
    coverage's binomial SD is ~1.7 %; the check allows 0.88-0.99 (about 4 SD below and 2.4
    above 0.95) and median |z| within 0.5-0.9 (calibrated: 0.674); the previous SE formula
    gave median |z| ~0.4 on the default cohort."""
    from bdft import fit, frf, signals, validation

    rng = np.random.default_rng(7)
    bins = signals.disturbance_bins()
    forcing = np.union1d(bins, signals.target_bins(None))
    H, SD, truth = [], [], []
    for pid, conds in TRUTH.items():
        for axis in ("y", "z"):
            for run in range(40):
                G, w, z, tau = conds[axis]
                G *= 1 + RUN_SPREAD * rng.standard_normal()
                w *= 1 + RUN_SPREAD * rng.standard_normal()
                df = run_log(rng, axis, (G, w, z, tau), run)
                win = slice(len(df) - N_WIN, len(df))
                lines, _ = frf.analyse_window(
                    df[f"touch_{axis}"].to_numpy()[win], df[f"accel_{axis}"].to_numpy()[win],
                    df[f"target_{axis}"].to_numpy()[win], bins,
                    frf.remnant_excluded_bins(forcing, signals.target_bins(axis)), 3)
                H.append(lines["H_re"].to_numpy() + 1j * lines["H_im"].to_numpy())
                SD.append(lines["H_sd"].to_numpy())
                truth.append({"participant_id": pid, "session": "ses-1", "run": len(truth),
                              "condition": axis, "G": G, "omega": w, "zeta": z, "tau": tau})
    settings = fit.FitSettings("gain_msd_delay", (0, 0, 0, 0), (35, 15, 2, 2),
                               (20, 6, 0.6, 0.1))
    # each run polished on its own (groups): one polish of all 160 costs the cube of their number
    results = fit.fit_frfs(DIST_N * W0, np.array(H), np.array(SD), settings,
                           groups=np.arange(len(H)))
    est = pd.DataFrame([{**{k: t[k] for k in validation.KEYS}, **r.as_dict()}
                        for t, r in zip(truth, results, strict=True)])
    rec = validation.recovery_table(est, pd.DataFrame(truth))
    sound = ~est["degenerate"].to_numpy(bool)
    assert sound.sum() >= 150
    for p in validation.PARAMETERS:
        ok = sound & np.isfinite(rec[f"se_{p}"]).to_numpy()
        coverage = rec.loc[ok, f"{p}_covered"].mean()
        median_z = np.median(np.abs(rec.loc[ok, f"{p}_z"]))
        assert 0.88 <= coverage <= 0.99, (p, coverage)
        assert 0.5 <= median_z <= 0.9, (p, median_z)


def test_pp_cancels_about_as_well_as_the_better_of_sa_and_osfa(independent):
    # issue 15: PP's median reduction (over participants of their mean over the evaluation
    # runs) reaches at least the better of SA and OSFA minus 2 percentage points, per condition
    work, _, _ = independent
    pursuit = pd.read_csv(work / "results/lab/cancellation/pursuit.tsv", sep="\t")
    medians = (pursuit[pursuit["model"].isin(["SA", "OSFA", "PP"])]
               .groupby(["condition", "model", "participant_id"])["reduction_pct"].mean()
               .groupby(["condition", "model"]).median().unstack())
    print("median reduction [%] by condition and model:\n", medians.round(2).to_string())
    assert set(medians.index) == {"HOR", "VER"}
    for condition, row in medians.iterrows():
        assert row["PP"] >= max(row["SA"], row["OSFA"]) - 2.0, (condition, row.to_dict())
    models = pd.read_csv(work / "results/lab/identification/models.tsv", sep="\t")
    pp = models[models["level"] == "PP"]
    assert len(pp) == 4  # two participants x two conditions
    # two participants: the moment estimator, recorded in every row
    assert set(pp["pp_method"]) == {"method of moments"}
