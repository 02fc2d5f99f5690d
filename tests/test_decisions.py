"""bdft.decisions: the three-outcome rules of H1-H3 and their operating characteristics, on
small arrays whose answers are known exactly."""

from __future__ import annotations

import numpy as np
import pytest
from bdft import decisions
from scipy.stats import binom


def test_sign_test_p_exact_binomial_tails_and_ties_dropped():
    x = np.arange(1.0, 11.0)[:, None]  # 1 ... 10, one row
    # threshold 2.5: 8 above, 2 below; P(X >= 8 | 10) = 56 / 1024
    assert decisions.sign_test_p(x, 2.5, "greater")[0] == pytest.approx(56 / 1024)
    assert decisions.sign_test_p(x, 2.5, "less")[0] == pytest.approx(1 - 11 / 1024)
    # threshold 3: the 3 is a tie and dropped: 7 of 9 above, P(X >= 7 | 9) = 46 / 512
    assert decisions.sign_test_p(x, 3.0, "greater")[0] == pytest.approx(46 / 512)
    # NaN is not counted; a stack of cohorts and per-row thresholds broadcast
    y = np.array([[1.0, 5.0], [2.0, np.nan], [3.0, 7.0]])
    p = decisions.sign_test_p(np.stack([y, y]), np.array([0.0, 4.0]), "greater")
    assert p.shape == (2, 2)
    assert p[0].tolist() == pytest.approx([1 / 8, 1 / 4])
    with pytest.raises(ValueError, match="alternative"):
        decisions.sign_test_p(x, 0.0, "two-sided")


def _holm_loop(p):
    """Holm (1979) step-down, one family, the textbook loop."""
    order = np.argsort(p)
    out, running = np.empty(len(p)), 0.0
    for j, i in enumerate(order):
        running = max(running, min(1.0, (len(p) - j) * p[i]))
        out[i] = running
    return out


def test_holm_adjust_by_hand_and_against_the_step_down_loop():
    assert decisions.holm_adjust([0.01, 0.04, 0.03]).tolist() == pytest.approx([0.03, 0.06, 0.06])
    out = decisions.holm_adjust([0.01, np.nan, 0.04])
    assert out[0] == pytest.approx(0.02) and np.isnan(out[1]) and out[2] == pytest.approx(0.04)
    rng = np.random.default_rng(0)
    p = rng.uniform(0, 0.2, size=(50, 4))
    expected = np.array([_holm_loop(r) for r in p])
    assert np.allclose(decisions.holm_adjust(p), expected)


def test_row_outcomes_and_their_combination():
    rows = decisions.row_outcomes([0.01, 0.2, 0.2, np.nan], [0.5, 0.01, 0.2, 0.1], 0.05)
    assert rows.tolist() == ["accepted", "rejected", "inconclusive", "not tested"]
    # both shown: acceptance wins, unless rejection is given priority (H3)
    assert decisions.row_outcomes([0.01], [0.01], 0.05).tolist() == ["accepted"]
    assert decisions.row_outcomes([0.01], [0.01], 0.05, reject_first=True).tolist() == [
        "rejected"]
    combine = decisions.combine_outcomes
    assert combine(["accepted", "accepted"]) == "accepted"
    assert combine(["accepted", "rejected"]) == "partially accepted"
    assert combine(["accepted", "inconclusive"]) == "partially accepted"
    assert combine(["rejected", "inconclusive"]) == "rejected"
    assert combine(["inconclusive", "inconclusive"]) == "inconclusive"
    assert combine(["accepted", "not tested"]) == "not tested"
    stacked = combine(np.array([["accepted", "accepted"], ["inconclusive", "rejected"]],
                               dtype=object))
    assert stacked.tolist() == ["accepted", "rejected"]


def test_step_reduction_and_shift_to_median():
    assert decisions.step_reduction_pct(2.0, 1.0) == pytest.approx(-300.0)
    assert decisions.step_reduction_pct(0.5, 1.0) == pytest.approx(75.0)
    x = np.array([[1.0, 10.0], [2.0, 20.0], [7.0, 60.0]])
    shifted = decisions.shift_to_median(x, [84.0, 0.0])
    assert np.median(shifted, axis=0).tolist() == [84.0, 0.0]
    assert np.allclose(np.diff(shifted, axis=0), np.diff(x, axis=0))


def test_h3_row_p_intersection_union_and_bonferroni():
    step = np.r_[np.full(10, -50.0)][:, None]  # step reduction -50 % for 10 participants
    contrast = np.r_[np.full(10, 100.0)][:, None]
    accept, reject = decisions.h3_row_p(step, contrast, 4.0)
    assert accept[0] == pytest.approx(2.0 ** -10)  # max(2^-10, 2^-10)
    assert reject[0] == pytest.approx(1.0)
    # the contrast reversed (pursuit worse than step): rejected, 2 x 2^-10
    accept, reject = decisions.h3_row_p(step, -contrast, 4.0)
    assert accept[0] == pytest.approx(1.0) and reject[0] == pytest.approx(2 * 2.0 ** -10)


def test_null_at_the_margin_accepts_one_row_at_the_sign_tests_exact_rate():
    """One row, 18 distinct values shifted to median 84: a resampled value is above 84 with
    probability 1/2 exactly, so the share accepted is P(X >= 13 | 18, 1/2) = 0.0481 up to
    binomial noise of 4000 cohorts; false acceptance <= alpha."""
    x = np.linspace(60.0, 99.0, 18)[:, None] ** 1.3 / 10  # skewed, distinct
    scenarios = decisions.h1_scenarios(x, 84.0, 0.05, 4000)
    table = decisions.operating_characteristics("H1", scenarios, 4000, seed=7)
    null = table[table["scenario"] == decisions.NULL].set_index("outcome")["share"]
    exact = binom.sf(12, 18, 0.5)
    assert null["accepted"] == pytest.approx(exact, abs=3 * np.sqrt(exact * (1 - exact) / 4000))
    assert null["rejected"] == pytest.approx(exact, abs=3 * np.sqrt(exact * (1 - exact) / 4000))
    assert null["accepted"] <= 0.05 + 3 * np.sqrt(0.05 * 0.95 / 4000)
    assert null["partially accepted"] == 0.0  # one row: all or nothing
    again = decisions.operating_characteristics("H1", scenarios, 4000, seed=7)
    assert table.equals(again)


def test_holm_keeps_false_acceptance_of_four_correlated_rows_below_alpha():
    rng = np.random.default_rng(3)
    base = rng.gamma(2.0, 3.0, size=(18, 1))
    x = 80 + base + rng.normal(0, 1, size=(18, 4))  # four rows sharing a participant effect
    table = decisions.operating_characteristics(
        "H1", decisions.h1_scenarios(x, 84.0, 0.05, 2000), 2000, seed=1)
    null = table[table["scenario"] == decisions.NULL].set_index("outcome")["share"]
    assert null["accepted"] + null["partially accepted"] <= 0.05 + 3 * np.sqrt(0.05 * 0.95 / 2000)
    assert table["n_cohorts"].eq(2000).all()
