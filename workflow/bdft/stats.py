"""Statistics of Part I: between-subject variability (Table 4, Appendix C) and hypotheses H1-H3
(and H2b of issue 15: PP at least as good as SA).

Everything here works on **per-participant means across runs**: a participant contributes one
value per condition (and model, or cancellation level), so that the tests' independence
assumption holds at the level of the participant, the unit that was sampled. The statistical
routines are those of scipy.stats and statsmodels; this module only prepares the data, calls
them, and states the decision rules.

Small samples never raise: a quantity that cannot be computed is NaN with a ``reason``.

Units: BDFT share ``bdft_ratio_pct`` = 100 var(u_fd)/var(u) [%] (Table 4's sigma^2_u_fd /
sigma^2_u, in percent); ``reduction_pct`` [%] (Eq. 6); endpoint SD ``sd_mm`` [mm]; height
[cm], weight [kg], BMI [kg/m^2]; model parameters G [mm/(m/s^2)], omega [rad/s], zeta [-],
tau [s].
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from bdft import io


def _scipy_stats():
    """scipy.stats, imported when a test first needs it: a job that uses only this module's
    tables and constants (the Appendix C figures, the run budget) does not pay its import."""
    from scipy import stats

    return stats

#: Parameters of Table 4 (Eq. 4; every models table carries them, also for Eq. 5.3).
PARAMETERS = ("G", "omega", "zeta", "tau")
#: Anthropometric measures of Table 4 and Appendix C.
ANTHROPOMETRICS = ("height_cm", "weight_kg", "bmi")
#: Models compared in H1-H3 (an adaptive canceller, if present, is not part of H1-H3).
MODELS = ("SA", "OSFA")
#: Pearson r with a Fisher-z CI needs n > 3 (standard error 1/sqrt(n - 3)).
MIN_N_CORRELATION = 4
#: Fewest participants for a test, a bootstrap CI or the mixed model: the default of config
#: ``hypotheses.min_participants`` (the ``min_n`` of the tests below).
MIN_N_TEST = 3
#: H1 margin delta [percentage points] (default of config ``hypotheses.h1_margin_pp``): accepted when the one-sided 95 % lower confidence bound
#: of the median reduction is at least expected - delta. Default 4 pp: the 88 % expectation is
#: the mean SA VAF of Mobertz' data (87.87 %, SD 3.92 % across subjects, Part I III.B), which the
#: thesis calls "close to 88 %"; a median within one between-subject SD of it is "close".
H1_MARGIN_PP = 4.0

HYPOTHESIS_COLUMNS = [
    "hypothesis", "condition", "model", "estimand", "estimate", "ci_low", "ci_high",
    "p_value", "verdict", "test", "alternative", "statistic", "n", "shapiro_p",
    "assumptions", "detail", "p_adjusted", "p_reject", "p_reject_adjusted", "threshold",
    "margin_pp", "verdict_previous_rule", "verdict_changed",
]
CORRELATION_COLUMNS = [
    "analysis", "session", "condition", "x", "y", "n", "r", "p_value", "ci_low", "ci_high",
    "boot_ci_low", "boot_ci_high", "p_holm", "significant_holm", "reason",
]
NOT_TESTED = "not tested"


# --------------------------------------------------------------------------- raw tables


#: Numeric columns of participants.tsv (spec section 2); io reads every column as text.
ANTHROPOMETRIC_NUMBERS = ("age", "height_cm", "weight_kg", "touchscreen_years")


def read_participants(raw_dir: str | Path) -> pd.DataFrame:
    """``participants.tsv`` of a cohort (read and checked by :func:`bdft.io.read_participants`)
    with BMI added, sorted by participant.

    BMI = weight / height^2 [kg/m^2] (Part I, IV.A.3), see :func:`body_mass_index`.
    """
    table = io.read_participants(raw_dir)
    for column in ANTHROPOMETRIC_NUMBERS:
        table[column] = pd.to_numeric(table[column], errors="coerce")
    table["bmi"] = body_mass_index(table["weight_kg"], table["height_cm"])
    return table.sort_values("participant_id").reset_index(drop=True)


def read_sessions(raw_dir: str | Path, participant_ids: Iterable[str]) -> pd.DataFrame:
    """Sessions of the given participants: participant_id, session_id, acq_date (datetime;
    NaT for ``n/a``), read by :func:`bdft.io.read_sessions`.

    A participant without a ``sub-XX/sub-XX_sessions.tsv`` simply has no rows.
    """
    columns = ["participant_id", "session_id", "acq_date"]
    frames = [
        io.read_sessions(Path(raw_dir) / pid, pid)[columns]
        for pid in sorted(participant_ids)
        if (Path(raw_dir) / pid / f"{pid}_sessions.tsv").exists()
    ]
    if not frames:
        return pd.DataFrame(columns=columns)
    out = pd.concat(frames, ignore_index=True)
    out["acq_date"] = pd.to_datetime(out["acq_date"], format="%Y-%m-%d", errors="coerce")
    return out


def body_mass_index(weight_kg, height_cm):
    """BMI = weight / height^2 [kg/m^2], height given in cm."""
    return np.asarray(weight_kg, dtype=float) / (np.asarray(height_cm, dtype=float) / 100.0) ** 2


def days_between_sessions(sessions: pd.DataFrame, first: str, second: str) -> pd.Series:
    """Days from session ``first`` to session ``second`` per participant (NaN if one is missing)."""
    dates = sessions.pivot_table(
        index="participant_id", columns="session_id", values="acq_date", aggfunc="first"
    )
    if first not in dates or second not in dates:
        return pd.Series(np.nan, index=dates.index, name="days_between", dtype=float)
    return ((dates[second] - dates[first]).dt.days).astype(float).rename("days_between")


# --------------------------------------------------------------------------- Eq. C.1


def min_max_normalise(x) -> np.ndarray:
    """Eq. C.1: x_norm = (x - min x) / (max x - min x), ignoring NaN; constant x gives NaN."""
    x = np.asarray(x, dtype=float)
    if np.all(np.isnan(x)):
        return np.full_like(x, np.nan)
    low, high = np.nanmin(x), np.nanmax(x)
    if high == low:
        return np.full_like(x, np.nan)
    return (x - low) / (high - low)


# --------------------------------------------------------------------------- per-participant


def participant_means(table: pd.DataFrame, value: str, by: Sequence[str]) -> pd.DataFrame:
    """Mean of ``value`` over runs (and anything else not in ``by``); column ``n_runs`` added."""
    grouped = table.groupby(list(by), sort=True)[value]
    out = grouped.mean().rename(value).to_frame()
    out["n_runs"] = grouped.count()
    return out.reset_index()


def session_bdft(fits: pd.DataFrame, session: str) -> pd.DataFrame:
    """Mean BDFT share [%] over the runs of one session: participant_id, condition, bdft_ratio_pct.

    ``fits`` has one row per run (identification fits or the pursuit table; duplicated rows of the
    same run, e.g. one per cancellation model, are collapsed first).
    """
    runs = fits.loc[fits["session"] == session, ["participant_id", "condition", "run", "bdft_ratio_pct"]]
    runs = runs.drop_duplicates(["participant_id", "condition", "run"])
    return participant_means(runs, "bdft_ratio_pct", ["participant_id", "condition"]).drop(
        columns="n_runs"
    )


def between_subject_table(
    anthropometrics: pd.DataFrame,
    sa_models: pd.DataFrame,
    bdft_identification: pd.DataFrame,
    bdft_evaluation: pd.DataFrame | None,
    days_between: pd.Series | None,
    conditions: Sequence[str],
) -> pd.DataFrame:
    """One row per participant and condition: anthropometrics, SA parameters, BDFT per session.

    Columns: participant_id, condition, height_cm, weight_kg, bmi, G, omega, zeta, tau,
    bdft_identification_pct, bdft_evaluation_pct, bdft_change_pct (identification minus
    evaluation, percentage points: positive = more feedthrough on the identification day, as in
    Appendix C-3), days_between.
    """
    base = pd.MultiIndex.from_product(
        [sorted(anthropometrics["participant_id"]), list(conditions)],
        names=["participant_id", "condition"],
    ).to_frame(index=False)
    out = base.merge(anthropometrics[["participant_id", *ANTHROPOMETRICS]], how="left")
    params = sa_models.loc[sa_models["level"] == "SA", ["participant_id", "condition", *PARAMETERS]]
    out = out.merge(params, how="left", on=["participant_id", "condition"])
    ident = bdft_identification.rename(columns={"bdft_ratio_pct": "bdft_identification_pct"})
    out = out.merge(ident, how="left", on=["participant_id", "condition"])
    if bdft_evaluation is not None:
        ev = bdft_evaluation.rename(columns={"bdft_ratio_pct": "bdft_evaluation_pct"})
        out = out.merge(ev, how="left", on=["participant_id", "condition"])
    else:
        out["bdft_evaluation_pct"] = np.nan
    out["bdft_change_pct"] = out["bdft_identification_pct"] - out["bdft_evaluation_pct"]
    if days_between is not None:
        out = out.merge(days_between.reset_index(), how="left", on="participant_id")
    else:
        out["days_between"] = np.nan
    return out.sort_values(["condition", "participant_id"]).reset_index(drop=True)


# --------------------------------------------------------------------------- correlations


def pearson(x, y, confidence: float = 0.95) -> dict:
    """Pearson r of the complete pairs of x and y, two-sided p, Fisher-z CI (scipy.stats.pearsonr).

    Returns n, r, p_value, ci_low, ci_high and reason ("" when computed).
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    keep = ~(np.isnan(x) | np.isnan(y))
    x, y = x[keep], y[keep]
    out = {"n": int(x.size), "r": np.nan, "p_value": np.nan, "ci_low": np.nan, "ci_high": np.nan,
           "reason": ""}
    if x.size < MIN_N_CORRELATION:
        out["reason"] = f"r not computed: n = {x.size} < {MIN_N_CORRELATION} (Fisher-z CI needs n > 3)"
    elif np.ptp(x) == 0 or np.ptp(y) == 0:
        out["reason"] = "a variable is constant"
    else:
        res = _scipy_stats().pearsonr(x, y)
        ci = res.confidence_interval(confidence_level=confidence)
        out.update(r=float(res.statistic), p_value=float(res.pvalue), ci_low=float(ci.low),
                   ci_high=float(ci.high))
    return out


