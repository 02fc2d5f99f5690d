"""The page's building blocks: plain-dict blocks (tables, paragraphs, flags, details ...), the
:class:`Section` that holds them, and the Jinja2 environment that renders them."""

from __future__ import annotations

import functools
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import jinja2
import pandas as pd
from markupsafe import Markup

from .format import (
    LONG_TABLE_ROWS,
    MAX_INLINE_ROWS,
    VARIABLE_LABELS,
    column_decimals,
    fmt_paper,
    fmt_value,
    header,
    is_numeric_column,
)

TEMPLATE_DIR = Path(__file__).resolve().parent.parent / "templates"


def table_block(df: pd.DataFrame | None, columns: Sequence[str] | None = None, *,
                caption: str = "", paper_columns: Iterable[str] = (), max_rows: int = 60,
                headers: dict[str, str] | None = None, empty: str = "none",
                decimals: dict[str, int] | None = None, align_right: Iterable[str] = (),
                source: str = "") -> dict:
    """A DataFrame as a table block: formatted header and cell texts with their CSS classes.

    ``paper_columns`` are shaded as thesis values (shown as transcribed); rows beyond
    ``max_rows`` are summarised in a note (the full table is in the TSV next to the report).
    A table of more than :data:`MAX_INLINE_ROWS` rows is collapsed behind a ``<details>``
    (``collapsed``: its summary line), so that no table inline is longer. A column that mixes
    numbers and text (e.g. the calibration's ``reached``) has its numbers rounded as a numeric
    column's.
    ``decimals`` overrides the decimals of columns (default :func:`column_decimals`);
    ``source`` names the TSV file that holds the rows left out.
    The markup is in ``templates/macros.html.j2`` (macro ``table``).
    """
    out = {"kind": "table", "empty": None, "caption": caption, "head": [], "rows": [],
           "more": 0, "collapsed": "", "source": source}
    if df is None:
        return {**out, "empty": empty}
    if columns is not None:
        df = df[[c for c in columns if c in df.columns]]
    if df.empty:
        return {**out, "empty": empty}
    paper_columns = set(paper_columns)
    headers = headers or {}
    cols = list(df.columns)
    out["head"] = [{"text": headers.get(c, header(c)), "cls": "paper" if c in paper_columns else ""}
                   for c in cols]
    numeric = {c: is_numeric_column(df[c]) or c in set(align_right) for c in cols}
    decimals = dict(decimals or {})
    for c in cols:
        if c in decimals or c in paper_columns:
            continue
        if is_numeric_column(df[c]):
            decimals[c] = column_decimals(c, df[c])
        elif df[c].dtype == object:  # numbers written as text beside words: round them alike
            as_number = pd.to_numeric(df[c], errors="coerce")
            if as_number.notna().any():
                decimals[c] = column_decimals(c, as_number.dropna())
    for record in df.head(max_rows).itertuples(index=False, name=None):
        cells = []
        for c, v in zip(cols, record, strict=True):
            classes = (["num"] if numeric[c] else []) + (["paper"] if c in paper_columns else [])
            text = fmt_paper(v) if c in paper_columns else fmt_value(v, c, decimals.get(c))
            cells.append({"text": text, "cls": " ".join(classes)})
        out["rows"].append(cells)
    out["more"] = max(0, len(df) - max_rows)
    if len(df) > MAX_INLINE_ROWS:
        out["collapsed"] = (f"Show the table ({len(df)} rows"
                            + (f", the first {max_rows} here" if out["more"] else "") + ")")
    return out


def table_html(df: pd.DataFrame | None, columns: Sequence[str] | None = None, **kwargs) -> Markup:
    """:func:`table_block` rendered to HTML."""
    return render_block(table_block(df, columns, **kwargs))


def long_table(summary: str, df: pd.DataFrame | None, **kwargs) -> dict:
    """A table, collapsed behind ``summary (n rows)`` when longer than :data:`LONG_TABLE_ROWS`."""
    table = table_block(df, **kwargs)
    n = 0 if df is None else len(df)
    if n > LONG_TABLE_ROWS:
        return details(f"{summary} ({n} rows)", table)
    return {"kind": "group", "blocks": [h3(summary), table]}


