"""The scorecard's scientific verdicts: does this cohort reproduce each headline claim of the
thesis? Only for a replication of the thesis' design (:mod:`.replication`); any other cohort's
headline is its own results and H1-H3 decisions (:func:`study_rows`), judged against nothing.

:func:`scorecard_rows` judges the claims from the cohort's result tables and the thesis' values
(``resources/paper/``) by the rule :func:`scorecard_rule` states (pure). Rule ``scorecard``
(``workflow/scripts/scorecard.py``) writes them to ``results/<cohort>/report/scorecard.tsv``
(:func:`scorecard_table`, columns :data:`SCORECARD_COLUMNS`), one row per claim with the reason
of its verdict; rule ``html_report`` reads that file back (:func:`read_scorecard`) and only
renders it: the page's scorecard and the sections' verdicts that cite it.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Sequence

import numpy as np
import pandas as pd

from .context import ReportContext
from .format import NOT_TRANSCRIBED, SKIPPED_NO_EVALUATION, _fmt, _missing, _per, fmt_paper
from .paper import first_row, paper_long, paper_value, thesis_verdicts
from .summaries import gain_optimum, pursuit_medians, step_medians, table4_r, vaf_medians

#: Relative tolerances of :func:`judge`: "yes" within the first, "partly" within the second.
TOLERANCE = (0.10, 0.25)
#: |r - r_thesis| for "yes" and (same sign) "partly" (:func:`judge_r`).
R_TOLERANCE = (0.15, 0.30)
#: "not tested": a hypothesis this cohort could not test (no evaluation session, too few
#: participants); never scored as not reproduced, counted apart. "n/a": no value to compare.
NOT_TESTED = "not tested"
OUTCOMES = ("yes", "partly", "no", NOT_TESTED, "n/a")
#: Scorecard outcome -> verdict box style.
OUTCOME_STYLE = {"yes": "ok", "partly": "partly", "no": "bad", NOT_TESTED: "skip", "n/a": "skip"}
#: Outcomes that judge nothing: :func:`worst` passes over them.
UNJUDGED = (NOT_TESTED, "n/a")


def judge(value: float, row: pd.Series | None, tolerance: tuple[float, float] = TOLERANCE
          ) -> str:
    """Whether a cohort value reproduces a ``reported_values.tsv`` row (:func:`scorecard_rule`).

    Returns "yes", "partly", "no", or "n/a" (no value or no thesis value); why: :func:`judge_why`.
    """
    return judge_why(value, row, tolerance)[0]


def _num(v: float) -> str:
    return f"{v:.4g}"


def judge_why(value: float, row: pd.Series | None, tolerance: tuple[float, float] = TOLERANCE
              ) -> tuple[str, str]:
    """:func:`judge`'s outcome and its reason, e.g. ``("partly", "93 is 3.3 % above the range
    85–90 (at most 10 %)")``."""
    if row is None:
        return "n/a", "no thesis value"
    if value is None or not np.isfinite(value):
        return "n/a", "no value in this cohort"
    yes, partly = tolerance
    relation = str(row.get("relation", "=")).strip()
    if relation == "range" or _missing(row.get("value")):
        lo, hi = row.get("value_low"), row.get("value_high")
        if _missing(lo) or _missing(hi):
            return "n/a", "no thesis value"
        lo, hi = float(lo), float(hi)
        span = f"the range {fmt_paper(lo)}–{fmt_paper(hi)}"
        if lo <= value <= hi:
            return "yes", f"{_num(value)} inside {span}"
        bound = lo if value < lo else hi
        off = abs(value - bound) / abs(bound) if bound else float("inf")
        side = "below" if value < lo else "above"
        within = abs(value - bound) <= yes * abs(bound)
        return ("partly" if within else "no",
                f"{_num(value)} is {100 * off:.1f} % {side} {span} "
                f"({'at most' if within else 'more than'} {100 * yes:g} %)")
    v = float(row["value"])
    if relation in (">", "≥", "<", "≤"):
        beyond = value > v if relation in (">", "≥") else value < v
        bound = f"the bound {relation} {fmt_paper(v)}"
        if beyond or value == v:
            return "yes", f"{_num(value)} meets {bound}"
        within = abs(value - v) <= yes * abs(v)
        off = abs(value - v) / abs(v) if v else float("inf")
        return ("partly" if within else "no",
                f"{_num(value)} misses {bound} by {100 * off:.1f} % "
                f"({'at most' if within else 'more than'} {100 * yes:g} %)")
    d = abs(value - v)
    scale = abs(v) if v else 1.0
    outcome = "yes" if d <= yes * scale else "partly" if d <= partly * scale else "no"
    limit = {"yes": f"at most {100 * yes:g} %", "partly": f"at most {100 * partly:g} %",
             "no": f"more than {100 * partly:g} %"}[outcome]
    return outcome, (f"{_num(value)} is {100 * (value - v) / scale:+.1f} % from "
                     f"{relation} {fmt_paper(v)} ({limit})")