def bootstrap_r_ci(x, y, n_resamples: int, seed, confidence: float = 0.95
                   ) -> tuple[float, float]:
    """Percentile bootstrap CI of Pearson r over participants (pairs resampled together;
    numpy, vectorised, seeded): no bivariate normality assumed, unlike the Fisher-z CI.
    Resamples with a constant variable are dropped; NaN with fewer than 4 pairs."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    keep = ~(np.isnan(x) | np.isnan(y))
    x, y = x[keep], y[keep]
    if x.size < MIN_N_CORRELATION or n_resamples <= 0 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return np.nan, np.nan
    idx = np.random.default_rng(seed).integers(0, x.size, (n_resamples, x.size))
    xs, ys = x[idx], y[idx]
    xs = xs - xs.mean(axis=1, keepdims=True)
    ys = ys - ys.mean(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = (xs * ys).sum(axis=1) / np.sqrt((xs ** 2).sum(axis=1) * (ys ** 2).sum(axis=1))
    r = r[np.isfinite(r)]
    if r.size == 0:
        return np.nan, np.nan
    a = 100 * (1 - confidence) / 2
    low, high = np.percentile(r, [a, 100 - a])
    return float(low), float(high)


def holm(p_values, alpha: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Holm step-down adjusted p-values and rejections; NaN p-values stay NaN and are not counted."""
    p = np.asarray(p_values, dtype=float)
    adjusted = np.full(p.shape, np.nan)
    reject = np.zeros(p.shape, dtype=bool)
    ok = ~np.isnan(p)
    if ok.any():
        from statsmodels.stats.multitest import multipletests

        rej, adj, _, _ = multipletests(p[ok], alpha=alpha, method="holm")
        adjusted[ok], reject[ok] = adj, rej
    return adjusted, reject


def table4_pairs() -> list[tuple[str, str]]:
    """(row, column) pairs of Table 4 without the trivial diagonal: rows BDFT share, height, weight,
    BMI; columns BDFT share and the SA parameters."""
    columns = ["bdft_identification_pct", *PARAMETERS]
    rows = ["bdft_identification_pct", *ANTHROPOMETRICS]
    return [(r, c) for r in rows for c in columns if r != c]


def correlation_table(
    between: pd.DataFrame,
    conditions: Sequence[str],
    identification_session: str,
    evaluation_session: str,
    alpha: float = 0.05,
    n_bootstrap: int = 0,
    seed: int = 1,
) -> pd.DataFrame:
    """Table 4 and the correlations behind Appendix C, one row per (analysis, condition, x, y).

    ``boot_ci_low``/``boot_ci_high``: the 1 - alpha percentile bootstrap CI of r over
    participants (:func:`bootstrap_r_ci`, ``n_bootstrap`` resamples, seeded per row).

    Analyses (each is one Holm family, corrected over all its conditions):
    ``table4`` (identification session: BDFT share and anthropometrics vs BDFT share and SA
    parameters), ``bdft_evaluation`` (evaluation-session BDFT vs anthropometrics, Figs. C-2/C-4)
    and ``session_change`` (BDFT change vs days between sessions, Figs. C-7/C-8).
    """
    specs = [("table4", identification_session, p) for p in table4_pairs()]
    specs += [("bdft_evaluation", evaluation_session, (a, "bdft_evaluation_pct"))
              for a in ANTHROPOMETRICS]
    specs += [("session_change", f"{identification_session} - {evaluation_session}",
               ("days_between", "bdft_change_pct"))]
    rows = []
    for i, (analysis, session, (x, y)) in enumerate(specs):
        for j, condition in enumerate(conditions):
            data = between[between["condition"] == condition]
            low, high = bootstrap_r_ci(data[x], data[y], n_bootstrap, [seed, i, j], 1 - alpha)
            rows.append({"analysis": analysis, "session": session, "condition": condition,
                         "x": x, "y": y, **pearson(data[x], data[y], 1 - alpha),
                         "boot_ci_low": low, "boot_ci_high": high})
    table = pd.DataFrame(rows)
    table["p_holm"] = np.nan
    table["significant_holm"] = False
    for _, index in table.groupby("analysis").groups.items():
        adjusted, reject = holm(table.loc[index, "p_value"], alpha)
        table.loc[index, "p_holm"] = adjusted
        table.loc[index, "significant_holm"] = reject
    table = table.sort_values(["analysis", "condition", "x", "y"]).reset_index(drop=True)
    return table[CORRELATION_COLUMNS]


# --------------------------------------------------------------------------- test helpers


def bootstrap_ci(sample, statistic: Callable = np.median, n_resamples: int = 5000,
                 seed: int = 1, confidence: float = 0.95,
                 min_n: int = MIN_N_TEST) -> tuple[float, float, str]:
    """Percentile bootstrap CI of ``statistic`` of one sample (scipy.stats.bootstrap, seeded).

    The percentile method is used because BCa's jackknife acceleration is unreliable for the
    median of small samples. Returns (low, high, reason); none with fewer than ``min_n`` values.
    """
    x = np.asarray(sample, dtype=float)
    x = x[~np.isnan(x)]
    if x.size < min_n:
        return np.nan, np.nan, f"n = {x.size} < {min_n}: no bootstrap CI"
    if np.ptp(x) == 0:
        value = float(statistic(x))
        return value, value, "all values equal"
    res = _scipy_stats().bootstrap((x,), statistic, n_resamples=n_resamples, confidence_level=confidence,
                          method="percentile", rng=np.random.default_rng(seed))
    return float(res.confidence_interval.low), float(res.confidence_interval.high), ""


def signed_rank(differences, alternative: str, min_n: int = MIN_N_TEST) -> dict:
    """Wilcoxon signed-rank test of ``differences`` against 0 (scipy.stats.wilcoxon); not
    tested (``reason``) with fewer than ``min_n`` values.

    Zero differences are dropped (zero_method "wilcox"). Also checks the assumptions: the
    Shapiro-Wilk p of the differences (normality, to say whether a t-test would also have been
    fine), the sample skewness (the signed-rank test assumes a distribution symmetric about
    its median) and, as a symmetry-free check, the sign test's p (``sign_test_p``).
    """
    d = np.asarray(differences, dtype=float)
    d = d[~np.isnan(d)]
    out = {"statistic": np.nan, "p_value": np.nan, "n": int(d.size), "shapiro_p": np.nan,
           "sign_test_p": np.nan, "assumptions": "", "reason": ""}
    if d.size < min_n:
        out["reason"] = f"n = {d.size} < {min_n}: not tested"
        return out
    if np.all(d == 0):
        out["reason"] = "all differences are zero"
        return out
    res = _scipy_stats().wilcoxon(d, alternative=alternative)
    out["statistic"], out["p_value"] = float(res.statistic), float(res.pvalue)
    notes = []
    if np.ptp(d) > 0:
        out["shapiro_p"] = float(_scipy_stats().shapiro(d).pvalue)
        skew = float(_scipy_stats().skew(d))
        symmetric = "roughly symmetric" if abs(skew) < 1 else "skewed: signed-rank p approximate"
        notes.append(f"skewness of differences {skew:.2f} ({symmetric})")
    notes.append(f"Shapiro-Wilk p = {out['shapiro_p']:.3g}")
    # the sign test (scipy.stats.binomtest) needs no symmetry: a check of the signed-rank p
    nonzero = d[d != 0]
    out["sign_test_p"] = float(_scipy_stats().binomtest(int((nonzero > 0).sum()), nonzero.size, 0.5,
                                               alternative=alternative).pvalue)
    notes.append(f"sign test p = {out['sign_test_p']:.3g}")
    out["assumptions"] = "; ".join(notes)
    return out


def _row(hypothesis, condition, model, estimand, **values) -> dict:
    row = dict.fromkeys(HYPOTHESIS_COLUMNS, np.nan)
    row.update(hypothesis=hypothesis, condition=condition, model=model, estimand=estimand,
               verdict=NOT_TESTED, test="", alternative="", assumptions="", detail="")
    row.update(values)
    if not isinstance(row["verdict_previous_rule"], str):
        row["verdict_previous_rule"] = row["verdict"]
    row["verdict_changed"] = row["verdict"] != row["verdict_previous_rule"]
    return row


def combine_verdicts(verdicts: Iterable[str]) -> str:
    """Overall verdict of per-condition rows: all accepted -> accepted; none -> rejected; else
    partially accepted. Rows that could not be tested make the overall verdict "not tested"."""
    verdicts = list(verdicts)
    if not verdicts or any(v == NOT_TESTED for v in verdicts):
        return NOT_TESTED
    if all(v == "accepted" for v in verdicts):
        return "accepted"
    if all(v == "rejected" for v in verdicts):
        return "rejected"
    return "partially accepted"


def _combined_row(hypothesis: str, rows: list[dict], n: int) -> dict:
    """The hypothesis' overall row ('both'): :func:`combine_verdicts` of its condition x model rows."""
    accepted = sum(r["verdict"] == "accepted" for r in rows)
    return _row(
        hypothesis, "both", "SA, OSFA", "verdict over the condition x model rows",
        verdict=combine_verdicts(r["verdict"] for r in rows), test="combination of the rows", n=n,
        verdict_previous_rule=combine_verdicts(r["verdict_previous_rule"] for r in rows),
        detail=f"{accepted} of {len(rows)} condition x model rows accepted; all -> accepted, "
               "none -> rejected, else partially accepted",
    )


