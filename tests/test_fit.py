"""Eq. 5 cost, multi-start bounded fit, bound flags, standard errors, VAF (bdft.fit)."""

from __future__ import annotations

import numpy as np
import pytest
from bdft import fit, models, signals

OMEGA = signals.disturbance_table()["omega"].to_numpy()
EQ4_ARGS = ("gain_msd_delay", (0, 0, 0, 0), (35, 15, 2, 2), (20, 6, 0.6, 0.1))
EQ4 = fit.FitSettings(*EQ4_ARGS)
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


# Noise of a typical run (sub-01 run 11 of the default cohort, issue 13): the relative SD of the
# FRF falls about 13-fold from line 1 to lines 7-10.
MC_TRUE = np.array([20.0, 6.0, 0.55, 0.05])
MC_REL_SD = np.array([0.40, 0.25, 0.12, 0.08, 0.06, 0.05, 0.03, 0.03, 0.03, 0.03])


def monte_carlo_fits(settings, n=120, seed=11):
    H = models.frequency_response("gain_msd_delay", MC_TRUE, OMEGA)
    sd = MC_REL_SD * np.abs(H)
    rng = np.random.default_rng(seed)
    noise = sd / np.sqrt(2) * (rng.standard_normal((n, 10)) + 1j * rng.standard_normal((n, 10)))
    # each run polished on its own (groups): the runs are independent, and one polish of all
    # 120 would cost the cube of their number
    results = fit.fit_frfs(OMEGA, H + noise, np.tile(sd, (n, 1)), settings, groups=np.arange(n))
    return H, sd, results


@pytest.mark.parametrize("cost,covariance", [("eq5", fit.m_estimator_covariance),
                                             ("ml", fit.weighted_ls_covariance)])
def test_standard_errors_match_monte_carlo(cost, covariance):
    """The SE formula of each cost against the spread of 120 seeded fits to noisy FRFs of a
    known system (circular complex noise of the stated SD, heteroscedastic as in the cohort).
    SE at the truth / Monte Carlo SD within [0.8, 1.25]: the SD of an SD from 120 draws is
    ~6.5 %, so this is ~3.5 sigma either side, while the unweighted least-squares formula the
    pipeline used before is 1.77x too large for G here (asserted: it must fail the check)."""
    settings = fit.FitSettings(*EQ4_ARGS, cost=cost)
    H, sd, results = monte_carlo_fits(settings)
    est = np.array([r.params for r in results])
    assert not any(r.degenerate for r in results)
    mc = np.std(est, axis=0, ddof=1)
    se = np.sqrt(np.diag(covariance("gain_msd_delay", MC_TRUE, OMEGA, H, sd)))
    ratio = se / mc
    assert np.all((ratio > 0.8) & (ratio < 1.25)), ratio
    # the per-run SEs the fit reports are those of the formula at the estimate
    reported = np.array([r.se for r in results])
    assert np.all(np.isfinite(reported))
    median_ratio = np.median(reported, axis=0) / mc
    assert np.all((median_ratio > 0.8) & (median_ratio < 1.25)), median_ratio
    if cost == "eq5":
        old = np.sqrt(np.diag(fit.linearised_covariance("gain_msd_delay", MC_TRUE, OMEGA, H, sd)))
        assert old[0] / mc[0] > 1.25


def test_standard_error_at_an_active_bound_is_nan():
    H = models.frequency_response("gain_msd_delay", (45.0, 6.0, 0.7, 0.1), OMEGA)
    for cost in fit.COSTS:
        r = fit.fit_frf(OMEGA, H, 0.05 * np.abs(H), fit.FitSettings(*EQ4_ARGS, cost=cost))
        assert r.at_bound.tolist() == [True, False, False, False]
        assert np.isnan(r.se[0]) and np.all(np.isfinite(r.se[1:])) and np.all(r.se[1:] > 0)