def judge_r(r: float, r_thesis: float, tolerance: tuple[float, float] = R_TOLERANCE) -> str:
    """A correlation against the thesis' r: yes, partly (same sign), no; n/a if missing."""
    return judge_r_why(r, r_thesis, tolerance)[0]


def judge_r_why(r: float, r_thesis: float, tolerance: tuple[float, float] = R_TOLERANCE
                ) -> tuple[str, str]:
    """:func:`judge_r`'s outcome and its reason."""
    if r_thesis is None or not np.isfinite(r_thesis):
        return "n/a", "no thesis r"
    if r is None or not np.isfinite(r):
        return "n/a", "no r in this cohort"
    d = abs(r - r_thesis)
    text = f"|r − r_thesis| = |{r:.2f} − {r_thesis:.2f}| = {d:.2f}"
    if d <= tolerance[0]:
        return "yes", f"{text} ≤ {tolerance[0]:g}"
    same = np.sign(r) == np.sign(r_thesis)
    if d <= tolerance[1] and same:
        return "partly", f"{text} ≤ {tolerance[1]:g}, same sign"
    return "no", f"{text} > {tolerance[1]:g}" if same else f"{text}, the other sign"


def judge_verdict(verdict: str, thesis: str | None) -> str:
    """A hypothesis verdict against the thesis' (:func:`scorecard_rule`)."""
    return judge_verdict_why(verdict, thesis)[0]


def judge_verdict_why(verdict: str, thesis: str | None) -> tuple[str, str]:
    """:func:`judge_verdict`'s outcome and its reason. A verdict that is (or includes) "not
    tested" is "not tested", whatever the thesis says: never "no"."""
    if verdict and NOT_TESTED in verdict:
        return NOT_TESTED, "not tested in this cohort"
    if not thesis:
        return "n/a", "no thesis verdict"
    if not verdict:
        return "n/a", "no verdict in this cohort"
    if verdict == thesis:
        return "yes", "the thesis' verdict"
    if "partially" in verdict + thesis:
        return "partly", f"“{verdict}” vs the thesis' “{thesis}”: one is “partially accepted”"
    return "no", f"“{verdict}” vs the thesis' “{thesis}”"


def worst(outcomes: Iterable[str]) -> str:
    """The worst of several judged outcomes; "not tested" or "n/a" (in this order) only if
    nothing was judged."""
    outcomes = list(outcomes)
    known = [o for o in outcomes if o in OUTCOMES and o not in UNJUDGED]
    if known:
        return max(known, key=OUTCOMES.index)
    return NOT_TESTED if NOT_TESTED in outcomes else "n/a"


def worst_why(parts: Iterable[tuple[str, tuple[str, str]]]) -> tuple[str, str]:
    """The worst outcome of a claim over several conditions or models, and the reasons of
    each part: ``[(label, (outcome, reason)), ...]`` -> ``("partly", "HOR yes: ...; VER ...")``."""
    parts = list(parts)
    outcome = worst(o for _, (o, _) in parts)
    if len(parts) == 1:
        return outcome, parts[0][1][1]
    return outcome, "; ".join(f"{label} {o}: {why}" for label, (o, why) in parts)


