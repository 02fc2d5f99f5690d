"""Identification-run budget (bdft.budget, issue 15): subsets, batched models, curves."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from bdft import budget, models

NAMES = ["G", "omega", "zeta", "tau"]
OMEGA = 2 * np.pi / 81.92 * np.array([5, 11, 23, 37, 51, 71, 101, 137, 171, 226])


def test_all_subsets_are_drawn_once_per_participant():
    chosen, how = budget.draw_subsets([4, 4, 3], n=2, max_draws=200, seed=1)
    assert how == "all" and chosen.shape == (6, 3, 4)
    assert (chosen.sum(-1) == 2).all()
    for i in (0, 1):
        subsets = {tuple(np.flatnonzero(chosen[d, i])) for d in range(6)}
        assert len(subsets) == math.comb(4, 2)
    assert not chosen[:, 2, 3].any()  # participant 3 has 3 runs
    many, how = budget.draw_subsets([8] * 5, n=4, max_draws=50, seed=1)
    assert how == "random" and many.shape == (50, 5, 8) and (many.sum(-1) == 4).all()
    again, _ = budget.draw_subsets([8] * 5, n=4, max_draws=50, seed=1)
    assert (many == again).all()


def test_batched_moments_equal_the_scalar_estimator():
    rng = np.random.default_rng(2)
    Z = rng.normal(size=(3, 6, 5, 2))
    mask = rng.random((3, 6, 5)) < 0.7
    mask[:, :, 0] = True
    counts, between, within = models.moment_variance_components_batch(Z, mask)
    for d in range(3):
        i, r = np.nonzero(mask[d])
        for p in range(2):
            _, b, w = models.moment_variance_components(Z[d, i, r, p], i)
            assert between[d, p] == pytest.approx(b, rel=1e-12, abs=1e-15)
            assert within[d, p] == pytest.approx(w, rel=1e-12)
    assert (counts == mask.sum(-1)).all()


def test_subset_models_with_all_runs_equal_build_models_levels():
    rng = np.random.default_rng(3)
    theta = np.exp(np.log([20.0, 6.0, 0.6, 0.1]) + rng.normal(0, 0.15, (7, 4, 4)))
    chosen = np.ones((1, 7, 4), bool)
    built = budget.subset_models(theta, chosen, "gain_msd_delay")
    rows = [{"participant_id": f"sub-{i}", "session": "ses-1", "run": r, "condition": "HOR",
             **dict(zip(NAMES, theta[i, r], strict=True))} for i in range(7) for r in range(4)]
    fits = pd.DataFrame(rows)
    sa = models.subject_average(fits, tuple(NAMES))
    pp, _ = models.partial_pooling(fits, "gain_msd_delay", min_participants=100)  # moments
    assert built["SA"][0] == pytest.approx(sa[NAMES].to_numpy(), rel=1e-12)
    assert built["OSFA"][0, 0] == pytest.approx(sa[NAMES].mean().to_numpy(), rel=1e-12)
    assert built["PP"][0] == pytest.approx(pp[NAMES].to_numpy(), rel=1e-12)


def simulated_cohort(seed, k=12, runs=6, eval_runs=3, between=0.15, within=0.15, noise=0.05):
    """Fits of ``runs`` identification runs per participant (true participant parameters times
    log-normal run variation ``within``; participants log-normal ``between``) and evaluation
    line spectra U = H(theta_ij) A + remnant of relative size ``noise``."""
    rng = np.random.default_rng(seed)
    centre = np.log([20.0, 6.0, 0.6])
    fits, lines = [], []
    A = 3.0 * np.exp(1j * rng.uniform(0, 2 * np.pi, OMEGA.size))
    for i in range(k):
        person = centre + rng.normal(0, between, 3)
        tau_i = 0.09 + rng.normal(0, 0.01)

        def draw(person=person, tau_i=tau_i):
            G, w, z = np.exp(person + rng.normal(0, within, 3))
            return np.array([G, w, z, tau_i + rng.normal(0, 0.005)])

        pid = f"sub-{i:02d}"
        for r in range(runs):
            fits.append({"participant_id": pid, "session": "ses-1", "run": r + 1,
                         "condition": "HOR", **dict(zip(NAMES, draw(), strict=True))})
        for r in range(eval_runs):
            H = models.frequency_response("gain_msd_delay", draw(), OMEGA)
            U = H * A
            U = U + noise * np.abs(U) * (rng.normal(size=U.size) + 1j * rng.normal(size=U.size))
            lines.append(pd.DataFrame({"participant_id": pid, "session": "ses-2", "run": r + 1,
                                       "condition": "HOR", "omega": OMEGA, "U_re": U.real,
                                       "U_im": U.imag, "A_re": A.real, "A_im": A.imag}))
    return pd.DataFrame(fits), pd.concat(lines, ignore_index=True)


def test_budget_curves_rise_with_the_number_of_runs():
    # known components: between = within = 0.15 on the log scale. SA(n) and PP(n) estimate the
    # participant's mean with variance within^2 / n, so their expected reduction rises with n,
    # steeply at first and by less than 0.1 pp per run near n = 6 (PP saturates earlier). The
    # mean over 10 simulated cohorts must rise at every step but for a slack of 0.1 pp (the
    # Monte-Carlo noise of that mean near saturation), and by more than 1 pp from n = 1 to 6.
    curves = []
    for seed in range(10):
        fits, lines = simulated_cohort(seed)
        table = budget.run_budget(fits, lines, "gain_msd_delay", ["HOR"], "session",
                                  max_draws=40, seed=seed)
        curves.append(table.pivot(index="n_runs", columns="model", values="reduction_pct"))
    mean = sum(curves) / len(curves)
    for model in ("SA", "PP"):
        y = mean[model].to_numpy()
        assert (np.diff(y) > -0.1).all(), (model, y)
        assert (np.diff(y)[:3] > 0.1).all(), (model, y)  # clearly rising for the first runs
        assert y[-1] - y[0] > 1.0, (model, y)  # n = 1 -> 6 gains more than 1 pp
    # OSFA is the cohort mean: it hardly depends on n (within 1 pp over n)
    assert np.ptp(mean["OSFA"]) < 1.0
    # PP is SA at n = 1 (no replicate); beyond, with between = within, it gains most at n = 2
    # (more than SA) and stays within 0.3 pp of SA (measured: -0.12 pp at n = 6)
    assert mean["PP"].iloc[0] == pytest.approx(mean["SA"].iloc[0], abs=1e-9)
    assert mean["PP"].loc[2] > mean["SA"].loc[2]
    assert (mean["PP"].iloc[1:] >= mean["SA"].iloc[1:] - 0.3).all()


def test_held_out_evaluation_and_summary():
    fits, _ = simulated_cohort(7, k=8, runs=5)
    # the identification runs' own lines: U = H(run) A
    A = np.full(OMEGA.size, 2.0 + 0j)
    rows = []
    for f in fits.itertuples():
        U = models.frequency_response("gain_msd_delay", [f.G, f.omega, f.zeta, f.tau], OMEGA) * A
        rows.append(pd.DataFrame({"participant_id": f.participant_id, "session": f.session,
                                  "run": f.run, "condition": "HOR", "omega": OMEGA,
                                  "U_re": U.real, "U_im": U.imag, "A_re": A.real,
                                  "A_im": A.imag}))
    lines = pd.concat(rows, ignore_index=True)
    table = budget.run_budget(fits, lines, "gain_msd_delay", ["HOR"], "held_out", max_draws=30)
    assert sorted(table["n_runs"].unique()) == [1, 2, 3, 4]  # at least one run held out
    assert (table["reduction_pct"] < 100).all()  # never evaluated on a fitted run
    summary = budget.budget_summary(table, tolerance_pp=2.0)
    assert set(summary["model"]) == {"SA", "PP", "OSFA"}
    for row in summary.itertuples():
        g = table[table["model"] == row.model].set_index("n_runs")["reduction_pct"]
        assert abs(g[row.n_runs_within_tolerance] - g[4]) <= 2.0
        earlier = g[g.index < row.n_runs_within_tolerance]
        assert (np.abs(earlier - g[4]) > 2.0).all()


def test_pooled_components_make_pp_pool_at_one_run():
    """With the cohort's pooled components PP(1) is not SA(1): lambda = b / (b + w / 1 + c)
    exactly, centre the mean of the other participants' single runs (leave one out)."""
    rng = np.random.default_rng(5)
    theta = np.exp(np.log([20.0, 6.0, 0.6, 0.1]) + rng.normal(0, 0.15, (5, 3, 4)))
    chosen = np.zeros((1, 5, 3), bool)
    chosen[0, :, 0] = True  # one run each
    b, w, c = np.full(4, 0.02), np.full(4, 0.01), np.full(4, 0.005)
    built = budget.subset_models(theta, chosen, "gain_msd_delay", leave_one_out=True,
                                 components=(b, w, c))
    sa = theta[:, 0, :]
    lam = 0.02 / (0.02 + 0.01 + 0.005)
    centre = (sa.sum(axis=0) - sa) / 4
    assert built["PP"][0] == pytest.approx(lam * sa + (1 - lam) * centre, rel=1e-12)
    assert built["OSFA"][0] == pytest.approx(centre, rel=1e-12)
    assert not np.allclose(built["PP"][0], built["SA"][0])


