"""A lab's own design, declared by a forcing TSV and nothing else (issue 22, "how it will be
checked"): logs from a generator that is not the project's, with ten disturbance lines on odd
multiples of 2*pi/40.96 s, targets on even multiples, 48 s runs analysed over [7.04, 48] s.

- the workflow, given ``signals.forcing`` and ``signals.measurement_time_s`` only, analyses
  every identification run, and its median |error| of G, omega, zeta and tau is each within
  1.1 times that of a plain one-run-at-a-time port of the method given the same lines;
- ``bdft propose-forcing`` recovers the declared design from the logs;
- logs of this design declared with the disturbance one bin off are refused by
  ``bdft validate``, naming the disturbance.
"""

from __future__ import annotations

import gzip
import json

import numpy as np
import pandas as pd
import pytest
from conftest import snakemake
from scipy import optimize
from shared_runs import bdft as _bdft
from test_independent_cohort import bdft_response, eq4

FS = 100.0
T_M = 40.96
RUN_S = 48.0
WINDOW = (7.04, 48.0)
N_WIN = int(round(T_M * FS))
W0 = 2 * np.pi / T_M
DIST_N = np.array([3, 5, 9, 15, 23, 35, 51, 71, 97, 131])  # odd multiples
# even multiples, none on the disturbance moved one bin up (the refused declaration below)
TARGET_N = {"y": np.array([2, 8, 20]), "z": np.array([12, 18, 28])}
PHASES = np.random.default_rng(4096).uniform(-np.pi, np.pi, DIST_N.size + 6)
DIST_A = 0.25 / (DIST_N * W0) ** 2  # position [m]: about 0.25 m/s^2 on every line
DIST_P = PHASES[: DIST_N.size]
TARGET_A = {"y": np.array([45.0, 35.0, 25.0]), "z": np.array([35.0, 25.0, 20.0])}
TARGET_P = {"y": PHASES[10:13], "z": PHASES[13:16]}
TRUTH = {"sub-L1": {"y": (22.0, 6.8, 0.7, 0.09), "z": (16.0, 7.5, 1.0, 0.07)},
         "sub-L2": {"y": (28.0, 6.0, 0.8, 0.11), "z": (13.0, 8.2, 1.2, 0.08)}}
RUNS = 3  # per axis


def forcing_tsv(path, disturbance_offset: int = 0):
    rows = [("disturbance", n + disturbance_offset, a, p)
            for n, a, p in zip(DIST_N, DIST_A, DIST_P, strict=True)]
    for axis in ("y", "z"):
        rows += [(f"target_{axis}", n, a, p) for n, a, p in
                 zip(TARGET_N[axis], TARGET_A[axis], TARGET_P[axis], strict=True)]
    pd.DataFrame(rows, columns=["signal", "n", "amplitude", "phase"]).to_csv(
        path, sep="\t", index=False, float_format="%.17g")
    return path


def run_log(rng, axis, params):
    t_fine = np.arange(-30.0, RUN_S, 1e-3)
    t = np.arange(int(RUN_S * FS)) / FS
    w = DIST_N * W0
    a_fine = -(np.sin(np.outer(t_fine, w) + DIST_P) @ (w**2 * DIST_A))
    target = {a: np.sin(np.outer(t, TARGET_N[a] * W0) + TARGET_P[a]) @ TARGET_A[a]
              for a in ("y", "z")}
    touch = {a: np.interp(t - 0.3, t, target[a]) for a in ("y", "z")}
    pick = np.searchsorted(t_fine, t - 1e-9)
    accel = {"y": np.zeros(t.size), "z": np.zeros(t.size)}
    accel[axis] = np.round(a_fine[pick], 6)
    touch[axis] = touch[axis] + bdft_response(a_fine, t_fine, *params)[pick]
    for a in ("y", "z"):
        touch[a] = np.round((touch[a] + 1.5 * rng.standard_normal(t.size)) / 0.297) * 0.297
    return pd.DataFrame({"time": t, "target_y": target["y"], "target_z": target["z"],
                         "accel_y": accel["y"], "accel_z": accel["z"], "touch_y": touch["y"],
                         "touch_z": touch["z"], "contact": 1})


