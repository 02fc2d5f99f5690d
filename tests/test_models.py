"""SA/OSFA averaging, Table 3, discrete realisation, model documents (bdft.models)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from bdft import fit, models, signals

REPO = Path(__file__).resolve().parents[1]
OMEGA = signals.disturbance_table()["omega"].to_numpy()
TABLE3 = {  # Part I, Table 3 [%]
    "HOR": {"G": 19.27, "omega": 13.08, "zeta": 18.19, "tau": 11.71},
    "VER": {"G": 25.42, "omega": 22.18, "zeta": 16.63, "tau": 15.25},
}


def appendix_b_long() -> pd.DataFrame:
    """Appendix B as run_parameters rows (participant_id, run, condition, G, omega, zeta, tau).

    Reads resources/paper/appendix_b.tsv or appendix_b_parameters.tsv (columns G_HOR,
    omega_HOR, ...) if present, else the shared transcription (columns G_HOR, w_HOR, z_HOR,
    t_HOR and subject numbers)."""
    for name in ("appendix_b.tsv", "appendix_b_parameters.tsv"):
        path = REPO / "resources" / "paper" / name
        if path.exists():
            wide = pd.read_csv(path, sep="\t")
            break
    else:
        wide = pd.read_csv("/work/shared/paper/appendix_b_transcribed.tsv", sep="\t")
        wide = wide.rename(columns=lambda c: c.replace("w_", "omega_").replace("z_", "zeta_")
                           .replace("t_", "tau_"))
        wide["participant_id"] = [f"sub-{s:02d}" for s in wide.pop("subject")]
    wide = wide.rename(columns={c: c.replace("w_", "omega_") for c in wide.columns
                                if c.startswith("w_")})
    rows = []
    for cond in ("HOR", "VER"):
        part = wide[["participant_id", "run"]].copy()
        part["condition"] = cond
        for p in models.SPEC_PARAMETERS:
            part[p] = wide[f"{p}_{cond}"]
        rows.append(part)
    return pd.concat(rows, ignore_index=True)


def test_table3_from_appendix_b():
    """SA = mean of each participant's runs, relative spread = sample SD / mean of the SA values
    across the 18 participants. Reproduces Table 3 within 3 percentage points; reached:
    HOR 19.31 / 14.66 / 17.84 / 11.46 % and VER 26.32 / 24.16 / 16.33 / 16.32 % for
    G / omega / zeta / tau (differences +0.04 / +1.58 / -0.35 / -0.25 and
    +0.90 / +1.98 / -0.30 / +1.07 points). Why they differ: Subject 5's table is damaged (two
    complete rows, two more HOR gains only), so its SA omega comes from two runs with omega
    9.07-15.00 rad/s (one VER value at the 15.00 bound); without Subject 5 the omega spreads drop
    to 10.3 / 16.0 %. Subject 8 has no Run 1. Appendix B prints two decimals, i.e. tau to
    10 ms on values of 40-130 ms. The thesis does not say whether it used the sample or the
    population SD (the population SD lowers every value by 2.8 %, relative)."""
    runs = appendix_b_long()
    sa = models.subject_average(runs.dropna(subset=["G"]), models.SPEC_PARAMETERS)
    # NaN runs (Subject 5's partial rows) drop out of each parameter's mean separately
    assert len(sa) == 2 * 18
    spread = models.relative_spread(sa).set_index(["condition", "parameter"])
    for cond, values in TABLE3.items():
        for p, expected in values.items():
            got = spread.at[(cond, p), "relative_spread_pct"]
            assert abs(got - expected) <= 3.0, (cond, p, got, expected)
    assert spread["n_participants"].eq(18).all()


def test_osfa_is_mean_of_sa_not_of_runs():
    runs = pd.DataFrame({
        "participant_id": ["sub-01"] * 3 + ["sub-02"],
        "condition": "HOR", "G": [10.0, 20.0, 30.0, 40.0], "omega": 1.0, "zeta": 1.0,
        "tau": 0.1,
    })
    sa = models.subject_average(runs, models.SPEC_PARAMETERS)
    assert sa["G"].tolist() == [20.0, 40.0]
    osfa = models.one_size_fits_all(sa, models.SPEC_PARAMETERS)
    assert osfa["G"].tolist() == [30.0]  # not the run mean 25
    assert osfa["n_participants"].tolist() == [2] and osfa["n_runs"].tolist() == [4]


@pytest.mark.parametrize("fs", [50.0, 100.0, 1000.0])
@pytest.mark.parametrize("structure,params", [
    ("gain_msd_delay", (27.0, 6.5, 0.7, 0.1)),
    ("gain_msd_delay", (20.0, 12.0, 0.3, 0.065)),
    ("gain_msd_delay", (35.0, 14.5, 0.05, 0.013)),   # lightly damped, resonance in the band
    ("mass_spring_damper_delay", (20.0, 0.03, 0.3, 1.2, 0.08)),
])
def test_discrete_matches_continuous(structure, params, fs):
    """The exported realisation against Eq. 4 / 5.3 at every disturbance line and over the band:
    within the issue's 0.5 % magnitude and 0.5 deg phase at 50, 100 and 1000 Hz (it reaches
    ~0.01 %; the old Tustin + Thiran realisation missed by 2 % at 50 Hz), the recorded worst
    error is the error, and the causal filter reproduces the steady-state response."""
    doc = models.discretise(structure, params, fs, lines=OMEGA)
    Hc = models.frequency_response(structure, params, OMEGA)
    Hd = models.discrete_frequency_response(doc, OMEGA)
    np.testing.assert_allclose(np.abs(Hd), np.abs(Hc), rtol=0.005)
    np.testing.assert_allclose(np.degrees(np.angle(Hd / Hc)), 0.0, atol=0.5)
    band = np.geomspace(OMEGA.min(), OMEGA.max(), 1000)
    mag, phase = models.realisation_error(doc, structure, params, band)
    assert mag < 0.5 and phase < 0.5
    # the JSON's worst error is that over its band grid: no denser grid finds much more
    assert doc["max_magnitude_error_pct"] == pytest.approx(mag, rel=0.2, abs=1e-4)
    assert doc["max_magnitude_error_lines_pct"] <= doc["max_magnitude_error_pct"] + 1e-12
    assert np.all(np.abs(np.roots(doc["a"])) < 1)  # stable
    # and in the time domain: the canceller's output to the disturbance acceleration
    n = int(round(81.92 * fs))
    t = np.arange(3 * n) / fs
    a = signals.disturbance_acceleration(t)
    y = models.apply_realisation(doc, a)[-n:]
    table = signals.disturbance_table()
    ph = table["phase"].to_numpy()
    amp = table["accel_amplitude"].to_numpy()
    y_exact = -np.sin(np.multiply.outer(t[-n:], OMEGA) + ph + np.angle(Hc)) @ (amp * np.abs(Hc))
    assert np.sqrt(np.mean((y - y_exact) ** 2)) < 0.005 * np.std(y_exact)


def test_freqz_is_scipys_bit_for_bit():
    """The realisation's frequency response without scipy.signal (its import is half of
    `bdft identify`'s run): equal to scipy.signal.freqz, bit for bit, so the model documents'
    recorded errors are unchanged."""
    from scipy import signal

    rng = np.random.default_rng(22)
    for _ in range(200):
        b = rng.normal(size=rng.integers(1, 6)) * 10.0 ** rng.uniform(-3, 3)
        a = np.concatenate([[1.0], rng.normal(size=rng.integers(0, 3))])
        w = rng.uniform(0.0, np.pi, size=rng.integers(1, 250))
        expected = signal.freqz(list(b), list(a), worN=w)[1]
        got = models._freqz(b, a, w)
        assert got.dtype == expected.dtype and np.array_equal(got, expected)


def test_old_tustin_export_missed_the_band_at_50_hz():
    """Why the export changed: the plain bilinear map of Eq. 4 at 50 Hz is > 0.5 % off at the
    top line (frequency warping), the fitted realisation is not."""
    params = (27.0, 6.5, 0.7, 0.1)
    num, den = models.rational_part("gain_msd_delay", params)
    b, a = models.bilinear_transform(num, den, 50.0)
    from scipy import signal

    _, h = signal.freqz(b, a, worN=OMEGA / 50.0)
    H_rational = models.frequency_response("gain_msd_delay", (*params[:3], 0.0), OMEGA)
    assert np.max(np.abs(np.abs(h) / np.abs(H_rational) - 1)) > 0.005


def test_model_document_records_the_export_error(tmp_path):
    doc = models.model_document("SA", "sub-01", "HOR", "gain_msd_delay",
                                {"G": 27.0, "omega": 6.5, "zeta": 0.7, "tau": 0.1}, 50.0,
                                "accel_y", "touch_y")
    d = doc["discrete"]
    for key in ("b", "a", "delay_samples", "method", "band_rad_s", "max_magnitude_error_pct",
                "max_phase_error_deg", "lines_rad_s", "max_magnitude_error_lines_pct",
                "max_phase_error_lines_deg"):
        assert key in d, key
    assert d["a"][0] == 1.0 and len(d["b"]) == models.NUMERATOR_TAPS
    assert d["max_magnitude_error_pct"] < 0.5 and d["max_phase_error_deg"] < 0.5
    np.testing.assert_allclose(d["lines_rad_s"], OMEGA)
    # every JSON field is documented
    text = (REPO / "docs" / "model_export.md").read_text()
    for key in [*doc, *d]:
        assert f"`{key}`" in text, key


def fits_with_failures():
    """Two participants x one condition x three runs; sub-02 run 3 degenerate, sub-01 run 2 at
    a bound with a low VAF, sub-01 run 3 at a bound with a good VAF."""
    rows = []
    for pid in ("sub-01", "sub-02"):
        for run in (1, 2, 3):
            G = {("sub-02", 3): 0.001, ("sub-01", 2): 35.0}.get((pid, run), 20.0 + run)
            rows.append({"participant_id": pid, "session": "ses-1", "run": run,
                         "condition": "HOR", "G": G, "omega": 6.0, "zeta": 0.5, "tau": 0.1,
                         "vaf": {("sub-01", 2): 50.0, ("sub-02", 3): 5.0}.get((pid, run), 95.0),
                         "degenerate": (pid, run) == ("sub-02", 3),
                         "at_bound_G": (pid, run) in (("sub-01", 2), ("sub-01", 3)),
                         "at_bound_omega": False, "at_bound_zeta": False, "at_bound_tau": False})
    return pd.DataFrame(rows)


def test_failed_fits_are_kept_out_of_the_averages_and_listed():
    names = models.STRUCTURES["gain_msd_delay"]
    fits = models.classify_fits(fits_with_failures(), names, low_vaf_pct=70.0)
    assert fits["failed"].tolist() == [False, True, False, False, False, True]
    assert "degenerate" in fits.loc[5, "failure"] and "G at a bound" in fits.loc[1, "failure"]
    sa = models.subject_average(fits, names).set_index("participant_id")
    assert sa.loc["sub-01", "G"] == pytest.approx((21.0 + 23.0) / 2)
    assert sa.loc["sub-02", "G"] == pytest.approx((21.0 + 22.0) / 2)
    assert sa["n_runs"].tolist() == [2, 2] and sa["n_runs_left_out"].tolist() == [1, 1]
    osfa = models.one_size_fits_all(sa.reset_index(), names)
    assert osfa["G"].iloc[0] == pytest.approx((22.0 + 21.5) / 2)
    # the switch includes them
    inc = models.classify_fits(fits_with_failures(), names, 70.0, include_failed=True)
    sa_inc = models.subject_average(inc, names).set_index("participant_id")
    assert sa_inc.loc["sub-02", "G"] == pytest.approx((21.0 + 22.0 + 0.001) / 3)
    assert sa_inc["includes_failed"].tolist() == [True, True]
    # the list names the models they would have entered, with the SA had they been
    left = models.left_out_runs(fits, models.subject_average(fits, names),
                                models.one_size_fits_all(models.subject_average(fits, names), names),
                                names)
    assert left[["participant_id", "run"]].values.tolist() == [["sub-01", 2], ["sub-02", 3]]
    assert left["sa_model"].tolist() == ["SA sub-01 HOR", "SA sub-02 HOR"]
    assert left["osfa_model"].tolist() == ["OSFA HOR", "OSFA HOR"]
    assert left["SA_G_other"].tolist() == pytest.approx([(21 + 35 + 23) / 3, (21 + 22 + 0.001) / 3])
    assert not left["in_average"].any()


def test_all_runs_failed_keeps_them_all():
    names = models.STRUCTURES["gain_msd_delay"]
    table = fits_with_failures()
    table["degenerate"] = table["participant_id"] == "sub-02"
    fits = models.classify_fits(table, names, 70.0)
    sa = models.subject_average(fits, names).set_index("participant_id")
    assert sa.loc["sub-02", "n_runs"] == 3 and bool(sa.loc["sub-02", "includes_failed"])


def test_bilinear_transform_equals_scipy():
    from scipy import signal

    for structure, params in (("gain_msd_delay", (27.0, 6.5, 0.7, 0.1)),
                              ("mass_spring_damper_delay", (20.0, 0.03, 0.3, 1.2, 0.08))):
        num, den = models.rational_part(structure, params)
        b, a = models.bilinear_transform(num, den, 100.0)
        bz, az, _ = signal.cont2discrete((num, den), 0.01, method="bilinear")
        np.testing.assert_allclose(b / a[0], np.squeeze(bz), rtol=1e-12)
        np.testing.assert_allclose(a / a[0], np.squeeze(az), rtol=1e-12)


def test_model_jacobian_against_finite_differences():
    for structure, params in (("gain_msd_delay", np.array([27.0, 6.5, 0.7, 0.1])),
                              ("mass_spring_damper_delay", np.array([20.0, 0.03, 0.3, 1.2, 0.08]))):
        J = models.model_jacobian(structure, params, OMEGA)
        for i in range(params.size):
            h = 1e-6 * params[i]
            up, down = params.copy(), params.copy()
            up[i] += h
            down[i] -= h
            fd = (models.frequency_response(structure, up, OMEGA)
                  - models.frequency_response(structure, down, OMEGA)) / (2 * h)
            np.testing.assert_allclose(J[:, i], fd, rtol=1e-6, atol=1e-9)


def test_build_models_tables(tmp_path):
    """Spec section 4 tables from two participants' fits and FRFs."""
    rows, frf_rows = [], []
    truth = {"HOR": (27.0, 6.5, 0.7, 0.1), "VER": (20.0, 7.0, 1.0, 0.08)}
    A = signals.disturbance_table()["accel_amplitude"].to_numpy() * (1 + 0j)
    for p_i, pid in enumerate(("sub-01", "sub-02")):
        for cond, base in truth.items():
            for run in (1, 2):
                params = np.array(base) * (1 + 0.02 * (p_i + run))
                H = models.frequency_response("gain_msd_delay", params, OMEGA)
                U = H * A
                ids = {"participant_id": pid, "session": "ses-1", "run": run + 2 * (cond == "VER"),
                       "condition": cond}
                rows.append({**ids, "structure": "gain_msd_delay",
                             **dict(zip(models.SPEC_PARAMETERS, params, strict=True)),
                             "vaf": 100.0, "sampling_frequency": 100.0})
                for k in range(10):
                    frf_rows.append({**ids, "k": k + 1, "n": signals.disturbance_bins()[k],
                                     "omega": OMEGA[k], "U_re": U[k].real, "U_im": U[k].imag,
                                     "A_re": A[k].real, "A_im": A[k].imag})
    out = models.build_models(pd.DataFrame(frf_rows), pd.DataFrame(rows), "gain_msd_delay")
    m = out["models"]
    assert m.columns[:7].tolist() == ["level", "participant_id", "condition", "G", "omega",
                                      "zeta", "tau"]
    assert set(m["level"]) == {"SA", "OSFA", "PP", "OSFA_lopo", "PP_lopo"}
    assert (m[m.level == "OSFA"].participant_id == "all").all()
    assert len(m[m.level == "PP"]) == 4  # every participant x condition
    # two participants < pp_min_participants: the moment estimator, recorded
    assert set(m.loc[m.level == "PP", "pp_method"]) == {models.PP_MOMENTS}
    assert set(out["pp_components"]["method"]) == {models.PP_MOMENTS}
    vaf = out["model_vaf"]
    # in sample: run, SA, OSFA, PP; the participant left out: OSFA_lopo, PP_lopo; leave one
    # run out: SA, OSFA, PP (each has a second run)
    assert len(vaf) == 8 * 9
    assert set(vaf["model"]) == {"run", "SA", "OSFA", "PP", "OSFA_lopo", "PP_lopo", "SA_loro",
                                 "OSFA_loro", "PP_loro"}
    # two participants: a participant's OSFA_lopo is the other's SA
    sa_rows = m[m.level == "SA"].set_index(["condition", "participant_id"])
    for row in m[m.level == "OSFA_lopo"].itertuples():
        other = [p for p in sa_rows.loc[row.condition].index if p != row.participant_id]
        assert row.G == pytest.approx(sa_rows.loc[(row.condition, other[0]), "G"], rel=1e-12)
    # SA without the run is the participant's other run: the other run's own model
    loro = vaf[vaf.model == "SA_loro"].set_index(["participant_id", "condition", "run"])["vaf"]
    assert (loro < 100).all() and (loro > 95).all()
    assert np.allclose(vaf[vaf.model == "run"]["vaf"], 100.0)
    assert (vaf[vaf.model == "SA"]["vaf"] > 99).all()
    assert out["relative_spread"]["parameter"].tolist() == list(models.SPEC_PARAMETERS) * 2
    sa = out["sa"].iloc[0]
    doc = models.model_document("SA", sa.participant_id, sa.condition, "gain_msd_delay", sa,
                                100.0, "accel_y", "touch_y")
    path = tmp_path / "m.json"
    models.write_model_document(doc, str(path))
    loaded = json.loads(path.read_text())
    assert loaded["parameters"]["G"] == pytest.approx(sa.G)
    assert loaded["discrete"]["sampling_frequency_hz"] == 100.0
    assert fit.variance_accounted_for(A, A, np.ones(10)) == pytest.approx(100.0)


