"""Unit tests of bdft.validation: the pseudo-true value the Eq. 5 estimator targets."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from bdft import fit, models, signals, simulate, validation

KEYS = validation.KEYS
N_MC = 300
#: relative FRF noise per line like the default cohort's (0.40 at line 1 to ~0.03 at lines 7-10)
RELATIVE_SD = np.array([0.40, 0.15, 0.08, 0.06, 0.05, 0.04, 0.03, 0.03, 0.03, 0.03])


def _mismatched_run():
    """Eq. 4 times a lightly damped arm mode (bdft.simulate), its Eq. 5 projection, noise SDs."""
    omega = signals.disturbance_table()["omega"].to_numpy()
    eq4 = {"G": 21.0, "omega": 6.0, "zeta": 0.7, "tau": 0.06}
    H = simulate.true_response(omega, eq4, {"gain": 0.6, "omega": 13.0, "zeta": 0.15})
    proj = simulate.eq4_projection(omega, H, eq4)
    return omega, H, RELATIVE_SD * np.abs(H), np.array([proj[p] for p in simulate.PARAMS])


def _tables(omega, H, sd, truth, n_runs=1):
    runs = [{"participant_id": "sub-01", "session": "ses-1", "run": r, "condition": "HOR"}
            for r in range(n_runs)]
    lines = pd.DataFrame([{**run, "k": k + 1, "omega": omega[k], "H_sd": sd[k],
                           "H_re": H[k].real, "H_im": H[k].imag}
                          for run in runs for k in range(omega.size)])
    truth_table = pd.DataFrame([{**run, **dict(zip(simulate.PARAMS, truth, strict=True))}
                                for run in runs])
    return lines, truth_table


@pytest.fixture(scope="module")
def monte_carlo():
    """N_MC noisy FRFs of the mismatched run (circular Gaussian noise of SD sd per line), each
    fitted by the pipeline's Eq. 5 fit with its mismatch-aware M-estimator SEs
    (fit.se_mismatch: true)."""
    omega, H, sd, proj = _mismatched_run()
    rng = np.random.default_rng(11)
    noise = (rng.standard_normal((N_MC, omega.size))
             + 1j * rng.standard_normal((N_MC, omega.size))) / np.sqrt(2)
    settings = fit.FitSettings("gain_msd_delay", (0, 0, 0, 0), (35, 15, 2, 2), (20, 6, 0.6, 0.1),
                               se_mismatch=True)
    # each draw polished on its own (groups): one polish of all 300 costs the cube of their number
    results = fit.fit_frfs(omega, H + noise * sd, np.tile(sd, (N_MC, 1)), settings,
                           groups=np.arange(N_MC))
    estimates = np.array([r.params for r in results])
    se = np.array([r.se for r in results])
    return omega, H, sd, proj, estimates, se


def test_pseudo_truth_is_what_the_estimator_converges_to(monte_carlo):
    """The mean of 300 Eq. 5 estimates agrees with the pseudo-true value within 3 standard
    errors of that mean (plus 0.1 SD for the 200-draw expectation) for every parameter, while
    it differs from the noise-free projection (the truth of run_parameters.tsv) in omega by
    more than 4 of them: with mismatch the noise moves the Eq. 5 target."""
    omega, H, sd, proj, estimates, _ = monte_carlo
    lines, truth = _tables(omega, H, sd, proj)
    true_frf = lines.drop(columns=["omega", "H_sd"])
    pseudo = validation.pseudo_true_parameters(true_frf, lines, truth, n_draws=200, seed=0)
    theta = pseudo[list(validation.PARAMETERS)].to_numpy()[0]
    mean, spread = estimates.mean(axis=0), estimates.std(axis=0, ddof=1)
    sem = spread / np.sqrt(N_MC)
    assert np.all(np.abs(mean - theta) < 3 * sem + 0.1 * spread), (mean, theta, sem)
    assert abs(mean[1] - proj[1]) > 4 * sem[1], (mean[1], proj[1], sem[1])


def test_pseudo_truth_of_exact_eq4_dynamics_is_close_to_the_truth():
    """Without mismatch the expected-cost minimiser stays within 0.25 SE of the Eq. 4 truth.
    What remains is the noisy denominator of Eq. 5's relative error at these noise levels:
    measured -0.19 (G), +0.06 (omega), -0.17 (zeta), -0.01 (tau) SE."""
    omega = signals.disturbance_table()["omega"].to_numpy()
    truth = np.array([21.0, 6.0, 0.7, 0.06])
    H = models.gain_msd_delay_response(omega, *truth)
    sd = RELATIVE_SD * np.abs(H)
    lines, truth_table = _tables(omega, H, sd, truth)
    pseudo = validation.pseudo_true_parameters(lines.drop(columns=["omega", "H_sd"]), lines,
                                               truth_table, n_draws=200, seed=0)
    theta = pseudo[list(validation.PARAMETERS)].to_numpy()[0]
    se = np.sqrt(np.diag(fit.m_estimator_covariance("gain_msd_delay", truth, omega, H, sd)))
    assert np.all(np.abs(theta - truth) < 0.25 * se), ((theta - truth) / se)


def test_coverage_of_the_pseudo_truth_and_deterministic_draws(monte_carlo):
    """The mismatch-aware M-estimator intervals cover the pseudo-true value in 92-98 % of the
    300 fits (the binomial SD of a coverage is 1.3 %), and the pseudo-true value is the same
    for the same seed and draws."""
    omega, H, sd, proj, estimates, se = monte_carlo
    lines, truth = _tables(omega, H, sd, proj)
    true_frf = lines.drop(columns=["omega", "H_sd"])
    first = validation.pseudo_true_parameters(true_frf, lines, truth, n_draws=200, seed=0)
    again = validation.pseudo_true_parameters(true_frf, lines, truth, n_draws=200, seed=0)
    pd.testing.assert_frame_equal(first, again)
    theta = first[list(validation.PARAMETERS)].to_numpy()[0]
    covered = np.abs(estimates - theta) <= 1.96 * se
    for p, share in zip(validation.PARAMETERS, covered.mean(axis=0), strict=True):
        assert 0.92 <= share <= 0.98, (p, share)


def test_recovery_table_takes_z_against_the_pseudo_truth():
    est = pd.DataFrame([{"participant_id": "sub-01", "session": "ses-1", "run": 1,
                         "condition": "HOR", "G": 20.0, "omega": 6.0, "zeta": 0.7, "tau": 0.06,
                         "se_G": 1.0, "se_omega": 0.1, "se_zeta": 0.05, "se_tau": 0.005}])
    truth = est[KEYS].assign(G=22.5, omega=6.0, zeta=0.7, tau=0.06)
    pseudo = est[KEYS].assign(G=21.0, omega=6.0, zeta=0.7, tau=0.06)
    rec = validation.recovery_table(est, truth, 0.95, pseudo)
    assert rec.loc[0, "G_z"] == pytest.approx(-1.0)            # against the pseudo-truth
    assert rec.loc[0, "G_error"] == pytest.approx(-2.5)        # errors against the truth
    assert rec.loc[0, "G_mismatch_bias"] == pytest.approx(-1.5)
    assert bool(rec.loc[0, "G_covered"]) and not bool(rec.loc[0, "G_covered_truth"])


def test_rice_sandwich_matches_the_monte_carlo_spread_under_mismatch(monte_carlo):
    """Median SE / empirical SD of the 300 fits within 0.85-1.2 for every parameter (measured
    0.96 / 1.01 / 1.14 / 1.06); the correct-model formula (mismatch=False) is too small for G
    and zeta (measured 0.71 and 0.68 of the SD)."""
    omega, H, sd, _, estimates, se = monte_carlo
    spread = estimates.std(axis=0, ddof=1)
    ratio = np.median(se, axis=0) / spread
    assert np.all((ratio > 0.85) & (ratio < 1.2)), ratio
    rng = np.random.default_rng(11)
    noise = (rng.standard_normal((N_MC, omega.size))
             + 1j * rng.standard_normal((N_MC, omega.size))) / np.sqrt(2)
    naive = np.array([np.sqrt(np.diag(fit.m_estimator_covariance(
        "gain_msd_delay", x, omega, H + noise[i] * sd, sd, mismatch=False)))
        for i, x in enumerate(estimates)])
    naive_ratio = np.median(naive, axis=0) / spread
    assert naive_ratio[0] < 0.8 and naive_ratio[2] < 0.8, naive_ratio


def _recovery_rows(errors_pct, z):
    """A recovery table of omega errors [% of the truth 10 rad/s] and their z (other
    parameters exact, z 0)."""
    rows = []
    for i, (e, zi) in enumerate(zip(errors_pct, z, strict=True)):
        row = {"participant_id": "sub-01", "session": "ses-1", "run": i, "condition": "HOR"}
        for p in validation.PARAMETERS:
            row[f"{p}_error"] = 0.0
            row[f"{p}_relative_error_pct"] = 0.0
            row[f"{p}_z"] = 0.0
        row["omega_relative_error_pct"] = e
        row["omega_error"] = e / 10.0
        row["omega_z"] = zi
        rows.append(row)
    return pd.DataFrame(rows)


def test_a_gross_failure_is_a_large_error_its_interval_does_not_explain():
    """Limit 25 %: 30 % at z 1.5 is a noisy run (no failure with gross_z 4), 30 % at z 6 and 30 %
    without an SE (z NaN: a parameter at a bound) are failures, 10 % at z 9 is not (within the
    limit); without gross_z every error beyond the limit is one."""
    limits = {"G": 40.0, "omega": 25.0, "zeta": 100.0, "tau": 40.0}
    rec = _recovery_rows([30.0, 30.0, 30.0, 10.0], [1.5, 6.0, np.nan, 9.0])
    assert validation.gross_failures(rec, limits, 4.0).tolist() == ["", "omega", "omega", ""]
    assert validation.gross_failures(rec, limits).tolist() == ["omega", "omega", "omega", ""]


def test_coverage_interval_is_the_wilson_interval():
    """131 of 135: the Wilson (1927) score interval by hand, 0.926-0.988; 95 of 100 contains 0.95."""
    low, high = validation.coverage_interval(131, 135)
    n, p, q = 135, 131 / 135, 1.959963985
    centre = (p + q**2 / (2 * n)) / (1 + q**2 / n)
    half = q * np.sqrt(p * (1 - p) / n + q**2 / (4 * n**2)) / (1 + q**2 / n)
    np.testing.assert_allclose([low, high], [centre - half, centre + half], rtol=1e-9)
    low, high = validation.coverage_interval(95, 100)
    assert low < 0.95 < high
    assert np.isnan(validation.coverage_interval(0, 0)[0])


def test_recovery_summary_reports_the_z_moments_and_takes_the_tables_gross_failures(tmp_path):
    """Four runs in the average with omega z of -1, 0, 1, 2: mean 0.5, SD sqrt(5/3) by hand.
    The recovery check writes gross_failure beside the table; the summary counts that column
    (one run named 'omega', though its 30 % error at z 2 is no failure by gross_z 4), also as
    recovery.tsv holds it when read back (an empty column is NaN)."""
    rec = _recovery_rows([0.0, 0.0, 0.0, 30.0], [-1.0, 0.0, 1.0, 2.0])
    for p in validation.PARAMETERS:
        rec[f"se_{p}"] = 1.0
        rec[f"{p}_covered"] = rec[f"{p}_z"].abs() <= 1.96
        rec[f"{p}_covered_truth"] = rec[f"{p}_covered"]
    rec = rec.assign(in_average=True, failed=False, degenerate=False)
    limits = {"G": 40.0, "omega": 25.0, "zeta": 100.0, "tau": 40.0}
    p95 = dict.fromkeys(validation.PARAMETERS, 50.0)

    def summary(table):
        out = validation.recovery_summary(table, p95, limits, (0.92, 0.97), gross_z=4.0)
        return out.set_index("parameter")

    computed = summary(rec)
    assert computed.loc["omega", "mean_z"] == pytest.approx(0.5)
    assert computed.loc["omega", "sd_z"] == pytest.approx(np.sqrt(5.0 / 3.0))
    assert computed.loc["omega", "coverage"] == pytest.approx(0.75)
    assert computed.loc["omega", "n_gross"] == 0
    marked = rec.assign(gross_failure=["", "", "", "omega"])
    assert summary(marked).loc["omega", "n_gross_in_average"] == 1
    assert not summary(marked).loc["omega", "pass"]
    path = tmp_path / "recovery.tsv"
    rec.assign(gross_failure="").to_csv(path, sep="\t", index=False)
    back = pd.read_csv(path, sep="\t", dtype={"participant_id": str, "session": str})
    assert back["gross_failure"].isna().all()
    assert summary(back).loc["all", "n_gross"] == 0


def test_model_interval_coverage_against_the_mean_truth_of_the_averaged_runs():
    keys = dict(session="ses-1", condition="HOR")
    est = pd.DataFrame([{"participant_id": "a", "run": r, **keys, "in_average": r < 3}
                        for r in (1, 2, 3)])
    truth = pd.DataFrame([{"participant_id": "a", "run": r, **keys, "G": g, "omega": 6.0,
                           "zeta": 0.7, "tau": 0.1} for r, g in ((1, 10.0), (2, 14.0),
                                                                 (3, 100.0))])
    row = {"level": "SA", "participant_id": "a", "condition": "HOR"}
    for p, (value, low, high) in {"G": (12.5, 11.0, 13.0), "omega": (6.0, 6.1, 7.0),
                                  "zeta": (0.7, 0.6, 0.8), "tau": (0.1, 0.09, 0.11)}.items():
        row.update({p: value, f"ci_low_{p}": low, f"ci_high_{p}": high})
    models_table = pd.DataFrame([row, {**row, "level": "OSFA"}])
    intervals, summary = validation.model_interval_coverage(models_table, est, truth)
    g = intervals.set_index("parameter").loc["G"]
    assert g["truth_mean"] == 12.0 and g["covered"]  # runs 1 and 2 only: (10 + 14) / 2
    assert not intervals.set_index("parameter").loc["omega", "covered"]  # 6 below [6.1, 7]
    assert set(intervals["level"]) == {"SA"}
    total = summary[(summary["level"] == "SA") & (summary["condition"] == "all")].iloc[0]
    assert (total["n_intervals"], total["n_covered"]) == (4, 3)
