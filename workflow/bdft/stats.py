"""Statistics of Part I: between-subject variability (Table 4, Appendix C) and hypotheses H1-H3.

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
from scipy import stats
from statsmodels.stats.multitest import multipletests

from bdft import io

#: Parameters of Table 4 (Eq. 4; every models table carries them, also for Eq. 5.3).
PARAMETERS = ("G", "omega", "zeta", "tau")
#: Anthropometric measures of Table 4 and Appendix C.
ANTHROPOMETRICS = ("height_cm", "weight_kg", "bmi")
#: Models compared in H1-H3 (an adaptive canceller, if present, is not part of H1-H3).
MODELS = ("SA", "OSFA")
#: Pearson r with a Fisher-z CI needs n > 3 (standard error 1/sqrt(n - 3)).
MIN_N_CORRELATION = 4
#: Fewest participants for a test, a bootstrap CI or the mixed model.
MIN_N_TEST = 3
#: H3: the pursuit cancellation counts as "large" when its median reduction (Eq. 6) is at
#: least this [%], i.e. at least half of the disturbance-frequency variance is removed.
PURSUIT_LARGE_REDUCTION_PCT = 50.0

HYPOTHESIS_COLUMNS = [
    "hypothesis", "condition", "model", "estimand", "estimate", "ci_low", "ci_high",
    "p_value", "verdict", "test", "alternative", "statistic", "n", "shapiro_p",
    "assumptions", "detail",
]
CORRELATION_COLUMNS = [
    "analysis", "session", "condition", "x", "y", "n", "r", "p_value", "ci_low", "ci_high",
    "p_holm", "significant_holm", "reason",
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
        res = stats.pearsonr(x, y)
        ci = res.confidence_interval(confidence_level=confidence)
        out.update(r=float(res.statistic), p_value=float(res.pvalue), ci_low=float(ci.low),
                   ci_high=float(ci.high))
    return out


def holm(p_values, alpha: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Holm step-down adjusted p-values and rejections; NaN p-values stay NaN and are not counted."""
    p = np.asarray(p_values, dtype=float)
    adjusted = np.full(p.shape, np.nan)
    reject = np.zeros(p.shape, dtype=bool)
    ok = ~np.isnan(p)
    if ok.any():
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
) -> pd.DataFrame:
    """Table 4 and the correlations behind Appendix C, one row per (analysis, condition, x, y).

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
    for analysis, session, (x, y) in specs:
        for condition in conditions:
            data = between[between["condition"] == condition]
            rows.append({"analysis": analysis, "session": session, "condition": condition,
                         "x": x, "y": y, **pearson(data[x], data[y])})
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
                 seed: int = 1, confidence: float = 0.95) -> tuple[float, float, str]:
    """Percentile bootstrap CI of ``statistic`` of one sample (scipy.stats.bootstrap, seeded).

    The percentile method is used because BCa's jackknife acceleration is unreliable for the
    median of small samples. Returns (low, high, reason).
    """
    x = np.asarray(sample, dtype=float)
    x = x[~np.isnan(x)]
    if x.size < MIN_N_TEST:
        return np.nan, np.nan, f"n = {x.size} < {MIN_N_TEST}: no bootstrap CI"
    if np.ptp(x) == 0:
        value = float(statistic(x))
        return value, value, "all values equal"
    res = stats.bootstrap((x,), statistic, n_resamples=n_resamples, confidence_level=confidence,
                          method="percentile", rng=np.random.default_rng(seed))
    return float(res.confidence_interval.low), float(res.confidence_interval.high), ""


def signed_rank(differences, alternative: str) -> dict:
    """Wilcoxon signed-rank test of ``differences`` against 0 (scipy.stats.wilcoxon).

    Zero differences are dropped (zero_method "wilcox"). Also checks the assumptions: the
    Shapiro-Wilk p of the differences (normality, to say whether a t-test would also have been
    fine), the sample skewness (the signed-rank test assumes a distribution symmetric about
    its median) and, as a symmetry-free check, the sign test's p (``sign_test_p``).
    """
    d = np.asarray(differences, dtype=float)
    d = d[~np.isnan(d)]
    out = {"statistic": np.nan, "p_value": np.nan, "n": int(d.size), "shapiro_p": np.nan,
           "sign_test_p": np.nan, "assumptions": "", "reason": ""}
    if d.size < MIN_N_TEST:
        out["reason"] = f"n = {d.size} < {MIN_N_TEST}: not tested"
        return out
    if np.all(d == 0):
        out["reason"] = "all differences are zero"
        return out
    res = stats.wilcoxon(d, alternative=alternative)
    out["statistic"], out["p_value"] = float(res.statistic), float(res.pvalue)
    notes = []
    if np.ptp(d) > 0:
        out["shapiro_p"] = float(stats.shapiro(d).pvalue)
        skew = float(stats.skew(d))
        symmetric = "roughly symmetric" if abs(skew) < 1 else "skewed: signed-rank p approximate"
        notes.append(f"skewness of differences {skew:.2f} ({symmetric})")
    notes.append(f"Shapiro-Wilk p = {out['shapiro_p']:.3g}")
    # the sign test (scipy.stats.binomtest) needs no symmetry: a check of the signed-rank p
    nonzero = d[d != 0]
    out["sign_test_p"] = float(stats.binomtest(int((nonzero > 0).sum()), nonzero.size, 0.5,
                                               alternative=alternative).pvalue)
    notes.append(f"sign test p = {out['sign_test_p']:.3g}")
    out["assumptions"] = "; ".join(notes)
    return out


def _row(hypothesis, condition, model, estimand, **values) -> dict:
    row = dict.fromkeys(HYPOTHESIS_COLUMNS, np.nan)
    row.update(hypothesis=hypothesis, condition=condition, model=model, estimand=estimand,
               verdict=NOT_TESTED, test="", alternative="", assumptions="", detail="")
    row.update(values)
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


def pursuit_means(pursuit: pd.DataFrame) -> pd.DataFrame:
    """Per-participant mean reduction [%] (Eq. 6) over the evaluation runs, per condition and model."""
    table = pursuit[pursuit["model"].isin(MODELS)]
    return participant_means(table, "reduction_pct", ["condition", "model", "participant_id"])


def h1_rows(means: pd.DataFrame, conditions: Sequence[str], expected_pct: float = 88.0,
            alpha: float = 0.05, n_bootstrap: int = 5000, seed: int = 1) -> list[dict]:
    """H1: the pursuit-task cancellation reaches the expected reduction (88 %, Part I III.G).

    Per condition and model: the median of the per-participant mean reductions with a percentile
    bootstrap CI, and a one-sided one-sample Wilcoxon signed-rank test of reduction - expected
    (alternative: median below the expectation).

    Decision rule per row: **accepted** if the median reaches the expectation or is not
    significantly below it (one-sided p >= alpha); **rejected** if it is significantly below
    (p < alpha and median < expected). The row "both" combines the rows with
    :func:`combine_verdicts` (all accepted -> accepted; some -> partially accepted).
    """
    rows = []
    for condition in conditions:
        for model in MODELS:
            x = means.loc[(means["condition"] == condition) & (means["model"] == model),
                          "reduction_pct"].to_numpy(float)
            median = float(np.median(x)) if x.size else np.nan
            low, high, ci_reason = bootstrap_ci(x, np.median, n_bootstrap, seed)
            test = signed_rank(x - expected_pct, "less")
            if test["reason"]:
                verdict = NOT_TESTED
                rule = test["reason"]
            elif median >= expected_pct or test["p_value"] >= alpha:
                verdict = "accepted"
                rule = (f"median {median:.1f} % {'>=' if median >= expected_pct else '<'} "
                        f"{expected_pct:g} %, one-sided p = {_fmt(test['p_value'])}"
                        f"{'' if median >= expected_pct else f' >= {alpha:g} (not significantly below)'}")
            else:
                verdict = "rejected"
                rule = (f"median {median:.1f} % significantly below {expected_pct:g} % "
                        f"(one-sided p = {_fmt(test['p_value'])} < {alpha:g})")
            rows.append(_row(
                "H1", condition, model, "median over participants of mean reduction_pct [%]",
                estimate=median, ci_low=low, ci_high=high, p_value=test["p_value"],
                verdict=verdict, test=f"one-sample Wilcoxon signed-rank vs {expected_pct:g} %",
                alternative="less", statistic=test["statistic"], n=int(x.size),
                shapiro_p=test["shapiro_p"], assumptions=test["assumptions"],
                detail="; ".join(s for s in (
                    rule, ci_reason, _sign_test_note(test, alpha),
                    "rule: accepted if median >= expected or not significantly below "
                    "(one-sided Wilcoxon p >= alpha); per-participant means across runs") if s),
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


def mixed_model(means: pd.DataFrame, conditions: Sequence[str]) -> dict:
    """Linear mixed model reduction_pct ~ model * condition + (1 | participant) (statsmodels, REML).

    Reference levels: model OSFA, the first condition. Returns the fitted terms, the SA - OSFA
    contrasts per condition and averaged over conditions (Wald, from ``result.t_test``), and the
    variance components: between-participant (random-intercept) variance and within-participant
    (residual) variance [%^2], with the intraclass correlation between / (between + within).
    Keys: terms (DataFrame), contrasts (dict condition -> (estimate, se, low, high, z, p)),
    between_var, within_var, converged, n_obs, n_groups, reason.
    """
    import statsmodels.formula.api as smf

    data = means[means["model"].isin(MODELS) & means["condition"].isin(conditions)].copy()
    n_groups = int(data["participant_id"].nunique())
    out = {"terms": pd.DataFrame(), "contrasts": {}, "between_var": np.nan,
           "within_var": np.nan, "converged": False, "n_obs": int(len(data)),
           "n_groups": n_groups, "reason": ""}
    if n_groups < MIN_N_TEST:
        out["reason"] = f"{n_groups} participants < {MIN_N_TEST}: mixed model not fitted"
        return out
    levels = [c for c in conditions if c in set(data["condition"])]
    data["model"] = pd.Categorical(data["model"], categories=["OSFA", "SA"])
    data["condition"] = pd.Categorical(data["condition"], categories=levels)
    formula = "reduction_pct ~ C(model) * C(condition)" if len(levels) > 1 else \
        "reduction_pct ~ C(model)"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            result = smf.mixedlm(formula, data, groups=data["participant_id"]).fit(reml=True)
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


def h2_rows(means: pd.DataFrame, conditions: Sequence[str], fit: dict, alpha: float = 0.05,
            n_bootstrap: int = 5000, seed: int = 1) -> list[dict]:
    """H2: individualised (SA) models cancel better than the one-size-fits-all (OSFA) model.

    Per condition: paired one-sided Wilcoxon signed-rank test of SA - OSFA (per-participant mean
    reductions; alternative: SA greater), the median difference [percentage points] with a
    percentile bootstrap CI, and the participants for whom SA is worse. Row "both": the SA - OSFA
    contrast of the mixed model (:func:`mixed_model`) averaged over conditions.

    Decision rule (explicit):
    - **accepted**: SA significantly better (one-sided p < alpha) in every condition and no
      participant's mean SA reduction below their OSFA reduction;
    - **partially accepted**: SA significantly better in every condition but some participants
      worse under SA (the thesis' reading), or significantly better in some conditions only, or
      in none but better overall (mixed-model contrast > 0 with p < alpha);
    - **rejected** otherwise.
    Per-condition rows: accepted if significant, rejected if not.
    """
    rows, worse_all, significant = [], [], []
    for condition in conditions:
        pairs = paired(means[means["condition"] == condition], "reduction_pct", "model",
                       "SA", "OSFA")
        d = (pairs["SA"] - pairs["OSFA"]).to_numpy(float)
        test = signed_rank(d, "greater")
        low, high, ci_reason = bootstrap_ci(d, np.median, n_bootstrap, seed)
        worse_pairs = [(pid, diff) for pid, diff in zip(pairs["participant_id"], d, strict=True)
                       if diff < 0]
        worse = [f"{pid} ({diff:+.1f} pp)" for pid, diff in worse_pairs]
        worse_all += [f"{pid} ({condition}, {diff:+.1f} pp)" for pid, diff in worse_pairs]
        if test["reason"]:
            verdict = NOT_TESTED
        else:
            verdict = "accepted" if test["p_value"] < alpha else "rejected"
            significant.append(verdict == "accepted")
        rows.append(_row(
            "H2", condition, "SA - OSFA",
            "median over participants of SA - OSFA mean reduction_pct [percentage points]",
            estimate=float(np.median(d)) if d.size else np.nan, ci_low=low, ci_high=high,
            p_value=test["p_value"], verdict=verdict,
            test="paired Wilcoxon signed-rank (SA vs OSFA)", alternative="greater",
            statistic=test["statistic"], n=int(d.size), shapiro_p=test["shapiro_p"],
            assumptions=test["assumptions"],
            detail="; ".join(s for s in (
                test["reason"], ci_reason, _sign_test_note(test, alpha),
                f"participants worse under SA: {', '.join(worse) if worse else 'none'}",
                "per-participant means across runs") if s),
        ))
    contrast = fit["contrasts"].get("both")
    overall_better = contrast is not None and contrast[0] > 0 and contrast[5] < alpha
    if any(r["verdict"] == NOT_TESTED for r in rows):
        overall, why = NOT_TESTED, "a condition could not be tested"
    elif significant and all(significant) and not worse_all:
        overall, why = "accepted", "SA significantly better in every condition, no participant worse"
    elif significant and all(significant):
        overall, why = "partially accepted", (
            "SA significantly better in every condition, but worse for "
            + ", ".join(worse_all))
    elif any(significant):
        overall, why = "partially accepted", "SA significantly better in some conditions only"
    elif overall_better:
        overall, why = "partially accepted", "SA better overall (mixed model) but in no single condition"
    else:
        overall, why = "rejected", "SA not significantly better in any condition nor overall"
    est, se, low, high, z, p = contrast if contrast else (np.nan,) * 6
    between, within = fit["between_var"], fit["within_var"]
    rows.append(_row(
        "H2", "both", "SA - OSFA",
        "mixed-model SA - OSFA difference averaged over conditions [percentage points]",
        estimate=est, ci_low=low, ci_high=high, p_value=p, verdict=overall,
        test="linear mixed model reduction_pct ~ model * condition + (1 | participant), REML, "
             "Wald test of the contrast", alternative="two-sided", statistic=z,
        n=fit["n_groups"],
        assumptions=f"converged: {fit['converged']}" + (f"; {fit['reason']}" if fit["reason"] else ""),
        detail=f"{why}; variance between participants {_fmt(between)} %^2, within {_fmt(within)} %^2; "
               "rule: accepted if SA significantly better (one-sided paired Wilcoxon p < alpha) in "
               "every condition and no participant worse; partially accepted if significant in "
               "every condition but some participants worse, in some conditions only, or only "
               "overall (mixed model); rejected otherwise",
    ))
    return rows


# --------------------------------------------------------------------------- H3


def step_means(step: pd.DataFrame) -> pd.DataFrame:
    """Per-participant mean endpoint SD [mm] over runs and endpoints, per condition and level."""
    return participant_means(step, "sd_mm", ["condition", "cancellation", "participant_id"])


def h3_rows(steps: pd.DataFrame, pursuit: pd.DataFrame, conditions: Sequence[str],
            alpha: float = 0.05, n_bootstrap: int = 5000, seed: int = 1,
            large_pct: float = PURSUIT_LARGE_REDUCTION_PCT) -> list[dict]:
    """H3: model cancellation is ineffective on the step task compared with the pursuit task.

    Per condition and model: per-participant ratio SD_model / SD_off of the endpoint SD (cancelled
    vs cancellation off, both under motion), its median with a percentile bootstrap CI, and a
    paired two-sided Wilcoxon signed-rank test of SD_model - SD_off. ``pursuit`` are the
    per-participant pursuit means (:func:`pursuit_means`).

    Decision rule per row: **accepted** if the ratio's CI lies at or above 1 (cancellation does
    not reduce the endpoint SD) while the pursuit median reduction of the same condition and
    model is large (>= ``large_pct``); **partially accepted** if the CI contains 1 (no
    significant change either way) and the pursuit reduction is large; **rejected** if the CI
    lies below 1 (cancellation reduces the SD) or the pursuit cancellation is not large either.
    Row "both": :func:`combine_verdicts`.
    """
    rows = []
    for condition in conditions:
        cond = steps[steps["condition"] == condition]
        nomotion = paired(cond, "sd_mm", "cancellation", "off", "nomotion")
        for model in MODELS:
            pairs = paired(cond, "sd_mm", "cancellation", model, "off")
            ratio = (pairs[model] / pairs["off"]).to_numpy(float)
            test = signed_rank((pairs[model] - pairs["off"]).to_numpy(float), "two-sided")
            low, high, ci_reason = bootstrap_ci(ratio, np.median, n_bootstrap, seed)
            pursuit_x = pursuit.loc[(pursuit["condition"] == condition)
                                    & (pursuit["model"] == model), "reduction_pct"]
            pursuit_median = float(np.median(pursuit_x)) if len(pursuit_x) else np.nan
            large = pursuit_median >= large_pct
            if test["reason"] or np.isnan(low):
                verdict = NOT_TESTED
            elif low >= 1 and large:
                verdict = "accepted"
            elif high >= 1 and large:
                verdict = "partially accepted"
            else:
                verdict = "rejected"
            excess = (f"median SD off / no motion {np.median(nomotion['off'] / nomotion['nomotion']):.3g}"
                      if len(nomotion) else "")
            rows.append(_row(
                "H3", condition, model,
                "median over participants of SD_model / SD_off (endpoint SD ratio) [-]",
                estimate=float(np.median(ratio)) if ratio.size else np.nan, ci_low=low,
                ci_high=high, p_value=test["p_value"], verdict=verdict,
                test=f"paired Wilcoxon signed-rank (SD {model} vs SD off)",
                alternative="two-sided", statistic=test["statistic"], n=int(ratio.size),
                shapiro_p=test["shapiro_p"], assumptions=test["assumptions"],
                detail="; ".join(s for s in (
                    test["reason"], ci_reason, _sign_test_note(test, alpha),
                    f"pursuit median reduction {pursuit_median:.1f} % "
                    f"({'large' if large else 'not large'}: threshold {large_pct:g} %)",
                    excess,
                    "rule: accepted if ratio CI >= 1 and pursuit reduction large; partially if CI "
                    "contains 1; rejected if CI < 1; per-participant means over runs and endpoints",
                ) if s),
            ))
    rows.append(_combined_row("H3", rows, n=int(steps["participant_id"].nunique())))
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


def hypotheses_table(rows: list[dict]) -> pd.DataFrame:
    """Rows as the ``stats/hypotheses.tsv`` table, sorted by hypothesis, condition, model."""
    table = pd.DataFrame(rows, columns=HYPOTHESIS_COLUMNS)
    table["n"] = table["n"].astype("Int64")
    return table.sort_values(["hypothesis", "condition", "model"]).reset_index(drop=True)


def evaluate_hypotheses(pursuit: pd.DataFrame | None, steps: pd.DataFrame | None,
                    conditions: Sequence[str], expected_pct: float = 88.0, alpha: float = 0.05,
                    n_bootstrap: int = 5000, seed: int = 1) -> tuple[pd.DataFrame, pd.DataFrame]:
    """H1-H3 from the pursuit and step tables (spec section 4); returns (hypotheses, mixed model).

    Without evaluation data (``pursuit`` or ``steps`` None) every row is "not tested".
    """
    if pursuit is None or steps is None:
        reason = "no evaluation session in this cohort"
        empty = {"terms": pd.DataFrame(), "contrasts": {}, "between_var": np.nan,
                 "within_var": np.nan, "converged": False, "n_obs": 0, "n_groups": 0,
                 "reason": reason}
        return hypotheses_table(not_tested_rows(conditions, reason)), mixed_model_table(empty)
    means = pursuit_means(pursuit)
    fit = mixed_model(means, conditions)
    rows = h1_rows(means, conditions, expected_pct, alpha, n_bootstrap, seed)
    rows += h2_rows(means, conditions, fit, alpha, n_bootstrap, seed)
    rows += h3_rows(step_means(steps), means, conditions, alpha, n_bootstrap, seed)
    return hypotheses_table(rows), mixed_model_table(fit)


# --------------------------------------------------------------------------- between-subject


SESSION_CHANGE_COLUMNS = ["participant_id", "condition", "bdft_identification_pct",
                          "bdft_evaluation_pct", "bdft_change_pct", "days_between"]


def between_subject_analysis(
    people: pd.DataFrame, sessions: pd.DataFrame, sa_models: pd.DataFrame, fits: pd.DataFrame,
    pursuit: pd.DataFrame | None, conditions: Sequence[str], identification: str,
    evaluation: str, alpha: float = 0.05,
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
    correlations = correlation_table(between, conditions, identification, evaluation, alpha)
    change = between[SESSION_CHANGE_COLUMNS].copy()
    return between, correlations, change
