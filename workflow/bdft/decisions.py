"""Three-outcome decision rules of H1-H3 and their operating characteristics (issue 25).

Every hypothesis is decided per row (a condition, or a condition x model) by two one-sided
**sign tests** on the per-participant values (the participant is the sampled unit): one that
would accept the row, one that would reject it. The sign test is exact and distribution-free
for the **median** of the per-participant values (or of the paired differences), the estimand
of every row; it assumes neither symmetry nor normality, which the skewed, bounded reductions
lack. The p-values of each direction are Holm-adjusted over the rows of the hypothesis, so the
chance of accepting any row of a hypothesis whose effect sits at the margin is at most alpha.

Row outcome: **accepted** if the Holm-adjusted acceptance p < alpha, else **rejected** if the
Holm-adjusted rejection p < alpha, else **inconclusive**. (H3 gives a shown rejection priority,
see :func:`h3_row_p`.) A hypothesis' outcome over its rows, one route only
(:func:`combine_outcomes`): all rows accepted -> accepted; some accepted -> partially accepted;
none accepted and some rejected -> rejected (the claim holds for every row, and a row shows it
does not); else inconclusive.

The functions work on stacks of cohorts: ``values`` has shape (..., n, k) (cohorts x
participants x rows), so that :func:`operating_characteristics` decides thousands of simulated
cohorts in a few numpy operations, with exactly the rule the observed cohort is decided by.

Units: reductions [%] (Eq. 6 and its step-task analogue :func:`step_reduction_pct`), their
differences and margins [percentage points].
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import pandas as pd

ACCEPTED, PARTIAL, REJECTED, INCONCLUSIVE = ("accepted", "partially accepted", "rejected",
                                             "inconclusive")
NOT_TESTED = "not tested"
#: Outcomes of a hypothesis over its rows, in the order of ``stats/decision_rules.tsv``.
OUTCOMES = (ACCEPTED, PARTIAL, REJECTED, INCONCLUSIVE)
#: Scenarios of the operating characteristics.
#: "null_at_margin": every row's effect at its margin; "alternative": the observed effect.
#: (Not "null", which pandas reads as NaN.)
NULL, ALTERNATIVE = "null_at_margin", "alternative"
SCENARIOS = (NULL, ALTERNATIVE)
DECISION_COLUMNS = ["hypothesis", "scenario", "n_cohorts", "outcome", "share"]


def sign_test_p(values, threshold, alternative: str) -> np.ndarray:
    """One-sided exact sign test of the median of ``values`` (shape (..., n, k)) against
    ``threshold`` (scalar or shape (..., k)), per row: ``"greater"`` tests median > threshold,
    ``"less"`` median < threshold.

    p = P(X >= m) for X ~ Binomial(n', 1/2), m the values beyond the threshold in the tested
    direction and n' the values not equal to it (NaN and ties dropped, the usual sign test).
    Returns shape (..., k); p = 1 where n' = 0. ``scipy.stats.binom``.
    """
    from scipy.stats import binom

    x = np.asarray(values, dtype=float)
    t = np.asarray(threshold, dtype=float)[..., None, :] if np.ndim(threshold) else threshold
    above = np.sum(x > t, axis=-2)
    below = np.sum(x < t, axis=-2)
    n = above + below
    m = above if alternative == "greater" else below
    if alternative not in ("greater", "less"):
        raise ValueError(f"alternative {alternative!r}: 'greater' or 'less'")
    return np.where(n > 0, binom.sf(m - 1, n, 0.5), 1.0)


def holm_adjust(p) -> np.ndarray:
    """Holm step-down adjusted p-values over the last axis (NaN stays NaN and is not counted),
    for a stack of families: shape (..., k). The same numbers as statsmodels'
    ``multipletests(method="holm")`` per family."""
    p = np.asarray(p, dtype=float)
    order = np.argsort(p, axis=-1)  # NaN last
    sp = np.take_along_axis(p, order, axis=-1)
    m = np.sum(~np.isnan(p), axis=-1, keepdims=True)
    j = np.arange(p.shape[-1])
    adj = np.fmax.accumulate(np.minimum(1.0, (m - j) * sp), axis=-1)
    adj = np.where(np.isnan(sp), np.nan, adj)
    out = np.empty_like(adj)
    np.put_along_axis(out, order, adj, axis=-1)
    return out


def row_outcomes(p_accept, p_reject, alpha: float, reject_first: bool = False) -> np.ndarray:
    """Outcome per row from the Holm-adjusted p of its acceptance and rejection tests.

    accepted if p_accept < alpha, else rejected if p_reject < alpha, else inconclusive
    (``reject_first``: a shown rejection wins). NaN p (a row not tested) -> "not tested".
    """
    pa, pr = np.asarray(p_accept, float), np.asarray(p_reject, float)
    acc, rej = pa < alpha, pr < alpha
    if reject_first:
        acc = acc & ~rej
    else:
        rej = rej & ~acc
    out = np.where(acc, ACCEPTED, np.where(rej, REJECTED, INCONCLUSIVE)).astype(object)
    out[np.isnan(pa) | np.isnan(pr)] = NOT_TESTED
    return out


def combine_outcomes(rows) -> np.ndarray:
    """A hypothesis' outcome from its rows' (last axis): all accepted -> accepted; some
    accepted -> partially accepted; none accepted, some rejected -> rejected; else inconclusive;
    any row not tested -> not tested."""
    r = np.asarray(rows, dtype=object)
    acc = np.sum(r == ACCEPTED, axis=-1)
    rej = np.sum(r == REJECTED, axis=-1)
    k = r.shape[-1]
    out = np.where(acc == k, ACCEPTED, np.where(acc > 0, PARTIAL, np.where(
        rej > 0, REJECTED, INCONCLUSIVE))).astype(object)
    out = np.where(np.any(r == NOT_TESTED, axis=-1), NOT_TESTED, out)
    return out


# ------------------------------------------------------------------- the hypotheses' tests


def h1_row_p(x, threshold) -> tuple[np.ndarray, np.ndarray]:
    """H1 per row: accept if median reduction > ``threshold`` (expected - delta), reject if
    median < threshold. ``x``: per-participant mean reductions [%], shape (..., n, k)."""
    return sign_test_p(x, threshold, "greater"), sign_test_p(x, threshold, "less")


def h2_row_p(d, margin_pp) -> tuple[np.ndarray, np.ndarray]:
    """H2 per condition: accept if the median of SA - OSFA > 0 (SA better), reject if it is
    < ``margin_pp`` (SA's gain shown smaller than the smallest worth individual models).
    ``d``: per-participant SA - OSFA [pp], shape (..., n, k)."""
    return sign_test_p(d, 0.0, "greater"), sign_test_p(d, margin_pp, "less")


def h2b_row_p(d, margin_pp) -> tuple[np.ndarray, np.ndarray]:
    """H2b per condition (non-inferiority of PP to SA): accept if the median of PP - SA
    > -``margin_pp`` (PP not worse by the margin), reject if it is < -``margin_pp`` (PP worse by
    more than the margin). ``d``: per-participant PP - SA [pp], shape (..., n, k)."""
    return sign_test_p(d, -margin_pp, "greater"), sign_test_p(d, -margin_pp, "less")


def h3_row_p(step, contrast, margin_pp) -> tuple[np.ndarray, np.ndarray]:
    """H3 per condition x model, two questions on the per-participant values:

    - non-superiority of the step cancellation (pre-specified): the median step reduction
      (:func:`step_reduction_pct`) is below ``margin_pp`` (the cancellation is ineffective:
      it lowers the endpoint variance by less than the margin, or raises it);
    - the paired contrast with the pursuit task: median of pursuit reduction (Eq. 6) - step
      reduction > 0.

    Accepted needs both (intersection-union test: p = max of the two); rejected if either
    opposite is shown, median step reduction > margin (effective on the step task) or contrast
    < 0 (Bonferroni over the two: p = min(1, 2 min)).
    """
    p_ineffective = sign_test_p(step, margin_pp, "less")
    p_contrast = sign_test_p(contrast, 0.0, "greater")
    p_effective = sign_test_p(step, margin_pp, "greater")
    p_reverse = sign_test_p(contrast, 0.0, "less")
    return (np.maximum(p_ineffective, p_contrast),
            np.minimum(1.0, 2.0 * np.minimum(p_effective, p_reverse)))


def step_reduction_pct(sd_model, sd_off) -> np.ndarray:
    """Step-task analogue of Eq. 6 [%]: 100 (SD_off^2 - SD_model^2) / SD_off^2, the reduction of
    the endpoint variance by the cancellation (SD [mm]); negative when it raises the SD."""
    ratio = np.asarray(sd_model, float) / np.asarray(sd_off, float)
    return 100.0 * (1.0 - ratio ** 2)


def decide(p_accept, p_reject, alpha: float, reject_first: bool = False, min_n=None,
           n=None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Holm over the rows, row outcomes, the hypothesis' outcome: returns (p_accept_adjusted,
    p_reject_adjusted, row outcomes, outcome). ``n`` (..., k) and ``min_n``: rows with fewer
    participants are not tested (their p NaN, not counted in Holm)."""
    pa, pr = np.asarray(p_accept, float), np.asarray(p_reject, float)
    if min_n is not None and n is not None:
        few = np.asarray(n) < min_n
        pa, pr = np.where(few, np.nan, pa), np.where(few, np.nan, pr)
    qa, qr = holm_adjust(pa), holm_adjust(pr)
    rows = row_outcomes(qa, qr, alpha, reject_first)
    return qa, qr, rows, combine_outcomes(rows)


# ------------------------------------------------------------------- operating characteristics


def resample_cohorts(values: np.ndarray, n_cohorts: int, rng: np.random.Generator
                     ) -> np.ndarray:
    """``n_cohorts`` cohorts of the same N: participants (rows of ``values``, shape (n, k))
    drawn with replacement, all of a participant's columns together. Shape (n_cohorts, n, k)."""
    values = np.asarray(values, float)
    idx = rng.integers(0, values.shape[0], size=(n_cohorts, values.shape[0]))
    return values[idx]


def shift_to_median(values: np.ndarray, target) -> np.ndarray:
    """``values`` (n, k) shifted per column so that its median is ``target`` (scalar or (k,)):
    the cohort's own distribution with the effect at the margin."""
    values = np.asarray(values, float)
    return values - np.nanmedian(values, axis=0) + np.asarray(target, float)


def outcome_shares(outcomes: np.ndarray) -> dict[str, float]:
    """Share of each of :data:`OUTCOMES` among the simulated cohorts' outcomes."""
    outcomes = np.asarray(outcomes, dtype=object)
    return {o: float(np.mean(outcomes == o)) for o in OUTCOMES}


def operating_characteristics(
        hypothesis: str, scenarios: dict[str, Callable[[np.ndarray], np.ndarray]],
        n_cohorts: int, seed: int) -> pd.DataFrame:
    """Rows of ``stats/decision_rules.tsv`` for one hypothesis: per scenario, the share of
    ``n_cohorts`` simulated cohorts ending in each outcome. ``scenarios``: name -> a function of
    a random generator that returns the outcomes of ``n_cohorts`` cohorts (see
    :func:`simulate_h1` ...). Seeded: the same seed, the same shares."""
    rows = []
    for i, (scenario, simulate) in enumerate(scenarios.items()):
        outcomes = simulate(np.random.default_rng([seed, i]))
        for outcome, share in outcome_shares(outcomes).items():
            rows.append({"hypothesis": hypothesis, "scenario": scenario,
                         "n_cohorts": int(len(outcomes)), "outcome": outcome, "share": share})
    return pd.DataFrame(rows, columns=DECISION_COLUMNS)


def complete_rows(values: np.ndarray) -> np.ndarray:
    """The participants (rows) with a value in every column."""
    values = np.asarray(values, float)
    return values[~np.isnan(values).any(axis=1)]


def _resampled_scenarios(values: np.ndarray, null_median: float, row_p: Callable,
                         alpha: float, n_cohorts: int) -> dict[str, Callable]:
    """The two scenarios of a hypothesis whose rows are decided on ``values`` (n, k) alone:
    null, every row's median shifted to ``null_median``; alternative, the observed values.
    Each maps a numpy Generator to the outcomes of ``n_cohorts`` resampled cohorts, decided
    by ``row_p`` (cohorts -> acceptance and rejection p of every row)."""

    def run(sample):
        def simulate(rng):
            return decide(*row_p(resample_cohorts(sample, n_cohorts, rng)), alpha)[3]
        return simulate

    return {NULL: run(shift_to_median(values, null_median)), ALTERNATIVE: run(values)}


def h1_scenarios(x: np.ndarray, threshold: float, alpha: float, n_cohorts: int
                 ) -> dict[str, Callable]:
    """H1's scenarios from the cohort's per-participant reductions ``x`` (n, k): null, every
    row's median at ``threshold`` (expected - delta); alternative, the observed values."""
    return _resampled_scenarios(complete_rows(x), threshold,
                                lambda cohorts: h1_row_p(cohorts, threshold), alpha, n_cohorts)


def h2_scenarios(d: np.ndarray, margin_pp: float, alpha: float, n_cohorts: int
                 ) -> dict[str, Callable]:
    """H2's scenarios from the per-participant SA - OSFA differences ``d`` (n, k): null, every
    condition's median difference 0 (no gain); alternative, the observed differences."""
    return _resampled_scenarios(complete_rows(d), 0.0,
                                lambda cohorts: h2_row_p(cohorts, margin_pp), alpha, n_cohorts)


def h3_scenarios(step: np.ndarray, pursuit: np.ndarray, margin_pp: float, alpha: float,
                 n_cohorts: int) -> dict[str, Callable]:
    """H3's scenarios from the per-participant step reductions ``step`` and pursuit reductions
    ``pursuit`` (n, k each, the same participants and rows): null, every row's median step
    reduction at the margin (the contrast recomputed from the shifted step values);
    alternative, the observed values."""
    both = complete_rows(np.concatenate([step, pursuit], axis=1))
    k = step.shape[1]
    step, pursuit = both[:, :k], both[:, k:]

    def run(step_values):
        values = np.concatenate([step_values, pursuit - step_values], axis=1)

        def simulate(rng):
            cohorts = resample_cohorts(values, n_cohorts, rng)
            p = h3_row_p(cohorts[..., :k], cohorts[..., k:], margin_pp)
            return decide(*p, alpha, reject_first=True)[3]
        return simulate

    return {NULL: run(shift_to_median(step, margin_pp)), ALTERNATIVE: run(step)}


def not_tested_characteristics(hypotheses: Sequence[str]) -> pd.DataFrame:
    """``stats/decision_rules.tsv`` of a cohort that cannot be tested: no cohort simulated."""
    rows = [{"hypothesis": h, "scenario": s, "n_cohorts": 0, "outcome": NOT_TESTED,
             "share": np.nan} for h in hypotheses for s in SCENARIOS]
    return pd.DataFrame(rows, columns=DECISION_COLUMNS)