def _sign_test_note(test: dict, alpha: float) -> str:
    """A note when the sign test and the signed-rank test fall on different sides of alpha."""
    p, q = test["p_value"], test["sign_test_p"]
    if np.isnan(p) or np.isnan(q) or (p < alpha) == (q < alpha):
        return ""
    return (f"caution: the sign test (p = {q:.3g}) disagrees with the signed-rank test at "
            f"alpha = {alpha:g}; the verdict follows the signed-rank test")


def _fmt(x) -> str:
    return "NaN" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.3g}"


# --------------------------------------------------------------------------- H1


def pursuit_means(pursuit: pd.DataFrame, models: Sequence[str] = MODELS) -> pd.DataFrame:
    """Per-participant mean reduction [%] (Eq. 6) over the evaluation runs, per condition and
    model (of ``models``)."""
    table = pursuit[pursuit["model"].isin(models)]
    return participant_means(table, "reduction_pct", ["condition", "model", "participant_id"])


def median_sign_test(x, threshold: float, confidence: float = 0.95,
                     min_n: int = MIN_N_TEST) -> dict:
    """One-sided sign test that the median of ``x`` exceeds ``threshold``, with the one-sided
    lower confidence bound of the median (``scipy.stats.quantile_test``, p = 0.5, alternative
    "greater": an order statistic of x, exact binomial coverage >= ``confidence``).

    Returns lower (the bound), p_value, n, reason. The sign test targets the median itself
    (unlike the signed-rank test, whose estimand is the pseudo-median and which assumes
    symmetry: skewed, bounded reductions are neither).
    """
    x = np.asarray(x, dtype=float)
    x = x[~np.isnan(x)]
    out = {"lower": np.nan, "p_value": np.nan, "n": int(x.size), "reason": ""}
    if x.size < min_n:
        out["reason"] = f"n = {x.size} < {min_n}: not tested"
        return out
    res = _scipy_stats().quantile_test(x, q=threshold, p=0.5, alternative="greater")
    out["lower"] = float(res.confidence_interval(confidence).low)
    out["p_value"] = float(res.pvalue)
    if not np.isfinite(out["lower"]):
        out["reason"] = f"n = {x.size}: too few values for a {confidence:g} lower bound"
    return out


def _h1_previous_verdict(median, test, expected_pct, alpha) -> str:
    """The withdrawn H1 rule (absence of evidence): accepted unless significantly below."""
    if test["reason"]:
        return NOT_TESTED
    return "accepted" if median >= expected_pct or test["p_value"] >= alpha else "rejected"


def h1_rows_round_one(means: pd.DataFrame, conditions: Sequence[str], expected_pct: float = 88.0,
            alpha: float = 0.05, n_bootstrap: int = 5000, seed: int = 1,
            margin_pp: float = H1_MARGIN_PP, min_n: int = MIN_N_TEST) -> list[dict]:
    """H1: the pursuit-task cancellation reaches the expected reduction (88 %, Part I III.G).

    Per condition and model: the median of the per-participant mean reductions (Eq. 6), its
    percentile bootstrap CI (two-sided, descriptive) and the one-sided 1 - alpha lower bound of
    the median from the sign test (:func:`median_sign_test`).

    Decision rule per row (docs/statistics.md): **accepted** when the lower bound is at least
    ``expected_pct - margin_pp`` (the median is shown to be close to the expectation or above:
    the sign test of median > expected - margin has p < alpha); **rejected** otherwise (not
    shown). Row "both": :func:`combine_verdicts` (all accepted -> accepted, none -> rejected,
    else partially accepted). The withdrawn rule (accepted unless the one-sided signed-rank
    test is significant) is in ``verdict_previous_rule``.
    """
    rows = []
    threshold = expected_pct - margin_pp
    for condition in conditions:
        for model in MODELS:
            x = means.loc[(means["condition"] == condition) & (means["model"] == model),
                          "reduction_pct"].to_numpy(float)
            median = float(np.median(x)) if x.size else np.nan
            low, high, ci_reason = bootstrap_ci(x, np.median, n_bootstrap, seed, min_n=min_n)
            test = signed_rank(x - expected_pct, "less", min_n)
            sign = median_sign_test(x, threshold, 1.0 - alpha, min_n)
            if sign["reason"]:
                verdict, rule = NOT_TESTED, sign["reason"]
            elif sign["lower"] >= threshold:
                verdict = "accepted"
                rule = (f"one-sided {100 * (1 - alpha):g} % lower bound of the median "
                        f"{sign['lower']:.1f} % >= {expected_pct:g} - {margin_pp:g} = "
                        f"{threshold:g} % (sign test p = {_fmt(sign['p_value'])})")
            else:
                verdict = "rejected"
                rule = (f"one-sided {100 * (1 - alpha):g} % lower bound of the median "
                        f"{sign['lower']:.1f} % < {threshold:g} % (median not shown to be within "
                        f"{margin_pp:g} pp of {expected_pct:g} %; sign test p = "
                        f"{_fmt(sign['p_value'])})")
            rows.append(_row(
                "H1", condition, model, "median over participants of mean reduction_pct [%]",
                estimate=median, ci_low=low, ci_high=high, p_value=sign["p_value"],
                verdict=verdict,
                verdict_previous_rule=_h1_previous_verdict(median, test, expected_pct, alpha),
                test=f"one-sample sign test of median > {threshold:g} % (expected "
                     f"{expected_pct:g} % - margin {margin_pp:g} pp)",
                alternative="greater", statistic=sign["lower"], n=int(x.size),
                shapiro_p=test["shapiro_p"], assumptions=test["assumptions"],
                detail="; ".join(s for s in (
                    rule, ci_reason,
                    f"statistic = one-sided lower bound of the median [%]; signed-rank test vs "
                    f"{expected_pct:g} % (less): p = {_fmt(test['p_value'])}",
                    f"rule: accepted if the lower bound >= {threshold:g} %, else rejected; "
                    "per-participant means across runs") if s),
            ))
    rows.append(_combined_row("H1", rows, n=int(means["participant_id"].nunique())))
    return rows


# --------------------------------------------------------------------------- H2


def paired(means: pd.DataFrame, value: str, key: str, a: str, b: str) -> pd.DataFrame:
    """Participants with both levels ``a`` and ``b`` of column ``key``: participant_id, a, b."""
    wide = means.pivot_table(index="participant_id", columns=key, values=value, aggfunc="mean")
    if a not in wide or b not in wide:
        return pd.DataFrame(columns=["participant_id", a, b])
    return wide[[a, b]].dropna().reset_index().sort_values("participant_id")


def mixed_model(means: pd.DataFrame, conditions: Sequence[str],
                min_n: int = MIN_N_TEST) -> dict:
    """Linear mixed model reduction_pct ~ model * condition + (1 | participant) (statsmodels, REML).

    Reference levels: model OSFA, the first condition. Returns the fitted terms, the SA - OSFA
    contrasts per condition and averaged over conditions (Wald, from ``result.t_test``), and the
    variance components: between-participant (random-intercept) variance and within-participant
    (residual) variance [%^2], with the intraclass correlation between / (between + within).
    Keys: terms (DataFrame), contrasts (dict condition -> (estimate, se, low, high, z, p)),
    between_var, within_var, converged, n_obs, n_groups, reason.
    """
    data = means[means["model"].isin(MODELS) & means["condition"].isin(conditions)].copy()
    n_groups = int(data["participant_id"].nunique())
    out = {"terms": pd.DataFrame(), "contrasts": {}, "between_var": np.nan,
           "within_var": np.nan, "converged": False, "n_obs": int(len(data)),
           "n_groups": n_groups, "reason": ""}
    if n_groups < min_n:
        out["reason"] = f"{n_groups} participants < {min_n}: mixed model not fitted"
        return out
    # imported only for a fit (about 1 CPU-s of a job's start): MixedLM.from_formula is
    # statsmodels.formula.api.mixedlm, without importing every model
    from statsmodels.regression.mixed_linear_model import MixedLM

    levels = [c for c in conditions if c in set(data["condition"])]
    data["model"] = pd.Categorical(data["model"], categories=["OSFA", "SA"])
    data["condition"] = pd.Categorical(data["condition"], categories=levels)
    formula = "reduction_pct ~ C(model) * C(condition)" if len(levels) > 1 else \
        "reduction_pct ~ C(model)"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            result = MixedLM.from_formula(formula, data, groups=data["participant_id"]).fit(
                reml=True)
        except (np.linalg.LinAlgError, ValueError) as exc:
            out["reason"] = f"mixed model failed: {exc}"
            return out
    names = list(result.params.index)
    sa = "C(model)[T.SA]"
    fixed = [n for n in names if n != "Group Var"]
    ci = result.conf_int()
    out["terms"] = pd.DataFrame({
        "term": fixed, "estimate": result.params[fixed].to_numpy(),
        "std_error": result.bse[fixed].to_numpy(), "ci_low": ci.loc[fixed, 0].to_numpy(),
        "ci_high": ci.loc[fixed, 1].to_numpy(), "statistic": result.tvalues[fixed].to_numpy(),
        "p_value": result.pvalues[fixed].to_numpy(),
    })
    vectors = {}
    for i, condition in enumerate(levels):
        v = np.zeros(len(fixed))
        v[fixed.index(sa)] = 1.0
        if i > 0:
            v[fixed.index(f"{sa}:C(condition)[T.{condition}]")] = 1.0
        vectors[condition] = v
    vectors["both"] = np.mean(list(vectors.values()), axis=0)
    for key, v in vectors.items():
        t = result.t_test(v[None, :])
        low, high = np.asarray(t.conf_int()).ravel()
        out["contrasts"][key] = (float(np.ravel(t.effect)[0]), float(np.ravel(t.sd)[0]),
                                 float(low), float(high), float(np.ravel(t.tvalue)[0]),
                                 float(np.ravel(t.pvalue)[0]))
    out["between_var"] = float(np.asarray(result.cov_re)[0, 0])
    out["within_var"] = float(result.scale)
    out["converged"] = bool(result.converged)
    if caught:
        out["reason"] = "; ".join(sorted({str(w.message).splitlines()[0] for w in caught}))
    return out


