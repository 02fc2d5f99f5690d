"""Eq. 5 cost, multi-start bounded fit, bound flags, standard errors, VAF (bdft.fit)."""

from __future__ import annotations

import numpy as np
import pytest
from bdft import fit, models, signals

OMEGA = signals.disturbance_table()["omega"].to_numpy()
EQ4 = fit.FitSettings("gain_msd_delay", (0, 0, 0, 0), (35, 15, 2, 2), (20, 6, 0.6, 0.1))
EQ53 = fit.FitSettings("mass_spring_damper_delay", (0,) * 5, (30, 4, 12, 40, 2),
                       (15, 2, 2, 30, 0.1))


def test_relative_error_cost_by_hand():
    H_hat = np.array([2 + 0j, 1j, -4 + 3j])
    H_mod = np.array([1 + 0j, 0j, -4 + 3j])
    # |(2-1)/2| + |(1j-0)/1j| + 0 = 0.5 + 1 + 0
    assert fit.relative_error_cost(H_hat, H_mod) == pytest.approx(1.5, abs=1e-15)
    H_mod = np.array([2 + 1j, 2j, 0j])
    # |-1j/2| = 0.5; |-1j/1j| = 1; |(-4+3j)/(-4+3j)| = 1
    assert fit.relative_error_cost(H_hat, H_mod) == pytest.approx(2.5, abs=1e-15)


@pytest.mark.parametrize("true", [
    (27.0, 6.5, 0.7, 0.1),        # a typical HOR run of Appendix B
    (15.0, 12.0, 0.3, 0.35),      # delay far from the initial 0.1 s: the delay-phase trap
    (10.0, 14.0, 0.2, 1.2),       # a second of delay: several phase turns at the top line
    (34.9, 4.0, 1.5, 0.02),
])
def test_fit_recovers_parameters_from_exact_frf(true):
    H = models.frequency_response("gain_msd_delay", true, OMEGA)
    result = fit.fit_frf(OMEGA, H, 0.05 * np.abs(H), EQ4)
    np.testing.assert_allclose(result.params, true, rtol=1e-6)
    assert result.cost < 1e-6
    assert not result.at_bound.any()


def test_fit_is_deterministic():
    rng = np.random.default_rng(3)
    H = models.frequency_response("gain_msd_delay", (25, 7, 0.8, 0.09), OMEGA)
    H = H * (1 + 0.05 * rng.standard_normal(10))
    a = fit.fit_frf(OMEGA, H, 0.05 * np.abs(H), EQ4)
    b = fit.fit_frf(OMEGA, H, 0.05 * np.abs(H), EQ4)
    np.testing.assert_array_equal(a.params, b.params)


def test_fit_minimises_eq5_better_than_neighbours():
    """On noisy data the solution is a local minimum of Eq. 5 itself (not of the smooth L2
    surrogate): every small move along a parameter axis raises J."""
    rng = np.random.default_rng(5)
    H = models.frequency_response("gain_msd_delay", (25, 7, 0.8, 0.09), OMEGA)
    H = H + 0.05 * np.abs(H) * (rng.standard_normal(10) + 1j * rng.standard_normal(10))
    r = fit.fit_frf(OMEGA, H, 0.05 * np.abs(H), EQ4)
    J0 = fit.relative_error_cost(H, models.frequency_response("gain_msd_delay", r.params, OMEGA))
    assert J0 == pytest.approx(r.cost)
    for i in range(4):
        for step in (-1e-4, 1e-4):
            x = r.params.copy()
            x[i] *= 1 + step
            J = fit.relative_error_cost(H, models.frequency_response("gain_msd_delay", x, OMEGA))
            assert J >= J0 - 1e-12


def test_gain_at_upper_bound_is_flagged():
    H = models.frequency_response("gain_msd_delay", (45.0, 6.0, 0.7, 0.1), OMEGA)
    r = fit.fit_frf(OMEGA, H, 0.05 * np.abs(H), EQ4)
    assert r.params[0] == pytest.approx(35.0)
    assert r.at_bound.tolist() == [True, False, False, False]


def test_standard_errors_match_monte_carlo():
    """Linearised SEs against the spread of 150 fits to noisy FRFs (circular complex noise of
    the stated SD). The SE is that of the smooth relative least-squares fit; the Eq. 5 (sum of
    moduli) estimator is somewhat less efficient, so the Monte Carlo SD is up to ~20 % larger:
    the check allows SE/SD in [0.7, 1.15] (SD of an SD from 150 draws ~6 %)."""
    true = (27.0, 6.5, 0.7, 0.1)
    H = models.frequency_response("gain_msd_delay", true, OMEGA)
    sd = 0.05 * np.abs(H)
    rng = np.random.default_rng(11)
    est = []
    for _ in range(150):
        noise = sd / np.sqrt(2) * (rng.standard_normal(10) + 1j * rng.standard_normal(10))
        est.append(fit.fit_frf(OMEGA, H + noise, sd, EQ4).params)
    mc = np.std(est, axis=0, ddof=1)
    se = fit.fit_frf(OMEGA, H, sd, EQ4).se
    ratio = se / mc
    assert np.all((ratio > 0.7) & (ratio < 1.15)), ratio


def test_eq53_structure_recovers_equivalent_parameters():
    true = (27.0 * 1.2, 1.2 / 6.5**2, 2 * 0.7 * 1.2 / 6.5, 1.2, 0.1)
    H = models.frequency_response("mass_spring_damper_delay", true, OMEGA)
    r = fit.fit_frf(OMEGA, H, 0.05 * np.abs(H), EQ53)
    eq = models.equivalent_second_order("mass_spring_damper_delay", r.params)
    np.testing.assert_allclose([eq["G"], eq["omega"], eq["zeta"], eq["tau"]],
                               [27.0, 6.5, 0.7, 0.1], rtol=1e-6)
    # G, m, b, k share a common scale the FRF cannot see: no finite SEs for them
    assert np.isnan(r.se).all()


def test_vaf():
    U = np.array([1 + 1j, 2 - 1j, 0.5j])
    A = np.array([0.5, 1j, 2.0])
    H = U / A
    assert fit.variance_accounted_for(U, A, H) == pytest.approx(100.0)
    assert fit.variance_accounted_for(U, A, 0 * H) == pytest.approx(0.0)
    # residual 10 % of the amplitude on every line: 1 - 0.01 = 99 %
    assert fit.variance_accounted_for(U, A, 0.9 * H) == pytest.approx(99.0)