def scorecard_rows(ctx: ReportContext) -> list[dict]:
    """One row per headline claim of the thesis: id, claim, thesis section (``source``), thesis
    value, this cohort's value, reproduced (``outcome``: yes / partly / no / n/a by
    :func:`scorecard_rule`) and why (``reason``), the report section (anchor), a note.

    Reads only the tables of ``bdft.report.inputs.SCORECARD_TABLES`` (and, with an evaluation
    session, ``SCORECARD_EVALUATION_TABLES``), the thesis tables of ``SCORECARD_PAPER`` and the
    config's conditions.
    """
    reported = ctx.paper.get("reported_values")
    conds = list(ctx.config.get("conditions", {}) or ["HOR", "VER"])
    rows: list[dict] = []

    def add(id, claim, source, thesis, cohort, judged, section, note=""):
        outcome, reason = judged
        rows.append({"id": id, "claim": claim, "source": source, "thesis": thesis,
                     "cohort": cohort, "outcome": outcome, "reason": reason, "section": section,
                     "note": note})

    # H1-H3
    hyp = ctx.table("stats/hypotheses")
    thesis_v = thesis_verdicts(ctx.paper.get("hypotheses_verdicts"))
    statements = {"H1": "pursuit cancellation up to 88 %",
                  "H2": "individual (SA) models cancel better than OSFA",
                  "H3": "cancellation ineffective in the step task"}
    for h, text in statements.items():
        v = ""
        if ctx.has_evaluation and hyp is not None and {"hypothesis", "verdict"} <= set(hyp):
            sel = hyp[hyp["hypothesis"].astype(str) == h]
            if "condition" in sel.columns and (sel["condition"].astype(str) == "both").any():
                sel = sel[sel["condition"].astype(str) == "both"]
            v = "/".join(sorted(set(map(str, sel["verdict"])))) if len(sel) else ""
        judged = judge_verdict_why(v, thesis_v.get(h))
        if not ctx.has_evaluation:
            judged = (NOT_TESTED, "no evaluation session")
        elif judged[0] == NOT_TESTED:
            judged = (NOT_TESTED, f"not tested in this cohort: {not_tested_reason(hyp, h)}")
        add(h, f"{h}: {text}", "Part I, V", thesis_v.get(h, NOT_TRANSCRIBED),
            v or ("not tested (no evaluation session)" if not ctx.has_evaluation else "–"),
            judged, "hypotheses", decision_note(ctx, h) if ctx.has_evaluation else "")

    # Fig. 11: median VAF over runs
    vaf = vaf_medians(ctx.table("identification/model_vaf"))
    for model in ("SA", "OSFA"):
        judged = worst_why(
            (c, judge_why(vaf.get((c, model), np.nan),
                          first_row(reported, "vaf_median_pct", c, model))) for c in conds)
        add(f"fig11_vaf_{model}", f"Fig. 11: median VAF of the {model} models (over runs)",
            "IV.A.1",
            _per((c, paper_value(reported, "vaf_median_pct", c, model) + " %") for c in conds),
            _per((c, _fmt(vaf.get((c, model), np.nan), "%")) for c in conds),
            judged, "identification")

    # Table 3
    claim3 = "Table 3: relative spread (SD/mean) of the SA parameters"
    spread = ctx.table("identification/relative_spread")
    paper3 = paper_long(ctx.paper.get("table3_relative_spread"), "thesis")
    if spread is not None and not paper3.empty and {"condition", "parameter"} <= set(paper3):
        m = spread.merge(paper3[["condition", "parameter", "thesis"]], on=["condition", "parameter"])
        m = m[np.isfinite(m["thesis"].astype(float))]
        close = (abs(m["relative_spread_pct"] - m["thesis"]) <= TOLERANCE[1] * m["thesis"].abs())
        n, k = len(m), int(close.sum())
        outcome = "n/a" if n == 0 else "yes" if k == n else "partly" if 2 * k >= n else "no"
        far = [f"{r.parameter} {r.condition} {r.relative_spread_pct:.1f} vs {r.thesis:g} %"
               for r, ok in zip(m.itertuples(), close, strict=True) if not ok]
        reason = ("no value of the thesis' Table 3 in this cohort" if n == 0 else
                  f"{k} of {n} within {100 * TOLERANCE[1]:g} % (yes: all; partly: at least half)"
                  + (f"; beyond: {', '.join(far)}" if far else ""))
        add("table3_spread", claim3, "IV.A.2",
            f"{n} values, {min(m['thesis']):.1f}–{max(m['thesis']):.1f} %" if n else NOT_TRANSCRIBED,
            f"{k} of {n} within 25 % of the thesis' value", (outcome, reason), "identification")
    else:
        add("table3_spread", claim3, "IV.A.2", NOT_TRANSCRIBED if paper3.empty else "–", "–",
            ("n/a", "no thesis Table 3" if paper3.empty
             else "identification/relative_spread.tsv not available"), "identification")

    # Table 4: BDFT share ~ G
    corr = ctx.table("stats/correlations")
    paper4 = ctx.paper.get("table4_correlations")
    r_thesis = {}
    if paper4 is not None and {"row_variable", "column_variable", "condition", "r"} <= set(paper4):
        sel = paper4[(paper4["row_variable"] == "fd_variance_share")
                     & (paper4["column_variable"] == "G")]
        r_thesis = {str(c): float(r) for c, r in zip(sel["condition"], sel["r"], strict=True)}
    r_cohort = {c: table4_r(corr, "bdft_identification_pct", "G", c) for c in conds}
    add("table4_share_G", "Table 4: correlation of the BDFT share with G_BDFT", "IV.A.3",
        _per((c, f"r = {r_thesis[c]:.2f}" if c in r_thesis else NOT_TRANSCRIBED) for c in conds),
        _per((c, f"r = {_fmt(r_cohort[c], '', 2)}") for c in conds),
        worst_why((c, judge_r_why(r_cohort[c], r_thesis.get(c, np.nan))) for c in conds),
        "between-subject", "the thesis reports r without a multiple-comparison correction")

    if not ctx.has_evaluation:
        for id, claim, source, section in (
                ("fig14_pursuit", "Fig. 14: median pursuit reduction (participant means)", "IV.B",
                 "pursuit"),
                ("fig17_sd", "Fig. 17: endpoint SD, cancellation on vs off", "IV.C.1", "step"),
                ("fig18_gain", "Fig. 18: optimal OSFA gain of the step task", "IV.C.2",
                 "gain-sweep")):
            add(id, claim, source, "", SKIPPED_NO_EVALUATION, ("n/a", "no evaluation session"),
                section)
        return rows

    # Fig. 14: median of participant means
    red = pursuit_medians(ctx.table("cancellation/pursuit"))
    for model in ("SA", "OSFA"):
        q = "pursuit_reduction_median_pct"
        judged = worst_why((c, judge_why(red.get((c, model), np.nan),
                                         first_row(reported, q, c, model))) for c in conds)
        add(f"fig14_pursuit_{model}",
            f"Fig. 14: median pursuit reduction, {model} (median of participant means)", "IV.B",
            _per((c, paper_value(reported, q, c, model) + " %") for c in conds),
            _per((c, _fmt(red.get((c, model), np.nan), "%")) for c in conds), judged,
            "pursuit")

    # Fig. 17: endpoint SD medians and the on/off ratio
    sd = step_medians(ctx.table("cancellation/step_endpoints"))
    q = "step_endpoint_sd_median_mm"
    for id, label, levels in (("fig17_sd_off", "cancellation off", ("off",)),
                              ("fig17_sd_on", "SA and OSFA cancellation", ("SA", "OSFA"))):
        judged = worst_why((f"{c} {m}" if len(levels) > 1 else c,
                            judge_why(sd.get((c, m), np.nan), first_row(reported, q, c, m)))
                           for c in conds for m in levels)
        add(id, f"Fig. 17: median endpoint SD, {label}", "IV.C.1",
            _per((c, paper_value(reported, q, c, levels[0]) + " mm") for c in conds),
            _per((f"{c} {m}" if len(levels) > 1 else c, _fmt(sd.get((c, m), np.nan), "mm", 2))
                 for c in conds for m in levels), judged, "step")
    ratio = {(c, m): sd.get((c, m), np.nan) / sd.get((c, "off"), np.nan)
             for c in conds for m in ("SA", "OSFA")}
    parts, thesis_txt, notes = [], [], []
    for c in conds:
        discussion = first_row(reported, "step_endpoint_sd_ratio_on_over_off", c, "SA")
        on, off = first_row(reported, q, c, "SA"), first_row(reported, q, c, "off")
        fig17 = (float(on["value"]) / float(off["value"]) if on is not None and off is not None
                 and not _missing(on["value"]) and not _missing(off["value"]) else np.nan)
        disc = float(discussion["value"]) if discussion is not None else np.nan
        for m in ("SA", "OSFA"):
            o_disc, why_disc = judge_why(ratio[c, m], discussion)
            o_fig, why_fig = judge_why(ratio[c, m], pd.Series({"value": fig17, "relation": "≈"}))
            if o_disc == "yes" or not np.isfinite(fig17):
                judged = (o_disc, f"Discussion: {why_disc}")
            elif o_fig == "yes":
                judged = ("partly", f"Fig. 17: {why_fig}; Discussion: {why_disc}")
            else:
                judged = (worst([o_disc, o_fig]), f"Discussion: {why_disc}; Fig. 17: {why_fig}")
            parts.append((f"{c} {m}", judged))
        contradicts = (np.isfinite(fig17) and np.isfinite(disc)
                       and abs(fig17 - disc) > TOLERANCE[1] * disc)
        if contradicts:
            notes.append(f"{c}: Fig. 17's text gives "
                         f"≈ {fmt_paper(on['value'])} vs ≈ {fmt_paper(off['value'])} mm "
                         f"(ratio {fig17:.1f}), the Discussion “{fmt_paper(disc)} times”")
            thesis_txt.append((c, f"≈ {fmt_paper(disc)} (Discussion) or {fig17:.1f} (Fig. 17)"))
        else:
            thesis_txt.append((c, f"≈ {fmt_paper(disc)}" if np.isfinite(disc) else NOT_TRANSCRIBED))
    add("fig17_ratio", "Fig. 17 / Discussion: endpoint SD with cancellation ÷ without",
        "IV.C.1, V", _per(thesis_txt),
        _per((f"{c} {m}", _fmt(v, "", 2)) for (c, m), v in ratio.items()),
        worst_why(parts), "step",
        ("the thesis contradicts itself. " + "; ".join(notes)) if notes else "")

    # Fig. 18
    opt = gain_optimum(ctx.table("cancellation/gain_optimum"), ctx.table("cancellation/gain_sweep"))
    og = opt.set_index("condition") if not opt.empty else pd.DataFrame()
    g = {c: float(og.at[c, "G"]) if c in og.index else np.nan for c in conds}
    dec = {c: float(og.at[c, "decrease_pct"]) if c in og.index else np.nan for c in conds}
    add("fig18_gain", "Fig. 18: optimal OSFA gain G_BDFT of the step task", "IV.C.2",
        _per((c, paper_value(reported, "gain_sweep_optimal_gain", c, "OSFA")) for c in conds)
        + " mm/(m/s²)", _per((c, _fmt(g[c], "", 1)) for c in conds) + " mm/(m/s²)",
        worst_why((c, judge_why(g[c], first_row(reported, "gain_sweep_optimal_gain", c, "OSFA")))
                  for c in conds), "gain-sweep")
    q = "gain_sweep_sd_decrease_vs_off_pct"
    add("fig18_decrease", "Fig. 18: decrease of the endpoint SD at the optimum vs cancellation off",
        "IV.C.2", _per((c, paper_value(reported, q, c, "OSFA") + " %") for c in conds),
        _per((c, _fmt(dec[c], "%")) for c in conds),
        worst_why((c, judge_why(dec[c], first_row(reported, q, c, "OSFA"))) for c in conds),
        "gain-sweep")
    return rows


