"""The page's first sections: the scorecard and the provenance."""

from __future__ import annotations

import json

import pandas as pd

from ..blocks import Section, flag, h3, kv, note, para, prose, table_block
from ..context import ReportContext
from ..format import PAPER_LABEL, fmt_value
from ..scorecard import OUTCOMES, scorecard_of, scorecard_rule
from ..summaries import design_table, qc_repairs


def section_scorecard(ctx: ReportContext) -> Section:
    """The headline: one row per thesis claim, reproduced or not (``sections/scorecard.html.j2``)."""
    rows = scorecard_of(ctx)
    counts = {o: sum(r["outcome"] == o for r in rows) for o in OUTCOMES}
    return Section("scorecard", "Headline: does this cohort reproduce the thesis?",
                   ref="IV, V", template="sections/scorecard.html.j2", nav="Scorecard",
                   data={"rows": rows, "counts": counts, "rule": scorecard_rule(),
                         "paper_label": PAPER_LABEL})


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
        table_block(design, empty="no runs"),
        h3("Excluded runs (qc/excluded_runs.tsv)"), *excl,
        *qc_repair_blocks(run_index, ctx.config.get("qc", {})),
        h3("Software"), table_block(versions, empty="unknown"),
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
        n_lift = int((repairs["n_liftoffs"] > 0).sum())
        n_edge = int((repairs["edge_fraction"] > 0).sum())
        blocks.append(flag(prose(
            "provenance", "repairs", n_lift=n_lift,
            liftoff_s=fmt_value(float(repairs["liftoff_s"].sum())), n_edge=n_edge,
            edge_pct=fmt_value(100 * float(repairs["edge_fraction"].max())))))
        blocks.append(table_block(repairs, max_rows=200))
    return blocks