def write_cohort(root):
    rng = np.random.default_rng(4100)
    truth = []
    root.mkdir(parents=True)
    pd.DataFrame({"participant_id": list(TRUTH), "age": [29, 35], "sex": ["F", "M"],
                  "height_cm": [170, 185], "weight_kg": [62, 84], "handedness": ["R", "R"],
                  "touchscreen_years": [8, 12]}).to_csv(root / "participants.tsv", sep="\t",
                                                        index=False)
    for pid, conds in TRUTH.items():
        beh = root / pid / "ses-1" / "beh"
        beh.mkdir(parents=True)
        pd.DataFrame({"session_id": ["ses-1"], "acq_date": ["2026-11-02"]}).to_csv(
            root / pid / f"{pid}_sessions.tsv", sep="\t", index=False)
        run = 0
        for axis in ("y", "z"):
            for _ in range(RUNS):
                run += 1
                G, w, z, tau = conds[axis]
                params = (G * (1 + 0.08 * rng.standard_normal()),
                          w * (1 + 0.08 * rng.standard_normal()), z, tau)
                stem = f"{pid}_ses-1_task-pursuit_acq-{axis}_run-{run:02d}_beh"
                with gzip.open(beh / f"{stem}.tsv.gz", "wt", compresslevel=1) as fh:
                    run_log(rng, axis, params).to_csv(fh, sep="\t", index=False,
                                                      float_format="%.6f")
                (beh / f"{stem}.json").write_text(json.dumps({
                    "SamplingFrequency": FS, "TaskName": "pursuit", "MotionAxis": axis,
                    "Training": False, "MeasurementWindow": list(WINDOW)}))
                truth.append({"participant_id": pid, "session": "ses-1", "run": run,
                              "condition": {"y": "HOR", "z": "VER"}[axis],
                              **dict(zip(("G", "omega", "zeta", "tau"), params, strict=True))})
    return pd.DataFrame(truth)


def plain_port_fit(log_path, axis):
    """The method ported plainly: U/A at the declared lines over the window, Eq. 5 once from
    Table 2's initial values with a bounded trust-region method (fmincon's single start)."""
    df = pd.read_csv(log_path, sep="\t")
    window = slice(int(round(WINDOW[0] * FS)), int(round(WINDOW[0] * FS)) + N_WIN)
    U = np.fft.rfft(df[f"touch_{axis}"].to_numpy()[window])[DIST_N]
    A = np.fft.rfft(df[f"accel_{axis}"].to_numpy()[window])[DIST_N]
    H_hat, omega = U / A, DIST_N * W0

    def cost(theta):
        return np.sum(np.abs((H_hat - eq4(omega, *theta)) / H_hat))

    return optimize.minimize(cost, x0=[20.0, 6.0, 0.6, 0.1], method="trust-constr",
                             bounds=optimize.Bounds([0, 0, 0, 0], [35, 15, 2, 2])).x


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    work = tmp_path_factory.mktemp("lab_design")
    raw = work / "lab" / "raw"
    truth = write_cohort(raw)
    forcing = forcing_tsv(work / "lab" / "forcing.tsv")
    config = work / "study.yaml"
    config.write_text(f"cohorts:\n  lab:\n    raw_dir: {raw}\nrun_cohorts: [lab]\n"
                      f"signals:\n  measurement_time_s: {T_M}\n  forcing: {forcing}\n")
    return work, raw, truth, config


def test_a_design_declared_by_its_forcing_file_is_analysed_as_well_as_a_plain_port(lab):
    work, raw, truth, config = lab
    snakemake(work, "results/lab/identification/run_parameters.tsv", configfile=config)
    est = pd.read_csv(work / "results/lab/identification/run_parameters.tsv", sep="\t")
    both = est.merge(truth, on=["participant_id", "session", "run", "condition"],
                     suffixes=("", "_true"))
    assert len(both) == len(truth) == 2 * 2 * RUNS  # every identification run
    plain = np.array([plain_port_fit(next(raw.glob(f"{r.participant_id}/ses-1/beh/"
                                                   f"*run-{r.run:02d}_beh.tsv.gz")),
                                     {"HOR": "y", "VER": "z"}[r.condition])
                      for r in both.itertuples()])
    for i, name in enumerate(("G", "omega", "zeta", "tau")):
        true = both[f"{name}_true"].to_numpy()
        err_pipeline = np.median(np.abs(both[name].to_numpy() - true) / true)
        err_plain = np.median(np.abs(plain[:, i] - true) / true)
        print(f"{name}: median |error| pipeline {100 * err_pipeline:.2f} %, "
              f"plain port {100 * err_plain:.2f} %")
        # the same lines and cost: the pipeline (multi-start) is no worse than one start,
        # with 1e-4 relative for the two optimisers' stopping tolerances
        assert err_pipeline <= 1.1 * err_plain + 1e-4, (name, err_pipeline, err_plain)
        assert err_pipeline < 0.10, (name, err_pipeline)


