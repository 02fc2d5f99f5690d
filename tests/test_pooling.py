"""Partially pooled (PP) models: the one-way random-effects estimator and its limits (issue 15)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from bdft import models


def balanced(k, n, mu, sb, sw, seed):
    rng = np.random.default_rng(seed)
    b = rng.normal(0.0, sb, k)
    y = mu + b[:, None] + rng.normal(0.0, sw, (k, n))
    groups = np.repeat([f"g{i:02d}" for i in range(k)], n)
    return y, groups


def test_moment_estimator_is_the_balanced_anova_closed_form():
    y, groups = balanced(k=12, n=6, mu=3.0, sb=0.4, sw=0.3, seed=1)
    k, n = y.shape
    means = y.mean(axis=1)
    msw = np.sum((y - means[:, None]) ** 2) / (k * (n - 1))
    msb = n * np.sum((means - y.mean()) ** 2) / (k - 1)
    mu, between, within = models.moment_variance_components(y.ravel(), groups)
    assert mu == pytest.approx(y.mean(), rel=1e-12)
    assert within == pytest.approx(msw, rel=1e-12)
    assert between == pytest.approx((msb - msw) / n, rel=1e-12)
    # balanced design: the shrinkage weight is the closed form 1 - MSW / MSB
    res = models.shrink(means, np.full(k, n), between, within)
    assert res["weight"] == pytest.approx(np.full(k, 1.0 - msw / msb), rel=1e-12)
    assert res["mu"] == pytest.approx(y.mean(), rel=1e-12)
    expected = y.mean() + (1.0 - msw / msb) * (means - y.mean())
    assert res["estimate"] == pytest.approx(expected, rel=1e-12)


def test_shrinkage_with_known_components_is_the_posterior_mean():
    # known components: theta_i | ybar_i is normal with mean mu + lam (ybar_i - mu) and
    # variance lam s_w^2 / n; the GLS centre adds (1 - lam)^2 Var(mu_hat), Var(mu_hat) = 1/sum w
    sb2, sw2, n, k = 0.09, 0.16, 4, 10
    ybar = np.linspace(-1.0, 1.0, k)
    res = models.shrink(ybar, np.full(k, n), sb2, sw2)
    lam = sb2 / (sb2 + sw2 / n)
    assert res["weight"] == pytest.approx(np.full(k, lam), rel=1e-12)
    pev = lam * sw2 / n + (1 - lam) ** 2 * (sb2 + sw2 / n) / k
    assert res["se"] == pytest.approx(np.full(k, np.sqrt(pev)), rel=1e-12)


def test_mixedlm_reml_equals_anova_on_a_balanced_design():
    # REML of the balanced one-way model is the ANOVA estimator when MSB > MSW (Searle et al.
    # 1992, Sec. 6.7); iterative fit: agreement to 1e-4 relative
    y, groups = balanced(k=15, n=5, mu=-1.0, sb=0.5, sw=0.2, seed=7)
    mu, between, within = models.moment_variance_components(y.ravel(), groups)
    m_mu, m_between, m_within, converged = models.mixedlm_variance_components(y.ravel(), groups)
    assert converged
    assert m_mu == pytest.approx(mu, rel=1e-6)
    assert m_between == pytest.approx(between, rel=1e-4)
    assert m_within == pytest.approx(within, rel=1e-4)


def test_moment_estimator_recovers_known_components_on_average():
    # 400 replicates: the ANOVA estimator is unbiased before truncation at 0; the mean of
    # 400 replicates lies within about 3 standard errors (here ~5 % of the truth)
    est = []
    for s in range(400):
        y, groups = balanced(20, 4, 0.0, 0.3, 0.2, s)
        est.append(models.moment_variance_components(y.ravel(), groups)[1:])
    est = np.array(est)
    assert est[:, 0].mean() == pytest.approx(0.09, rel=0.06)
    assert est[:, 1].mean() == pytest.approx(0.04, rel=0.03)


def cohort_fits(sb_rel, sw_rel, k=12, n=6, seed=3):
    """Run fits of Eq. 4 with log-normal between (sb_rel) and within (sw_rel) variation."""
    rng = np.random.default_rng(seed)
    rows = []
    centre = np.log([20.0, 6.0, 0.6])
    for i in range(k):
        person = centre + rng.normal(0.0, sb_rel, 3)
        tau_i = 0.08 + rng.normal(0.0, 0.01 * sb_rel / max(sb_rel, sw_rel))
        for r in range(n):
            G, w, z = np.exp(person + rng.normal(0.0, sw_rel, 3))
            rows.append({"participant_id": f"sub-{i:02d}", "session": "ses-1", "run": r + 1,
                         "condition": "HOR", "G": G, "omega": w, "zeta": z,
                         "tau": tau_i + rng.normal(0.0, 0.01 * sw_rel / max(sb_rel, sw_rel))})
    return pd.DataFrame(rows)


PARAMS = ["G", "omega", "zeta", "tau"]


def test_pp_is_sa_when_between_dominates():
    fits = cohort_fits(sb_rel=0.4, sw_rel=0.004)
    pp, comp = models.partial_pooling(fits, "gain_msd_delay")
    sa = models.subject_average(fits, tuple(PARAMS)).set_index("participant_id")
    pp = pp.set_index("participant_id")
    assert set(comp["method"]) == {models.PP_MIXEDLM}
    weights = pp[[f"weight_{p}" for p in PARAMS]].to_numpy()
    assert (weights > 0.999).all()
    # PP - SA = (1 - lambda)(OSFA - SA): below 1e-3 of the between-participant spread
    assert pp[PARAMS].to_numpy() == pytest.approx(sa.loc[pp.index, PARAMS].to_numpy(), rel=1e-3)


@pytest.mark.parametrize("min_participants", [100, 5])  # method of moments, MixedLM
def test_pp_is_osfa_when_participant_means_differ_less_than_runs(min_participants):
    # log-scale run values m + c_i + d_j: offsets c_i (SD 1 %) far below what the within
    # spread d_j (SD 20 %) lets the participants' means vary by chance, so MSB < MSW: the
    # between variance is 0 (moments: truncated at 0; REML: on the boundary), lambda ~ 0 and
    # PP is OSFA although the SA models differ
    k, n = 10, 5
    rng = np.random.default_rng(4)
    d = rng.normal(0.0, 0.2, n)
    d -= d.mean()
    c = rng.normal(0.0, 0.01, k)
    rows = []
    for i in range(k):
        for j in range(n):
            G, w, z = np.exp(np.log([20.0, 6.0, 0.6]) + c[i] + d[(j + i) % n])
            rows.append({"participant_id": f"sub-{i:02d}", "session": "ses-1", "run": j + 1,
                         "condition": "HOR", "G": G, "omega": w, "zeta": z,
                         "tau": 0.08 + 0.01 * (c[i] + d[(j + i) % n])})
    fits = pd.DataFrame(rows)
    pp, comp = models.partial_pooling(fits, "gain_msd_delay", min_participants=min_participants)
    sa = models.subject_average(fits, tuple(PARAMS))
    osfa = models.one_size_fits_all(sa, tuple(PARAMS)).iloc[0]
    assert (comp["between_var"] <= 1e-6 * comp["within_var"]).all()
    for p in PARAMS:
        # PP - OSFA = lambda (SA - OSFA) with lambda <= 5e-6, while the SA models differ
        assert np.ptp(sa[p]) > 0.002 * osfa[p] if p != "tau" else np.ptp(sa[p]) > 1e-4, p
        assert np.ptp(pp[p]) <= 1e-5 * np.ptp(sa[p]), p
        assert pp[p].to_numpy() == pytest.approx(np.full(len(pp), osfa[p]), rel=1e-6), p


def test_pp_near_osfa_when_within_dominates():
    fits = cohort_fits(sb_rel=0.002, sw_rel=0.2, k=30, n=8)
    pp, comp = models.partial_pooling(fits, "gain_msd_delay")
    sa = models.subject_average(fits, tuple(PARAMS))
    # the estimated between variance is noise of about s_w^2 / n * sqrt(2 / (k - 1)), so the
    # weights stay small but not 0: below 0.35 with k = 30, n = 8 (expected ~0.15)
    assert (pp[[f"weight_{p}" for p in ["G", "omega", "zeta"]]].to_numpy() < 0.35).all()
    for p in ["G", "omega", "zeta"]:
        assert pp[p].std() < 0.35 * sa[p].std(), p


def test_pp_between_the_limits_and_mask():
    fits = cohort_fits(sb_rel=0.15, sw_rel=0.15)
    included = np.ones(len(fits), bool)
    included[:3] = False  # three runs of sub-00 left out
    pp, comp = models.partial_pooling(fits, "gain_msd_delay", included=included)
    w = pp["weight_G"].to_numpy()
    assert ((w > 0.2) & (w < 0.98)).all()
    row = pp.set_index("participant_id").loc["sub-00"]
    assert row["n_runs"] == 3
    # fewer runs, more shrinkage
    assert row["weight_G"] < pp.set_index("participant_id").drop("sub-00")["weight_G"].min()
    assert (comp["n_runs"] == len(fits) - 3).all()
    assert (pp["se_G"] > 0).all()


def test_pp_few_participants_uses_moments_and_records_it():
    fits = cohort_fits(sb_rel=0.2, sw_rel=0.1, k=3, n=3)
    pp, comp = models.partial_pooling(fits, "gain_msd_delay", min_participants=5)
    assert set(comp["method"]) == {models.PP_MOMENTS}
    assert set(pp["pp_method"]) == {models.PP_MOMENTS}
    one_run = fits.groupby("participant_id").head(1)
    pp1, comp1 = models.partial_pooling(one_run, "gain_msd_delay")
    assert (pp1["weight_G"] == 1.0).all()
    assert set(comp1["method"]) == {models.PP_NO_REPLICATE}
    sa1 = models.subject_average(one_run, tuple(PARAMS))
    assert pp1[PARAMS].to_numpy() == pytest.approx(sa1[PARAMS].to_numpy(), rel=1e-12)


def test_non_positive_log_parameters_are_left_out_and_counted():
    fits = cohort_fits(sb_rel=0.2, sw_rel=0.1)
    fits.loc[0, "zeta"] = 0.0
    pp, comp = models.partial_pooling(fits, "gain_msd_delay")
    assert (comp["n_runs_left_out"] == 1).all()
    assert np.isfinite(pp[PARAMS].to_numpy()).all()


def test_shrinkage_with_a_session_change_variance():
    """s_c^2 in the weight: lambda = s_b^2 / (s_b^2 + s_w^2 / n + s_c^2), the next session's
    PEV lambda (s_w^2 / n + s_c^2) + (1 - lambda)^2 / sum w."""
    sb2, sw2, sc2, n, k = 0.09, 0.16, 0.03, 4, 10
    ybar = np.linspace(-1.0, 1.0, k)
    res = models.shrink(ybar, np.full(k, n), sb2, sw2, sc2)
    total = sb2 + sw2 / n + sc2
    lam = sb2 / total
    assert res["weight"] == pytest.approx(np.full(k, lam), rel=1e-12)
    pev = lam * (sw2 / n + sc2) + (1 - lam) ** 2 * total / k
    assert res["se"] == pytest.approx(np.full(k, np.sqrt(pev)), rel=1e-12)
    assert models.pp_weights(1, sb2, sw2, sc2) == pytest.approx(sb2 / (sb2 + sw2 + sc2))


def _cv_cohort(second_half_at_centre: bool):
    """6 participants x 4 runs, FRF lines U = H(theta) A exactly; runs 3-4 at the participant's
    own parameters, or (``second_half_at_centre``) at the population centre."""
    omega = np.linspace(2.0, 20.0, 10)
    A = np.full(omega.size, 2.0 + 0j)
    centre = np.array([20.0, 6.0, 0.6, 0.1])
    fits, frf = [], []
    for i in range(6):
        own = centre * np.array([1 + 0.15 * (i - 2.5), 1 + 0.05 * (i - 2.5), 1.0, 1.0])
        for run in range(1, 5):
            theta = centre if (second_half_at_centre and run > 2) else own
            theta = theta * (1 + 0.01 * (run % 2))  # a little run scatter
            ids = {"participant_id": f"sub-{i}", "session": "ses-1", "run": run,
                   "condition": "HOR"}
            fits.append({**ids, **dict(zip(["G", "omega", "zeta", "tau"], theta, strict=True))})
            U = models.frequency_response("gain_msd_delay", theta, omega) * A
            frf.append(pd.DataFrame({**ids, "omega": omega, "U_re": U.real, "U_im": U.imag,
                                     "A_re": A.real, "A_im": A.imag}))
    return pd.DataFrame(fits), pd.concat(frf, ignore_index=True)


def test_change_factor_by_cv_follows_what_the_second_half_does():
    """Second halves at the participant's own parameters: no shrinkage helps, f = 0. Second
    halves at the population centre: the most shrinkage helps, f = the grid's largest."""
    between, within = [0.02, 0.002, 0.001, 0.001], [0.001, 0.001, 0.001, 0.001]
    fits, frf = _cv_cohort(False)
    f, scores = models.change_factor_by_cv(fits, frf, "gain_msd_delay", between, within,
                                           (0.0, 1.0, 3.0))
    assert f == 0.0 and list(scores["factor"]) == [0.0, 1.0, 3.0]
    assert scores["score_pct"].is_monotonic_decreasing
    fits, frf = _cv_cohort(True)
    f, _ = models.change_factor_by_cv(fits, frf, "gain_msd_delay", between, within,
                                      (0.0, 1.0, 3.0))
    assert f == 3.0
    # partial_pooling for the next session records the factor and s_c^2 = f s_b^2
    _, comp = models.partial_pooling(fits, "gain_msd_delay", frf=frf, target="next_session",
                                     change_factors=(0.0, 3.0), min_participants=100)
    assert (comp["change_factor"] == 3.0).all()
    assert np.allclose(comp["change_var"], 3.0 * comp["between_var"])
    _, comp = models.partial_pooling(fits, "gain_msd_delay", min_participants=100)
    assert (comp["change_factor"] == 0.0).all() and (comp["target"] == "identification_session"
                                                     ).all()