def decision_note(ctx: ReportContext, hypothesis: str) -> str:
    """The three-outcome decision of ``hypothesis`` beside its verdict: its rows' outcomes
    (``stats/hypotheses.tsv``), the rule's operating characteristics at the cohort's N
    (``stats/decision_rules.tsv``: the share of each outcome among the simulated cohorts of the
    null, the effect at the margin, and of the alternative, the observed effect) and the
    verdict with each margin of ``stats/margin_sensitivity.tsv``; "" when none is available."""
    parts = []
    hyp = ctx.table("stats/hypotheses")
    if hyp is not None and {"hypothesis", "condition", "model", "verdict"} <= set(hyp):
        sel = hyp[(hyp["hypothesis"].astype(str) == hypothesis)
                  & (hyp["condition"].astype(str) != "both")]
        if len(sel):
            parts.append("rows: " + ", ".join(
                f"{r.condition} {r.model} {r.verdict}" for r in sel.itertuples()))
    rules = ctx.table("stats/decision_rules")
    if rules is not None and {"hypothesis", "scenario", "outcome", "share"} <= set(rules):
        sel = rules[(rules["hypothesis"].astype(str) == hypothesis)
                    & (rules["n_cohorts"].astype(float) > 0)]
        labels = {"null_at_margin": "null (effect at the margin)", "alternative": "alternative (observed "
                  "effect)"}
        for scenario, group in sel.groupby("scenario", sort=False):
            share = dict(zip(group["outcome"].astype(str), group["share"].astype(float),
                             strict=True))
            shares = ", ".join(f"{o} {100 * v:.1f} %" for o, v in share.items())
            if scenario == "null_at_margin":  # a false acceptance: accepted in full or in part
                false = share.get("accepted", 0.0) + share.get("partially accepted", 0.0)
                shares = f"false acceptance {100 * false:.1f} % ({shares})"
            parts.append(f"{labels.get(str(scenario), scenario)}, "
                         f"{int(group['n_cohorts'].iloc[0])} simulated cohorts: {shares}")
    sens = ctx.table("stats/margin_sensitivity")
    if sens is not None and {"hypothesis", "condition", "margin_pp", "verdict"} <= set(sens):
        sel = sens[(sens["hypothesis"].astype(str) == hypothesis)
                   & (sens["condition"].astype(str) == "both")].sort_values("margin_pp")
        if len(sel):
            parts.append("margin δ = " + " / ".join(f"{float(m):g}" for m in sel["margin_pp"])
                         + " pp: " + " / ".join(map(str, sel["verdict"])))
    return "; ".join(parts)