def mixed_model_table(fit: dict) -> pd.DataFrame:
    """``stats/mixed_model.tsv``: fixed terms, SA - OSFA contrasts and variance components."""
    columns = ["kind", "term", "estimate", "std_error", "ci_low", "ci_high", "statistic",
               "p_value", "n_obs", "n_groups", "converged", "reason"]
    rows = []
    if not fit["terms"].empty:
        for _, t in fit["terms"].iterrows():
            rows.append({"kind": "fixed", **t.to_dict()})
    for key, (est, se, low, high, z, p) in sorted(fit["contrasts"].items()):
        rows.append({"kind": "contrast", "term": f"SA - OSFA ({key})", "estimate": est,
                     "std_error": se, "ci_low": low, "ci_high": high, "statistic": z,
                     "p_value": p})
    between, within = fit["between_var"], fit["within_var"]
    icc = between / (between + within) if between + within > 0 else np.nan
    rows += [{"kind": "variance", "term": "between-participant (random intercept)",
              "estimate": between},
             {"kind": "variance", "term": "within-participant (residual)", "estimate": within},
             {"kind": "variance", "term": "intraclass correlation", "estimate": icc}]
    table = pd.DataFrame(rows, columns=columns)
    table["n_obs"], table["n_groups"] = fit["n_obs"], fit["n_groups"]
    table["converged"], table["reason"] = fit["converged"], fit["reason"]
    return table


def participant_bootstrap_mean(differences, n_resamples: int = 5000, seed: int = 1,
                               alpha: float = 0.05, min_n: int = MIN_N_TEST) -> dict:
    """Participant-level bootstrap of the mean SA - OSFA difference [percentage points].

    ``differences``: one value per participant (their mean over conditions of SA - OSFA).
    Participants are resampled with replacement (scipy.stats.bootstrap, percentile, seeded), so
    no distribution is assumed for the heavy-tailed, bounded differences (a participant can be
    70 pp worse under SA), unlike the Gaussian mixed model. Returns estimate (the mean), lower
    (one-sided 1 - alpha lower bound, alternative "greater"), ci_low/ci_high (two-sided),
    p_value (share of resampled means <= 0: a bootstrap one-sided p), n, reason.
    """
    d = np.asarray(differences, dtype=float)
    d = d[~np.isnan(d)]
    out = {"estimate": float(np.mean(d)) if d.size else np.nan, "lower": np.nan,
           "ci_low": np.nan, "ci_high": np.nan, "p_value": np.nan, "n": int(d.size), "reason": ""}
    if d.size < min_n:
        out["reason"] = f"n = {d.size} < {min_n}: no bootstrap"
        return out
    if np.ptp(d) == 0:
        out.update(lower=float(d[0]), ci_low=float(d[0]), ci_high=float(d[0]),
                   p_value=0.0 if d[0] > 0 else 1.0, reason="all differences equal")
        return out
    rng = np.random.default_rng(seed)
    res = _scipy_stats().bootstrap((d,), np.mean, n_resamples=n_resamples, method="percentile",
                          alternative="greater", confidence_level=1.0 - alpha, rng=rng)
    two = _scipy_stats().bootstrap((d,), np.mean, n_resamples=n_resamples, method="percentile",
                          confidence_level=1.0 - alpha, rng=np.random.default_rng(seed))
    out["lower"] = float(res.confidence_interval.low)
    out["ci_low"], out["ci_high"] = (float(two.confidence_interval.low),
                                     float(two.confidence_interval.high))
    out["p_value"] = float(np.mean(res.bootstrap_distribution <= 0.0))
    return out


def _h2_previous_verdict(rows, worse_all, fit, alpha) -> tuple[str, str]:
    """The withdrawn H2 rule: no participant worse for "accepted", no multiplicity control."""
    significant = [r["p_value"] < alpha for r in rows if r["verdict"] != NOT_TESTED]
    contrast = fit["contrasts"].get("both")
    overall_better = contrast is not None and contrast[0] > 0 and contrast[5] < alpha
    if any(r["verdict"] == NOT_TESTED for r in rows):
        return NOT_TESTED, "a condition could not be tested"
    if significant and all(significant) and not worse_all:
        return "accepted", "SA significantly better in every condition, no participant worse"
    if significant and all(significant):
        return "partially accepted", "significant in every condition but some participants worse"
    if any(significant):
        return "partially accepted", "SA significantly better in some conditions only"
    if overall_better:
        return "partially accepted", "SA better overall (mixed model) but in no single condition"
    return "rejected", "SA not significantly better in any condition nor overall"


def h2_rows_round_one(means: pd.DataFrame, conditions: Sequence[str], fit: dict, alpha: float = 0.05,
            n_bootstrap: int = 5000, seed: int = 1, min_n: int = MIN_N_TEST) -> list[dict]:
    """H2: individualised (SA) models cancel better than the one-size-fits-all (OSFA) model.

    Per condition (primary test): paired one-sided Wilcoxon signed-rank test of SA - OSFA
    (per-participant mean reductions; alternative: SA greater), Holm-adjusted over the
    conditions (``p_adjusted``); the median difference [percentage points] with a percentile
    bootstrap CI; the participants worse under SA (reported, not part of the rule). Row "both":
    the participant-level bootstrap of the mean difference over conditions
    (:func:`participant_bootstrap_mean`), the robust alternative to the Gaussian mixed model
    (:func:`mixed_model`, reported in ``detail`` and stats/mixed_model.tsv, not deciding).

    Decision rule (docs/statistics.md):
    - **accepted**: SA significantly better (Holm-adjusted p < alpha) in every condition;
    - **partially accepted**: significantly better in some conditions, or in none but better
      overall (one-sided 1 - alpha bootstrap lower bound of the mean difference > 0);
    - **rejected** otherwise.
    Per-condition rows: accepted if Holm-significant, rejected if not. The withdrawn rule
    (accepted only if no participant is worse; no multiplicity control) is in
    ``verdict_previous_rule``.
    """
    rows, worse_all, per_pid = [], [], []
    for condition in conditions:
        pairs = paired(means[means["condition"] == condition], "reduction_pct", "model",
                       "SA", "OSFA")
        d = (pairs["SA"] - pairs["OSFA"]).to_numpy(float)
        per_pid.append(pd.Series(d, index=pairs["participant_id"].to_numpy(), name=condition))
        test = signed_rank(d, "greater", min_n)
        low, high, ci_reason = bootstrap_ci(d, np.median, n_bootstrap, seed, min_n=min_n)
        worse_pairs = [(pid, diff) for pid, diff in zip(pairs["participant_id"], d, strict=True)
                       if diff < 0]
        worse = [f"{pid} ({diff:+.1f} pp)" for pid, diff in worse_pairs]
        worse_all += [f"{pid} ({condition}, {diff:+.1f} pp)" for pid, diff in worse_pairs]
        previous = (NOT_TESTED if test["reason"] else
                    "accepted" if test["p_value"] < alpha else "rejected")
        rows.append(_row(
            "H2", condition, "SA - OSFA",
            "median over participants of SA - OSFA mean reduction_pct [percentage points]",
            estimate=float(np.median(d)) if d.size else np.nan, ci_low=low, ci_high=high,
            p_value=test["p_value"], verdict=NOT_TESTED, verdict_previous_rule=previous,
            test="paired Wilcoxon signed-rank (SA vs OSFA), Holm over the conditions",
            alternative="greater", statistic=test["statistic"], n=int(d.size),
            shapiro_p=test["shapiro_p"], assumptions=test["assumptions"],
            detail="; ".join(s for s in (
                test["reason"], ci_reason, _sign_test_note(test, alpha),
                f"participants worse under SA: {', '.join(worse) if worse else 'none'}",
                "per-participant means across runs") if s),
        ))
    tested = [r for r in rows if not np.isnan(r["p_value"])]
    adjusted, reject = holm([r["p_value"] for r in tested], alpha)
    for r, p_adj, rej in zip(tested, adjusted, reject, strict=True):
        r["p_adjusted"] = float(p_adj)
        r["verdict"] = "accepted" if rej else "rejected"
        r["verdict_changed"] = r["verdict"] != r["verdict_previous_rule"]
    significant = [r["verdict"] == "accepted" for r in rows]
    pooled_d = pd.concat(per_pid, axis=1).mean(axis=1) if per_pid else pd.Series(dtype=float)
    boot = participant_bootstrap_mean(pooled_d.to_numpy(float), n_bootstrap, seed, alpha, min_n)
    overall_better = bool(np.isfinite(boot["lower"]) and boot["lower"] > 0)
    if any(r["verdict"] == NOT_TESTED for r in rows) or (boot["reason"] and
                                                          "equal" not in boot["reason"]):
        overall, why = NOT_TESTED, "a condition could not be tested"
    elif significant and all(significant):
        overall, why = "accepted", "SA significantly better in every condition (Holm)"
    elif any(significant):
        overall, why = "partially accepted", "SA significantly better in some conditions only (Holm)"
    elif overall_better:
        overall, why = "partially accepted", ("SA better overall (bootstrap lower bound "
                                              f"{boot['lower']:.2f} pp > 0) but in no single condition")
    else:
        overall, why = "rejected", ("SA not significantly better in any condition (Holm) nor "
                                    f"overall (bootstrap lower bound {_fmt(boot['lower'])} pp <= 0)")
    previous, previous_why = _h2_previous_verdict(rows, worse_all, fit, alpha)
    contrast = fit["contrasts"].get("both")
    est, se, low, high, z, p = contrast if contrast else (np.nan,) * 6
    between, within = fit["between_var"], fit["within_var"]
    rows.append(_row(
        "H2", "both", "SA - OSFA",
        "mean over participants of their mean over conditions of SA - OSFA reduction_pct "
        "[percentage points]",
        estimate=boot["estimate"], ci_low=boot["ci_low"], ci_high=boot["ci_high"],
        p_value=boot["p_value"], verdict=overall, verdict_previous_rule=previous,
        test="participant-level bootstrap of the mean difference (percentile, one-sided lower "
             "bound)", alternative="greater", statistic=boot["lower"], n=boot["n"],
        assumptions=f"mixed model converged: {fit['converged']}"
                    + (f"; {fit['reason']}" if fit["reason"] else ""),
        detail=f"{why}; statistic = one-sided {100 * (1 - alpha):g} % bootstrap lower bound [pp]; "
               f"mixed model reduction ~ model * condition + (1 | participant) (REML, Wald, "
               f"reported, not deciding: Gaussian errors do not fit the heavy tails): SA - OSFA "
               f"{_fmt(est)} pp [{_fmt(low)}, {_fmt(high)}], p = {_fmt(p)}; variance between "
               f"participants {_fmt(between)} %^2, within {_fmt(within)} %^2; participants worse "
               f"under SA: {', '.join(worse_all) if worse_all else 'none'}; previous rule: "
               f"{previous_why}; rule: accepted if SA significantly better (one-sided paired "
               "Wilcoxon, Holm over the conditions) in every condition; partially accepted if in "
               "some, or in none but the bootstrap lower bound of the mean difference > 0; "
               "rejected otherwise",
    ))
    return rows