def test_pp_lopo_prediction_se_matches_its_monte_carlo_error():
    """PP_lopo's own SE (issue 25): lambda_i ybar_i + (1 - lambda_i) m_-i, m_-i the mean of the
    other groups' means, predicts mu + b_i with the PEV of lopo_prediction_se, not PP's (whose
    GLS centre contains the group). 40 000 simulated cohorts of 4 unequal groups with a
    session effect: the Monte-Carlo MSE within 3 % (its own SE is under 1 %); PP's formula is
    off by more than 10 % here."""
    sb2, sw2, sc2, mu = 0.04, 0.4, 0.02, 1.5
    counts = np.array([1.0, 2.0, 3.0, 6.0])
    rng = np.random.default_rng(25)
    R, k = 40000, counts.size
    b = rng.normal(0.0, np.sqrt(sb2), (R, k))
    ybar = mu + b + rng.normal(0.0, np.sqrt(sc2), (R, k)) + rng.normal(
        0.0, np.sqrt(sw2 / counts), (R, k))
    lam = models.pp_weights(counts, sb2, sw2, sc2)
    estimate = models.pp_estimate(ybar[..., None], lam[:, None], leave_one_out=True)[..., 0]
    mse = np.mean((estimate - (mu + b)) ** 2, axis=0)
    se = models.lopo_prediction_se(counts, sb2, sw2, sc2)
    assert se ** 2 == pytest.approx(mse, rel=0.03)
    pp_se = models.shrink(ybar[0], counts, sb2, sw2, sc2)["se"]
    assert (se > pp_se).all() and np.max(np.abs(pp_se ** 2 / mse - 1)) > 0.1
    assert np.isnan(models.lopo_prediction_se([3.0], sb2, sw2)).all()


def test_pp_lopo_rows_carry_their_own_standard_errors():
    fits = cohort_fits(sb_rel=0.15, sw_rel=0.15)
    pp, _ = models.partial_pooling(fits, "gain_msd_delay", with_lopo=True)
    own = pp[pp["level"] == "PP"].set_index("participant_id")
    lopo = pp[pp["level"] == "PP_lopo"].set_index("participant_id").loc[own.index]
    for p in PARAMS:  # log-scale parameters: SE / value is the pooling-scale SE
        lopo_rel, own_rel = ((lopo[f"se_{p}"], own[f"se_{p}"]) if p == "tau" else
                             (lopo[f"se_{p}"] / lopo[p], own[f"se_{p}"] / own[p]))
        assert (lopo[f"weight_{p}"] == own[f"weight_{p}"]).all()
        assert (lopo_rel > own_rel).all(), p