def test_leave_one_out_mean_exact():
    x = np.array([[1.0, 10.0], [2.0, np.nan], [6.0, 30.0]])
    out = models.leave_one_out_mean(x)
    # column 0: (2 + 6) / 2, (1 + 6) / 2, (1 + 2) / 2; column 1: 30, mean of all 20, 10
    assert out.tolist() == [[4.0, 30.0], [3.5, 20.0], [1.5, 10.0]]
    assert np.isnan(models.leave_one_out_mean(np.array([[5.0]]))).all()  # one alone
    sa = np.array([[1.0], [2.0], [6.0]])
    lam = np.array([[0.5], [0.5], [0.5]])
    # PP_lopo: 0.5 SA_i + 0.5 mean of the others; PP: 0.5 SA_i + 0.5 mean of all (3)
    assert models.pp_estimate(sa, lam, leave_one_out=True).ravel().tolist() == [2.5, 2.75, 3.75]
    assert models.pp_estimate(sa, lam).ravel().tolist() == [2.0, 2.5, 4.5]


def test_leave_one_participant_out_keeps_the_osfa_pool():
    """OSFA_lopo of each participant: the mean of the *other* pool members' SA. A participant
    outside the pool (diagnosed, left out of the OSFA) gets the pool's mean."""
    sa = pd.DataFrame({"participant_id": ["a", "b", "c", "a", "b", "c"],
                       "condition": ["HOR"] * 3 + ["VER"] * 3,
                       "G": [10.0, 20.0, 60.0, 1.0, 2.0, 3.0]})
    out = models.leave_one_participant_out(sa, ["G"]).set_index(["condition", "participant_id"])
    assert out.loc[("HOR", "a"), "G"] == 40.0 and out.loc[("HOR", "c"), "G"] == 15.0
    assert out.loc[("VER", "b"), "G"] == 2.0 and (out["n_participants"] == 2).all()
    assert set(out["level"]) == {"OSFA_lopo"}
    pool = np.array([True, True, False, True, True, True])
    out = models.leave_one_participant_out(sa, ["G"], pool).set_index(
        ["condition", "participant_id"])
    assert out.loc[("HOR", "c"), "G"] == 15.0  # outside the pool: the mean of a and b
    assert out.loc[("HOR", "a"), "G"] == 20.0  # only b is left in the pool