# --------------------------------------------------------------------------- H2b

H2B_MARGIN_PP = 2.0
"""Non-inferiority margin of H2b [percentage points]: "at least as well" allows PP to lose
at most this much of Eq. 6 against SA (issue 15's tolerance for "as good as")."""


def h2b_rows(means: pd.DataFrame, conditions: Sequence[str], alpha: float = 0.05,
             margin_pp: float = H2B_MARGIN_PP, min_n: int = MIN_N_TEST) -> list[dict]:
    """H2b: the partially pooled (PP) models cancel at least as well as the SA models.

    The three-outcome rule of H1-H3 (:mod:`bdft.decisions`, issue 25), as a non-inferiority
    question. Estimand per condition: the median over participants of PP - SA (their mean
    reductions, Eq. 6) [percentage points]. Accepted if the sign test shows the median
    > -``margin_pp`` (PP not worse than SA by the margin or more), else rejected if it shows
    the median < -``margin_pp`` (PP worse by more than the margin), else inconclusive; each
    direction Holm-adjusted over the conditions (:func:`bdft.decisions.h2b_row_p`). CI: the
    order-statistic CI of the median. The superiority sign test (median > 0) is in the detail.
    ``means``: :func:`pursuit_means` with models SA and PP.
    """
    from bdft import decisions

    keys = [(c, "PP - SA") for c in conditions]
    _, pp = _wide(means[means["model"] == "PP"], "reduction_pct", [(c,) for c in conditions],
                  ["condition"])
    _, sa = _wide(means[means["model"] == "SA"], "reduction_pct", [(c,) for c in conditions],
                  ["condition"])
    d = pp - sa
    pa, pr = decisions.h2b_row_p(d, margin_pp)
    superiority = decisions.sign_test_p(d, 0.0, "greater")

    def describe(j, v):
        low, high = median_ci(v, 1 - alpha)
        worse = int(np.sum(v < -margin_pp))
        return dict(
            estimand="median over participants of PP - SA mean reduction_pct "
                     "[percentage points]",
            estimate=float(np.median(v)) if v.size else np.nan, ci_low=low, ci_high=high,
            threshold=-margin_pp, margin_pp=margin_pp, statistic=float(np.sum(v > -margin_pp)),
            test=f"paired sign tests of PP - SA: > -{margin_pp:g} pp (accept, non-inferior), "
                 f"< -{margin_pp:g} pp (reject), Holm over the conditions",
            alternative="greater (accept) / less (reject)",
            detail=[f"statistic = participants with PP - SA > -{margin_pp:g} pp; {worse} worse "
                    f"under PP by more than the margin (down to "
                    f"{float(np.min(v)) if v.size else np.nan:+.1f} pp); mean "
                    f"{float(np.mean(v)) if v.size else np.nan:+.2f} pp",
                    f"superiority (median PP - SA > 0) sign test p = "
                    f"{_fmt(float(superiority[j]))}",
                    f"rule: accepted if median > -{margin_pp:g} pp is shown, else rejected if "
                    f"median < -{margin_pp:g} pp is shown, else inconclusive"])

    return _decided("H2b", keys, d, pa, pr, alpha, min_n, False, describe)


def h2b_rows_round_one(means: pd.DataFrame, conditions: Sequence[str], alpha: float = 0.05,
                       margin_pp: float = H2B_MARGIN_PP, n_bootstrap: int = 5000,
                       seed: int = 1, min_n: int = MIN_N_TEST) -> list[dict]:
    """H2b by the round-one rule (before issue 25; ``verdict_previous_rule`` of
    :func:`h2b_rows`): the partially pooled (PP) models cancel at least as well as the SA models.

    The same kind of test as H2 (:func:`h2_rows_round_one`), as a non-inferiority test: per condition a
    paired one-sided Wilcoxon signed-rank test of PP - SA + ``margin_pp`` on the
    per-participant mean reductions (alternative: greater, i.e. PP is not worse than SA by
    ``margin_pp`` or more), the median PP - SA difference [percentage points] with a percentile
    bootstrap CI, the one-sided p of PP - SA alone (superiority) in the detail, and the
    participants for whom PP is worse by more than the margin. ``means``:
    :func:`pursuit_means` with models SA and PP.

    Decision rule: per condition **accepted** if non-inferior (Holm-adjusted over the
    conditions, as H2's per-condition rows, p < alpha), **rejected** otherwise (absence of
    evidence does not accept). Row "both": :func:`combine_verdicts` (all accepted -> accepted,
    some -> partially accepted, none -> rejected).
    """
    rows, p_raw = [], []
    for condition in conditions:
        pairs = paired(means[means["condition"] == condition], "reduction_pct", "model",
                       "PP", "SA")
        d = (pairs["PP"] - pairs["SA"]).to_numpy(float)
        test = signed_rank(d + margin_pp, "greater", min_n)
        superiority = signed_rank(d, "greater", min_n)
        low, high, ci_reason = bootstrap_ci(d, np.median, n_bootstrap, seed, min_n=min_n)
        worse = [f"{pid} ({diff:+.1f} pp)" for pid, diff in
                 zip(pairs["participant_id"], d, strict=True) if diff < -margin_pp]
        verdict = NOT_TESTED if test["reason"] else ""  # decided below, on the Holm p
        p_raw.append(test["p_value"])
        rows.append(_row(
            "H2b", condition, "PP - SA",
            "median over participants of PP - SA mean reduction_pct [percentage points]",
            estimate=float(np.median(d)) if d.size else np.nan, ci_low=low, ci_high=high,
            p_value=test["p_value"], verdict=verdict,
            test=f"paired Wilcoxon signed-rank of PP - SA + {margin_pp:g} pp "
                 "(non-inferiority)",
            alternative="greater", statistic=test["statistic"], n=int(d.size),
            shapiro_p=test["shapiro_p"], assumptions=test["assumptions"],
            detail="; ".join(s for s in (
                test["reason"], ci_reason, _sign_test_note(test, alpha),
                f"superiority (PP > SA) one-sided p = {_fmt(superiority['p_value'])}",
                f"participants worse under PP by more than {margin_pp:g} pp: "
                f"{', '.join(worse) if worse else 'none'}",
                f"rule: accepted if PP is non-inferior to SA with margin {margin_pp:g} pp "
                "(one-sided p, Holm-adjusted over the conditions as H2, < alpha); "
                "per-participant means across runs") if s),
        ))
    tested = [i for i, r in enumerate(rows) if r["verdict"] != NOT_TESTED]
    if tested:
        adjusted, _ = holm([p_raw[i] for i in tested], alpha)
        for i, q in zip(tested, adjusted, strict=True):
            rows[i]["p_adjusted"] = float(q)
            rows[i]["verdict"] = "accepted" if q < alpha else "rejected"
    rows.append(_row(
        "H2b", "both", "PP - SA", "verdict over the condition rows",
        verdict=combine_verdicts(r["verdict"] for r in rows), test="combination of the rows",
        n=int(means["participant_id"].nunique()),
        detail=f"{sum(r['verdict'] == 'accepted' for r in rows)} of {len(rows)} conditions "
               "accepted; all -> accepted, none -> rejected, else partially accepted",
    ))
    return rows


def h2b_not_tested_rows(conditions: Sequence[str], reason: str) -> list[dict]:
    """The H2b rows of a cohort where it cannot be tested (no evaluation session, no PP)."""
    return [_row("H2b", c, "PP - SA", "", detail=reason) for c in [*conditions, "both"]]


# --------------------------------------------------------------------------- H3


def step_means(step: pd.DataFrame, value: str = "sd_mm") -> pd.DataFrame:
    """Per-participant mean endpoint SD [mm] over runs and endpoints, per condition and level.

    ``value``: the endpoint SD column (``sd_mm``: the configured definition; ``sd_pooled_mm``,
    ``sd_within_mm``: bdft.cancel.ENDPOINT_SD_DEFINITIONS); returned as ``sd_mm``.
    """
    table = step if value == "sd_mm" else step.drop(columns="sd_mm", errors="ignore").rename(
        columns={value: "sd_mm"})
    return participant_means(table, "sd_mm", ["condition", "cancellation", "participant_id"])