def test_budget_table_has_intervals_over_participants():
    fits, lines = simulated_cohort(3, k=8, runs=4)
    comp = pd.DataFrame([{"condition": "HOR", "parameter": p, "between_var": 0.02,
                          "within_var": 0.02, "change_var": 0.0} for p in NAMES])
    table = budget.run_budget(fits, lines, "gain_msd_delay", ["HOR"], "session", max_draws=100,
                              components=comp, n_bootstrap=500)
    assert (table["ci_low_pct"] <= table["reduction_pct"]).all()
    assert (table["reduction_pct"] <= table["ci_high_pct"]).all()
    assert (table["q10_pct"] <= table["reduction_pct"]).all()  # the 10th percentile <= median
    # every subset of n runs: C(4, n) draws
    draws = table[table["model"] == "SA"].set_index("n_runs")["n_draws"]
    assert draws.to_dict() == {1: 4, 2: 6, 3: 4, 4: 1}
    one = table[table["n_runs"] == 1].set_index("model")["reduction_pct"]
    assert one["PP"] != one["SA"]


def test_budget_summary_leaves_out_a_model_without_values():
    # a cohort of one participant has no leave-one-out centre: its OSFA rows are NaN at every n
    table = pd.DataFrame({"condition": "HOR", "model": ["SA"] * 3 + ["OSFA"] * 3,
                          "evaluation": "ses-2", "n_runs": [1, 2, 3] * 2,
                          "reduction_pct": [80.0, 85.0, 86.0, np.nan, np.nan, np.nan]})
    summary = budget.budget_summary(table, tolerance_pp=2.0)
    assert summary["model"].tolist() == ["SA"]
    assert summary["n_runs_within_tolerance"].tolist() == [2]
    assert summary["reduction_all_pct"].tolist() == [86.0]


def test_a_cohort_without_a_budget_gets_a_figure_that_says_why():
    """One identification run per condition and no evaluation session (tests/cohort_factory's
    identification day): the budget has no row, and its figure says what it needs (the rule
    stopped on it before: no panel to draw)."""
    import matplotlib.pyplot as plt

    fig = budget.budget_figure(pd.DataFrame(columns=budget.BUDGET_COLUMNS),
                               pd.DataFrame(columns=budget.SUMMARY_COLUMNS))
    texts = [t.get_text() for t in fig.axes[0].texts]
    assert len(fig.axes) == 1 and any(t.startswith("no run budget") for t in texts), texts
    plt.close(fig)
