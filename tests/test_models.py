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


@pytest.mark.parametrize("structure,params", [
    ("gain_msd_delay", (27.0, 6.5, 0.7, 0.1)),
    ("gain_msd_delay", (20.0, 12.0, 0.3, 0.065)),
    ("mass_spring_damper_delay", (20.0, 0.03, 0.3, 1.2, 0.08)),
])
def test_discrete_matches_continuous(structure, params):
    """Bilinear transform + integer delay + Thiran all-pass at 100 Hz: at the disturbance lines
    (<= 17.3 rad/s, i.e. <= 0.055 of the sampling rate) the magnitude agrees within 1 % and the
    phase within 1 deg (Tustin frequency warping ~ (w T / 2)^2 / 3 = 0.25 % at the top line;
    the Thiran all-pass' group delay is flat to ~1e-3 samples there)."""
    doc = models.discretise(structure, params, 100.0)
    Hc = models.frequency_response(structure, params, OMEGA)
    Hd = models.discrete_frequency_response(doc, OMEGA)
    np.testing.assert_allclose(np.abs(Hd), np.abs(Hc), rtol=0.01)
    np.testing.assert_allclose(np.degrees(np.angle(Hd / Hc)), 0.0, atol=1.0)
    # and in the time domain: the canceller's output to the disturbance acceleration
    fs = 100.0
    t = np.arange(3 * 8192) / fs
    a = signals.disturbance_acceleration(t)
    y = models.apply_realisation(doc, a)[-8192:]
    table = signals.disturbance_table()
    ph = table["phase"].to_numpy()
    amp = table["accel_amplitude"].to_numpy()
    y_exact = -np.sin(np.multiply.outer(t[-8192:], OMEGA) + ph + np.angle(Hc)) @ (amp * np.abs(Hc))
    assert np.sqrt(np.mean((y - y_exact) ** 2)) < 0.01 * np.std(y_exact)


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
    assert set(m["level"]) == {"SA", "OSFA"} and (m[m.level == "OSFA"].participant_id == "all").all()
    vaf = out["model_vaf"]
    assert len(vaf) == 8 * 3 and set(vaf["model"]) == {"run", "SA", "OSFA"}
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