def h3_rows_round_one(steps: pd.DataFrame, pursuit: pd.DataFrame, conditions: Sequence[str],
            alpha: float = 0.05, n_bootstrap: int = 5000, seed: int = 1, hypothesis: str = "H3",
            sd_definition: str = "", min_n: int = MIN_N_TEST) -> list[dict]:
    """H3: model cancellation is ineffective on the step task compared with the pursuit task.

    Per condition and model, two one-sided tests on per-participant means:
    - step: paired Wilcoxon signed-rank of SD_model - SD_off (endpoint SD with vs without
      cancellation, both under motion), alternative "less" (cancellation reduces the SD);
    - pursuit: one-sample Wilcoxon signed-rank of the pursuit reduction (Eq. 6, ``pursuit``:
      :func:`pursuit_means`) against 0, alternative "greater" (cancellation is effective).
    Reported: the median ratio SD_model / SD_off with a percentile bootstrap CI.

    Decision rule per row (docs/statistics.md): **accepted** when the pursuit cancellation is
    effective (p < alpha) and the step cancellation is not (step p >= alpha); **rejected** when
    the step cancellation significantly reduces the endpoint SD (step p < alpha: effective on
    the step task too); **partially accepted** when neither is shown (ineffective on the step
    task, but not shown effective on the pursuit task either). Row "both":
    :func:`combine_verdicts`. ``hypothesis`` and ``sd_definition``
    label the rows (the same test on another endpoint SD definition).
    """
    rows = []
    for condition in conditions:
        cond = steps[steps["condition"] == condition]
        nomotion = paired(cond, "sd_mm", "cancellation", "off", "nomotion")
        for model in MODELS:
            pairs = paired(cond, "sd_mm", "cancellation", model, "off")
            ratio = (pairs[model] / pairs["off"]).to_numpy(float)
            diff = (pairs[model] - pairs["off"]).to_numpy(float)
            test = signed_rank(diff, "two-sided", min_n)
            step_test = signed_rank(diff, "less", min_n)
            low, high, ci_reason = bootstrap_ci(ratio, np.median, n_bootstrap, seed, min_n=min_n)
            pursuit_x = pursuit.loc[(pursuit["condition"] == condition)
                                    & (pursuit["model"] == model), "reduction_pct"].to_numpy(float)
            pursuit_median = float(np.median(pursuit_x)) if pursuit_x.size else np.nan
            pursuit_test = signed_rank(pursuit_x, "greater", min_n)
            if step_test["reason"] or pursuit_test["reason"]:
                verdict = NOT_TESTED
            elif step_test["p_value"] < alpha:
                verdict = "rejected"
            elif pursuit_test["p_value"] < alpha:
                verdict = "accepted"
            else:
                verdict = "partially accepted"
            excess = (f"median SD off / no motion {np.median(nomotion['off'] / nomotion['nomotion']):.3g}"
                      if len(nomotion) else "")
            rows.append(_row(
                hypothesis, condition, model,
                "median over participants of SD_model / SD_off (endpoint SD ratio) [-]"
                + (f", endpoint SD {sd_definition}" if sd_definition else ""),
                estimate=float(np.median(ratio)) if ratio.size else np.nan, ci_low=low,
                ci_high=high, p_value=step_test["p_value"], verdict=verdict,
                test=f"paired Wilcoxon signed-rank (SD {model} vs SD off, one-sided) and "
                     f"one-sample Wilcoxon of the pursuit reduction > 0",
                alternative="less", statistic=step_test["statistic"], n=int(ratio.size),
                shapiro_p=step_test["shapiro_p"], assumptions=step_test["assumptions"],
                detail="; ".join(s for s in (
                    step_test["reason"], pursuit_test["reason"], ci_reason,
                    _sign_test_note(step_test, alpha),
                    f"step: cancellation reduces the endpoint SD, one-sided p = "
                    f"{_fmt(step_test['p_value'])} (two-sided p = {_fmt(test['p_value'])})",
                    f"pursuit: median reduction {pursuit_median:.1f} %, one-sided p (> 0) = "
                    f"{_fmt(pursuit_test['p_value'])}",
                    excess,
                    "rule: rejected if the step cancellation significantly reduces the endpoint "
                    "SD; else accepted if the pursuit cancellation is significantly effective; "
                    "else partially accepted; per-participant means over runs and endpoints",
                ) if s),
            ))
    combined = _combined_row(hypothesis, rows, n=int(steps["participant_id"].nunique()))
    if sd_definition:
        combined["estimand"] += f" (endpoint SD {sd_definition})"
    rows.append(combined)
    return rows


# --------------------------------------------------------------------------- all hypotheses


def not_tested_rows(conditions: Sequence[str], reason: str) -> list[dict]:
    """The H1-H3 rows of a cohort where they cannot be tested (e.g. no evaluation session)."""
    rows = []
    for hypothesis, models in (("H1", MODELS), ("H2", ("SA - OSFA",)), ("H3", MODELS)):
        for condition in conditions:
            for model in models:
                rows.append(_row(hypothesis, condition, model, "", detail=reason))
        rows.append(_row(hypothesis, "both", ", ".join(MODELS) if hypothesis != "H2"
                         else "SA - OSFA", "", detail=reason))
    return rows


# --------------------------------------------------------------------------- three-outcome rules

#: H2 margin [percentage points] (default of config ``hypotheses.h2_margin_pp``): rejected when
#: the median SA - OSFA gain is shown smaller than this (the smallest gain worth individual
#: models: one between-subject SD of the Mobertz SA VAF, as H1's margin).
H2_MARGIN_PP = 4.0
#: H3 margin [percentage points of the step-task reduction] (default of config
#: ``hypotheses.h3_margin_pp``): the step cancellation is ineffective when it lowers the endpoint
#: variance by less than this.
H3_MARGIN_PP = 4.0
#: Margins of the sensitivity table (default of config ``hypotheses.margin_sensitivity_pp``).
SENSITIVITY_MARGINS_PP = (3.0, 4.0, 5.0)


def median_ci(x, confidence: float = 0.95) -> tuple[float, float]:
    """Distribution-free two-sided CI of the median: order statistics with exact binomial
    coverage >= ``confidence`` (``scipy.stats.quantile_test``); NaN when n is too small."""
    x = np.asarray(x, dtype=float)
    x = x[~np.isnan(x)]
    if x.size < 2:
        return np.nan, np.nan
    ci = _scipy_stats().quantile_test(x, q=float(np.median(x)), p=0.5).confidence_interval(
        confidence)
    low, high = float(ci.low), float(ci.high)
    return (low if np.isfinite(low) else np.nan), (high if np.isfinite(high) else np.nan)


def _wide(means: pd.DataFrame, value: str, keys: Sequence[tuple], columns: Sequence[str]
          ) -> tuple[list[str], np.ndarray]:
    """Participants x rows matrix of ``value`` (NaN where a participant lacks a row): the rows
    are ``keys``, tuples of the values of ``columns``."""
    wide = means.pivot_table(index="participant_id", columns=list(columns), values=value,
                             aggfunc="mean")
    pids = sorted(map(str, wide.index))
    out = np.full((len(pids), len(keys)), np.nan)
    for j, key in enumerate(keys):
        col = key if len(columns) > 1 else key[0]
        if col in wide.columns:
            out[:, j] = wide[col].reindex(pids).to_numpy(float)
    return pids, out


def _skew_note(x) -> str:
    x = np.asarray(x, float)
    x = x[~np.isnan(x)]
    if x.size < 3 or np.ptp(x) == 0:
        return ""
    return f"skewness {float(_scipy_stats().skew(x)):.2f}; the sign test needs no symmetry"


def _decided(hypothesis, keys, values, p_accept, p_reject, alpha, min_n, reject_first,
             describe) -> list[dict]:
    """Rows of one hypothesis decided by :func:`bdft.decisions.decide`, plus its row "both".
    ``describe(j, x)`` gives the fields of row j (values column x) besides the decision."""
    from bdft import decisions

    n = np.sum(~np.isnan(values), axis=0)
    qa, qr, outcomes, overall = decisions.decide(p_accept, p_reject, alpha, reject_first,
                                                 min_n=min_n, n=n)
    rows = []
    for j, (condition, model) in enumerate(keys):
        x = values[:, j]
        fields = describe(j, x[~np.isnan(x)])
        reason = f"n = {int(n[j])} < {min_n}: not tested" if n[j] < min_n else ""
        detail = "; ".join(s for s in (reason, *fields.pop("detail")) if s)
        tested = not reason
        rows.append(_row(
            hypothesis, condition, model, verdict=str(outcomes[j]), n=int(n[j]),
            p_value=float(p_accept[j]) if tested else np.nan,
            p_adjusted=float(qa[j]), p_reject=float(p_reject[j]) if tested else np.nan,
            p_reject_adjusted=float(qr[j]), assumptions=_skew_note(x), detail=detail,
            **fields))
    counts = {o: int(np.sum(outcomes == o)) for o in
              (decisions.ACCEPTED, decisions.REJECTED, decisions.INCONCLUSIVE)}
    rows.append(_row(
        hypothesis, "both", ", ".join(dict.fromkeys(m for _, m in keys)),
        "verdict over the rows", verdict=str(overall), test="combination of the rows",
        n=int(values.shape[0]),
        detail=f"{counts['accepted']} of {len(keys)} rows accepted, {counts['rejected']} "
               f"rejected, {counts['inconclusive']} inconclusive; all accepted -> accepted, "
               "some -> partially accepted, none accepted and some rejected -> rejected, else "
               "inconclusive (acceptance and rejection p Holm-adjusted over the rows)"))
    return rows