def test_propose_forcing_recovers_the_declared_design(lab, tmp_path):
    _, raw, _, _ = lab
    out = tmp_path / "proposed.tsv"
    result = _bdft("propose-forcing", raw, "-o", out, "--measurement-time-s", T_M)
    assert result.returncode == 0, result.stderr
    proposed = pd.read_csv(out, sep="\t", comment="#")
    declared = pd.read_csv(forcing_tsv(tmp_path / "declared.tsv"), sep="\t")
    assert proposed[["signal", "n"]].values.tolist() == declared[["signal", "n"]].values.tolist()
    # written to 4 significant digits; the 0.3 mm pixel rounding of the touch is not in these
    np.testing.assert_allclose(proposed["amplitude"], declared["amplitude"], rtol=1e-3)
    phase_error = np.angle(np.exp(1j * (proposed["phase"] - declared["phase"])))
    assert np.max(np.abs(phase_error)) < 1e-3


def test_logs_declared_with_the_disturbance_one_bin_off_are_refused(lab, tmp_path):
    _, raw, _, _ = lab
    off = forcing_tsv(tmp_path / "off.tsv", disturbance_offset=1)
    config = tmp_path / "off.yaml"
    config.write_text(f"signals:\n  measurement_time_s: {T_M}\n  forcing: {off}\n")
    result = _bdft("validate", raw, "--config", config)
    assert result.returncode == 1
    errors = [line for line in result.stdout.splitlines() if line.startswith("ERROR")]
    assert len(errors) == 2 * 2 * RUNS
    assert all("at the declared disturbance lines n = 4, 6, 10," in e for e in errors)
    assert all("strongest bins are n = 3, 5, 9, 15, 23, 35, 51, 71, 97, 131" in e
               for e in errors)
    # the design as declared passes
    good = tmp_path / "good.yaml"
    good.write_text(f"signals:\n  measurement_time_s: {T_M}\n"
                    f"  forcing: {forcing_tsv(tmp_path / 'good.tsv')}\n")
    assert _bdft("validate", raw, "--config", good).returncode == 0


def test_the_simulator_runs_the_declared_design(tmp_path):
    """`bdft simulate` takes the same two settings: its logs carry the lab's lines (found back
    by propose-forcing, which does not know the design) and validate against it."""
    forcing = forcing_tsv(tmp_path / "forcing.tsv")
    raw = tmp_path / "raw"
    result = _bdft("simulate", raw, tmp_path / "truth", "--n-participants", 1,
                   "--runs-per-condition", 1, "--no-evaluation-session", "--forcing", forcing,
                   "--measurement-time-s", T_M)
    assert result.returncode == 0, result.stderr
    out = tmp_path / "proposed.tsv"
    assert _bdft("propose-forcing", raw, "-o", out, "--measurement-time-s", T_M).returncode == 0
    proposed = pd.read_csv(out, sep="\t", comment="#")
    assert proposed.loc[proposed["signal"] == "disturbance", "n"].tolist() == DIST_N.tolist()
    assert proposed.loc[proposed["signal"] == "target_y", "n"].tolist() == TARGET_N["y"].tolist()
    config = tmp_path / "lab.yaml"
    config.write_text(f"signals:\n  measurement_time_s: {T_M}\n  forcing: {forcing}\n")
    assert _bdft("validate", raw, "--config", config).returncode == 0
    missing = _bdft("simulate", tmp_path / "r2", tmp_path / "t2", "--forcing", tmp_path / "no.tsv")
    assert missing.returncode == 2
    assert missing.stderr.strip().splitlines() == [
        f"bdft simulate: error: {tmp_path / 'no.tsv'}: forcing file not found (signals.forcing)"]
