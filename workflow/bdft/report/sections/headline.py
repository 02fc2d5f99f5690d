"""The page's first sections: the scorecard and the provenance."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd

from ..blocks import Section, details, flag, h3, kv, note, para, prose, table_block
from ..context import ReportContext
from ..format import PAPER_LABEL, fmt_value
from ..scorecard import NOT_TESTED, headline_counts, scorecard_of, scorecard_rule
from ..summaries import design_table, qc_repairs


def cohort_size(ctx: ReportContext) -> int | None:
    """N: the participants of the run index (qc/run_index.tsv), else those simulated."""
    index = ctx.table("qc/run_index")
    if index is not None and "participant_id" in index.columns:
        return int(index["participant_id"].astype(str).nunique())
    n = (ctx.source.get("simulate") or {}).get("n_participants")
    return int(n) if n else None


def design_text(ctx: ReportContext) -> str:
    """The design in a few words: the sessions of the run index, the runs, the conditions."""
    index = ctx.table("qc/run_index")
    parts = []
    if index is not None and "session" in index.columns:
        sessions = sorted(index["session"].astype(str).unique())
        parts.append(f"sessions {', '.join(sessions)}, {len(index)} runs")
    parts.append("with an evaluation session" if ctx.has_evaluation
                 else "no evaluation session")
    conds = ", ".join(ctx.config.get("conditions", {}) or ())
    if conds:
        parts.append(f"conditions {conds}")
    return "; ".join(parts)


def origin_text(ctx: ReportContext) -> str:
    """The headline's first line: simulated (a ``simulate:`` section in the config; the
    simulator was calibrated to the thesis, so agreement is not independent evidence) or
    measured, its N and design, and where the logs come from."""
    src = ctx.source
    if ctx.simulated:
        sim = src.get("simulate") or {}
        source = (f"bdft.simulate, design {sim.get('design', 'khoshnewiszadeh2020')}, "
                  f"seed {sim.get('seed')}")
    elif "import" in src:
        source = f"a lab export imported with the run sheet {src['import'].get('runs')}"
    elif "raw_dir" in src:
        source = f"raw logs in {src['raw_dir']}"
    else:
        source = "source not stated"
    return prose("scorecard", "origin", simulated=ctx.simulated, source=source,
                 n=cohort_size(ctx) or "", design=design_text(ctx))


#: The hypotheses of the headline, and the statistic of each (stats/hypotheses.tsv).
HEADLINE_HYPOTHESES = ("H1", "H2", "H2b", "H3")
#: The unit printed after an estimate, from the end of its estimand.
ESTIMAND_UNITS = (("[percentage points]", " pp"), ("[%]", " %"), ("[-]", ""))


def _estimand_unit(estimand: str) -> str:
    return next((u for k, u in ESTIMAND_UNITS if k in str(estimand)), "")


def _num(v, decimals: int) -> str:
    try:
        v = float(v)
    except (TypeError, ValueError):
        return "–"
    return f"{v:.{decimals}f}" if np.isfinite(v) else "–"


def hypothesis_intervals(hyp: pd.DataFrame | None, hypothesis: str) -> list[str]:
    """The estimates of a hypothesis with their 95 % intervals, one text per condition and
    model row of stats/hypotheses.tsv (e.g. "HOR SA 92.2 % [89.0, 93.4]"); the pooled row
    ("both") when it has an estimate."""
    if hyp is None or not {"hypothesis", "estimate"} <= set(hyp):
        return []
    rows = hyp[hyp["hypothesis"].astype(str) == hypothesis]
    out = []
    for r in rows.to_dict("records"):
        est = pd.to_numeric(pd.Series([r.get("estimate")]), errors="coerce").iloc[0]
        if not np.isfinite(est):
            continue
        unit = _estimand_unit(r.get("estimand", ""))
        d = 2 if unit == "" or abs(est) < 10 and unit == " pp" else 1
        label = f"{r.get('condition', '')} {r.get('model', '')}".strip()
        label = "pooled" if str(r.get("condition")) == "both" else label
        out.append(f"{label} {_num(est, d)}{unit} [{_num(r.get('ci_low'), d)}, "
                   f"{_num(r.get('ci_high'), d)}]")
    return out


def hypothesis_headline(ctx: ReportContext, rows: list[dict]) -> list[dict]:
    """One line per hypothesis: this cohort's verdict (the scorecard's rows, report/
    scorecard.tsv), the thesis' verdict and whether they agree (a replication), the estimates
    with their 95 % intervals (stats/hypotheses.tsv) and what the statistic means."""
    hyp = ctx.table("stats/hypotheses")
    by_id = {r["id"]: r for r in rows}
    out = []
    for h in HEADLINE_HYPOTHESES:
        r = by_id.get(h)
        verdict = (r["cohort"] if ctx.replication else r["outcome"]) if r else ""
        if r is None:  # H2b is an extension: no scorecard row, its verdict from the table
            from ..scorecard import hypothesis_verdict

            verdict = hypothesis_verdict(hyp, h) if ctx.has_evaluation else ""
            if not verdict:
                continue
        out.append({"id": h, "claim": r["claim"] if r else HYPOTHESIS_CLAIMS.get(h, h),
                    "verdict": verdict, "thesis": r["thesis"] if r and ctx.replication else "",
                    "outcome": r["outcome"] if r and ctx.replication else "",
                    "reason": r["reason"] if r else "",
                    "intervals": "; ".join(hypothesis_intervals(hyp, h)) or "–",
                    "meaning": prose("scorecard", "statistic", hypothesis=h)})
    return out


#: Claims of hypotheses with no scorecard row (extensions of the thesis).
HYPOTHESIS_CLAIMS = {"H2b": "H2b (extension): partially pooled (PP) models cancel at least as "
                            "well as SA"}


def decision_rules_block(ctx: ReportContext) -> dict | None:
    """PLACE OF THE OPERATING CHARACTERISTICS of each verdict: how often each decision rule
    gives each outcome over simulated cohorts (stats/decision_rules.tsv: hypothesis, scenario,
    n_cohorts, outcome, share). Rendered when that table is an input of the report, left out
    otherwise."""
    rules = ctx.table("stats/decision_rules")
    need = {"hypothesis", "scenario", "n_cohorts", "outcome", "share"}
    if rules is None or rules.empty or not need <= set(rules.columns):
        return None
    # a hypothesis not tested in this cohort (too few participants) has no simulated cohorts
    rules = rules[pd.to_numeric(rules["n_cohorts"], errors="coerce").fillna(0) > 0]
    if rules.empty:
        return None
    wide = rules.assign(share=100 * rules["share"].astype(float)).pivot_table(
        index=["hypothesis", "scenario", "n_cohorts"], columns="outcome", values="share",
        aggfunc="first", sort=False).reset_index()
    wide.columns = [str(c) for c in wide.columns]
    outcomes = [c for c in wide.columns if c not in ("hypothesis", "scenario", "n_cohorts")]
    wide = wide.rename(columns={c: f"{c} [%]" for c in outcomes})
    return table_block(wide, decimals={f"{c} [%]": 1 for c in outcomes},
                       caption=prose("scorecard", "decision_rules_caption"),
                       source="stats/decision_rules.tsv")


def self_check(ctx: ReportContext) -> dict | None:
    """A simulated cohort's self-check in the words of validation/recovery.png
    (bdft.selfcheck.recovery_state); None for a measured cohort or without the table."""
    rec = ctx.table("validation/recovery_summary")
    if not ctx.simulated or rec is None or "pass" not in rec.columns:
        return None
    from bdft.selfcheck import recovery_state

    passed, state = recovery_state(rec)
    return {"passed": passed, "text": state}


def section_scorecard(ctx: ReportContext) -> Section:
    """The headline. A replication of the thesis: one row per thesis claim, reproduced or not
    (``sections/scorecard.html.j2``); any other cohort: its own results and H1-H3 decisions
    (:func:`section_study_headline`). Its first line says simulated or measured."""
    if not ctx.replication:
        return section_study_headline(ctx)
    rows = scorecard_of(ctx)
    counts = headline_counts(rows)
    not_tested = "; ".join(f"{r['id']}: {r['reason']}" for r in rows
                           if r["outcome"] == NOT_TESTED)
    summary = prose("scorecard", "summary", yes=counts["yes"], partly=counts["partly"],
                    no=counts["no"], assessed=counts["assessed"], not_tested=not_tested,
                    n_not_tested=counts[NOT_TESTED], n_na=counts["n/a"])
    return Section("scorecard", "Headline: does this cohort reproduce the thesis?",
                   ref="IV, V", template="sections/scorecard.html.j2", nav="Headline",
                   data={"rows": [r for r in rows if r["section"] != "hypotheses"],
                         "hypotheses": hypothesis_headline(ctx, rows), "counts": counts,
                         "rule": scorecard_rule(), "paper_label": PAPER_LABEL,
                         "origin": origin_text(ctx), "summary": summary,
                         "self_check": self_check(ctx),
                         "decision_rules": decision_rules_block(ctx)})


def section_study_headline(ctx: ReportContext) -> Section:
    """The headline of a study (a cohort whose design is not the thesis'): the first line, how
    its design differs, its H1-H3 decisions and main results (``sections/study.html.j2``); no
    thesis verdict."""
    rows = scorecard_of(ctx)
    decisions = ", ".join(
        f"{r['id']} {r['outcome']}" + (f" ({r['reason']})" if r["outcome"] == NOT_TESTED
                                       else "")
        for r in rows if r["section"] == "hypotheses")
    h = ctx.config.get("hypotheses", {})
    alpha = ctx.config.get("stats", {}).get("alpha", 0.05)
    rule = prose("scorecard", "study_rule",
                 expected=f"{float(h.get('h1_expected_reduction_pct', 88.0)):g}",
                 margin=f"{float(h.get('h1_margin_pp', 4.0)):g}",
                 h2b_margin=f"{float(h.get('h2b_margin_pp', 2.0)):g}",
                 min_participants=h.get("min_participants", 3), alpha=f"{float(alpha):g}")
    differences = "; ".join(ctx.design_differences) or "its design is not the thesis'"
    return Section("scorecard", "Headline: this study's results", ref="III.G, IV",
                   template="sections/study.html.j2", nav="Headline",
                   data={"rows": [r for r in rows if r["section"] != "hypotheses"],
                         "hypotheses": hypothesis_headline(ctx, rows),
                         "self_check": self_check(ctx),
                         "decision_rules": decision_rules_block(ctx),
                         "origin": origin_text(ctx),
                         "intro": prose("scorecard", "study_intro", differences=differences),
                         "decisions": prose("scorecard", "study_decisions",
                                            decisions=decisions or "none"),
                         "rule": rule})


def section_provenance(ctx: ReportContext) -> Section:
    """Source, design found, excluded runs, software versions, config digest, date."""
    src = ctx.source
    items: list[tuple[str, str]] = [("cohort", ctx.cohort)]
    if "raw_dir" in src:
        items.append(("source", f"raw logs in {src['raw_dir']}"))
    elif "simulate" in src:
        sim = src["simulate"]
        items.append(("source", "built-in simulator (bdft.simulate)"))
        items.append(("simulator design", str(sim.get("design", "khoshnewiszadeh2020"))))
        items.append(("simulator seed", str(sim.get("seed"))))
        items.append(("participants simulated", str(sim.get("n_participants", "default"))))
        if sim.get("options"):
            items.append(("simulator options", json.dumps(sim["options"], sort_keys=True)))
    elif "import" in src:
        items.append(("source", f"lab export imported (docs/import.md): run sheet "
                                f"{src['import']['runs']}, format {src['import']['format']}"))
    if src.get("description"):
        items.append(("description", src["description"]))
    items.append(("evaluation session", "yes" if ctx.has_evaluation else "no"))
    model = ctx.config.get("model", {})
    if model.get("structure"):
        items.append(("model structure", model["structure"]))
    items.append(("bdft-repro version", ctx.versions.get("bdft", "–")))
    items.append(("git commit", ctx.git_commit or "unknown (not a git checkout)"))
    items.append(("config digest (sha256 of canonical JSON)", ctx.config_digest or "–"))
    items.append(("software lock (sha256 of requirements.lock)", ctx.lock_digest or "–"))
    items.append(("generated", ctx.generated or "–"))

    run_index = ctx.table("qc/run_index")
    design = design_table(run_index)
    if run_index is not None and "participant_id" in run_index.columns:
        found = sorted(run_index["participant_id"].astype(str).unique())
        sessions = sorted(run_index["session"].astype(str).unique()) if "session" in run_index else []
        design_intro = para(prose("provenance", "design", n=len(found),
                                  participants=", ".join(found),
                                  sessions=", ".join(sessions) or "–", runs=len(run_index)))
    else:
        design_intro = note("qc/run_index.tsv not available.")
    excluded = ctx.table("qc/excluded_runs")
    if excluded is None or excluded.empty:
        excl = [para(prose("provenance", "no_exclusion"))]
    else:
        excl = [flag(prose("provenance", "excluded", n=len(excluded),
                           on_invalid_run=ctx.config.get("on_invalid_run", "error"))),
                table_block(excluded)]
    versions = pd.DataFrame(sorted(ctx.versions.items()), columns=["software", "version"])
    blocks = [
        kv(items),
        h3("Design found (qc/run_index.tsv)"), design_intro,
        details("Runs per participant, session and condition",
                table_block(design, empty="no runs")),
        h3("Excluded runs (qc/excluded_runs.tsv)"), *excl,
        *qc_repair_blocks(run_index, ctx.config.get("qc", {})),
        details("Software versions", table_block(versions, empty="unknown")),
    ]
    return Section("provenance", "Provenance", blocks=blocks)


def qc_repair_blocks(run_index: pd.DataFrame | None, qc: dict) -> list[dict]:
    """Report blocks of the tolerant QC (docs/import.md section 3): its limits and every
    valid run with a bridged lift-off or a touch at the screen edge."""
    limits = prose("provenance", "qc_limits",
                   liftoff_s=fmt_value(qc.get("max_liftoff_s", 0.25)),
                   liftoff_pct=fmt_value(100 * qc.get("max_liftoff_fraction", 0.01)),
                   edge_pct=fmt_value(100 * qc.get("max_edge_fraction", 0.02)))
    blocks = [h3("Repairs and flags of the QC (qc/run_index.tsv)"), para(limits)]
    repairs = qc_repairs(run_index)
    if run_index is None or "n_liftoffs" not in run_index.columns:
        blocks.append(note("qc/run_index.tsv has no QC repair columns."))
    elif repairs.empty:
        blocks.append(para(prose("provenance", "no_repair")))
    else:
        # the warnings summarised: how many, the worst value, the limit; the list collapsed
        n_lift = int((repairs["n_liftoffs"] > 0).sum())
        n_edge = int((repairs["edge_fraction"] > 0).sum())
        blocks.append(flag(prose(
            "provenance", "repairs", n_lift=n_lift,
            liftoff_s=fmt_value(float(repairs["liftoff_s"].sum())), n_edge=n_edge,
            edge_pct=fmt_value(100 * float(repairs["edge_fraction"].max()), "", 2),
            edge_limit=fmt_value(100 * qc.get("max_edge_fraction", 0.02)))))
        blocks.append(details(f"Every repaired or flagged run ({len(repairs)}, "
                              "qc/run_index.tsv)", table_block(repairs, max_rows=300)))
    return blocks
