"""Helpers of the section builders: a section's block order, the sections skipped without an
evaluation session, further tables, the thesis' values of a section."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ..blocks import Section, details, note, table_block, verdict_block
from ..context import SECTIONS, ReportContext
from ..figures import Figure, figures_block
from ..format import NOT_TRANSCRIBED, PAPER_LABEL, SKIPPED_NO_EVALUATION
from ..paper import format_reported

#: Prefixes of the reported_values.tsv quantities shown in each section.
SECTION_QUANTITIES = {
    "identification": ("vaf_", "omega_median", "zeta_median", "tau_hor"),
    "pursuit": ("pursuit_reduction",),
    "step": ("step_",),
    "gain-sweep": ("gain_sweep",),
    "between-subject": ("days_between", "participant_"),
    "hypotheses": ("pursuit_reduction_expected",),
}


def assemble(verdict: str, kind: str, parts: Sequence[dict],
             figures: Sequence[Figure], optional: bool = False, main: int = 2,
             section: str = "") -> list[dict]:
    """A section's blocks: the verdict first, the main comparison table (the first ``main``
    parts), the figures, then the rest: its warnings (flags) in view, everything else
    collapsed behind one summary that names its tables (:func:`collapse_rest`).
    ``optional``: no note when no figures."""
    return ([verdict_block(verdict, kind), *parts[:main],
             figures_block(figures, section, optional), *collapse_rest(parts[main:])])


def collapse_rest(parts: Sequence[dict]) -> list[dict]:
    """The further blocks of a section: the warnings (flags) stay in view, the rest goes
    behind one ``<details>`` whose summary names its sub-headings and collapsed tables, so that
    a section is its verdict, its thesis comparison and its figures at first sight."""
    parts = [p for p in parts if p is not None]
    flags = [p for p in parts if p.get("kind") == "flag"]
    rest = [p for p in parts if p.get("kind") != "flag"]
    if not any(p.get("kind") in ("table", "h3", "details", "group") for p in rest):
        return [*flags, *rest]
    names = [p["text"] if p["kind"] == "h3" else p["summary"].split(" (")[0]
             for p in rest if p.get("kind") in ("h3", "details")]
    summary = "More tables: " + "; ".join(dict.fromkeys(names)) if names else "More tables"
    return [*flags, details(summary, *rest)]


def make_section(section_id: str, blocks: list[dict]) -> Section:
    """The :class:`Section` of one of :data:`SECTIONS`."""
    title, ref = next((t, r) for s, t, r in SECTIONS if s == section_id)
    return Section(section_id, title, ref, list(blocks))


def _skipped(ctx: ReportContext, section_id: str) -> Section | None:
    if ctx.has_evaluation:
        return None
    blocks = [verdict_block(SKIPPED_NO_EVALUATION, "skip")]
    table = ctx.table("stats/hypotheses") if section_id == "hypotheses" else None
    if table is not None and not table.empty:
        blocks.append(table_block(table))
    return make_section(section_id, blocks)


def extra_tables(ctx: ReportContext, prefix: str, names: Sequence[str] | None = None
                 ) -> list[dict]:
    """Further tables of a stage (e.g. cross-run matrices) in collapsed blocks."""
    keys = sorted(k for k in ctx.tables if k.startswith(prefix))
    if names is not None:
        keys = [k for k in keys if any(k.endswith(n) or Path(k).name.startswith(n) for n in names)]
    out = []
    for k in keys:
        df = ctx.tables[k]
        out.append(details(f"{k}.tsv ({len(df)} rows)", table_block(df, max_rows=80)))
    return out


def paper_section_details(ctx: ReportContext, section_id: str) -> dict:
    """All values of ``reported_values.tsv`` that belong to a section, with their quotes."""
    reported = ctx.paper.get("reported_values")
    if reported is None or "quantity" not in reported.columns:
        return note(f"{PAPER_LABEL}: reported_values.tsv {NOT_TRANSCRIBED}.")
    prefixes = SECTION_QUANTITIES.get(section_id, ())
    rows = reported[reported["quantity"].astype(str).str.startswith(prefixes)]
    if rows.empty:
        return note(f"{PAPER_LABEL}: no reported values transcribed for this section.")
    rows = rows.assign(thesis=[format_reported(r) for _, r in rows.iterrows()])
    cols = [c for c in ("quantity", "condition", "model", "thesis", "unit", "source", "quote")
            if c in rows.columns]
    return details("All values the thesis reports for this section "
                   f"({len(rows)} rows of resources/paper/reported_values.tsv)",
                   table_block(rows[cols], caption=PAPER_LABEL, paper_columns=cols, max_rows=100))
