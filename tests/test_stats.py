"""bdft.stats on constructed cohorts whose answer is known by construction."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from bdft import stats

CONDITIONS = ["HOR", "VER"]


def pursuit_cohort(n=18, sa=90.0, osfa=87.0, spread=2.0, noise=0.5, seed=0, runs=4,
                   sa_by_condition=None):
    """Pursuit table (spec section 4): each participant's OSFA reduction ~ N(osfa, spread) (the
    same in both conditions, as a participant effect); SA adds ``sa - osfa`` (or
    ``sa_by_condition[c] - osfa``); run noise N(0, noise)."""
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(1, n + 1):
        participant = rng.normal(0, spread)
        for condition in CONDITIONS:
            base = osfa + participant
            target_sa = (sa_by_condition or {}).get(condition, sa)
            for run in range(1, runs + 1):
                for model, level in (("SA", base + target_sa - osfa), ("OSFA", base)):
                    rows.append({"participant_id": f"sub-{i:02d}", "session": "ses-2", "run": run,
                                 "condition": condition, "model": model,
                                 "reduction_pct": level + rng.normal(0, noise),
                                 "bdft_ratio_pct": 10.0})
    return pd.DataFrame(rows)


def step_cohort(n=18, ratio=2.0, seed=0, runs=2):
    """Step endpoints (spec section 4): SD off ~ 3 mm per participant, SA and OSFA ``ratio`` times."""
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(1, n + 1):
        for condition in CONDITIONS:
            off = 3.0 + rng.normal(0, 0.3)
            for run in range(1, runs + 1):
                for endpoint in range(1, 5):
                    for level, f in (("nomotion", 0.7), ("off", 1.0), ("SA", ratio),
                                     ("OSFA", ratio)):
                        rows.append({"participant_id": f"sub-{i:02d}", "run": run,
                                     "condition": condition, "endpoint": endpoint,
                                     "cancellation": level,
                                     "sd_mm": off * f * (1 + rng.normal(0, 0.02))})
    return pd.DataFrame(rows)


def run_hypotheses(pursuit, steps, **kwargs):
    kwargs.setdefault("n_bootstrap", 500)
    return stats.evaluate_hypotheses(pursuit, steps, CONDITIONS, **kwargs)


def row(table, hypothesis, condition, model=None):
    sel = (table["hypothesis"] == hypothesis) & (table["condition"] == condition)
    if model is not None:
        sel &= table["model"] == model
    assert sel.sum() == 1, table[["hypothesis", "condition", "model"]]
    return table[sel].iloc[0]


# ----------------------------------------------------------------------------- Eq. C.1, BMI


def test_min_max_normalise_eq_c1():
    np.testing.assert_allclose(stats.min_max_normalise([2.0, 4.0, 6.0, 3.0]), [0, 0.5, 1, 0.25])
    out = stats.min_max_normalise([1.0, np.nan, 3.0])
    assert out[0] == 0 and out[2] == 1 and np.isnan(out[1])
    assert np.isnan(stats.min_max_normalise([5.0, 5.0])).all()


def test_bmi_is_weight_over_height_squared():
    np.testing.assert_allclose(stats.body_mass_index([80.0, 72.25], [200.0, 170.0]), [20.0, 25.0])


# ----------------------------------------------------------------------------- correlations


def test_holm_matches_hand_computation():
    # sorted p: 0.01, 0.03, 0.04 (m = 3): 3*0.01 = 0.03; 2*0.03 = 0.06; max(1*0.04, 0.06) = 0.06
    adjusted, reject = stats.holm([0.01, 0.04, 0.03, np.nan], alpha=0.05)
    np.testing.assert_allclose(adjusted[:3], [0.03, 0.06, 0.06])
    assert np.isnan(adjusted[3])
    assert reject.tolist() == [True, False, False, False]


def test_pearson_r_p_and_fisher_z_interval():
    rng = np.random.default_rng(1)
    x = rng.normal(size=20)
    y = x + rng.normal(size=20)
    out = stats.pearson(x, y)
    r = np.corrcoef(x, y)[0, 1]
    assert out["r"] == pytest.approx(r)
    half = 1.959963984540054 / math.sqrt(20 - 3)
    assert out["ci_low"] == pytest.approx(math.tanh(math.atanh(r) - half))
    assert out["ci_high"] == pytest.approx(math.tanh(math.atanh(r) + half))
    assert out["n"] == 20 and out["reason"] == ""


def test_pearson_small_n_is_nan_with_reason():
    out = stats.pearson([1.0, 2.0, 3.0], [2.0, 1.0, np.nan])
    assert out["n"] == 2 and np.isnan(out["r"]) and "n = 2" in out["reason"]
    assert "constant" in stats.pearson([1.0] * 5, [1.0, 2, 3, 4, 5])["reason"]


def between_tables(n=12, seed=2):
    """Anthropometrics, SA models and identification fits where BDFT share = 0.5 G exactly."""
    rng = np.random.default_rng(seed)
    pids = [f"sub-{i:02d}" for i in range(1, n + 1)]
    people = pd.DataFrame({"participant_id": pids, "height_cm": rng.normal(178, 8, n),
                           "weight_kg": rng.normal(75, 9, n)})
    people["bmi"] = stats.body_mass_index(people["weight_kg"], people["height_cm"])
    models, fits = [], []
    for pid in pids:
        for condition in CONDITIONS:
            g = rng.uniform(10, 30)
            models.append({"level": "SA", "participant_id": pid, "condition": condition, "G": g,
                           "omega": rng.normal(7, 1), "zeta": rng.normal(0.8, 0.1),
                           "tau": rng.normal(0.08, 0.01)})
            for run, dev in enumerate((-1.0, 1.0)):  # runs average to exactly 0.5 G
                fits.append({"participant_id": pid, "session": "ses-1", "run": run + 1,
                             "condition": condition, "bdft_ratio_pct": 0.5 * g + dev})
    models.append({"level": "OSFA", "participant_id": "all", "condition": "HOR", "G": 20.0,
                   "omega": 7.0, "zeta": 0.8, "tau": 0.08})
    return people, pd.DataFrame(models), pd.DataFrame(fits)


def test_table4_bdft_share_vs_gain_and_session_change():
    people, models, fits = between_tables()
    pursuit = fits.assign(session="ses-2", bdft_ratio_pct=fits["bdft_ratio_pct"] - 2.0,
                          model="SA")
    sessions = pd.DataFrame({
        "participant_id": np.repeat(people["participant_id"], 2),
        "session_id": ["ses-1", "ses-2"] * len(people),
        "acq_date": pd.to_datetime(["2019-10-01", "2019-10-08"] * len(people)),
    })
    between, corr, change = stats.between_subject_analysis(
        people, sessions, models, fits, pursuit, CONDITIONS, "ses-1", "ses-2")
    g = corr[(corr["analysis"] == "table4") & (corr["x"] == "bdft_identification_pct")
             & (corr["y"] == "G")]
    assert len(g) == 2 and np.allclose(g["r"], 1.0)
    # 19 pairs of Table 4 per condition (the diagonal left out), 3 + 1 further per condition
    assert (corr["analysis"] == "table4").sum() == 2 * 19
    assert len(corr) == 2 * (19 + 3 + 1)
    np.testing.assert_allclose(change["bdft_change_pct"], 2.0)
    np.testing.assert_allclose(change["days_between"], 7.0)
    # the change is constant, so its correlation with the (constant) days is undefined
    assert (corr.loc[corr["analysis"] == "session_change", "reason"] != "").all()
    hor = between[between["condition"] == "HOR"].set_index("participant_id")
    sa = models[(models["level"] == "SA") & (models["condition"] == "HOR")].set_index(
        "participant_id")
    np.testing.assert_allclose(hor["bdft_identification_pct"], 0.5 * sa.loc[hor.index, "G"])


def test_between_subject_without_evaluation_session():
    people, models, fits = between_tables(n=6)
    between, corr, change = stats.between_subject_analysis(
        people, pd.DataFrame(columns=["participant_id", "session_id", "acq_date"]), models,
        fits, None, CONDITIONS, "ses-1", "ses-2")
    assert change["bdft_evaluation_pct"].isna().all()
    assert (corr.loc[corr["analysis"] == "table4", "reason"] == "").all()
    assert corr.loc[corr["analysis"] != "table4", "r"].isna().all()


def test_read_participants_and_sessions(tmp_path):
    pd.DataFrame({"participant_id": ["sub-02", "sub-01"], "age": [30, 25], "sex": ["M", "F"],
                  "height_cm": [180.0, 160.0], "weight_kg": [81.0, 64.0],
                  "handedness": ["R", "R"], "touchscreen_years": [5, 3]}).to_csv(
        tmp_path / "participants.tsv", sep="\t", index=False)
    (tmp_path / "sub-01").mkdir()
    pd.DataFrame({"session_id": ["ses-1", "ses-2"], "acq_date": ["2019-10-01", "2019-10-15"]}
                 ).to_csv(tmp_path / "sub-01" / "sub-01_sessions.tsv", sep="\t", index=False)
    people = stats.read_participants(tmp_path)
    assert people["participant_id"].tolist() == ["sub-01", "sub-02"]
    np.testing.assert_allclose(people["bmi"], [25.0, 25.0])
    sessions = stats.read_sessions(tmp_path, people["participant_id"])
    days = stats.days_between_sessions(sessions, "ses-1", "ses-2")
    assert days.to_dict() == {"sub-01": 14.0}


# ----------------------------------------------------------------------------- H1


def test_h1_known_median_is_accepted():
    # every participant's runs average to their level; medians 90 (SA) and 88.5 (OSFA) by design
    hyp, _ = run_hypotheses(pursuit_cohort(sa=90.0, osfa=88.5, spread=1.0, noise=0.0),
                            step_cohort())
    for condition in CONDITIONS:
        sa = row(hyp, "H1", condition, "SA")
        assert sa["estimate"] == pytest.approx(90.0, abs=0.8)
        assert sa["ci_low"] <= sa["estimate"] <= sa["ci_high"]
        assert sa["verdict"] == "accepted" and sa["n"] == 18
    assert row(hyp, "H1", "both")["verdict"] == "accepted"


def test_h1_median_exactly_known():
    # 5 participants with reductions 80, 85, 90, 95, 99 (no run noise): median 90
    pursuit = pursuit_cohort(n=5, spread=0.0, noise=0.0)
    levels = dict(zip([f"sub-0{i}" for i in range(1, 6)], [80.0, 85.0, 90.0, 95.0, 99.0],
                      strict=True))
    pursuit["reduction_pct"] = pursuit["participant_id"].map(levels)
    hyp, _ = run_hypotheses(pursuit, step_cohort(n=5))
    assert row(hyp, "H1", "HOR", "SA")["estimate"] == 90.0


def test_h1_clearly_below_expectation_is_rejected():
    hyp, _ = run_hypotheses(pursuit_cohort(sa=80.0, osfa=75.0, spread=1.0), step_cohort())
    r = row(hyp, "H1", "VER", "OSFA")
    assert r["verdict"] == "rejected" and r["p_value"] > 0.5 and r["ci_high"] < 88
    assert r["statistic"] < 84  # the one-sided lower bound of the median
    assert row(hyp, "H1", "both")["verdict"] == "rejected"
    assert row(hyp, "H1", "both")["verdict_previous_rule"] == "rejected"


def pursuit_from(levels, conditions=CONDITIONS):
    """Pursuit table with one run per participant: ``levels[(condition, model)]`` the
    per-participant reductions [%] (participant i gets element i)."""
    rows = []
    for (condition, model), values in levels.items():
        for i, v in enumerate(values, start=1):
            rows.append({"participant_id": f"sub-{i:02d}", "session": "ses-2", "run": 1,
                         "condition": condition, "model": model, "reduction_pct": float(v),
                         "bdft_ratio_pct": 10.0})
    return pd.DataFrame(rows)


def above(k, n=18, threshold=84.0):
    """n values, k of them above ``threshold`` (threshold + 1 ... ), the rest below."""
    return np.r_[threshold + 1.0 + np.arange(k), threshold - 1.0 - np.arange(n - k)]


def test_h1_three_outcomes_with_exact_sign_test_p_and_holm():
    """18 participants; participants above 84 %: HOR SA 16, HOR OSFA 13, VER SA 3, VER OSFA 9.
    Sign test p (> 84): P(X >= 16) = 0.000656, P(X >= 13) = 0.0481 (X ~ Bin(18, 1/2)); Holm over
    the four rows: 4 x 0.000656 accepted, 3 x 0.0481 = 0.144 inconclusive (significant alone);
    VER SA is shown below (P(X >= 15 below) = 0.00377, x 4 = 0.0151): rejected. Overall:
    partially accepted (some accepted)."""
    from scipy.stats import binom

    levels = {("HOR", "SA"): above(16), ("HOR", "OSFA"): above(13), ("VER", "SA"): above(3),
              ("VER", "OSFA"): above(9)}
    hyp, _ = run_hypotheses(pursuit_from(levels), step_cohort())
    hor_sa, hor_osfa = row(hyp, "H1", "HOR", "SA"), row(hyp, "H1", "HOR", "OSFA")
    assert hor_sa["p_value"] == pytest.approx(binom.sf(15, 18, 0.5), rel=1e-12)
    assert hor_sa["p_adjusted"] == pytest.approx(4 * binom.sf(15, 18, 0.5), rel=1e-12)
    assert hor_sa["verdict"] == "accepted" and hor_sa["threshold"] == 84.0
    assert hor_osfa["p_value"] == pytest.approx(0.048126, abs=1e-6)
    assert hor_osfa["p_adjusted"] == pytest.approx(3 * 0.048126, abs=1e-5)
    assert hor_osfa["verdict"] == "inconclusive"
    ver_sa = row(hyp, "H1", "VER", "SA")
    assert ver_sa["p_reject_adjusted"] == pytest.approx(4 * binom.sf(14, 18, 0.5), rel=1e-12)
    assert ver_sa["verdict"] == "rejected"
    assert row(hyp, "H1", "VER", "OSFA")["verdict"] == "inconclusive"
    assert row(hyp, "H1", "both")["verdict"] == "partially accepted"
    # the median and its order-statistic CI (18 values: the 5th and 14th, 95 % coverage)
    x = np.sort(above(16))
    assert hor_sa["estimate"] == np.median(x)
    assert (hor_sa["ci_low"], hor_sa["ci_high"]) == (x[4], x[13])


def test_h1_overall_rejected_and_inconclusive():
    """No row accepted: one shown below -> rejected; none shown either way -> inconclusive."""
    nine = above(9)
    levels = {(c, m): nine for c in CONDITIONS for m in ("SA", "OSFA")}
    hyp, _ = run_hypotheses(pursuit_from(levels), step_cohort())
    assert row(hyp, "H1", "both")["verdict"] == "inconclusive"
    levels[("VER", "OSFA")] = above(1)
    hyp, _ = run_hypotheses(pursuit_from(levels), step_cohort())
    assert row(hyp, "H1", "VER", "OSFA")["verdict"] == "rejected"
    assert row(hyp, "H1", "both")["verdict"] == "rejected"
    hyp, _ = run_hypotheses(pursuit_cohort(sa=90.0, osfa=89.0, spread=1.5), step_cohort())
    assert row(hyp, "H1", "both")["verdict"] == "accepted"


def test_h1_margin_changes_the_threshold():
    pursuit = pursuit_cohort(sa=86.0, osfa=86.0, spread=0.5, noise=0.1)
    hyp, _ = run_hypotheses(pursuit, step_cohort(), margin_pp=4.0)
    assert row(hyp, "H1", "both")["verdict"] == "accepted"
    hyp, _ = run_hypotheses(pursuit, step_cohort(), margin_pp=0.0)
    assert row(hyp, "H1", "both")["verdict"] == "rejected"


def test_median_sign_test_lower_bound_is_an_order_statistic():
    x = np.arange(1.0, 19.0)  # 18 values 1..18
    out = stats.median_sign_test(x, 5.0)
    # one-sided 95 %: the largest k with P(Bin(18, 0.5) >= 18 - k + 1) >= 0.95 -> x_(6) = 6
    from scipy.stats import binom

    k = max(j for j in range(1, 19) if binom.sf(j - 1, 18, 0.5) >= 0.95)
    assert out["lower"] == pytest.approx(x[k - 1])
    assert out["p_value"] == pytest.approx(binom.sf(12, 18, 0.5))  # 13 of 18 above 5


# ----------------------------------------------------------------------------- H2


def test_h2_sa_beats_osfa_by_set_margin_is_supported():
    hyp, mixed = run_hypotheses(pursuit_cohort(sa=91.0, osfa=88.0, noise=0.3), step_cohort())
    for condition in CONDITIONS:
        r = row(hyp, "H2", condition)
        # every participant better under SA: sign test p = 2^-18, Holm 2 x 2^-18
        assert r["verdict"] == "accepted" and r["p_value"] == pytest.approx(2.0 ** -18)
        assert r["p_adjusted"] == pytest.approx(2 * 2.0 ** -18)
        assert r["estimate"] == pytest.approx(3.0, abs=0.5)
        assert r["ci_low"] < 3.0 < r["ci_high"]
    assert row(hyp, "H2", "both")["verdict"] == "accepted"
    contrast = mixed.set_index("term").loc["SA - OSFA (both)"]
    assert contrast["estimate"] == pytest.approx(3.0, abs=0.3)
    # participants differ (spread 2) much more than runs (noise 0.3): between > within variance
    var = mixed[mixed["kind"] == "variance"].set_index("term")["estimate"]
    assert var["between-participant (random intercept)"] > var["within-participant (residual)"]


def test_h2_equal_models_are_rejected_by_the_margin():
    """SA = OSFA up to run noise: the gain is shown below the 4 pp margin (every difference
    is), so H2 is rejected; with a margin of 0 it is neither shown above nor below 0."""
    pursuit = pursuit_cohort(sa=88.0, osfa=88.0, noise=1.0, seed=4)
    hyp, _ = run_hypotheses(pursuit, step_cohort())
    for condition in CONDITIONS:
        r = row(hyp, "H2", condition)
        assert r["verdict"] == "rejected" and r["p_reject_adjusted"] < 1e-4
    assert row(hyp, "H2", "both")["verdict"] == "rejected"
    hyp, _ = run_hypotheses(pursuit, step_cohort(), h2_margin_pp=0.0)
    assert row(hyp, "H2", "both")["verdict"] == "inconclusive"


def test_h2_better_in_one_condition_only_is_partially_accepted():
    pursuit = pursuit_cohort(sa_by_condition={"HOR": 91.0, "VER": 88.0}, osfa=88.0, noise=0.5,
                             seed=5)
    hyp, _ = run_hypotheses(pursuit, step_cohort())
    assert row(hyp, "H2", "HOR")["verdict"] == "accepted"
    assert row(hyp, "H2", "VER")["verdict"] == "rejected"
    assert row(hyp, "H2", "both")["verdict"] == "partially accepted"


def test_h2_some_participants_worse_under_sa_is_still_accepted():
    """One participant 15 pp worse under SA (the thesis' Subject 18 in HOR): 17 of 18 better,
    sign test p = 19 / 2^18, accepted."""
    pursuit = pursuit_cohort(sa=91.0, osfa=88.0, noise=0.3)
    worse = (pursuit["participant_id"] == "sub-18") & (pursuit["model"] == "SA") & (
        pursuit["condition"] == "HOR")
    pursuit.loc[worse, "reduction_pct"] -= 15.0
    hyp, _ = run_hypotheses(pursuit, step_cohort())
    hor = row(hyp, "H2", "HOR")
    assert hor["p_value"] == pytest.approx(19 / 2 ** 18) and hor["statistic"] == 17
    assert hor["verdict"] == "accepted" and "1 worse" in hor["detail"]
    assert row(hyp, "H2", "both")["verdict"] == "accepted"


def test_h2_holm_controls_the_two_conditions():
    """13 of 18 participants 5 pp better under SA, 5 of them 1 pp worse, in both conditions:
    sign test p = P(X >= 13) = 0.0481 each, significant alone, not after Holm (0.096), and the
    gain is not shown below 4 pp: inconclusive. With one condition, Holm is the p: accepted."""
    d = np.r_[np.full(13, 5.0), np.full(5, -1.0)]
    osfa = np.full(18, 85.0)
    levels = {(c, m): (osfa + d if m == "SA" else osfa) for c in CONDITIONS
              for m in ("SA", "OSFA")}
    hyp, _ = run_hypotheses(pursuit_from(levels), step_cohort())
    for c in CONDITIONS:
        r = row(hyp, "H2", c)
        assert r["p_value"] == pytest.approx(0.048126, abs=1e-6)
        assert r["p_adjusted"] == pytest.approx(2 * r["p_value"])
        assert r["verdict"] == "inconclusive"
        assert r["verdict_previous_rule"] != "inconclusive"  # round one had no such outcome
    assert row(hyp, "H2", "both")["verdict"] == "inconclusive"
    hor = {k: v for k, v in levels.items() if k[0] == "HOR"}
    one, _ = stats.evaluate_hypotheses(pursuit_from(hor, ["HOR"]), step_cohort(), ["HOR"],
                                       n_bootstrap=200)
    assert row(one, "H2", "HOR")["verdict"] == "accepted"


def test_participant_bootstrap_mean_is_robust_to_a_heavy_tail():
    d = np.r_[np.full(17, 3.0), -70.0]  # one participant 70 pp worse under SA
    out = stats.participant_bootstrap_mean(d, 2000, 1)
    assert out["estimate"] == pytest.approx((17 * 3 - 70) / 18)
    assert out["lower"] < out["estimate"] < out["ci_high"]
    assert stats.participant_bootstrap_mean(np.full(18, 3.0) + np.linspace(0, 1, 18))["lower"] > 3


# ----------------------------------------------------------------------------- H3


def test_h3_cancellation_doubling_endpoint_sd_is_accepted():
    """SD with cancellation twice SD off: step reduction 100 (1 - 2^2) = -300 %, far below the
    4 % margin, and the contrast with the ~88 % pursuit reduction is > 0: accepted."""
    hyp, _ = run_hypotheses(pursuit_cohort(), step_cohort(ratio=2.0))
    for condition in CONDITIONS:
        for model in stats.MODELS:
            r = row(hyp, "H3", condition, model)
            assert r["estimate"] == pytest.approx(-300.0, abs=10.0)
            assert r["ci_high"] < 4.0 and r["verdict"] == "accepted"
            assert r["p_value"] == pytest.approx(2.0 ** -18)  # max of the two sign tests
    assert row(hyp, "H3", "both")["verdict"] == "accepted"


def test_h3_cancellation_halving_endpoint_sd_is_rejected():
    hyp, _ = run_hypotheses(pursuit_cohort(), step_cohort(ratio=0.5))
    r = row(hyp, "H3", "HOR", "SA")
    assert r["estimate"] == pytest.approx(75.0, abs=3.0)  # 100 (1 - 0.5^2)
    assert r["verdict"] == "rejected"
    assert row(hyp, "H3", "both")["verdict"] == "rejected"


def test_h3_inconclusive_at_the_margin():
    """Step reductions 4 +- 1 % alternately (SD_model / SD_off = sqrt(1 - r / 100)): the median
    is the margin, neither side is shown: inconclusive."""
    steps = step_cohort(ratio=1.0)
    pids = sorted(steps["participant_id"].unique())
    r = dict(zip(pids, np.where(np.arange(len(pids)) % 2 == 0, 5.0, 3.0), strict=True))
    on = steps["cancellation"].isin(["SA", "OSFA"])
    off = steps[steps["cancellation"] == "off"].set_index(
        ["participant_id", "run", "condition", "endpoint"])["sd_mm"]
    keys = list(zip(*(steps.loc[on, k] for k in ("participant_id", "run", "condition",
                                                 "endpoint")), strict=True))
    steps.loc[on, "sd_mm"] = [off[k] * np.sqrt(1 - r[k[0]] / 100) for k in keys]
    hyp, _ = run_hypotheses(pursuit_cohort(), steps)
    assert row(hyp, "H3", "HOR", "SA")["estimate"] == pytest.approx(4.0, abs=1.2)
    assert row(hyp, "H3", "both")["verdict"] == "inconclusive"
    # a larger margin makes the same data ineffective
    hyp, _ = run_hypotheses(pursuit_cohort(), steps, h3_margin_pp=8.0)
    assert row(hyp, "H3", "both")["verdict"] == "accepted"


def test_h3_under_both_endpoint_sd_definitions():
    steps = step_cohort(ratio=2.0)
    steps["sd_pooled_mm"] = steps["sd_mm"]
    steps["sd_within_mm"] = np.where(steps["cancellation"].isin(["SA", "OSFA"]),
                                     0.5 * steps["sd_mm"] / 2.0, steps["sd_mm"] * 0.9)
    hyp, _ = run_hypotheses(pursuit_cohort(), steps)
    assert row(hyp, "H3", "both")["verdict"] == "accepted"
    assert row(hyp, "H3 (SD pooled)", "both")["verdict"] == "accepted"
    within = row(hyp, "H3 (SD within-window)", "HOR", "SA")
    assert within["estimate"] == pytest.approx(100 * (1 - (0.5 / 0.9) ** 2), abs=1.0)
    assert row(hyp, "H3 (SD within-window)", "both")["verdict"] == "rejected"


def test_margin_sensitivity_and_decision_rules_tables():
    """H1 medians at 85.5 % (all 18 participants within 85-86 %): accepted with delta 4 and 5
    (threshold 84, 83), rejected with delta 2 (threshold 86). The decision rules: every
    hypothesis and scenario with its cohorts, the shares summing to 1."""
    levels = {(c, m): np.linspace(85.0, 86.0, 18) for c in CONDITIONS for m in ("SA", "OSFA")}
    pursuit = pursuit_from(levels)
    sens = stats.margin_sensitivity(pursuit, step_cohort(), CONDITIONS, [2.0, 4.0, 5.0])
    h1 = sens[(sens["hypothesis"] == "H1") & (sens["condition"] == "both")]
    assert list(h1["verdict"]) == ["rejected", "accepted", "accepted"]
    assert set(sens["hypothesis"]) == {"H1", "H2", "H3"}
    rules = stats.decision_characteristics(pursuit_cohort(), step_cohort(), CONDITIONS,
                                           n_cohorts=200, seed=1)
    assert list(rules.columns) == ["hypothesis", "scenario", "n_cohorts", "outcome", "share"]
    assert set(rules["hypothesis"]) == {"H1", "H2", "H3"}
    assert (rules["n_cohorts"] == 200).all()
    sums = rules.groupby(["hypothesis", "scenario"])["share"].sum()
    assert np.allclose(sums, 1.0)
    again = stats.decision_characteristics(pursuit_cohort(), step_cohort(), CONDITIONS,
                                           n_cohorts=200, seed=1)
    pd.testing.assert_frame_equal(rules, again)
    none = stats.decision_characteristics(None, None, CONDITIONS, n_cohorts=200, seed=1)
    assert (none["outcome"] == "not tested").all() and (none["n_cohorts"] == 0).all()


# ----------------------------------------------------------------------------- edge cases


def test_no_evaluation_session_is_not_tested():
    hyp, mixed = run_hypotheses(None, None)
    assert set(hyp["verdict"]) == {"not tested"}
    assert hyp["estimate"].isna().all() and hyp["p_value"].isna().all()
    assert set(hyp["hypothesis"]) == {"H1", "H2", "H2b", "H3"}
    assert {"HOR", "VER", "both"} <= set(hyp["condition"])
    assert (mixed["reason"] == "no evaluation session in this cohort").all()


def test_two_participants_give_nan_with_reasons_not_errors():
    hyp, mixed = run_hypotheses(pursuit_cohort(n=2), step_cohort(n=2))
    assert set(hyp["verdict"]) == {"not tested"}
    tested = hyp[(hyp["condition"] != "both") & (hyp["hypothesis"] != "H2b")]
    assert tested["p_value"].isna().all()
    assert tested["detail"].str.contains("n = 2 < 3").all()
    # this cohort has no PP rows: H2b says so
    h2b = hyp[hyp["hypothesis"] == "H2b"]
    assert h2b["detail"].str.contains("no PP model").all()
    assert mixed["reason"].str.contains("mixed model not fitted").all()


def test_hypotheses_table_is_deterministic_and_complete():
    first, _ = run_hypotheses(pursuit_cohort(), step_cohort(), seed=3)
    second, _ = run_hypotheses(pursuit_cohort(), step_cohort(), seed=3)
    pd.testing.assert_frame_equal(first, second)
    for column in ["hypothesis", "condition", "estimate", "ci_low", "ci_high", "p_value",
                   "verdict"]:
        assert column in first
    assert set(first["verdict"]) <= {"accepted", "partially accepted", "rejected", "inconclusive",
                                     "not tested"}
    keys = first[["hypothesis", "condition", "model"]].apply(tuple, axis=1).tolist()
    assert keys == sorted(keys)


def test_signed_rank_reports_assumption_checks():
    out = stats.signed_rank(np.array([1.0, 2.0, 2.5, 3.0, 4.0, 5.5, 6.0]), "greater")
    assert out["p_value"] < 0.05 and 0 <= out["shapiro_p"] <= 1
    assert "skewness" in out["assumptions"] and "Shapiro-Wilk" in out["assumptions"]
    # all 7 differences positive: one-sided sign test p = 0.5^7
    assert out["sign_test_p"] == pytest.approx(0.5 ** 7)


# ----------------------------------------------------------------------------- H2b (issue 15)


def with_pp(pursuit, shift_by_condition, noise=0.3, seed=9):
    """``pursuit`` plus PP rows: each SA row shifted by the condition's shift [pp] plus noise."""
    rng = np.random.default_rng(seed)
    pp = pursuit[pursuit["model"] == "SA"].copy()
    pp["model"] = "PP"
    pp["reduction_pct"] += pp["condition"].map(shift_by_condition) + rng.normal(0, noise, len(pp))
    return pd.concat([pursuit, pp], ignore_index=True)


def test_h2b_pp_as_good_as_sa_is_accepted():
    pursuit = with_pp(pursuit_cohort(sa=91.0, osfa=88.0, noise=0.3), {"HOR": 0.0, "VER": 0.0})
    hyp, _ = run_hypotheses(pursuit, step_cohort())
    for condition in CONDITIONS:
        r = row(hyp, "H2b", condition)
        # PP - SA ~ 0 against a 2 pp margin: 18 participants all non-inferior, p = 2^-18
        assert r["verdict"] == "accepted" and r["p_value"] < 1e-4
        assert r["estimate"] == pytest.approx(0.0, abs=0.3)
    assert row(hyp, "H2b", "both")["verdict"] == "accepted"
    # H1-H3 do not see the PP rows
    assert set(hyp.loc[hyp["hypothesis"] != "H2b", "model"]) <= {
        "SA", "OSFA", "SA - OSFA", "SA, OSFA"}


def test_h2b_pp_worse_than_the_margin_in_one_condition_is_partially_accepted():
    pursuit = with_pp(pursuit_cohort(sa=91.0, osfa=88.0, noise=0.3), {"HOR": 0.5, "VER": -4.0})
    hyp, _ = run_hypotheses(pursuit, step_cohort())
    assert row(hyp, "H2b", "HOR")["verdict"] == "accepted"
    ver = row(hyp, "H2b", "VER")
    assert ver["verdict"] == "rejected" and ver["estimate"] == pytest.approx(-4.0, abs=0.5)
    # every participant worse by more than the 2 pp margin: rejection shown by the sign test
    assert "18 worse under PP by more than the margin" in ver["detail"]
    assert ver["p_reject"] == pytest.approx(0.5 ** 18)
    assert row(hyp, "H2b", "both")["verdict"] == "partially accepted"


def test_h2b_at_the_margin_is_inconclusive_and_the_rule_is_the_sign_test():
    """PP - SA spread around -2 pp (the margin): neither direction shown, inconclusive (the
    Wilcoxon rule of round one had no such outcome). The acceptance p is the sign test's."""
    pursuit = with_pp(pursuit_cohort(sa=91.0, osfa=88.0, noise=0.3), {"HOR": -2.0, "VER": -2.0},
                      noise=3.0)
    hyp, _ = run_hypotheses(pursuit, step_cohort())
    for condition in CONDITIONS:
        r = row(hyp, "H2b", condition)
        assert r["verdict"] == "inconclusive", condition
        assert r["threshold"] == -2.0 and "sign tests" in r["test"]
        above = int(r["statistic"])
        assert r["p_value"] == pytest.approx(stats_binom_sf(above - 1, 18))
        # the round-one Wilcoxon rule had two outcomes only
        assert r["verdict_previous_rule"] in ("accepted", "rejected")
    assert row(hyp, "H2b", "both")["verdict"] == "inconclusive"
    from bdft import decisions
    d = np.array([[-1.0], [-1.5], [0.5], [-3.0], [1.0]])  # 4 of 5 above -2
    pa, pr = decisions.h2b_row_p(d, 2.0)
    assert pa[0] == pytest.approx(6 / 32) and pr[0] == pytest.approx(31 / 32)


def stats_binom_sf(k, n):
    from scipy.stats import binom
    return float(binom.sf(k, n, 0.5))


def test_h2b_without_pp_rows_is_not_tested():
    hyp, _ = run_hypotheses(pursuit_cohort(sa=91.0, osfa=88.0, noise=0.3), step_cohort())
    assert set(hyp.loc[hyp["hypothesis"] == "H2b", "verdict"]) == {"not tested"}


def test_bootstrap_r_ci_and_table3_bootstrap():
    """r of y = x + noise: the bootstrap CI brackets r, is seeded, and is NaN below 4 pairs.
    Table 3: with SA se the between-participant spread is sqrt(SD^2 - mean se^2) / mean."""
    from bdft import models

    rng = np.random.default_rng(0)
    x = rng.normal(size=18)
    y = x + rng.normal(scale=0.5, size=18)
    r = np.corrcoef(x, y)[0, 1]
    low, high = stats.bootstrap_r_ci(x, y, 2000, 1)
    assert low < r < high and (low, high) == stats.bootstrap_r_ci(x, y, 2000, 1)
    assert np.isnan(stats.bootstrap_r_ci(x[:3], y[:3], 2000, 1)[0])
    sa = pd.DataFrame({"condition": "HOR", "G": [10.0, 12.0, 14.0, 16.0],
                       "se_G": [1.0, 1.0, 1.0, 1.0]})
    t3 = models.relative_spread(sa, ["G"], n_bootstrap=500, seed=2).iloc[0]
    sd2 = np.var([10, 12, 14, 16], ddof=1)  # 20 / 3
    assert t3["relative_spread_pct"] == pytest.approx(100 * np.sqrt(sd2) / 13)
    assert t3["relative_spread_between_pct"] == pytest.approx(100 * np.sqrt(sd2 - 1) / 13)
    assert t3["within_share_pct"] == pytest.approx(100 / sd2)
    assert t3["ci_low_pct"] <= t3["relative_spread_pct"] <= t3["ci_high_pct"]