def hypothesis_verdict(hyp: pd.DataFrame | None, hypothesis: str) -> str:
    """The overall verdict of ``hypothesis`` in ``stats/hypotheses.tsv`` (its row "both", else
    its rows' verdicts joined by "/"); "" when the table has none."""
    if hyp is None or not {"hypothesis", "verdict"} <= set(hyp):
        return ""
    sel = hyp[hyp["hypothesis"].astype(str) == hypothesis]
    if "condition" in sel.columns and (sel["condition"].astype(str) == "both").any():
        sel = sel[sel["condition"].astype(str) == "both"]
    return "/".join(sorted(set(map(str, sel["verdict"])))) if len(sel) else ""


def not_tested_reason(hyp: pd.DataFrame | None, hypothesis: str) -> str:
    """Why ``hypothesis`` was not tested, from the details of its rows in
    ``stats/hypotheses.tsv``: e.g. "n = 2 < 3 participants" or "no evaluation session"."""
    if hyp is None or not {"hypothesis", "detail"} <= set(hyp):
        return "too few data"
    details_ = " ; ".join(map(str, hyp.loc[hyp["hypothesis"].astype(str) == hypothesis,
                                          "detail"].dropna()))
    m = re.search(r"n = (\d+) < (\d+)", details_)
    if m:
        return f"n = {m.group(1)} < {m.group(2)} participants with the data of a test"
    if "no evaluation session" in details_:
        return "no evaluation session"
    return "too few data"