def readable_variables(df: pd.DataFrame, columns: Sequence[str] = ("x", "y")) -> pd.DataFrame:
    """The variable names of ``columns`` as readable names with units (:data:`VARIABLE_LABELS`)."""
    out = df.copy()
    for c in columns:
        if c in out.columns:
            out[c] = [VARIABLE_LABELS.get(str(v), str(v)) for v in out[c]]
    return out


def h3(text: str) -> dict:
    """A sub-heading."""
    return {"kind": "h3", "text": text}


def para(text: str, cls: str = "") -> dict:
    """A paragraph (``cls="note"``: small grey text)."""
    return {"kind": "p", "text": text, "cls": cls}


def note(text: str) -> dict:
    return para(text, "note")


def explained_table(title: str, explanation: str, df: pd.DataFrame | None, **table) -> list[dict]:
    """A sub-heading, a note saying what the table holds, and the table (``table``: keywords of
    :func:`table_block`)."""
    return [h3(title), note(explanation), table_block(df, **table)]


def flag(text: str) -> dict:
    """A highlighted warning (runs excluded, fits at a bound, ...)."""
    return {"kind": "flag", "text": text}


def details(summary: str, *blocks: dict) -> dict:
    """Blocks collapsed behind a one-line summary."""
    return {"kind": "details", "summary": summary, "blocks": list(blocks)}


def kv(items: Sequence[tuple[str, str]]) -> dict:
    """A key/value list."""
    return {"kind": "kv", "items": [(str(k), str(v)) for k, v in items]}


def thesis_note(text: str) -> dict:
    """A remark about the thesis itself (e.g. two statements that contradict each other)."""
    return {"kind": "thesis-note", "text": text}


def verdict_block(text: str, outcome: str = "") -> dict:
    """The one-line verdict of a section (``outcome``: '', 'bad' or 'skip')."""
    return {"kind": "verdict", "text": text, "outcome": outcome}


def pair(left_title: str, left: Sequence[dict], right_title: str, right: Sequence[dict]) -> dict:
    """Two blocks side by side (this cohort | thesis), wrapping on narrow screens."""
    return {"kind": "pair", "columns": [(left_title, list(left)), (right_title, list(right))]}


@dataclass
class Section:
    """One section of the page: its id (anchor), title, thesis reference and blocks.

    ``template`` renders it (default ``section.html.j2``; e.g. ``sections/validation.html.j2``);
    ``nav`` is its label in the navigation bar (default: the title).
    """

    id: str
    title: str
    ref: str = ""
    blocks: list[dict] = field(default_factory=list)
    template: str = "section.html.j2"
    nav: str = ""
    data: dict = field(default_factory=dict)


@functools.cache
def environment() -> jinja2.Environment:
    """The Jinja2 environment of ``bdft/templates`` (autoescaping on, undefined names fail)."""
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(TEMPLATE_DIR), autoescape=True,
        undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True,
        keep_trailing_newline=True)
    env.globals["raise_unknown_block"] = _unknown_block
    return env


@functools.cache
def prose_environment() -> jinja2.Environment:
    """The Jinja2 environment of the prose (``templates/sections/<name>.txt.j2``): plain text,
    no autoescaping, since the page escapes a block's text once, when it renders the block."""
    return jinja2.Environment(loader=jinja2.FileSystemLoader(TEMPLATE_DIR), autoescape=False,
                              undefined=jinja2.StrictUndefined)


def prose(name: str, key: str, **values) -> str:
    """The text ``key`` (a macro) of ``templates/sections/<name>.txt.j2`` filled in with
    ``values`` (already formatted); the template's line breaks and indentation become single
    spaces, so that a paragraph can be wrapped there as it reads best."""
    macro = getattr(prose_environment().get_template(f"sections/{name}.txt.j2").module, key)
    return " ".join(str(macro(**values)).split())


def _unknown_block(kind: str):
    raise ValueError(f"report block of unknown kind {kind!r} (see the macros in "
                     f"{TEMPLATE_DIR / 'macros.html.j2'})")


def render_block(b: dict) -> Markup:
    """One block rendered with the ``block`` macro."""
    return Markup(environment().get_template("macros.html.j2").module.block(b))


def render_section(section: Section) -> Markup:
    """A section rendered with its template."""
    return Markup(environment().get_template(section.template).render(section=section))