def h1_rows(means: pd.DataFrame, conditions: Sequence[str], expected_pct: float = 88.0,
            alpha: float = 0.05, margin_pp: float = H1_MARGIN_PP,
            min_n: int = MIN_N_TEST) -> list[dict]:
    """H1: the pursuit cancellation reaches the expected reduction (88 %, Part I III.G).

    Estimand per condition x model: the median over participants of their mean reduction
    (Eq. 6) [%]. Threshold theta = ``expected_pct - margin_pp``. Accepted if the sign test shows
    median > theta, rejected if it shows median < theta (Holm over the four rows each;
    :mod:`bdft.decisions`), else inconclusive. CI: the order-statistic 95 % CI of the median.
    """
    from bdft import decisions

    keys = [(c, m) for c in conditions for m in MODELS]
    _, x = _wide(means, "reduction_pct", keys, ["condition", "model"])
    threshold = expected_pct - margin_pp
    pa, pr = decisions.h1_row_p(x, threshold)

    def describe(j, v):
        low, high = median_ci(v, 1 - alpha)
        return dict(
            estimand="median over participants of mean reduction_pct [%]",
            estimate=float(np.median(v)) if v.size else np.nan, ci_low=low, ci_high=high,
            threshold=threshold, margin_pp=margin_pp, statistic=float(np.sum(v > threshold)),
            test=f"sign tests of the median vs {threshold:g} % (expected {expected_pct:g} % - "
                 f"margin {margin_pp:g} pp), Holm over the rows",
            alternative="greater (accept) / less (reject)",
            detail=[f"statistic = participants above {threshold:g} %",
                    f"rule: accepted if median > {threshold:g} % is shown, rejected if "
                    f"median < {threshold:g} % is shown, else inconclusive"])

    return _decided("H1", keys, x, pa, pr, alpha, min_n, False, describe)


def h2_rows(means: pd.DataFrame, conditions: Sequence[str], fit: dict, alpha: float = 0.05,
            margin_pp: float = H2_MARGIN_PP, min_n: int = MIN_N_TEST) -> list[dict]:
    """H2: individualised (SA) models cancel better than the one-size-fits-all (OSFA) model.

    Estimand per condition: the median over participants of SA - OSFA (their mean reductions,
    Eq. 6) [percentage points]. Accepted if the sign test shows the median > 0, else rejected if
    it shows the median < ``margin_pp`` (SA's gain smaller than the smallest worth individual
    models), else inconclusive; Holm over the conditions. The linear mixed model
    (:func:`mixed_model`) is reported in the row "both", not deciding.
    """
    from bdft import decisions

    keys = [(c, "SA - OSFA") for c in conditions]
    _, sa = _wide(means[means["model"] == "SA"], "reduction_pct", [(c,) for c in conditions],
                  ["condition"])
    _, osfa = _wide(means[means["model"] == "OSFA"], "reduction_pct",
                    [(c,) for c in conditions], ["condition"])
    pids_sa = sorted(set(means.loc[means["model"] == "SA", "participant_id"].astype(str)))
    pids_osfa = sorted(set(means.loc[means["model"] == "OSFA", "participant_id"].astype(str)))
    if pids_sa != pids_osfa:
        raise ValueError("H2: the SA and OSFA rows of cancellation/pursuit.tsv have different "
                         f"participants ({len(pids_sa)} vs {len(pids_osfa)})")
    d = sa - osfa
    pa, pr = decisions.h2_row_p(d, margin_pp)

    def describe(j, v):
        low, high = median_ci(v, 1 - alpha)
        worse = int(np.sum(v < 0))
        return dict(
            estimand="median over participants of SA - OSFA mean reduction_pct "
                     "[percentage points]",
            estimate=float(np.median(v)) if v.size else np.nan, ci_low=low, ci_high=high,
            threshold=0.0, margin_pp=margin_pp, statistic=float(np.sum(v > 0)),
            test=f"paired sign tests of SA - OSFA: > 0 (accept), < {margin_pp:g} pp (reject), "
                 "Holm over the conditions",
            alternative="greater (accept) / less (reject)",
            detail=[f"statistic = participants better under SA; {worse} worse "
                    f"(down to {float(np.min(v)) if v.size else np.nan:+.1f} pp); mean "
                    f"{float(np.mean(v)) if v.size else np.nan:+.2f} pp",
                    f"rule: accepted if median > 0 is shown, else rejected if median < "
                    f"{margin_pp:g} pp is shown, else inconclusive"])

    rows = _decided("H2", keys, d, pa, pr, alpha, min_n, False, describe)
    contrast = fit["contrasts"].get("both")
    est, _, low, high, _, p = contrast if contrast else (np.nan,) * 6
    both = rows[-1]
    both["model"] = "SA - OSFA"
    both["assumptions"] = f"mixed model converged: {fit['converged']}" + (
        f"; {fit['reason']}" if fit["reason"] else "")
    both["detail"] += (f"; mixed model reduction ~ model * condition + (1 | participant) (REML, "
                       f"reported, not deciding): SA - OSFA {_fmt(est)} pp [{_fmt(low)}, "
                       f"{_fmt(high)}], p = {_fmt(p)}; variance between participants "
                       f"{_fmt(fit['between_var'])} %^2, within {_fmt(fit['within_var'])} %^2")
    return rows