def _hypothesis_statements(settings: dict | None) -> dict[str, str]:
    """H1-H3 as a study states them, with the config's thresholds (``hypotheses:``)."""
    s = settings or {}
    expected = float(s.get("h1_expected_reduction_pct", 88.0))
    margin = float(s.get("h1_margin_pp", 4.0))
    return {
        "H1": f"H1: the pursuit cancellation reaches {expected:g} % (one-sided lower bound of "
              f"the median ≥ {expected - margin:g} %)",
        "H2": "H2: individual (SA) models cancel better than the one-size-fits-all (OSFA) model",
        "H3": "H3: the cancellation is ineffective in the step task, compared with the "
              "pursuit task",
    }


def study_rows(ctx: ReportContext, hypotheses: dict | None = None) -> list[dict]:
    """The headline of a cohort that is not a replication of the thesis (a study): its own H1-H3
    decisions and main results, judged against nothing. The rows have the keys of
    :func:`scorecard_rows`; ``outcome`` is the hypothesis' decision (accepted / partially
    accepted / rejected / not tested) or empty for a result, ``thesis`` is empty, ``source``
    the thesis section whose method the row applies. ``hypotheses``: the config's
    ``hypotheses:`` section (the thresholds the statements name)."""
    conds = list(ctx.config.get("conditions", {}) or ["HOR", "VER"])
    rows: list[dict] = []

    def add(id, claim, source, cohort, outcome, reason, section, note=""):
        rows.append({"id": id, "claim": claim, "source": source, "thesis": "",
                     "cohort": cohort, "outcome": outcome, "reason": reason,
                     "section": section, "note": note})

    hyp = ctx.table("stats/hypotheses")
    for h, text in _hypothesis_statements(hypotheses).items():
        v = hypothesis_verdict(hyp, h) if ctx.has_evaluation else ""
        if not ctx.has_evaluation:
            outcome, reason = NOT_TESTED, "no evaluation session"
        elif not v:
            outcome, reason = "n/a", "stats/hypotheses.tsv not available"
        elif NOT_TESTED in v:
            outcome, reason = NOT_TESTED, not_tested_reason(hyp, h)
        else:
            outcome, reason = v, "stats/hypotheses.tsv, the decision over the conditions"
        add(h, text, "Part I, III.G", v or f"{NOT_TESTED} ({reason})", outcome, reason,
            "hypotheses", decision_note(ctx, h) if ctx.has_evaluation else "")

    vaf = vaf_medians(ctx.table("identification/model_vaf"))
    for model in ("SA", "OSFA"):
        add(f"vaf_{model}", f"median VAF of the {model} models (over runs)", "IV.A.1",
            _per((c, _fmt(vaf.get((c, model), np.nan), "%")) for c in conds), "", "",
            "identification")
    spread = ctx.table("identification/relative_spread")
    if spread is not None and {"condition", "parameter", "relative_spread_pct"} <= set(spread):
        add("relative_spread", "relative spread (SD/mean) of the SA parameters", "IV.A.2",
            _per((c, ", ".join(f"{r.parameter} {r.relative_spread_pct:.1f} %" for r in
                               spread[spread["condition"].astype(str) == c].itertuples()))
                 for c in conds), "", "", "identification")
    corr = ctx.table("stats/correlations")
    add("share_G", "correlation of the BDFT share with G_BDFT", "IV.A.3",
        _per((c, f"r = {_fmt(table4_r(corr, 'bdft_identification_pct', 'G', c), '', 2)}")
             for c in conds), "", "", "between-subject")
    if not ctx.has_evaluation:
        for id, claim, source, section in (
                ("pursuit", "median pursuit reduction (participant means)", "IV.B", "pursuit"),
                ("step_sd", "endpoint SD, cancellation on vs off", "IV.C.1", "step"),
                ("gain", "optimal OSFA gain of the step task", "IV.C.2", "gain-sweep")):
            add(id, claim, source, SKIPPED_NO_EVALUATION, "", "", section)
        return rows
    red = pursuit_medians(ctx.table("cancellation/pursuit"))
    for model in ("SA", "OSFA"):
        add(f"pursuit_{model}", f"median pursuit reduction, {model} (median of participant "
            "means)", "IV.B", _per((c, _fmt(red.get((c, model), np.nan), "%")) for c in conds),
            "", "", "pursuit")
    sd = step_medians(ctx.table("cancellation/step_endpoints"))
    add("step_sd", "median endpoint SD: off, SA, OSFA", "IV.C.1",
        _per((c, ", ".join(f"{m} {_fmt(sd.get((c, m), np.nan), 'mm', 2)}"
                           for m in ("off", "SA", "OSFA"))) for c in conds), "", "", "step")
    opt = gain_optimum(ctx.table("cancellation/gain_optimum"), ctx.table("cancellation/gain_sweep"))
    og = opt.set_index("condition") if not opt.empty else pd.DataFrame()
    add("gain", "optimal OSFA gain G_BDFT of the step task, and the endpoint SD decrease vs off",
        "IV.C.2", _per((c, f"G = {_fmt(float(og.at[c, 'G']), 'mm/(m/s²)', 1)}, "
                           f"{_fmt(float(og.at[c, 'decrease_pct']), '%')} below off"
                        if c in og.index else "–") for c in conds), "", "", "gain-sweep")
    return rows