def test_sa_intervals_from_the_scatter_of_the_runs():
    """SA se = SD / sqrt(n) of the runs in the average, CI mean +- t_{n-1} se: runs G 10, 12,
    14, 16 -> mean 13, SD sqrt(20 / 3), se sqrt(5 / 3), t_{3, 0.975} = 3.1824."""
    from scipy.stats import t

    runs = pd.DataFrame({"participant_id": ["a"] * 5 + ["b"], "condition": ["HOR"] * 6,
                         "G": [10.0, 12.0, 14.0, 16.0, 99.0, 5.0],
                         "in_average": [True, True, True, True, False, True]})
    out = models.sa_intervals(runs, parameters=["G"]).set_index("participant_id")
    se = np.sqrt(5 / 3)
    assert out.at["a", "se_G"] == pytest.approx(se, rel=1e-12)
    q = t.ppf(0.975, 3)
    assert out.at["a", "ci_low_G"] == pytest.approx(13 - q * se, rel=1e-12)
    assert out.at["a", "ci_high_G"] == pytest.approx(13 + q * se, rel=1e-12)
    assert np.isnan(out.at["b", "se_G"]) and np.isnan(out.at["b", "ci_low_G"])  # one run
    pp = models.normal_intervals(pd.DataFrame({"G": [20.0], "se_G": [1.0]}), ["G"], 0.95)
    assert pp.at[0, "ci_low_G"] == pytest.approx(20 - 1.959964, abs=1e-6)