def step_reductions(steps_means: pd.DataFrame, conditions: Sequence[str]
                    ) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Per-participant step reductions [%] (:func:`bdft.decisions.step_reduction_pct` of their
    mean endpoint SD with SA / OSFA vs off) and SD ratios, participants x (condition, model)."""
    from bdft import decisions

    keys = [(c, m) for c in conditions for m in MODELS]
    pids, on = _wide(steps_means, "sd_mm", keys, ["condition", "cancellation"])
    _, off = _wide(steps_means, "sd_mm", [(c, "off") for c, _ in keys],
                   ["condition", "cancellation"])
    return pids, decisions.step_reduction_pct(on, off), on / off


def h3_rows(steps_means: pd.DataFrame, means: pd.DataFrame, conditions: Sequence[str],
            alpha: float = 0.05, margin_pp: float = H3_MARGIN_PP, hypothesis: str = "H3",
            sd_definition: str = "", min_n: int = MIN_N_TEST) -> list[dict]:
    """H3: model cancellation is ineffective on the step task, compared with the pursuit task.

    Per condition x model, on per-participant values (``steps_means``: :func:`step_means`,
    ``means``: :func:`pursuit_means`): the step reduction, Eq. 6's analogue on the endpoint
    variance (:func:`bdft.decisions.step_reduction_pct`), and the paired contrast pursuit
    reduction - step reduction [pp]. Pre-specified question: the step reduction is below the
    margin (non-superiority: ineffective) and the pursuit reduction exceeds it (contrast > 0).
    Accepted if both are shown; rejected if the step cancellation is shown effective (median
    step reduction > margin) or the contrast < 0; else inconclusive
    (:func:`bdft.decisions.h3_row_p`, Holm over the rows).
    """
    from bdft import decisions

    keys = [(c, m) for c in conditions for m in MODELS]
    pids, step, ratio = step_reductions(steps_means, conditions)
    _, pursuit = _wide(means, "reduction_pct", keys, ["condition", "model"])
    pursuit_pids = sorted(set(means["participant_id"].astype(str)))
    pursuit = pd.DataFrame(pursuit, index=pursuit_pids).reindex(pids).to_numpy(float)
    contrast = pursuit - step
    pa, pr = decisions.h3_row_p(step, contrast, margin_pp)
    label = f", endpoint SD {sd_definition}" if sd_definition else ""

    def describe(j, v):
        low, high = median_ci(v, 1 - alpha)
        c = contrast[:, j][~np.isnan(contrast[:, j])]
        r = ratio[:, j][~np.isnan(ratio[:, j])]
        c_low, c_high = median_ci(c, 1 - alpha)
        p_ineffective = decisions.sign_test_p(step[:, [j]], margin_pp, "less")[0]
        p_contrast = decisions.sign_test_p(contrast[:, [j]], 0.0, "greater")[0]
        return dict(
            estimand="median over participants of the step reduction 100 (1 - (SD_model / "
                     f"SD_off)^2) [%]{label}",
            estimate=float(np.median(v)) if v.size else np.nan, ci_low=low, ci_high=high,
            threshold=margin_pp, margin_pp=margin_pp, statistic=float(np.sum(v < margin_pp)),
            test=f"sign tests: step reduction < {margin_pp:g} % (non-superiority) and pursuit - "
                 "step > 0 (paired contrast), both to accept; Holm over the rows",
            alternative="less (step) and greater (contrast)",
            detail=[f"statistic = participants with a step reduction below {margin_pp:g} %",
                    f"median SD_model / SD_off {float(np.median(r)) if r.size else np.nan:.3g}",
                    f"step ineffective p = {_fmt(float(p_ineffective))}",
                    f"contrast pursuit - step: median "
                    f"{float(np.median(c)) if c.size else np.nan:.1f} pp [{_fmt(c_low)}, "
                    f"{_fmt(c_high)}], p (> 0) = {_fmt(float(p_contrast))}",
                    f"rule: accepted if step reduction < {margin_pp:g} % and contrast > 0 are "
                    f"both shown; rejected if step reduction > {margin_pp:g} % or contrast < 0 "
                    "is shown; else inconclusive"])

    rows = _decided(hypothesis, keys, step, pa, pr, alpha, min_n, True, describe)
    if sd_definition:
        rows[-1]["estimand"] += f" (endpoint SD {sd_definition})"
    return rows


def _previous(rows: list[dict], previous: list[dict]) -> list[dict]:
    """``verdict_previous_rule``: the verdict of the round-one rule (issue 21) on the same data."""
    old = {(r["hypothesis"], r["condition"], r["model"]): r["verdict"] for r in previous}
    for r in rows:
        r["verdict_previous_rule"] = old.get((r["hypothesis"], r["condition"], r["model"]),
                                             r["verdict"])
        r["verdict_changed"] = r["verdict"] != r["verdict_previous_rule"]
    return rows


def hypotheses_table(rows: list[dict]) -> pd.DataFrame:
    """Rows as the ``stats/hypotheses.tsv`` table, sorted by hypothesis, condition, model."""
    table = pd.DataFrame(rows, columns=HYPOTHESIS_COLUMNS)
    table["n"] = table["n"].astype("Int64")
    return table.sort_values(["hypothesis", "condition", "model"]).reset_index(drop=True)


def evaluate_hypotheses(pursuit: pd.DataFrame | None, steps: pd.DataFrame | None,
                        conditions: Sequence[str], expected_pct: float = 88.0, alpha: float = 0.05,
                        n_bootstrap: int = 5000, seed: int = 1, margin_pp: float = H1_MARGIN_PP,
                        h2b_margin_pp: float = H2B_MARGIN_PP,
                        min_n: int = MIN_N_TEST, h2_margin_pp: float = H2_MARGIN_PP,
                        h3_margin_pp: float = H3_MARGIN_PP,
                        ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """H1-H3 from the pursuit and step tables (spec section 4); returns (hypotheses, mixed model).

    The three-outcome rules of :func:`h1_rows`, :func:`h2_rows`, :func:`h3_rows`
    (:mod:`bdft.decisions`, docs/statistics.md). The thresholds and margins are the config's
    ``hypotheses`` section (the thesis' values by default): ``expected_pct`` H1's expected
    reduction (``h1_expected_reduction_pct``), ``margin_pp`` H1's delta (``h1_margin_pp``),
    ``h2_margin_pp`` and ``h3_margin_pp`` the margins of H2 and H3, ``h2b_margin_pp`` H2b's
    non-inferiority margin and ``min_n`` the fewest participants of a test
    (``min_participants``: with fewer, "not tested"). ``verdict_previous_rule`` is the
    round-one rule's verdict (:func:`h1_rows_round_one` ...; ``n_bootstrap``, ``seed`` their
    bootstrap). H3 is decided on the configured endpoint SD (``sd_mm``); when ``steps`` carries
    both definitions (``sd_pooled_mm``, ``sd_within_mm``), the rows "H3 (SD pooled)" and "H3
    (SD within-window)" repeat the test on each. Without evaluation data (``pursuit`` or
    ``steps`` None) every row is "not tested".
    """
    if pursuit is None or steps is None:
        reason = "no evaluation session in this cohort"
        empty = {"terms": pd.DataFrame(), "contrasts": {}, "between_var": np.nan,
                 "within_var": np.nan, "converged": False, "n_obs": 0, "n_groups": 0,
                 "reason": reason}
        rows = not_tested_rows(conditions, reason) + h2b_not_tested_rows(conditions, reason)
        return hypotheses_table(rows), mixed_model_table(empty)
    means = pursuit_means(pursuit)
    fit = mixed_model(means, conditions, min_n)
    rows = _previous(h1_rows(means, conditions, expected_pct, alpha, margin_pp, min_n),
                     h1_rows_round_one(means, conditions, expected_pct, alpha, n_bootstrap,
                                       seed, margin_pp, min_n))
    rows += _previous(h2_rows(means, conditions, fit, alpha, h2_margin_pp, min_n),
                      h2_rows_round_one(means, conditions, fit, alpha, n_bootstrap, seed, min_n))
    variants = [("sd_mm", "H3", "")] + [
        (column, f"H3 (SD {label})", label)
        for column, label in (("sd_pooled_mm", "pooled"), ("sd_within_mm", "within-window"))
        if column in steps]
    for column, hypothesis, label in variants:
        sd = step_means(steps, column)
        rows += _previous(
            h3_rows(sd, means, conditions, alpha, h3_margin_pp, hypothesis, label, min_n),
            h3_rows_round_one(sd, means, conditions, alpha, n_bootstrap, seed,
                              hypothesis=hypothesis, sd_definition=label, min_n=min_n))
    if (pursuit["model"] == "PP").any():
        pp_means = pursuit_means(pursuit, ("SA", "PP"))
        rows += _previous(h2b_rows(pp_means, conditions, alpha, h2b_margin_pp, min_n),
                          h2b_rows_round_one(pp_means, conditions, alpha, h2b_margin_pp,
                                             n_bootstrap, seed, min_n))
    else:
        rows += h2b_not_tested_rows(conditions, "no PP model in cancellation/pursuit.tsv")
    return hypotheses_table(rows), mixed_model_table(fit)


def margin_sensitivity(pursuit: pd.DataFrame | None, steps: pd.DataFrame | None,
                       conditions: Sequence[str], margins_pp: Sequence[float],
                       expected_pct: float = 88.0, alpha: float = 0.05,
                       min_n: int = MIN_N_TEST) -> pd.DataFrame:
    """``stats/margin_sensitivity.tsv``: the verdict of every row of H1, H2 and H3 with each
    margin of ``margins_pp`` (H1's delta, H2's and H3's margin alike). Columns hypothesis,
    condition, model, margin_pp, verdict; "not tested" without evaluation data."""
    columns = ["hypothesis", "condition", "model", "margin_pp", "verdict"]
    out = []
    for delta in margins_pp:
        if pursuit is None or steps is None:
            rows = not_tested_rows(conditions, "no evaluation session in this cohort")
        else:
            means = pursuit_means(pursuit)
            fit = {"contrasts": {}, "converged": False, "reason": "",
                   "between_var": np.nan, "within_var": np.nan}
            rows = (h1_rows(means, conditions, expected_pct, alpha, delta, min_n)
                    + h2_rows(means, conditions, fit, alpha, delta, min_n)
                    + h3_rows(step_means(steps), means, conditions, alpha, delta, min_n=min_n))
        out += [{"hypothesis": r["hypothesis"], "condition": r["condition"],
                 "model": r["model"], "margin_pp": float(delta), "verdict": r["verdict"]}
                for r in rows]
    table = pd.DataFrame(out, columns=columns)
    return table.sort_values(["hypothesis", "condition", "model", "margin_pp"]).reset_index(
        drop=True)


def decision_characteristics(pursuit: pd.DataFrame | None, steps: pd.DataFrame | None,
                             conditions: Sequence[str], n_cohorts: int, seed: int,
                             expected_pct: float = 88.0, alpha: float = 0.05,
                             margin_pp: float = H1_MARGIN_PP,
                             h2_margin_pp: float = H2_MARGIN_PP,
                             h3_margin_pp: float = H3_MARGIN_PP,
                             min_n: int = MIN_N_TEST) -> pd.DataFrame:
    """``stats/decision_rules.tsv``: the operating characteristics of the H1-H3 rules at the
    cohort's N (:mod:`bdft.decisions`). Per hypothesis, ``n_cohorts`` cohorts resampled from the
    cohort's own per-participant values (participants with every row), under the null (each
    row's effect at its margin: H1 median at expected - delta, H2 median gain 0, H3 median
    step reduction at its margin) and the alternative (the observed values), each decided by
    the rule the cohort is decided by; the share of each outcome. Seeded by ``seed``."""
    from bdft import decisions

    hypotheses = ("H1", "H2", "H3")
    if pursuit is None or steps is None:
        return decisions.not_tested_characteristics(hypotheses)
    means = pursuit_means(pursuit)
    keys = [(c, m) for c in conditions for m in MODELS]
    pids, x = _wide(means, "reduction_pct", keys, ["condition", "model"])
    d = np.stack([x[:, keys.index((c, "SA"))] - x[:, keys.index((c, "OSFA"))]
                  for c in conditions], axis=1)
    step_pids, step, _ = step_reductions(step_means(steps), conditions)
    pursuit_x = pd.DataFrame(x, index=pids).reindex(step_pids).to_numpy(float)
    specs = {
        "H1": (x, lambda: decisions.h1_scenarios(x, expected_pct - margin_pp, alpha, n_cohorts)),
        "H2": (d, lambda: decisions.h2_scenarios(d, h2_margin_pp, alpha, n_cohorts)),
        "H3": (np.concatenate([step, pursuit_x], axis=1),
               lambda: decisions.h3_scenarios(step, pursuit_x, h3_margin_pp, alpha, n_cohorts)),
    }
    frames = []
    for i, (hypothesis, (values, scenarios)) in enumerate(specs.items()):
        if decisions.complete_rows(values).shape[0] < min_n:
            frames.append(decisions.not_tested_characteristics([hypothesis]))
            continue
        frames.append(decisions.operating_characteristics(hypothesis, scenarios(), n_cohorts,
                                                          seed + i))
    return pd.concat(frames, ignore_index=True)


# --------------------------------------------------------------------------- between-subject


SESSION_CHANGE_COLUMNS = ["participant_id", "condition", "bdft_identification_pct",
                          "bdft_evaluation_pct", "bdft_change_pct", "days_between"]


def between_subject_analysis(
    people: pd.DataFrame, sessions: pd.DataFrame, sa_models: pd.DataFrame, fits: pd.DataFrame,
    pursuit: pd.DataFrame | None, conditions: Sequence[str], identification: str,
    evaluation: str, alpha: float = 0.05, n_bootstrap: int = 0, seed: int = 1,
) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """Table 4 and Appendix C from the cohort's tables; returns (between, correlations, change).

    ``people``: :func:`read_participants`; ``sessions``: :func:`read_sessions`; ``sa_models``:
    ``identification/models.tsv``; ``fits``: the per-run identification fits (with
    ``bdft_ratio_pct``); ``pursuit``: ``cancellation/pursuit.tsv`` or None without an evaluation
    session. The BDFT share of a session is the mean over the participant's runs of that session.
    """
    ident = session_bdft(fits, identification)
    ev = session_bdft(pursuit, evaluation) if pursuit is not None else None
    days = days_between_sessions(sessions, identification, evaluation) if ev is not None else None
    between = between_subject_table(people, sa_models, ident, ev, days, conditions)
    correlations = correlation_table(between, conditions, identification, evaluation, alpha,
                                     n_bootstrap, seed)
    change = between[SESSION_CHANGE_COLUMNS].copy()
    return between, correlations, change