def headline_counts(rows: Sequence[dict]) -> dict[str, int]:
    """How many rows have each outcome (:data:`OUTCOMES`), and ``assessed``: yes + partly + no
    (the claims judged; "not tested" and "n/a" count apart)."""
    counts = {o: sum(r["outcome"] == o for r in rows) for o in OUTCOMES}
    counts["assessed"] = counts["yes"] + counts["partly"] + counts["no"]
    return counts


# --------------------------------------------------------------------------------------------
# The scorecard as data: computed by rule scorecard, rendered by rule html_report
# --------------------------------------------------------------------------------------------

#: Columns of ``report/scorecard.tsv`` -> the keys of :func:`scorecard_rows`' rows.
SCORECARD_COLUMNS = {
    "id": "id",  # a stable name of the claim (H1, fig11_vaf_SA, table4_share_G, ...)
    "claim": "claim",  # the claim as the page states it
    "thesis_section": "source",  # where the thesis makes it
    "thesis_value": "thesis",  # the thesis' value (resources/paper), as printed
    "cohort_value": "cohort",  # this cohort's value
    # reproduced? yes / partly / no / not tested / n/a (scorecard_rule); a study: the decision
    "verdict": "outcome",
    "reason": "reason",  # why: the comparison the verdict rests on
    "note": "note",  # a remark (e.g. the thesis contradicts itself)
    "report_section": "section",  # the section of index.html that shows the claim
}