def test_free_parameters_at_a_bound_get_the_marginal_standard_errors():
    """With omega at its bound, the SEs of G, zeta, tau are those of the whole sandwich (the
    bound parameter's uncertainty propagated), larger than with omega held fixed: omega and
    zeta of a lightly damped mode are strongly correlated (here their conditional SE is less
    than half the marginal one)."""
    x = np.array([20.0, 15.0, 0.9, 0.08])
    H = models.frequency_response("gain_msd_delay", x, OMEGA)
    sd = 0.05 * np.abs(H)
    full = fit.m_estimator_covariance("gain_msd_delay", x, OMEGA, H, sd)
    at = fit.m_estimator_covariance("gain_msd_delay", x, OMEGA, H, sd,
                                    free=np.array([True, False, True, True]))
    assert np.isnan(at[1]).all() and np.isnan(at[:, 1]).all()
    keep = [0, 2, 3]
    np.testing.assert_allclose(at[np.ix_(keep, keep)], full[np.ix_(keep, keep)], rtol=1e-12)
    # the conditional covariance (omega known) of the free block alone, for comparison
    H_model = models.frequency_response("gain_msd_delay", x, OMEGA)
    Jc = -models.model_jacobian("gain_msd_delay", x, OMEGA) / H[:, None]
    s = fit.relative_error_sd(H, H_model, sd)
    Jr = np.vstack([Jc.real, Jc.imag])
    w = np.tile(np.sqrt(np.pi) / (2 * s), 2)
    bread = (Jr * w[:, None]).T @ Jr
    meat = Jr.T @ Jr / 2
    b, m = bread[np.ix_(keep, keep)], meat[np.ix_(keep, keep)]
    conditional = np.linalg.inv(b) @ m @ np.linalg.inv(b) * 20 / 16
    assert np.sqrt(conditional[1, 1]) < 0.5 * np.sqrt(at[2, 2])


def test_ml_cost_recovers_exact_frf_and_is_the_weighted_sum():
    true = (27.0, 6.5, 0.7, 0.1)
    H = models.frequency_response("gain_msd_delay", true, OMEGA)
    sd = 0.05 * np.abs(H)
    r = fit.fit_frf(OMEGA, H, sd, fit.FitSettings(*EQ4_ARGS, cost="ml"))
    np.testing.assert_allclose(r.params, true, rtol=1e-6)
    assert r.cost_function == "ml" and r.cost < 1e-8
    H_mod = models.frequency_response("gain_msd_delay", (26.0, 6.5, 0.7, 0.1), OMEGA)
    assert fit.ml_cost(H, H_mod, sd) == pytest.approx(np.sum(np.abs(H - H_mod) ** 2 / sd**2))
    with pytest.raises(ValueError, match="fit.cost"):
        fit.FitSettings(*EQ4_ARGS, cost="l2")


def test_degenerate_detector_on_a_constructed_frf():
    """The degenerate minimum of Eq. 5: G ~ 0, zeta ~ 0 and the resonance on line 4, so the
    model is ~0 on nine lines (e = 1) and fits line 4 exactly. It is flagged; the true model,
    a 30 % gain error and a fit missing one line are not."""
    true = (20.0, 6.0, 0.55, 0.05)
    H = models.frequency_response("gain_msd_delay", true, OMEGA)
    w4 = OMEGA[3]
    # resonance peak of G w^2 / (2 j zeta w^2) * exp(-j w tau) = H[3]: solve for G / zeta
    zeta = 1e-9
    tau = float(np.mod(-np.pi / 2 - np.angle(H[3]), 2 * np.pi) / w4)  # phase -pi/2 - w tau
    G = float(np.abs(H[3]) * 2 * zeta)
    degenerate = models.frequency_response("gain_msd_delay", (G, w4, zeta, tau), OMEGA)
    e = np.abs(fit.relative_error(H, degenerate))
    assert e[3] < 1e-6 and np.all(np.abs(np.delete(e, 3) - 1) < 1e-3)
    assert fit.degenerate_fit(H, degenerate)
    assert not fit.degenerate_fit(H, H)
    assert not fit.degenerate_fit(H, 0.7 * H)
    one_off = H.copy()
    one_off[0] = 0.0
    assert not fit.degenerate_fit(H, one_off)
    assert fit.degenerate_fit(H, 0.0 * H)  # nothing explained at all


def test_fit_flags_a_degenerate_solution():
    """An FRF whose first nine lines are pure noise around 0 (the feedthrough is buried) and
    whose last line is clean: whatever the cost finds, it cannot explain the lines, and the
    result is flagged."""
    rng = np.random.default_rng(2)
    H = models.frequency_response("gain_msd_delay", (20.0, 6.0, 0.55, 0.05), OMEGA)
    noisy = H.copy()
    noisy[:9] = 5.0 * np.abs(H[:9]) * np.exp(2j * np.pi * rng.random(9))  # unrelated phases
    sd = np.abs(H) * np.r_[np.full(9, 5.0), 0.01]
    r = fit.fit_frf(OMEGA, noisy, sd, EQ4)
    H_fit = models.frequency_response("gain_msd_delay", r.params, OMEGA)
    assert r.degenerate == fit.degenerate_fit(noisy, H_fit)
    assert r.degenerate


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