def compute_scorecard(tables: dict[str, pd.DataFrame], paper: dict[str, pd.DataFrame],
                      conditions: Sequence[str], has_evaluation: bool,
                      cohort: str = "", replication: bool = True,
                      hypotheses: dict | None = None) -> list[dict]:
    """The headline rows of a cohort's tables (``{"stats/hypotheses": df, ...}``, keys as in
    :class:`ReportContext`), the thesis tables by file stem and the conditions in order: for a
    ``replication`` of the thesis the thesis scorecard (:func:`scorecard_rows`), else the
    study's own results and decisions (:func:`study_rows`, with the config's ``hypotheses``)."""
    ctx = ReportContext(cohort=cohort, config={"conditions": {c: {} for c in conditions}},
                        tables=dict(tables), paper=dict(paper), has_evaluation=has_evaluation,
                        replication=replication)
    return scorecard_rows(ctx) if replication else study_rows(ctx, hypotheses)


def scorecard_table(rows: Sequence[dict]) -> pd.DataFrame:
    """The rows as the table ``report/scorecard.tsv`` (columns :data:`SCORECARD_COLUMNS`)."""
    return pd.DataFrame([{c: str(r.get(k, "")) for c, k in SCORECARD_COLUMNS.items()}
                         for r in rows], columns=list(SCORECARD_COLUMNS))


def write_scorecard(rows: Sequence[dict], path: str | os.PathLike) -> pd.DataFrame:
    """Write ``report/scorecard.tsv``; returns the table."""
    table = scorecard_table(rows)
    table.to_csv(path, sep="\t", index=False, lineterminator="\n")
    return table


def read_scorecard(path: str | os.PathLike) -> list[dict]:
    """The rows of a ``report/scorecard.tsv`` as :func:`scorecard_rows` returns them (every
    cell text: "n/a" stays "n/a", an empty note stays empty)."""
    table = pd.read_csv(path, sep="\t", dtype=str, keep_default_na=False)
    missing = [c for c in SCORECARD_COLUMNS if c not in table.columns]
    if missing:
        raise ValueError(f"{path}: not a scorecard table, columns {missing} missing")
    return [{k: r[c] for c, k in SCORECARD_COLUMNS.items()} for r in table.to_dict("records")]


def scorecard_of(ctx: ReportContext) -> list[dict]:
    """The context's headline rows: read from ``report/scorecard.tsv`` (``ctx.scorecard``),
    else computed from its tables (a context built in memory): the thesis scorecard of a
    replication, the study rows of any other cohort."""
    if ctx.scorecard is not None:
        return ctx.scorecard
    if ctx.replication:
        return scorecard_rows(ctx)
    return study_rows(ctx, ctx.config.get("hypotheses"))


def scorecard_rule() -> str:
    """The rule of the verdicts as the page states it (``templates/sections/scorecard.txt.j2``,
    macro ``rule``), with the tolerances of :data:`TOLERANCE` and :data:`R_TOLERANCE`."""
    from .blocks import prose

    return prose("scorecard", "rule", yes_pct=f"{100 * TOLERANCE[0]:g}",
                 partly_pct=f"{100 * TOLERANCE[1]:g}", r_yes=f"{R_TOLERANCE[0]:.2f}",
                 r_partly=f"{R_TOLERANCE[1]:.2f}")