def test_rice_moments_exact_limits_and_monte_carlo():
    """nu = 0: the Rayleigh values (1/2, 0, sqrt(pi/2)/2) to 1e-4; nu = 50: the asymptotics
    (cos2 -> 1, sin2 -> 1/nu^2, cos2_rho -> 1/nu, sin2_rho -> 1/nu^3) to 2 %; nu = 1.5: a
    seeded Monte Carlo of 400 000 draws (SE of each mean below 0.2 %) within 1 %."""
    m = fit.rice_moments(np.array([0.0, 50.0, 1.5]))
    assert m["cos2"][0] == pytest.approx(0.5, abs=1e-4)
    assert m["sin2"][0] == pytest.approx(0.5, abs=1e-4)
    assert m["cos"][0] == pytest.approx(0.0, abs=1e-12)
    assert m["cos2_rho"][0] == pytest.approx(np.sqrt(np.pi / 2) / 2, rel=1e-4)
    assert m["sin2_rho"][0] == pytest.approx(np.sqrt(np.pi / 2) / 2, rel=1e-4)
    nu = 50.0
    for key, value in {"cos2": 1.0, "sin2": nu**-2, "cos2_rho": 1 / nu,
                       "sin2_rho": nu**-3}.items():
        assert m[key][1] == pytest.approx(value, rel=0.02), key
    rng = np.random.default_rng(5)
    x, y = 1.5 + rng.standard_normal(400_000), rng.standard_normal(400_000)
    rho, c, s = np.hypot(x, y), x / np.hypot(x, y), y / np.hypot(x, y)
    mc = {"cos2": np.mean(c**2), "sin2": np.mean(s**2), "cos": np.mean(c),
          "cos2_rho": np.mean(c**2 / rho), "sin2_rho": np.mean(s**2 / rho)}
    for key, value in mc.items():
        assert m[key][2] == pytest.approx(value, rel=0.01), key


def test_mismatch_threshold_is_the_family_wise_noise_quantile():
    """10 lines, alpha 0.05: ln(200) = 5.298 with the SD known; with an SD of 12 degrees of
    freedom the F(2, 12) quantile 0.995, which a seeded Monte Carlo of |e|^2 / s_hat^2 exceeds
    in 0.5 % of draws (within 0.1 % at 400 000 draws, 7 binomial SDs)."""
    assert fit.mismatch_threshold(10) == pytest.approx(np.log(200.0))
    q = fit.mismatch_threshold(10, 0.05, np.array([12.0, 8.0]))
    assert q[0] == pytest.approx(8.51, abs=0.01) and q[1] == pytest.approx(11.04, abs=0.01)
    from scipy import stats

    np.testing.assert_allclose(q, stats.f.isf(0.005, 2, [12.0, 8.0]), rtol=1e-12)
    rng = np.random.default_rng(3)
    n = 400_000
    e2 = rng.exponential(size=n)                         # |e|^2 / s^2, s known
    s2 = rng.chisquare(12, size=n) / 12                  # s_hat^2 / s^2 from 12 dof
    assert abs(np.mean(e2 / s2 > q[0]) - 0.005) < 0.001


def test_rice_moments_of_noise_lines_are_those_of_a_row_wise_call():
    """Lines with nu = 0 take one shared row (computed once), lines with nu > 0 their own: the
    values are bit for bit those of each line computed alone, and at nu = 0 the closed forms
    (cos2 = sin2 = 1/2, cos = 0, cos2_rho = sin2_rho = sqrt(pi/2)/2) to the rule's 1e-5."""
    nu = np.array([0.0, 3.0, 0.0, 0.7])
    mixed = fit.rice_moments(nu)
    for i, v in enumerate(nu):
        alone = fit.rice_moments(np.array([v]))
        for k in mixed:
            assert mixed[k][i] == alone[k][0], (k, v)
    zero = fit.rice_moments(np.zeros(1))
    np.testing.assert_allclose([zero["cos2"][0], zero["sin2"][0], zero["cos2_rho"][0]],
                               [0.5, 0.5, np.sqrt(np.pi / 2) / 2], rtol=1e-5)
    assert abs(zero["cos"][0]) < 1e-12
