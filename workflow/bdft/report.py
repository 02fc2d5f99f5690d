"""The self-contained HTML reproduction report (``results/<cohort>/report/index.html``) and
its gallery of per-participant figures (``gallery.html`` beside it).

A researcher reads this page instead of the results chapter of the thesis (Part I, Section IV):
a headline scorecard (one row per claim of the thesis, reproduced yes / partly / no by
:data:`SCORECARD_RULE`), provenance of the cohort, then one section per stage in the thesis'
order, each with a verdict styled by its outcome, its figures, and this cohort's numbers beside
the thesis' values transcribed in ``resources/paper/``. Fits at a bound, runs with a low VAF
and excluded runs are listed.

Design:

- ``render_report(context) -> str`` is pure: a :class:`ReportContext` of DataFrames and
  :class:`Figure` s in, one HTML string out (the cohort-level figures inlined as base64 data
  URIs, CSS inline, no JavaScript, no external request; click-to-enlarge is CSS only). Same
  context -> identical HTML. :func:`write_report` writes the same page streaming (one figure in
  memory at a time); :func:`render_gallery` the gallery page, which links the per-participant
  PNG files relative to the page (no server needed), so neither page nor job grows with the
  figures' bytes.
- Data and markup are apart: the ``section_*`` builders take the context and return a
  :class:`Section`, a list of plain-dict blocks (``h3``, ``para``, ``flag``, ``table_block``,
  ``long_table``, ``figures_block``, ``details``, ``thesis_note`` ...) holding formatted text
  only; the Jinja2 templates in ``bdft/templates/`` (``report.html.j2``, ``section.html.j2``,
  ``macros.html.j2``, ``sections/<id>.html.j2``, ``gallery.html.j2``, ``report.css``) hold all
  markup, with autoescaping on. Adding a section: a builder listed in :data:`SECTION_BUILDERS`
  (page order), and a template ``sections/<id>.html.j2`` only if the generic one does not fit
  (it gets ``section`` with ``section.data`` for free-form data).
- I/O (reading the tables, the figures, the versions, the date) is in the ``load_*`` /
  ``report_date`` / ``software_versions`` helpers, used by ``workflow/scripts/html_report.py``.

Thesis values are read from whatever ``resources/paper/*.tsv`` exists and are labelled
"thesis (paper)"; without the tables a value is "not transcribed", a model the thesis does
not have (run model, adaptive canceller) is "not in the thesis (extension)", anything else the
tables lack "not stated as a number in the thesis". The only content that comes from a
simulator's truth is the recovery summary, shown in a box labelled as a simulator check.
"""

from __future__ import annotations

import base64
import datetime as _dt
import functools
import hashlib
import json
import math
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

import jinja2
import numpy as np
import pandas as pd
from markupsafe import Markup

TEMPLATE_DIR = Path(__file__).resolve().parent / "templates"

NOT_TRANSCRIBED = "not transcribed"
PAPER_LABEL = "thesis (paper)"
SKIPPED_NO_EVALUATION = "skipped: this cohort has no evaluation session"

#: Sections in the thesis' order: (id, title, thesis section).
SECTIONS: tuple[tuple[str, str, str], ...] = (
    ("identification", "BDFT identification", "IV.A.1-2, Fig. 11-12, Table 3"),
    ("pursuit", "Cancellation: pursuit task", "IV.B, Fig. 13-15"),
    ("step", "Cancellation: step task", "IV.C.1, Fig. 16-17"),
    ("gain-sweep", "Step task: gain sweep", "IV.C.2, Fig. 18"),
    ("between-subject", "Between-subject variability", "IV.A.3, Table 4, App. C"),
    ("hypotheses", "Hypotheses H1-H3", "III.G, V"),
    ("pooling", "Extension: partially pooled models and the identification-run budget",
     "not in the thesis"),
)
SECTION_IDS = tuple(s[0] for s in SECTIONS)
EVALUATION_SECTIONS = ("pursuit", "step", "gain-sweep", "hypotheses")

#: Python distributions whose versions are listed under provenance.
VERSIONED = ("numpy", "scipy", "pandas", "statsmodels", "matplotlib", "seaborn", "jinja2",
             "snakemake")
DISTRIBUTION = "bdft-repro"

#: Column -> header with unit.
HEADERS = {
    "participant_id": "participant",
    "G": "G [mm/(m/s²)]",
    "omega": "ω [rad/s]",
    "zeta": "ζ [-]",
    "tau": "τ [s]",
    "m": "m [kg]",
    "b": "b [kg/s]",
    "k": "k [kg/s²]",
    "vaf": "VAF [%]",
    "reduction_pct": "reduction [%]",
    "bdft_ratio_pct": "σ²u_fd/σ²u [%]",
    "relative_spread_pct": "relative spread [%]",
    "sd_mm": "endpoint SD [mm]",
    "p_value": "p",
    "p_holm": "p (Holm)",
    "ci_low": "CI low",
    "ci_high": "CI high",
    "n": "n",
    "change_pct": "Δσ²e_fd [%]",
    "n_participants": "participants",
    "n_runs": "runs",
    "delay_mismatch_ms": "delay mismatch [ms]",
    "bdft_identification_pct": "BDFT share, identification [%]",
    "bdft_evaluation_pct": "BDFT share, evaluation [%]",
    "bdft_change_pct": "BDFT share change, identification − evaluation [pp]",
    "days_between": "days between sessions",
    "height_cm": "height [cm]",
    "weight_kg": "weight [kg]",
    "bmi": "BMI [kg/m²]",
    "median_abs_error": "median |error|",
    "median_abs_relative_error_pct": "median |relative error| [%]",
    "std_error": "SE",
    "n_obs": "observations",
    "n_groups": "participants",
    "significant_holm": "significant (Holm)",
    "level": "model",
    "delay_ms": "delay mismatch [ms]",
    "sd_off_mm": "SD, cancellation off [mm]",
    "decrease_pct": "decrease [%]",
}

#: Variable names (values of the x / y columns of stats/correlations.tsv) -> readable names.
VARIABLE_LABELS = {
    "bdft_identification_pct": "BDFT share σ²u_fd/σ²u (identification) [%]",
    "bdft_evaluation_pct": "BDFT share σ²u_fd/σ²u (evaluation) [%]",
    "bdft_change_pct": "BDFT share change [pp]",
    "days_between": "days between sessions",
    "height_cm": "height [cm]", "weight_kg": "weight [kg]", "bmi": "BMI [kg/m²]",
    "G": "G [mm/(m/s²)]", "omega": "ω [rad/s]", "zeta": "ζ [-]", "tau": "τ [s]",
}

#: Models and cancellers this pipeline adds to the thesis' SA and OSFA (no thesis value).
EXTENSION_MODELS = ("run", "adaptive")
EXTENSION = "not in the thesis (extension)"
NOT_STATED = "not stated as a number in the thesis"
#: Tables longer than this are collapsed behind a one-line summary.
LONG_TABLE_ROWS = 15

#: Column -> decimals (columns not listed: see :func:`fmt_value`).
DECIMALS = {
    "G": 2, "omega": 2, "zeta": 2, "tau": 3, "vaf": 1, "sd_mm": 2, "r": 2,
    "reduction_pct": 1, "bdft_ratio_pct": 2, "relative_spread_pct": 1,
}

#: Figure file-name keywords -> section, for the cancellation and stats figure directories.
FIGURE_KEYWORDS: tuple[tuple[str, str], ...] = (
    ("run_budget", "pooling"),
    ("gain", "gain-sweep"),
    ("step", "step"),
    ("endpoint", "step"),
    ("trace", "step"),
    ("hypothes", "hypotheses"),
    ("h1", "hypotheses"),
    ("h2", "hypotheses"),
    ("h3", "hypotheses"),
    ("mixed", "hypotheses"),
)

#: Prefixes of the reported_values.tsv quantities shown in each section.
SECTION_QUANTITIES = {
    "identification": ("vaf_", "omega_median", "zeta_median", "tau_hor"),
    "pursuit": ("pursuit_reduction",),
    "step": ("step_",),
    "gain-sweep": ("gain_sweep",),
    "between-subject": ("days_between", "participant_"),
    "hypotheses": ("pursuit_reduction_expected",),
}

#: Table 4 variable names of resources/paper -> the names of stats/correlations.tsv.
TABLE4_NAMES = {"fd_variance_share": "bdft_identification_pct", "height": "height_cm",
                "weight": "weight_kg", "bmi": "bmi"}



@dataclass(frozen=True)
class Figure:
    """A figure file the report shows.

    ``name``: its path below ``<stage>/figures/`` (e.g. ``HOR/psd.png``); ``png`` its bytes or
    ``path`` its file (read only while the page is written, see :class:`DataURI`);
    ``inline``: inlined in index.html, else (a per-participant figure) shown on the gallery
    page by reference, so that neither the page nor the report job grows with the cohort;
    ``href`` and ``svg``: the PNG and the SVG beside it relative to the report page ('' when
    unknown / none).
    """

    name: str
    png: bytes | None = None
    href: str = ""
    svg: str = ""
    stage: str = ""
    path: str = ""
    inline: bool = True

    def read(self) -> bytes:
        """The PNG bytes (from ``png`` or the file)."""
        return self.png if self.png is not None else Path(self.path).read_bytes()

    def size(self) -> tuple[int, int]:
        """(width, height) from the PNG header."""
        if self.png is not None:
            return png_size(self.png)
        with open(self.path, "rb") as f:
            return png_size(f.read(24))

    @property
    def anchor(self) -> str:
        """An id unique on the page (for the click-to-enlarge toggle)."""
        return "fig-" + re.sub(r"[^A-Za-z0-9]+", "-", f"{self.stage}-{self.name}").strip("-")


@dataclass
class ReportContext:
    """Everything the report shows; built by the rule script, rendered by :func:`render_report`.

    ``tables`` maps a key such as ``"identification/run_parameters"`` (path under the cohort's
    results without ``.tsv``) to a DataFrame; a stage that did not produce a table simply has
    no key. ``figures`` maps a section id to :class:`Figure` s. ``paper`` maps the
    stem of a ``resources/paper/*.tsv`` file to its DataFrame.
    """

    cohort: str
    config: dict
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)
    figures: dict[str, list[Figure]] = field(default_factory=dict)
    paper: dict[str, pd.DataFrame] = field(default_factory=dict)
    has_evaluation: bool = True
    versions: dict[str, str] = field(default_factory=dict)
    generated: str = ""
    config_digest: str = ""
    git_commit: str = ""
    lock_digest: str = ""

    def table(self, key: str) -> pd.DataFrame | None:
        """The table ``key`` or None when it was not produced."""
        return self.tables.get(key)

    @property
    def source(self) -> dict:
        return self.config.get("cohorts", {}).get(self.cohort, {})

    @property
    def simulated(self) -> bool:
        return "simulate" in self.source


# --------------------------------------------------------------------------------------------
# Formatting helpers
# --------------------------------------------------------------------------------------------


def fmt_p(p) -> str:
    """A p-value: three significant digits, ``< 0.001`` below that."""
    if p is None or (isinstance(p, float) and math.isnan(p)):
        return "–"
    p = float(p)
    if p < 0.001:
        return "< 0.001"
    return f"{p:.3f}"


def column_decimals(column: str, values: Sequence | pd.Series | None = None) -> int | None:
    """Decimals of a numeric column: from :data:`DECIMALS`, else from the column's magnitude.

    One number of decimals per column keeps a table's digits aligned. None: integers.
    """
    if column in DECIMALS:
        return DECIMALS[column]
    if column.startswith("se_") and column[3:] in DECIMALS:
        return DECIMALS[column[3:]] + 1
    if column.endswith("_pct"):
        return 1
    if values is None:
        return None
    arr = pd.to_numeric(pd.Series(values), errors="coerce").to_numpy(dtype=float)
    arr = arr[np.isfinite(arr)]
    if arr.size == 0 or np.all(arr == np.round(arr)):
        return None
    a = float(np.median(np.abs(arr)))
    return 1 if a >= 100 else 2 if a >= 1 else 3


def fmt_value(value, column: str = "", decimals: int | None = None) -> str:
    """A table cell as text: sensible decimals per column, integers as integers, NaN as a dash.

    ``decimals`` overrides the column's default (:func:`column_decimals`).
    """
    if value is None:
        return "–"
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        v = float(value)
        if math.isnan(v):
            return "–"
        if math.isinf(v):
            return "∞" if v > 0 else "-∞"
        if column.startswith("p_") or column in ("p", "pvalue"):
            return fmt_p(v)
        if column in ("run", "n", "session_days", "days") and v.is_integer():
            return str(int(v))
        if decimals is None:
            decimals = column_decimals(column)
        if decimals is None:
            a = abs(v)
            decimals = 0 if v.is_integer() and a < 1e6 else 1 if a >= 100 else 2 if a >= 1 else 3
        return f"{v:.{decimals}f}"
    return str(value)


def header(column: str) -> str:
    """Column header with its unit."""
    if column in HEADERS:
        return HEADERS[column]
    if column.startswith("se_") and column[3:] in HEADERS:
        return "SE " + HEADERS[column[3:]]
    return column.replace("_", " ")


def is_numeric_column(series: pd.Series) -> bool:
    return pd.api.types.is_numeric_dtype(series) and not pd.api.types.is_bool_dtype(series)


def table_block(df: pd.DataFrame | None, columns: Sequence[str] | None = None, *,
                caption: str = "", paper_columns: Iterable[str] = (), max_rows: int = 60,
                headers: dict[str, str] | None = None, empty: str = "none",
                decimals: dict[str, int] | None = None, align_right: Iterable[str] = ()) -> dict:
    """A DataFrame as a table block: formatted header and cell texts with their CSS classes.

    ``paper_columns`` are shaded as thesis values (shown as transcribed); rows beyond
    ``max_rows`` are summarised in a note (the full table is in the TSV next to the report).
    ``decimals`` overrides the decimals of columns (default :func:`column_decimals`).
    The markup is in ``templates/macros.html.j2`` (macro ``table``).
    """
    out = {"kind": "table", "empty": None, "caption": caption, "head": [], "rows": [],
           "more": 0}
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
        if is_numeric_column(df[c]) and c not in decimals and c not in paper_columns:
            decimals[c] = column_decimals(c, df[c])
    for record in df.head(max_rows).itertuples(index=False, name=None):
        cells = []
        for c, v in zip(cols, record, strict=True):
            classes = (["num"] if numeric[c] else []) + (["paper"] if c in paper_columns else [])
            text = fmt_paper(v) if c in paper_columns else fmt_value(v, c, decimals.get(c))
            cells.append({"text": text, "cls": " ".join(classes)})
        out["rows"].append(cells)
    out["more"] = max(0, len(df) - max_rows)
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


# --- block constructors: a section is a list of these dicts, rendered by macros.html.j2 ------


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


def _unknown_block(kind: str):
    raise ValueError(f"report block of unknown kind {kind!r} (see the macros in "
                     f"{TEMPLATE_DIR / 'macros.html.j2'})")


def render_block(b: dict) -> Markup:
    """One block rendered with the ``block`` macro."""
    return Markup(environment().get_template("macros.html.j2").module.block(b))


def render_section(section: Section) -> Markup:
    """A section rendered with its template."""
    return Markup(environment().get_template(section.template).render(section=section))


def fmt_paper(value) -> str:
    """A transcribed thesis value as printed: numbers without padding (19.27, 90), text as is."""
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            return value
    if isinstance(value, bool | np.bool_):
        return fmt_value(value)
    if isinstance(value, int | np.integer | float | np.floating):
        if math.isnan(float(value)):
            return "–"
        return f"{float(value):.6g}"
    return str(value)


def png_data_uri(png: bytes) -> str:
    """A PNG as a ``data:`` URI."""
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def figure_caption(name: str, section: str = "") -> str:
    """Readable caption of a figure from its name (``HOR/psd.png`` -> ``Fig. 13: ... (HOR)``).

    Known figures get their thesis caption (:data:`FIGURE_CAPTIONS`); others their file name
    with underscores as spaces. A condition (subdirectory or ``_HOR`` suffix) is appended.
    """
    path = Path(name)
    stem = path.stem
    condition = path.parent.name if str(path.parent) not in ("", ".") else ""
    participant = ""
    if re.match(r"^sub-[A-Za-z0-9]+$", stem):  # <group>/<condition>/<participant>.png
        participant, stem = stem, (path.parts[0] if len(path.parts) > 2 else stem)
    m = re.match(r"^(.*)_([A-Z][A-Z0-9_]*)$", stem)
    if not condition and m:
        stem, condition = m.group(1), m.group(2)
    text = next((c for w, c in FIGURE_CAPTIONS if w == f"{section}:{stem.lower()}"), None)
    if text is None:
        text = next((c for w, c in FIGURE_CAPTIONS if ":" not in w and w in stem.lower()), None)
    if text is None:
        text = re.sub(r"[_\-]+", " ", stem).strip()
    if participant:
        text = f"{text}, {participant}"
    return f"{text} ({condition})" if condition else text


def png_size(png: bytes) -> tuple[int, int]:
    """(width, height) of a PNG from its IHDR chunk; (0, 0) if it is not a PNG."""
    if len(png) < 24 or png[:8] != b"\x89PNG\r\n\x1a\n":
        return (0, 0)
    return (int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big"))


class DataURI:
    """The ``data:`` URI of a figure, made when the template writes it (``__html__``): with
    :func:`write_report` streaming the page, one figure's bytes are in memory at a time."""

    __slots__ = ("figure",)

    def __init__(self, figure: Figure):
        self.figure = figure

    def __str__(self) -> str:
        return png_data_uri(self.figure.read())

    def __html__(self) -> str:  # base64 needs no escaping
        return str(self)


def figure_data(fig: Figure, section: str = "") -> dict:
    """One figure for the templates: caption, image source (inlined PNG or the file), links.

    A wide figure (aspect > 1.9) spans the grid."""
    cap = figure_caption(fig.name, section)
    w, h = fig.size() if fig.inline else (0, 0)
    return {"name": fig.name, "caption": cap, "anchor": fig.anchor,
            "src": DataURI(fig) if fig.inline else fig.href,
            "href": fig.href, "svg": fig.svg, "wide": bool(h and w / h > 1.9)}


def figure_group(name: str) -> str:
    """'' for a figure shown in the section, else the group of per-participant figures
    (the first directory of ``group/<condition>/<participant>.png``)."""
    parts = Path(name).parts
    return parts[0] if len(parts) > 2 else ""


GALLERY_PAGE = "gallery.html"


def gallery_groups(figures: Sequence[Figure], section: str = "") -> list[dict]:
    """Per-participant figures by group (``bode``) and condition, for the gallery page."""
    groups: dict[str, dict[str, list]] = {}
    for f in figures:
        g = figure_group(f.name)
        if g and not f.inline:
            cond = Path(f.name).parts[1]
            # the group and the condition are the headings: the caption names the participant
            entry = {**figure_data(f, section), "caption": f"{Path(f.name).stem}, {cond}"}
            groups.setdefault(g, {}).setdefault(cond, []).append(entry)
    return [{"id": f"{section}-{g}" if section else g, "caption": figure_caption(g),
             "n": sum(len(v) for v in conds.values()),
             "conditions": [{"name": c, "figures": v} for c, v in conds.items()]}
            for g, conds in groups.items()]


def figures_block(figures: Sequence[Figure], section: str = "",
                  optional: bool = False) -> dict:
    """A grid of figures, or a note when the stage wrote none (none if ``optional``).

    Per-participant figures (``group/<condition>/<participant>.png``) are not on the page: a
    link leads to their group on the gallery page (:data:`GALLERY_PAGE`).
    """
    main = [figure_data(f, section) for f in figures if f.inline]
    links = [{"caption": g["caption"], "n": g["n"], "href": f"{GALLERY_PAGE}#{g['id']}"}
             for g in gallery_groups(figures, section)]
    return {"kind": "figures", "main": main, "optional": optional, "groups": links}


def figures_html(figures: Sequence[Figure], section: str = "") -> Markup:
    """:func:`figures_block` rendered to HTML."""
    return render_block(figures_block(figures, section))


def assemble(verdict: str, kind: str, parts: Sequence[dict],
             figures: Sequence[Figure], optional: bool = False, main: int = 2,
             section: str = "") -> list[dict]:
    """A section's blocks: the verdict first, the main comparison table (the first ``main``
    parts), the figures, then the rest (details and lists). ``optional``: no note when no
    figures."""
    return ([verdict_block(verdict, kind), *parts[:main],
             figures_block(figures, section, optional), *parts[main:]])


def make_section(section_id: str, blocks: list[dict]) -> Section:
    """The :class:`Section` of one of :data:`SECTIONS`."""
    title, ref = next((t, r) for s, t, r in SECTIONS if s == section_id)
    return Section(section_id, title, ref, list(blocks))


# --------------------------------------------------------------------------------------------
# Summaries of the cohort's tables (pure)
# --------------------------------------------------------------------------------------------


def median_iqr(df: pd.DataFrame, by: Sequence[str], value: str) -> pd.DataFrame:
    """n, median, q25, q75 and range of ``value`` per group ``by``; empty frame if absent."""
    if df is None or value not in df.columns or not set(by) <= set(df.columns):
        return pd.DataFrame()
    g = df.dropna(subset=[value]).groupby(list(by), sort=True)[value]
    out = pd.DataFrame({
        "n": g.size(),
        "median": g.median(),
        "q25": g.quantile(0.25),
        "q75": g.quantile(0.75),
        "min": g.min(),
        "max": g.max(),
    }).reset_index()
    out["IQR"] = out["q75"] - out["q25"]
    return out


STAT_COLUMNS = ("median", "q25", "q75", "IQR", "min", "max", "mean", "std", "sd")
MODEL_ORDER = ("run", "SA", "OSFA")


def stat_decimals(value: str) -> dict[str, int]:
    """Decimals of the summary columns of :func:`median_iqr` for the quantity ``value``."""
    d = column_decimals(value)
    return {c: d for c in STAT_COLUMNS} if d is not None else {}


def format_stats_by_row(df: pd.DataFrame, parameter_column: str = "parameter") -> pd.DataFrame:
    """Summary statistics as text with the decimals of each row's parameter (G 2, tau 3, ...)."""
    out = df.copy()
    for c in STAT_COLUMNS:
        if c in out.columns:
            out[c] = [fmt_value(v, str(p)) for v, p in zip(out[c], out[parameter_column],
                                                           strict=True)]
    return out


def sort_levels(df: pd.DataFrame, config: dict, model_column: str = "model",
                order: Sequence[str] = MODEL_ORDER) -> pd.DataFrame:
    """Rows in config condition order, then ``order`` of the model (or cancellation) column."""
    if df.empty:
        return df
    conds = {c: i for i, c in enumerate(condition_order(df["condition"], config))}
    levels = {m: i for i, m in enumerate(order)}
    key = df["condition"].map(conds) * 1000
    if model_column in df.columns:
        key = key + df[model_column].map(levels).fillna(len(order))
    return df.iloc[np.argsort(key.to_numpy(), kind="stable")].reset_index(drop=True)


def condition_order(values: Iterable[str], config: dict) -> list[str]:
    """Conditions in config order, unknown ones after them (sorted)."""
    configured = list(config.get("conditions", {}) or {})
    values = list(dict.fromkeys(values))
    return [c for c in configured if c in values] + sorted(v for v in values if v not in configured)


def fits_at_bound(fits: pd.DataFrame | None) -> pd.DataFrame:
    """Runs with any ``at_bound_<param>`` true: identifiers, the parameters at a bound, values."""
    if fits is None or fits.empty:
        return pd.DataFrame()
    flags = [c for c in fits.columns if c.startswith("at_bound_")]
    if not flags:
        return pd.DataFrame()
    flag_values = fits[flags].apply(_as_bool)
    hit = flag_values.any(axis=1)
    rows = []
    ids = [c for c in ("participant_id", "session", "run", "condition") if c in fits.columns]
    for i in fits.index[hit]:
        params = [c[len("at_bound_"):] for c in flags if flag_values.at[i, c]]
        values = ", ".join(
            f"{p} = {fmt_value(fits.at[i, p], p)}" for p in params if p in fits.columns
        )
        row = {c: fits.at[i, c] for c in ids}
        row["at bound"] = ", ".join(params)
        row["values"] = values
        if "vaf" in fits.columns:
            row["vaf"] = fits.at[i, "vaf"]
        rows.append(row)
    return pd.DataFrame(rows)


def _as_bool(series: pd.Series) -> pd.Series:
    if pd.api.types.is_bool_dtype(series):
        return series
    return series.astype(str).str.strip().str.lower().isin(("true", "1", "yes"))


def low_vaf_runs(run_parameters: pd.DataFrame | None, threshold: float) -> pd.DataFrame:
    """Identification runs whose own-model VAF is below ``threshold`` %."""
    if run_parameters is None or "vaf" not in run_parameters.columns:
        return pd.DataFrame()
    low = run_parameters[run_parameters["vaf"] < threshold]
    cols = [c for c in ("participant_id", "session", "run", "condition", "G", "omega", "zeta",
                        "tau", "vaf") if c in low.columns]
    return low[cols].sort_values(cols[:4]).reset_index(drop=True)


def design_table(run_index: pd.DataFrame | None) -> pd.DataFrame:
    """Runs found per session, task and condition: analysed, training, excluded."""
    if run_index is None or run_index.empty:
        return pd.DataFrame()
    df = run_index.copy()
    for c in ("session", "task", "condition"):
        if c not in df.columns:
            df[c] = "?"
    df["condition"] = df["condition"].fillna("none")
    training = _as_bool(df["training"]) if "training" in df.columns else pd.Series(False, df.index)
    status = df["status"].astype(str) if "status" in df.columns else pd.Series("ok", df.index)
    df["_analysed"] = (~training) & (status == "ok")
    df["_training"] = training & (status == "ok")
    df["_excluded"] = status != "ok"
    g = df.groupby(["session", "task", "condition"], sort=True)
    out = pd.DataFrame({
        "participants": g["participant_id"].nunique() if "participant_id" in df else g.size(),
        "analysed runs": g["_analysed"].sum().astype(int),
        "training runs": g["_training"].sum().astype(int),
        "excluded runs": g["_excluded"].sum().astype(int),
    }).reset_index()
    return out


def gain_sweep_optimum(sweep: pd.DataFrame | None) -> pd.DataFrame:
    """Per condition: the gain with the smallest endpoint SD and its decrease w.r.t. G = 0."""
    if sweep is None or not {"condition", "G", "sd_mm"} <= set(sweep.columns):
        return pd.DataFrame()
    rows = []
    for cond, d in sweep.groupby("condition", sort=True):
        d = d.sort_values("G")
        best = d.loc[d["sd_mm"].idxmin()]
        off = d.loc[d["G"].abs().idxmin()]
        decrease = 100.0 * (off["sd_mm"] - best["sd_mm"]) / off["sd_mm"] if off["sd_mm"] else np.nan
        rows.append({"condition": cond, "G": float(best["G"]), "sd_mm": float(best["sd_mm"]),
                     "sd_off_mm": float(off["sd_mm"]), "decrease_pct": float(decrease)})
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------------------------
# Thesis values (resources/paper)
# --------------------------------------------------------------------------------------------

VALUE_COLUMNS = ("value", "median", "r", "relative_spread_pct", "share_pct")
RELATION_PREFIX = {"=": "", "≈": "≈ ", ">": "> ", "≥": "≥ ", "<": "< ", "≤": "≤ "}


def format_reported(row: pd.Series) -> str:
    """A row of ``reported_values.tsv`` as text: ``90``, ``≈ 7``, ``> 90``, ``85–90``."""
    relation = str(row.get("relation", "=")).strip()
    if relation == "range" or _missing(row.get("value")):
        lo, hi = row.get("value_low"), row.get("value_high")
        if _missing(lo) or _missing(hi):
            return NOT_TRANSCRIBED
        return f"{fmt_paper(lo)}–{fmt_paper(hi)}"
    return RELATION_PREFIX.get(relation, relation + " ") + fmt_paper(row["value"])


def reported_rows(df: pd.DataFrame | None, quantity: str, condition: str | None = None,
                  model: str | None = None) -> pd.DataFrame:
    """Rows of ``reported_values.tsv`` for a quantity key (spec: resources/paper/README.md).

    ``condition`` also matches the thesis' ``both`` (a statement for HOR and VER) and ``model``
    matches exactly; a row for the very condition wins over a ``both`` row.
    """
    if df is None or df.empty or "quantity" not in df.columns:
        return pd.DataFrame()
    rows = df[df["quantity"].astype(str) == quantity]
    if condition is not None and "condition" in rows.columns:
        cond = rows["condition"].astype(str)
        rows = rows[cond.isin([condition, "both"])]
        rows = rows.iloc[np.argsort((rows["condition"].astype(str) != condition).to_numpy(),
                                    kind="stable")]
    if model is not None and "model" in rows.columns:
        rows = rows[rows["model"].astype(str) == model]
    return rows


def paper_value(df: pd.DataFrame | None, quantity: str, condition: str | None = None,
                model: str | None = None) -> str:
    """The thesis value of a quantity as text: 'not transcribed' without a thesis table,
    'not in the thesis (extension)' for a model the thesis does not have (run, adaptive),
    'not stated as a number in the thesis' for another quantity the table lacks."""
    rows = reported_rows(df, quantity, condition, model)
    if rows.empty:
        if df is None or df.empty:
            return NOT_TRANSCRIBED
        return EXTENSION if model in EXTENSION_MODELS else NOT_STATED
    return format_reported(rows.iloc[0])


def _missing(v) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v)) or (isinstance(v, str) and not v)


def paper_long(df: pd.DataFrame | None, value_name: str = "value") -> pd.DataFrame:
    """A thesis table in long form: key columns (text) + ``value_name``.

    Wide tables (one numeric column per parameter, e.g. Table 3 as condition | G | omega ...)
    are melted with the numeric column names as ``parameter``.
    """
    if df is None or df.empty:
        return pd.DataFrame()
    df = df.drop(columns=[c for c in ("source", "page", "note", "notes") if c in df.columns])
    for c in VALUE_COLUMNS:
        if c in df.columns and is_numeric_column(df[c]):
            return df.rename(columns={c: value_name})
    keys = [c for c in df.columns if not is_numeric_column(df[c])]
    return df.melt(id_vars=keys, var_name="parameter", value_name=value_name)


def compare(cohort: pd.DataFrame, paper: pd.DataFrame | None, keys: Sequence[str],
            value: str, paper_value_name: str = PAPER_LABEL) -> pd.DataFrame:
    """``cohort`` with a thesis column joined on the ``keys`` the thesis table also has.

    Without a thesis table every value is 'not transcribed'; a key the table lacks is 'not
    stated as a number in the thesis'.
    """
    out = cohort.copy()
    long = paper_long(paper, "_paper")
    shared = [k for k in keys if k in long.columns and k in out.columns]
    if long.empty or not shared or "_paper" not in long.columns:
        out[paper_value_name] = NOT_TRANSCRIBED
        return out
    long = long[shared + ["_paper"]].copy()
    for k in shared:
        long[k] = long[k].astype(str)
    long = long.drop_duplicates(subset=shared)
    keyed = out[shared].astype(str)
    merged = keyed.merge(long, on=shared, how="left")
    out[paper_value_name] = [
        NOT_STATED if _missing(v) else fmt_paper(v) for v in merged["_paper"]
    ]
    return out


def fit_limits_compare(limits: pd.DataFrame, paper: pd.DataFrame | None
                       ) -> tuple[pd.DataFrame, list[str]]:
    """Config fit limits (parameter, lower, upper, initial) beside the thesis' Table 2."""
    cols = ["lower", "upper", "initial"]
    names = [f"thesis {c}" for c in cols]
    out = limits.copy()
    if paper is None or "parameter" not in paper.columns:
        out["thesis Table 2"] = NOT_TRANSCRIBED
        return out, ["thesis Table 2"]
    p = paper.set_index(paper["parameter"].astype(str))
    for c, n in zip(cols, names, strict=True):
        out[n] = [fmt_paper(p.at[k, c]) if k in p.index and c in p.columns else NOT_TRANSCRIBED
                  for k in out["parameter"].astype(str)]
    return out, names


def appendix_b_summary(df: pd.DataFrame | None) -> pd.DataFrame:
    """Median of the Appendix B per-run estimates per condition and parameter (long form).

    Accepts the wide transcription (``G_HOR``, ``w_VER``, ...) or a long one with
    ``condition`` and parameter columns.
    """
    if df is None or df.empty:
        return pd.DataFrame()
    rename = {"w": "omega", "z": "zeta", "t": "tau", "G": "G"}
    rows = []
    wide = [c for c in df.columns if re.match(r"^(G|w|z|t|omega|zeta|tau)_[A-Za-z0-9]+$", c)]
    if wide:
        for c in wide:
            p, cond = c.split("_", 1)
            vals = pd.to_numeric(df[c], errors="coerce").dropna()
            rows.append({"condition": cond, "parameter": rename.get(p, p),
                         "median": float(vals.median()) if len(vals) else np.nan,
                         "n": int(len(vals))})
    elif "condition" in df.columns:
        for p in ("G", "omega", "zeta", "tau"):
            if p in df.columns:
                for cond, d in df.groupby("condition"):
                    vals = pd.to_numeric(d[p], errors="coerce").dropna()
                    rows.append({"condition": cond, "parameter": p, "median": vals.median(),
                                 "n": int(len(vals))})
    return pd.DataFrame(rows)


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


# --------------------------------------------------------------------------------------------
# The cohort's headline numbers and how they compare with the thesis (pure)
# --------------------------------------------------------------------------------------------

#: Relative tolerances of :func:`judge`: "yes" within the first, "partly" within the second.
TOLERANCE = (0.10, 0.25)
#: |r - r_thesis| for "yes" and (same sign) "partly" (:func:`judge_r`).
R_TOLERANCE = (0.15, 0.30)
OUTCOMES = ("yes", "partly", "no", "n/a")
#: Scorecard outcome -> verdict box style.
OUTCOME_STYLE = {"yes": "ok", "partly": "partly", "no": "bad", "n/a": "skip"}
SCORECARD_RULE = (
    "Reproduced? yes: within 10 % of a value the thesis gives as “=” or “≈”, beyond a “>” or "
    "“<” bound, or inside a range; partly: within 25 % of the value, or within 10 % of the bound "
    "or of the range's nearer end; no: otherwise. A claim over several conditions or models "
    "takes its worst outcome. Hypotheses: yes if the verdict is the thesis' verdict, partly if "
    "one of the two is “partially accepted”, no otherwise. Correlations: yes if |r − r_thesis| "
    "≤ 0.15, partly if r has the thesis' sign and |r − r_thesis| ≤ 0.30. Table 3: yes if every "
    "relative spread is within 25 % of the thesis' value, partly if at least half are."
)


def judge(value: float, row: pd.Series | None, tolerance: tuple[float, float] = TOLERANCE
          ) -> str:
    """Whether a cohort value reproduces a ``reported_values.tsv`` row (:data:`SCORECARD_RULE`).

    Returns "yes", "partly", "no", or "n/a" (no value or no thesis value).
    """
    if row is None or value is None or not np.isfinite(value):
        return "n/a"
    yes, partly = tolerance
    relation = str(row.get("relation", "=")).strip()
    if relation == "range" or _missing(row.get("value")):
        lo, hi = row.get("value_low"), row.get("value_high")
        if _missing(lo) or _missing(hi):
            return "n/a"
        lo, hi = float(lo), float(hi)
        if lo <= value <= hi:
            return "yes"
        bound = lo if value < lo else hi
        return "partly" if abs(value - bound) <= yes * abs(bound) else "no"
    v = float(row["value"])
    if relation in (">", "≥", "<", "≤"):
        beyond = value > v if relation in (">", "≥") else value < v
        if beyond or value == v:
            return "yes"
        return "partly" if abs(value - v) <= yes * abs(v) else "no"
    d = abs(value - v)
    scale = abs(v) if v else 1.0
    return "yes" if d <= yes * scale else "partly" if d <= partly * scale else "no"


def judge_r(r: float, r_thesis: float, tolerance: tuple[float, float] = R_TOLERANCE) -> str:
    """A correlation against the thesis' r: yes, partly (same sign), no; n/a if missing."""
    if r is None or r_thesis is None or not (np.isfinite(r) and np.isfinite(r_thesis)):
        return "n/a"
    d = abs(r - r_thesis)
    if d <= tolerance[0]:
        return "yes"
    return "partly" if d <= tolerance[1] and np.sign(r) == np.sign(r_thesis) else "no"


def judge_verdict(verdict: str, thesis: str | None) -> str:
    """A hypothesis verdict against the thesis' (:data:`SCORECARD_RULE`)."""
    if not verdict or not thesis:
        return "n/a"
    if verdict == thesis:
        return "yes"
    return "partly" if "partially" in verdict + thesis else "no"


def worst(outcomes: Iterable[str]) -> str:
    """The worst of several outcomes ("n/a" only if all are)."""
    known = [o for o in outcomes if o != "n/a"]
    return max(known, key=OUTCOMES.index) if known else "n/a"


def first_row(df: pd.DataFrame | None, quantity: str, condition: str | None = None,
              model: str | None = None) -> pd.Series | None:
    """The first ``reported_values.tsv`` row of a quantity (see :func:`reported_rows`)."""
    rows = reported_rows(df, quantity, condition, model)
    return None if rows.empty else rows.iloc[0]


def vaf_medians(model_vaf: pd.DataFrame | None) -> dict[tuple[str, str], float]:
    """(condition, model) -> median VAF [%] over identification runs (the statistic of Fig. 11)."""
    if model_vaf is None or model_vaf.empty:
        return {}
    return {k: float(v) for k, v in
            model_vaf.groupby(["condition", "model"])["vaf"].median().items()}


def participant_means(pursuit: pd.DataFrame | None) -> pd.DataFrame:
    """Mean, SD and number of runs of the pursuit reduction per participant, condition, model."""
    if pursuit is None or not {"participant_id", "condition", "model"} <= set(pursuit.columns):
        return pd.DataFrame()
    return (pursuit.groupby(["participant_id", "condition", "model"])["reduction_pct"]
            .agg(["mean", "std", "count"]).reset_index())


def pursuit_medians(pursuit: pd.DataFrame | None) -> dict[tuple[str, str], float]:
    """(condition, model) -> median over participants of their mean reduction [%] (Fig. 14, H1)."""
    per = participant_means(pursuit)
    if per.empty:
        return {}
    return {k: float(v) for k, v in per.groupby(["condition", "model"])["mean"].median().items()}


def step_participant_means(step: pd.DataFrame | None) -> pd.DataFrame:
    """Endpoint SD [mm] per participant, condition, endpoint and cancellation, mean over runs
    (the points of Fig. 17)."""
    if step is None or step.empty:
        return pd.DataFrame()
    keys = [c for c in ("participant_id", "condition", "endpoint", "cancellation") if c in step]
    return step.groupby(keys)["sd_mm"].mean().reset_index()


def step_medians(step: pd.DataFrame | None) -> dict[tuple[str, str], float]:
    """(condition, cancellation) -> median of the participant × endpoint means [mm] (Fig. 17)."""
    per = step_participant_means(step)
    if per.empty:
        return {}
    return {k: float(v) for k, v in
            per.groupby(["condition", "cancellation"])["sd_mm"].median().items()}


def gain_optimum(optimum: pd.DataFrame | None, sweep: pd.DataFrame | None) -> pd.DataFrame:
    """Per condition: the optimal OSFA gain, the SD there and with cancellation off, and the
    decrease [%] (cancellation/gain_optimum.tsv; computed from the sweep if it is absent)."""
    if optimum is not None and {"condition", "G_opt", "sd_opt_mm", "sd_off_mm"} <= set(optimum):
        if "endpoint_sd" in optimum:  # one row per definition: the configured one comes first
            optimum = optimum[optimum["endpoint_sd"] == optimum["endpoint_sd"].iloc[0]]
        out = pd.DataFrame({"condition": optimum["condition"].astype(str),
                            "G": optimum["G_opt"].astype(float),
                            "sd_mm": optimum["sd_opt_mm"].astype(float),
                            "sd_off_mm": optimum["sd_off_mm"].astype(float)})
        out["decrease_pct"] = 100.0 * (out["sd_off_mm"] - out["sd_mm"]) / out["sd_off_mm"]
        return out
    return gain_sweep_optimum(sweep)


def table4_r(corr: pd.DataFrame | None, x: str, y: str, condition: str) -> float:
    """r of (x, y, condition) in the table4 rows of stats/correlations.tsv (NaN if absent)."""
    if corr is None or not {"x", "y", "condition", "r"} <= set(corr.columns):
        return float("nan")
    sel = corr[(corr["x"] == x) & (corr["y"] == y) & (corr["condition"].astype(str) == condition)]
    if "analysis" in sel.columns:
        sel = sel[sel["analysis"] == "table4"]
    return float(sel["r"].iloc[0]) if len(sel) else float("nan")


def _fmt(v: float, unit: str = "", decimals: int = 1) -> str:
    if v is None or not np.isfinite(v):
        return "–"
    return f"{v:.{decimals}f}" + (f" {unit}" if unit else "")


def _per(items: Sequence[tuple[str, str]]) -> str:
    """'HOR 90, VER > 90'."""
    return ", ".join(f"{k} {v}" for k, v in items)


def scorecard_rows(ctx: ReportContext) -> list[dict]:
    """One row per headline claim of the thesis: claim, thesis value, this cohort's value,
    reproduced (yes / partly / no / n/a by :data:`SCORECARD_RULE`), section anchor, note."""
    reported = ctx.paper.get("reported_values")
    conds = list(ctx.config.get("conditions", {}) or ["HOR", "VER"])
    rows: list[dict] = []

    def add(claim, source, thesis, cohort, outcome, section, note=""):
        rows.append({"claim": claim, "source": source, "thesis": thesis, "cohort": cohort,
                     "outcome": outcome, "section": section, "note": note})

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
        add(f"{h}: {text}", "Part I, V", thesis_v.get(h, NOT_TRANSCRIBED),
            v or ("not tested (no evaluation session)" if not ctx.has_evaluation else "–"),
            judge_verdict(v, thesis_v.get(h)), "hypotheses")

    # Fig. 11: median VAF over runs
    vaf = vaf_medians(ctx.table("identification/model_vaf"))
    for model in ("SA", "OSFA"):
        outs = [judge(vaf.get((c, model), np.nan), first_row(reported, "vaf_median_pct", c, model))
                for c in conds]
        add(f"Fig. 11: median VAF of the {model} models (over runs)", "IV.A.1",
            _per((c, paper_value(reported, "vaf_median_pct", c, model) + " %") for c in conds),
            _per((c, _fmt(vaf.get((c, model), np.nan), "%")) for c in conds),
            worst(outs), "identification")

    # Table 3
    spread = ctx.table("identification/relative_spread")
    paper3 = paper_long(ctx.paper.get("table3_relative_spread"), "thesis")
    if spread is not None and not paper3.empty and {"condition", "parameter"} <= set(paper3):
        m = spread.merge(paper3[["condition", "parameter", "thesis"]], on=["condition", "parameter"])
        m = m[np.isfinite(m["thesis"].astype(float))]
        close = (abs(m["relative_spread_pct"] - m["thesis"]) <= TOLERANCE[1] * m["thesis"].abs())
        n, k = len(m), int(close.sum())
        outcome = "n/a" if n == 0 else "yes" if k == n else "partly" if 2 * k >= n else "no"
        add("Table 3: relative spread (SD/mean) of the SA parameters", "IV.A.2",
            f"{n} values, {min(m['thesis']):.1f}–{max(m['thesis']):.1f} %" if n else NOT_TRANSCRIBED,
            f"{k} of {n} within 25 % of the thesis' value", outcome, "identification")
    else:
        add("Table 3: relative spread (SD/mean) of the SA parameters", "IV.A.2",
            NOT_TRANSCRIBED if paper3.empty else "–", "–", "n/a", "identification")

    # Table 4: BDFT share ~ G
    corr = ctx.table("stats/correlations")
    paper4 = ctx.paper.get("table4_correlations")
    r_thesis = {}
    if paper4 is not None and {"row_variable", "column_variable", "condition", "r"} <= set(paper4):
        sel = paper4[(paper4["row_variable"] == "fd_variance_share")
                     & (paper4["column_variable"] == "G")]
        r_thesis = {str(c): float(r) for c, r in zip(sel["condition"], sel["r"], strict=True)}
    r_cohort = {c: table4_r(corr, "bdft_identification_pct", "G", c) for c in conds}
    add("Table 4: correlation of the BDFT share with G_BDFT", "IV.A.3",
        _per((c, f"r = {r_thesis[c]:.2f}" if c in r_thesis else NOT_TRANSCRIBED) for c in conds),
        _per((c, f"r = {_fmt(r_cohort[c], '', 2)}") for c in conds),
        worst(judge_r(r_cohort[c], r_thesis.get(c, np.nan)) for c in conds), "between-subject",
        "the thesis reports r without a multiple-comparison correction")

    if not ctx.has_evaluation:
        for claim, source, section in (
                ("Fig. 14: median pursuit reduction (participant means)", "IV.B", "pursuit"),
                ("Fig. 17: endpoint SD, cancellation on vs off", "IV.C.1", "step"),
                ("Fig. 18: optimal OSFA gain of the step task", "IV.C.2", "gain-sweep")):
            add(claim, source, "", SKIPPED_NO_EVALUATION, "n/a", section)
        return rows

    # Fig. 14: median of participant means
    red = pursuit_medians(ctx.table("cancellation/pursuit"))
    for model in ("SA", "OSFA"):
        q = "pursuit_reduction_median_pct"
        outs = [judge(red.get((c, model), np.nan), first_row(reported, q, c, model)) for c in conds]
        add(f"Fig. 14: median pursuit reduction, {model} (median of participant means)", "IV.B",
            _per((c, paper_value(reported, q, c, model) + " %") for c in conds),
            _per((c, _fmt(red.get((c, model), np.nan), "%")) for c in conds), worst(outs),
            "pursuit")

    # Fig. 17: endpoint SD medians and the on/off ratio
    sd = step_medians(ctx.table("cancellation/step_endpoints"))
    q = "step_endpoint_sd_median_mm"
    for label, levels in (("cancellation off", ("off",)), ("SA and OSFA cancellation", ("SA", "OSFA"))):
        outs = [judge(sd.get((c, m), np.nan), first_row(reported, q, c, m))
                for c in conds for m in levels]
        add(f"Fig. 17: median endpoint SD, {label}", "IV.C.1",
            _per((c, paper_value(reported, q, c, levels[0]) + " mm") for c in conds),
            _per((f"{c} {m}" if len(levels) > 1 else c, _fmt(sd.get((c, m), np.nan), "mm", 2))
                 for c in conds for m in levels), worst(outs), "step")
    ratio = {(c, m): sd.get((c, m), np.nan) / sd.get((c, "off"), np.nan)
             for c in conds for m in ("SA", "OSFA")}
    outs, thesis_txt, notes = [], [], []
    for c in conds:
        discussion = first_row(reported, "step_endpoint_sd_ratio_on_over_off", c, "SA")
        on, off = first_row(reported, q, c, "SA"), first_row(reported, q, c, "off")
        fig17 = (float(on["value"]) / float(off["value"]) if on is not None and off is not None
                 and not _missing(on["value"]) and not _missing(off["value"]) else np.nan)
        disc = float(discussion["value"]) if discussion is not None else np.nan
        for m in ("SA", "OSFA"):
            o_disc = judge(ratio[c, m], discussion)
            o_fig = judge(ratio[c, m], pd.Series({"value": fig17, "relation": "≈"}))
            outs.append(o_disc if o_disc == "yes" or not np.isfinite(fig17)
                        else "partly" if o_fig == "yes" else worst([o_disc, o_fig]))
        contradicts = (np.isfinite(fig17) and np.isfinite(disc)
                       and abs(fig17 - disc) > TOLERANCE[1] * disc)
        if contradicts:
            notes.append(f"{c}: Fig. 17's text gives "
                         f"≈ {fmt_paper(on['value'])} vs ≈ {fmt_paper(off['value'])} mm "
                         f"(ratio {fig17:.1f}), the Discussion “{fmt_paper(disc)} times”")
            thesis_txt.append((c, f"≈ {fmt_paper(disc)} (Discussion) or {fig17:.1f} (Fig. 17)"))
        else:
            thesis_txt.append((c, f"≈ {fmt_paper(disc)}" if np.isfinite(disc) else NOT_TRANSCRIBED))
    add("Fig. 17 / Discussion: endpoint SD with cancellation ÷ without", "IV.C.1, V",
        _per(thesis_txt), _per((f"{c} {m}", _fmt(v, "", 2)) for (c, m), v in ratio.items()),
        worst(outs), "step", ("the thesis contradicts itself. " + "; ".join(notes)) if notes else "")

    # Fig. 18
    opt = gain_optimum(ctx.table("cancellation/gain_optimum"), ctx.table("cancellation/gain_sweep"))
    og = opt.set_index("condition") if not opt.empty else pd.DataFrame()
    g = {c: float(og.at[c, "G"]) if c in og.index else np.nan for c in conds}
    dec = {c: float(og.at[c, "decrease_pct"]) if c in og.index else np.nan for c in conds}
    add("Fig. 18: optimal OSFA gain G_BDFT of the step task", "IV.C.2",
        _per((c, paper_value(reported, "gain_sweep_optimal_gain", c, "OSFA")) for c in conds)
        + " mm/(m/s²)", _per((c, _fmt(g[c], "", 1)) for c in conds) + " mm/(m/s²)",
        worst(judge(g[c], first_row(reported, "gain_sweep_optimal_gain", c, "OSFA"))
              for c in conds), "gain-sweep")
    add("Fig. 18: decrease of the endpoint SD at the optimum vs cancellation off", "IV.C.2",
        _per((c, paper_value(reported, "gain_sweep_sd_decrease_vs_off_pct", c, "OSFA") + " %")
             for c in conds), _per((c, _fmt(dec[c], "%")) for c in conds),
        worst(judge(dec[c], first_row(reported, "gain_sweep_sd_decrease_vs_off_pct", c, "OSFA"))
              for c in conds), "gain-sweep")
    return rows


def section_scorecard(ctx: ReportContext) -> Section:
    """The headline: one row per thesis claim, reproduced or not (``sections/scorecard.html.j2``)."""
    rows = scorecard_rows(ctx)
    counts = {o: sum(r["outcome"] == o for r in rows) for o in OUTCOMES}
    return Section("scorecard", "Headline: does this cohort reproduce the thesis?",
                   ref="IV, V", template="sections/scorecard.html.j2", nav="Scorecard",
                   data={"rows": rows, "counts": counts, "rule": SCORECARD_RULE,
                         "paper_label": PAPER_LABEL})


# --------------------------------------------------------------------------------------------
# Sections
# --------------------------------------------------------------------------------------------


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
        design_intro = para(f"{len(found)} participants ({', '.join(found)}); sessions "
                            f"{', '.join(sessions) or '–'}; {len(run_index)} runs in the run index.")
    else:
        design_intro = note("qc/run_index.tsv not available.")
    excluded = ctx.table("qc/excluded_runs")
    if excluded is None or excluded.empty:
        excl = [para("No run was excluded.")]
    else:
        excl = [flag(f"{len(excluded)} run(s) excluded (config on_invalid_run = "
                     f"{ctx.config.get('on_invalid_run', 'error')}):"), table_block(excluded)]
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


def qc_repairs(run_index: pd.DataFrame | None) -> pd.DataFrame:
    """Runs whose tolerant QC repaired or flagged something (qc/run_index.tsv): bridged
    lift-offs (n_liftoffs, liftoff_s) or touches at the screen edge (edge_fraction)."""
    cols = ["participant_id", "session", "run", "condition", "n_liftoffs", "liftoff_s",
            "edge_fraction"]
    if run_index is None or not {"n_liftoffs", "edge_fraction"} <= set(run_index.columns):
        return pd.DataFrame(columns=cols)
    ok = run_index[run_index["status"] == "ok"]
    hit = ok[(ok["n_liftoffs"].fillna(0) > 0) | (ok["edge_fraction"].fillna(0) > 0)]
    return hit[[c for c in cols if c in hit.columns]].reset_index(drop=True)


def qc_repair_blocks(run_index: pd.DataFrame | None, qc: dict) -> list[dict]:
    """Report blocks of the tolerant QC (docs/import.md section 3): its limits and every
    valid run with a bridged lift-off or a touch at the screen edge."""
    limits = (f"lift-offs of at most {fmt_value(qc.get('max_liftoff_s', 0.25))} s bridged, "
              f"together at most {fmt_value(100 * qc.get('max_liftoff_fraction', 0.01))} % of "
              f"a window; at most {fmt_value(100 * qc.get('max_edge_fraction', 0.02))} % of a "
              f"window at the screen edge (config qc)")
    blocks = [h3("Repairs and flags of the QC (qc/run_index.tsv)"), para(limits)]
    repairs = qc_repairs(run_index)
    if run_index is None or "n_liftoffs" not in run_index.columns:
        blocks.append(note("qc/run_index.tsv has no QC repair columns."))
    elif repairs.empty:
        blocks.append(para("No run needed a repair: no lift-off in a measurement window and "
                           "no touch at the screen edge."))
    else:
        n_lift = int((repairs["n_liftoffs"] > 0).sum())
        n_edge = int((repairs["edge_fraction"] > 0).sum())
        blocks.append(flag(f"{n_lift} run(s) with bridged lift-offs "
                           f"({fmt_value(float(repairs['liftoff_s'].sum()))} s in all), "
                           f"{n_edge} run(s) with the touch at the screen edge "
                           f"(at most {fmt_value(100 * float(repairs['edge_fraction'].max()))} "
                           f"% of a window):"))
        blocks.append(table_block(repairs, max_rows=200))
    return blocks


def diagnostics_blocks(ctx: ReportContext) -> list[dict]:
    """Report blocks of the plausibility diagnostics (docs/import.md section 5): the diagnosed
    participants, how the OSFA treats them (models.osfa_exclude_diagnosed), every fired check."""
    table = ctx.table("identification/diagnostics")
    flagged = ctx.table("identification/diagnosed")
    exclude = ctx.config.get("models", {}).get("osfa_exclude_diagnosed", True)
    blocks = [h3("Plausibility diagnostics (identification/diagnostics.tsv)")]
    if table is None:
        return blocks + [note("identification/diagnostics.tsv not available.")]
    if table.empty:
        return blocks + [para("No run looks like a flipped axis, a unit error or a clock "
                              "offset.")]
    if flagged is not None and not flagged.empty:
        blocks.append(flag(f"{len(flagged)} participant-condition(s) diagnosed (half or more "
                           f"of their runs): "
                           + ("left out of the OSFA average" if exclude else
                              "averaged into the OSFA as they are")
                           + " (config models.osfa_exclude_diagnosed)."))
        blocks.append(table_block(flagged, max_rows=200))
    else:
        blocks.append(para("Single runs are flagged below; no participant is diagnosed (that "
                           "needs half or more of a condition's runs)."))
    blocks.append(details(f"Every fired check ({len(table)})", table_block(table, max_rows=500)))
    return blocks


def identification_verdict(ctx: ReportContext, vaf: dict[tuple[str, str], float]
                           ) -> tuple[str, str]:
    """Fig. 11 verdict: medians over runs, SA vs OSFA, each against the thesis' statement."""
    reported = ctx.paper.get("reported_values")
    conds = condition_order([c for c, _ in vaf], ctx.config)
    bits = [f"{c} SA {_fmt(vaf.get((c, 'SA'), np.nan), '%')}, OSFA "
            f"{_fmt(vaf.get((c, 'OSFA'), np.nan), '%')}" for c in conds]
    better = all(vaf.get((c, "SA"), np.nan) >= vaf.get((c, "OSFA"), np.nan) for c in conds)
    comparisons, outcomes = [], []
    for model in ("SA", "OSFA"):
        thesis = paper_value(reported, "vaf_median_pct", conds[0] if conds else None, model)
        outs = {c: judge(vaf.get((c, model), np.nan),
                         first_row(reported, "vaf_median_pct", c, model)) for c in conds}
        outcomes += outs.values()
        row = first_row(reported, "vaf_median_pct", conds[0] if conds else None, model)
        hi = row.get("value_high") if row is not None else None
        above = [c for c in conds if outs[c] != "yes" and not _missing(hi)
                 and vaf.get((c, model), np.nan) > float(hi)]
        if row is None:
            comparisons.append(f"{model}: thesis value {NOT_TRANSCRIBED}")
        elif all(o == "yes" for o in outs.values()):
            comparisons.append(f"{model} within the thesis' {thesis} %")
        elif above:
            comparisons.append(f"{model} above the thesis' {thesis} % in {', '.join(above)} "
                               "(this cohort's models fit better than the thesis')")
        else:
            comparisons.append(f"{model} outside the thesis' {thesis} % in "
                               + ", ".join(c for c in conds if outs[c] != "yes"))
    order = ("SA fits at least as well as OSFA, as in the thesis" if better
             else "OSFA fits better than SA somewhere, unlike the thesis")
    text = ("median VAF over runs: " + "; ".join(bits) + f" — {order}; "
            + "; ".join(comparisons))
    outcome = worst(outcomes) if better else "no"
    return text, OUTCOME_STYLE[outcome]


def section_identification(ctx: ReportContext) -> Section:
    """Fig. 11 (VAF of SA/OSFA), Fig. 12 (parameters), Table 3; fits at a bound, low VAF."""
    parts: list[dict] = []
    reported = ctx.paper.get("reported_values")
    model_vaf = ctx.table("identification/model_vaf")
    vaf = median_iqr(model_vaf, ["condition", "model"], "vaf")
    verdict, kind = "identification tables not available", "bad"
    if not vaf.empty:
        vaf = sort_levels(vaf, ctx.config)
        vaf["thesis median"] = [
            paper_value(reported, "vaf_median_pct", str(r.condition), str(r.model))
            for r in vaf.itertuples()
        ]
        vaf["thesis IQR"] = [
            paper_value(reported, "vaf_iqr_pct", str(r.condition), str(r.model))
            for r in vaf.itertuples()
        ]
        parts.append(h3("Model validation (Fig. 11): VAF [%], statistics over runs"))
        parts.append(table_block(
            vaf, ["condition", "model", "n", "median", "q25", "q75", "IQR", "min", "max",
                  "thesis median", "thesis IQR"],
            paper_columns=["thesis median", "thesis IQR"], decimals=stat_decimals("vaf"),
            caption=f"this cohort vs {PAPER_LABEL}; VAF of the disturbance-frequency part of the input"))
        verdict, kind = identification_verdict(ctx, vaf_medians(model_vaf))

    run_params = ctx.table("identification/run_parameters")
    if run_params is not None:
        params = [p for p in ("G", "omega", "zeta", "tau", "vaf") if p in run_params.columns]
        long = run_params.melt(id_vars=["condition"], value_vars=params, var_name="parameter")
        summary = median_iqr(long, ["condition", "parameter"], "value")
        summary = sort_levels(summary, ctx.config, "parameter", params)
        summary = format_stats_by_row(summary)
        summary["parameter"] = summary["parameter"].map(header)
        paper_b = appendix_b_summary(ctx.paper.get("appendix_b_parameters"))
        if not paper_b.empty:
            paper_b = paper_b.assign(parameter=paper_b["parameter"].map(header))
            summary = compare(summary, paper_b.rename(columns={"median": "value"}),
                              ["condition", "parameter"], "", "thesis median (App. B)")
        else:
            summary["thesis median (App. B)"] = NOT_TRANSCRIBED
        parts.append(h3("Per-run parameter estimates (Fig. 12, Appendix B)"))
        parts.append(table_block(
            summary.drop(columns=["IQR"]), paper_columns=["thesis median (App. B)"],
            align_right=STAT_COLUMNS,
            headers={"median": "median", "q25": "q25", "q75": "q75"},
            caption=f"identification runs of this cohort vs the per-run estimates of Appendix B ({PAPER_LABEL})"))

    models = ctx.table("identification/models")
    if models is not None:
        cols = [c for c in ("level", "participant_id", "condition", "G", "omega", "zeta", "tau",
                            "diagnosed", "excluded_participants", "diagnosed_in")
                if c in models.columns]
        sort = [c for c in ("level", "condition", "participant_id") if c in models.columns]
        parts.append(details("SA and OSFA model parameters "
                             f"(identification/models.tsv, {len(models)} models)",
                             table_block(models.sort_values(sort)[cols], max_rows=200)))

    spread = ctx.table("identification/relative_spread")
    if spread is not None:
        table3 = compare(spread, ctx.paper.get("table3_relative_spread"),
                         ["condition", "parameter"], "relative_spread_pct",
                         "thesis Table 3 [%]")
        table3 = format_stats_by_row(table3)
        table3["parameter"] = table3["parameter"].map(header)
        parts.append(h3("Relative spread of the SA parameters (Table 3)"))
        parts.append(table_block(table3, paper_columns=["thesis Table 3 [%]"], align_right=STAT_COLUMNS,
                                caption=f"SD / mean of the SA parameters; {PAPER_LABEL} shaded"))

    fit_cfg = ctx.config.get("fit", {})
    structure = ctx.config.get("model", {}).get("structure", "gain_msd_delay")
    limits = ctx.config.get("model", {}).get("structures", {}).get(structure)
    if limits:
        lim = pd.DataFrame({"parameter": limits["parameters"], "lower": limits["lower"],
                            "upper": limits["upper"], "initial": limits["initial"]})
        lim, paper_cols = fit_limits_compare(
            lim, ctx.paper.get("table2_fit_limits" if structure == "gain_msd_delay"
                               else "table5_3_fit_limits"))
        lim["parameter"] = lim["parameter"].map(header)
        parts.append(details("Fit limits used (config model.structures; Table 2)",
                             table_block(lim, paper_columns=paper_cols)))

    at_bound = fits_at_bound(ctx.table("identification/fits"))
    parts.append(h3("Fits at a bound"))
    if ctx.table("identification/fits") is None:
        parts.append(note("the participants' fits (identification/batches/*/<id>_fits.tsv) are not available."))
    elif at_bound.empty:
        parts.append(para("No fitted parameter is at a bound of the fit limits."))
    else:
        parts.append(flag(f"{len(at_bound)} run(s) have a parameter at a bound "
                          f"(tolerance {fit_cfg.get('bound_tolerance', 0.001)} of the range); "
                          "their estimates are limited by the fit, not by the data."))
        parts.append(table_block(at_bound, max_rows=200))

    threshold = float(fit_cfg.get("low_vaf_pct", 70.0))
    low = low_vaf_runs(run_params, threshold)
    parts.append(h3(f"Runs with VAF below {fmt_value(threshold)} % (config fit.low_vaf_pct)"))
    if run_params is None:
        parts.append(note("identification/run_parameters.tsv not available."))
    elif low.empty:
        parts.append(para("None."))
    else:
        parts.append(flag(f"{len(low)} run(s) with a low VAF:"))
        parts.append(table_block(low, max_rows=200))
    parts += diagnostics_blocks(ctx)
    parts.append(paper_section_details(ctx, "identification"))
    return make_section("identification", assemble(verdict, kind, parts, ctx.figures.get("identification", []), section="identification"))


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


def delay_summary_block(delay: pd.DataFrame) -> dict:
    """The delay sensitivity as the figure shows it: participant means, then median and IQR."""
    need = {"participant_id", "condition", "model", "delay_mismatch_ms", "reduction_pct"}
    if not need <= set(delay.columns):
        return table_block(delay, max_rows=120)
    per = delay.groupby(["condition", "model", "delay_mismatch_ms", "participant_id"])[
        "reduction_pct"].mean().reset_index()
    summary = median_iqr(per, ["condition", "model", "delay_mismatch_ms"], "reduction_pct")
    return table_block(summary, ["condition", "model", "delay_mismatch_ms", "n", "median",
                                 "q25", "q75"], max_rows=200,
                       decimals=stat_decimals("reduction_pct"), headers={"n": "participants"},
                       caption="reduction [%] of the participant means at each delay mismatch")


def pursuit_verdict(ctx: ReportContext, red: pd.DataFrame) -> tuple[str, str]:
    """Fig. 14 / H1 verdict from the medians of participant means (the table ``red``)."""
    reported = ctx.paper.get("reported_values")
    q = "pursuit_reduction_median_pct"
    med = red.set_index(["condition", "model"])["median"]
    # H1/H2 concern the SA and OSFA models; other cancellers (e.g. adaptive) are extensions
    thesis_models = med.index.get_level_values("model").isin(["SA", "OSFA"])
    med = med[thesis_models] if thesis_models.any() else med
    bits = [f"{c} {m} {fmt_value(v, 'reduction_pct')} %" for (c, m), v in med.items()]
    expected = float(ctx.config.get("stats", {}).get("h1_expected_reduction_pct", 88.0))
    reach = [f"{c} {m}" for (c, m), v in med.items() if v >= expected]
    below = [f"{c} {m}" for (c, m), v in med.items() if v < expected]
    thesis = ", ".join(f"{c} {m} {paper_value(reported, q, str(c), str(m))} %"
                       for c, m in med.index)
    outcome = worst(judge(v, first_row(reported, q, str(c), str(m))) for (c, m), v in med.items())
    text = ("median of participant means: " + ", ".join(bits) + " — "
            + (f"every one reaches the expected {expected:g} %" if not below else
               (f"{', '.join(reach)} reach the expected {expected:g} %, " if reach else "")
               + f"{', '.join(below)} below it")
            + f" (thesis Fig. 14: {thesis}; reproduced: {outcome})")
    return text, OUTCOME_STYLE[outcome]


def section_pursuit(ctx: ReportContext) -> Section:
    """Eq. 6 reduction of the pursuit task per condition and model (Fig. 14)."""
    skipped = _skipped(ctx, "pursuit")
    if skipped:
        return skipped
    parts: list[dict] = []
    reported = ctx.paper.get("reported_values")
    pursuit = ctx.table("cancellation/pursuit")
    verdict, kind = "cancellation/pursuit.tsv not available", "bad"
    if pursuit is not None and not pursuit.empty:
        q = "pursuit_reduction_median_pct"
        per = participant_means(pursuit)
        # the statistic of Fig. 14 and H1: per participant the mean over runs, then the median
        red = sort_levels(median_iqr(per.rename(columns={"mean": "reduction_pct"}),
                                     ["condition", "model"], "reduction_pct"), ctx.config)
        red["thesis median"] = [paper_value(reported, q, str(r.condition), str(r.model))
                                for r in red.itertuples()]
        parts.append(h3("BDFT reduction (Eq. 6) [%]: statistics of the participant means"))
        parts.append(table_block(
            red, ["condition", "model", "n", "median", "q25", "q75", "min", "max", "thesis median"],
            paper_columns=["thesis median"], decimals=stat_decimals("reduction_pct"),
            headers={"n": "participants"},
            caption=f"per participant the mean over evaluation runs, then median and quartiles "
                    f"over participants (as Fig. 14 and H1); {PAPER_LABEL} shaded"))
        runs = sort_levels(median_iqr(pursuit, ["condition", "model"], "reduction_pct"), ctx.config)
        parts.append(details(
            "The same over single runs (not the statistic of Fig. 14)",
            table_block(runs, ["condition", "model", "n", "median", "q25", "q75", "min", "max"],
                        decimals=stat_decimals("reduction_pct"), headers={"n": "runs"})))
        if not per.empty:
            wide = per.pivot_table(index="participant_id", columns=["condition", "model"],
                                   values="mean")
            wide = wide[sorted(wide.columns, key=lambda cm: (
                condition_order(per["condition"], ctx.config).index(cm[0]),
                MODEL_ORDER.index(cm[1]) if cm[1] in MODEL_ORDER else 9))]
            wide.columns = [f"{c} {m} mean [%]" for c, m in wide.columns]
            wide = wide.reset_index()
            parts.append(details("Per participant: mean reduction across runs (Fig. 14)",
                                 table_block(wide, max_rows=200,
                                             decimals=dict.fromkeys(wide.columns, 1))))
            poor = per[per["mean"] < 50]
            if not poor.empty:
                parts.append(flag(f"{len(poor)} participant/condition/model "
                                  "combination(s) with a mean reduction below 50 %:"))
                parts.append(table_block(
                    poor.rename(columns={"mean": "reduction_pct", "std": "SD over runs [%]",
                                         "count": "runs"})))
        if "bdft_ratio_pct" in pursuit.columns:
            ratio = median_iqr(pursuit.drop_duplicates(
                [c for c in ("participant_id", "session", "run", "condition") if c in pursuit]),
                ["condition"], "bdft_ratio_pct")
            parts.append(h3("BDFT share σ²u_fd/σ²u [%] of the evaluation runs"))
            parts.append(table_block(ratio, ["condition", "n", "median", "q25", "q75", "min", "max"],
                                     decimals=stat_decimals("bdft_ratio_pct"),
                                     headers={"n": "runs"},
                                     caption="statistics over single evaluation runs"))
        verdict, kind = pursuit_verdict(ctx, red)
    delay = ctx.table("cancellation/delay_sensitivity")
    if delay is not None:
        parts.append(details("Delay mismatch sensitivity (cancellation/delay_sensitivity.tsv; "
                             "not in the thesis, extension)", delay_summary_block(delay)))
    parts.extend(extra_tables(ctx, "cancellation/cross_run"))
    parts.append(paper_section_details(ctx, "pursuit"))
    return make_section("pursuit", assemble(verdict, kind, parts, ctx.figures.get("pursuit", []), section="pursuit"))


CANCELLATION_ORDER = ("nomotion", "off", "SA", "OSFA")


def section_step(ctx: ReportContext) -> Section:
    """Endpoint SD of the step task per condition and cancellation (Fig. 17)."""
    skipped = _skipped(ctx, "step")
    if skipped:
        return skipped
    parts: list[dict] = []
    main = 2
    reported = ctx.paper.get("reported_values")
    step = ctx.table("cancellation/step_endpoints")
    verdict, kind = "cancellation/step_endpoints.tsv not available", "bad"
    if step is not None and not step.empty:
        # Fig. 17: per participant and endpoint, averaged across runs; then the median.
        keys = [c for c in ("participant_id", "condition", "endpoint", "cancellation") if c in step]
        per = step.groupby(keys)["sd_mm"].mean().reset_index()
        sd = median_iqr(per, ["condition", "cancellation"], "sd_mm")
        sd = sort_levels(sd, ctx.config, "cancellation", CANCELLATION_ORDER)
        sd["thesis median [mm]"] = [
            paper_value(reported, "step_endpoint_sd_median_mm", str(r.condition),
                        str(r.cancellation))
            for r in sd.itertuples()
        ]
        parts.append(h3("Endpoint SD [mm] (last part of each dwell)"))
        parts.append(table_block(
            sd, ["condition", "cancellation", "n", "median", "q25", "q75", "min", "max",
                 "thesis median [mm]"],
            paper_columns=["thesis median [mm]"], decimals=stat_decimals("sd_mm"),
            headers={"n": "participant × endpoint means", "median": "median [mm]",
                     "q25": "q25 [mm]", "q75": "q75 [mm]", "min": "min [mm]", "max": "max [mm]"},
            caption=f"per participant and endpoint the mean SD over runs (the points of Fig. 17), "
                    f"then statistics over them; {PAPER_LABEL} shaded"))
        med = sd.set_index(["condition", "cancellation"])["median"]
        bits, worse = [], []
        for cond in condition_order(sd["condition"], ctx.config):
            off = med.get((cond, "off"), np.nan)
            on = {m: med.get((cond, m), np.nan) for m in ("SA", "OSFA")}
            if np.isfinite(off) and off > 0 and any(np.isfinite(v) for v in on.values()):
                bits.append(f"{cond} off {off:.2f} mm, " + ", ".join(
                    f"{m} {v:.2f} mm (× {v / off:.2f})" for m, v in on.items() if np.isfinite(v)))
                worse += [v > off for v in on.values() if np.isfinite(v)]
        if bits:
            harmful = all(worse)
            rows = [r for r in scorecard_rows(ctx) if r["section"] == "step"]
            outcome = worst(r["outcome"] for r in rows) if harmful else "no"
            thesis = "; ".join(
                f"{c} ≈ {paper_value(reported, 'step_endpoint_sd_median_mm', c, 'SA')} vs "
                f"≈ {paper_value(reported, 'step_endpoint_sd_median_mm', c, 'off')} mm".replace(
                    "≈ ≈", "≈")
                for c in condition_order(sd["condition"], ctx.config))
            verdict = ("median of participant × endpoint means (the table below): "
                       + "; ".join(bits)
                       + (" — cancellation increases the endpoint variation, as in the thesis"
                          if harmful else
                          " — cancellation does not increase the endpoint variation everywhere, "
                          "unlike the thesis")
                       + f" (thesis Fig. 17, cancellation on vs off: {thesis}; "
                       f"reproduced: {outcome})")
            kind = OUTCOME_STYLE[outcome]
            notes = [r["note"] for r in rows if r["note"]]
            if notes:
                parts.insert(2, thesis_note(
                    "Note: " + "; ".join(notes) + ". This cohort is compared with both; "
                    "matching only one of them counts as “partly”."))
                main = 3
        else:
            verdict = "no 'off' reference in step_endpoints.tsv"
    parts.append(paper_section_details(ctx, "step"))
    return make_section("step", assemble(verdict, kind, parts, ctx.figures.get("step", []), section="step",
                                         main=main))


def section_gain_sweep(ctx: ReportContext) -> Section:
    """Endpoint SD against the OSFA gain (Fig. 18): optimum and its decrease vs off."""
    skipped = _skipped(ctx, "gain-sweep")
    if skipped:
        return skipped
    parts: list[dict] = []
    reported = ctx.paper.get("reported_values")
    opt = gain_optimum(ctx.table("cancellation/gain_optimum"), ctx.table("cancellation/gain_sweep"))
    verdict, kind = "cancellation/gain_optimum.tsv and gain_sweep.tsv not available", "bad"
    if not opt.empty:
        opt = opt.iloc[np.argsort([condition_order(opt["condition"], ctx.config).index(c)
                                   for c in opt["condition"]], kind="stable")]
        opt["thesis optimal G"] = [paper_value(reported, "gain_sweep_optimal_gain", c, "OSFA")
                                   for c in opt["condition"]]
        opt["thesis decrease [%]"] = [
            paper_value(reported, "gain_sweep_sd_decrease_vs_off_pct", c, "OSFA")
            for c in opt["condition"]]
        source = ("cancellation/gain_optimum.tsv" if ctx.table("cancellation/gain_optimum")
                  is not None else "the grid of cancellation/gain_sweep.tsv")
        parts.append(h3("Optimal OSFA gain (minimum of the mean endpoint SD)"))
        parts.append(table_block(
            opt, paper_columns=["thesis optimal G", "thesis decrease [%]"],
            headers={"G": "optimal G [mm/(m/s²)]", "sd_mm": "SD at optimum [mm]",
                     "sd_off_mm": "SD at G = 0 (off) [mm]", "decrease_pct": "decrease vs off [%]",
                     "thesis optimal G": "thesis optimal G [mm/(m/s²)]"},
            decimals={"G": 2, "sd_mm": 2, "sd_off_mm": 2, "decrease_pct": 1},
            caption=f"OSFA model with the gain swept, endpoint SD averaged over participants, "
                    f"endpoints and runs; from {source}; {PAPER_LABEL} shaded"))
        bits = [f"{r.condition} G = {r.G:.1f} mm/(m/s²) ({r.decrease_pct:.1f} % below off)"
                for r in opt.itertuples()]
        thesis = ", ".join(
            f"{c} G = {g}, {d} % below off"
            for c, g, d in zip(opt["condition"], opt["thesis optimal G"],
                               opt["thesis decrease [%]"], strict=True))
        outcome = worst(r["outcome"] for r in scorecard_rows(ctx) if r["section"] == "gain-sweep")
        verdict = (f"optimum {', '.join(bits)} (thesis Fig. 18: {thesis}; reproduced: {outcome})")
        kind = OUTCOME_STYLE[outcome]
    parts.append(paper_section_details(ctx, "gain-sweep"))
    return make_section("gain-sweep", assemble(verdict, kind, parts, ctx.figures.get("gain-sweep", []), section="gain-sweep"))


def between_subject_verdict(ctx: ReportContext, table4: pd.DataFrame, alpha: float
                            ) -> tuple[str, str]:
    """Table 4 verdict: r of BDFT share ~ G beside the thesis' r, then significance (Holm and
    uncorrected, since the thesis applied no correction)."""
    conds = condition_order(table4["condition"].astype(str), ctx.config)
    row = next((r for r in scorecard_rows(ctx) if r["claim"].startswith("Table 4")), None)
    outcome = row["outcome"] if row else "n/a"
    rs = ", ".join(f"{_fmt(table4_r(table4, 'bdft_identification_pct', 'G', c), '', 2)} {c}"
                   for c in conds)
    thesis_r = paper_r(ctx.paper.get("table4_correlations"), "fd_variance_share", "G")
    text = (f"BDFT share ~ G: r = {rs} (thesis Table 4: r = {thesis_r}; reproduced: {outcome})")
    n = int(table4["r"].notna().sum())
    if "significant_holm" in table4.columns:
        sig = table4[_as_bool(table4["significant_holm"])]
        names = [f"{VARIABLE_LABELS.get(r.x, r.x)} ~ {VARIABLE_LABELS.get(r.y, r.y)} "
                 f"{r.condition} (r = {r.r:.2f})" for r in sig.itertuples()]
        text += (f"; {len(sig)} of {n} Table 4 correlations significant after Holm "
                 f"(α = {alpha:g})" + (": " + "; ".join(names) if names else ""))
    if "p_value" in table4.columns:
        raw = int((table4["p_value"] < alpha).sum())
        text += (f"; {raw} of {n} with uncorrected p < {alpha:g}. The thesis applied no "
                 "multiple-comparison correction, so compare r, not significance")
    return text, OUTCOME_STYLE[outcome]


def section_between_subject(ctx: ReportContext) -> Section:
    """Table 4 correlations with the thesis' r; session change (App. C)."""
    parts: list[dict] = []
    corr = ctx.table("stats/correlations")
    verdict, kind = "stats/correlations.tsv not available", "bad"
    alpha = float(ctx.config.get("stats", {}).get("alpha", 0.05))
    if corr is not None and not corr.empty:
        table4 = corr[corr["analysis"] == "table4"] if "analysis" in corr.columns else corr
        others = corr[corr["analysis"] != "table4"] if "analysis" in corr.columns else None
        table4 = table4_compare(table4, ctx.paper.get("table4_correlations"))
        cols = ["condition", "x", "y", "n", "r", "ci_low", "ci_high", "p_value", "p_holm",
                "thesis r (Table 4)", "reason"]
        cols = [c for c in cols if c in table4.columns
                and not (c == "reason" and table4[c].isna().all())]
        shown = readable_variables(table4[cols])
        key = table4["x"].astype(str).eq("bdft_identification_pct").to_numpy()
        table_args = dict(paper_columns=["thesis r (Table 4)"], max_rows=120,
                          headers={"x": "row variable", "y": "column variable",
                                   "ci_low": "r CI low", "ci_high": "r CI high"},
                          decimals={"ci_low": 2, "ci_high": 2})
        parts.append(h3("Pearson correlations (Table 4), identification session: "
                        "BDFT share vs the SA parameters"))
        parts.append(table_block(
            shown[key], **table_args,
            caption=f"95 % Fisher-z CI, Holm-corrected p over the {len(table4)} correlations "
                    f"of the table; {PAPER_LABEL} r shaded"))
        if (~key).any():
            parts.append(details(f"The other Table 4 correlations: anthropometrics vs BDFT share "
                                 f"and parameters ({int((~key).sum())} rows)",
                                 table_block(shown[~key], **table_args)))
        if others is not None and not others.empty:
            oc = [c for c in ("analysis", "session", "condition", "x", "y", "n", "r", "ci_low",
                              "ci_high", "p_value", "p_holm", "reason") if c in others.columns]
            parts.append(long_table(
                "Evaluation-day BDFT and change between sessions (App. C)",
                readable_variables(others[oc]), decimals={"ci_low": 2, "ci_high": 2},
                headers={"x": "x", "y": "y", "ci_low": "r CI low", "ci_high": "r CI high"}))
        computed = table4["r"].notna().sum() if "r" in table4.columns else 0
        if computed == 0:
            reason = (str(table4["reason"].dropna().iloc[0]) if "reason" in table4.columns
                      and table4["reason"].notna().any() else "no data")
            verdict, kind = f"Table 4 correlations not computed ({reason})", "skip"
        else:
            verdict, kind = between_subject_verdict(ctx, table4, alpha)
    change = ctx.table("stats/session_change")
    if change is not None:
        if ctx.has_evaluation:
            parts.append(long_table("Change of BDFT between sessions (Fig. 15, C-7, C-8)",
                                    change, max_rows=400))
        else:
            parts.append(note(f"Session change: {SKIPPED_NO_EVALUATION}."))
    parts.append(paper_section_details(ctx, "between-subject"))
    return make_section("between-subject", assemble(verdict, kind, parts, ctx.figures.get("between-subject", []), section="between-subject"))


def section_hypotheses(ctx: ReportContext) -> Section:
    """H1-H3: estimate, CI, p, verdict beside the thesis' verdicts."""
    skipped = _skipped(ctx, "hypotheses")
    if skipped:
        return skipped
    parts: list[dict] = []
    hyp = ctx.table("stats/hypotheses")
    verdict, kind = "stats/hypotheses.tsv not available", "bad"
    if hyp is not None and not hyp.empty:
        hyp = hyp.copy()
        thesis = thesis_verdicts(ctx.paper.get("hypotheses_verdicts"))
        hyp["thesis verdict"] = [thesis.get(str(h), NOT_TRANSCRIBED) if str(c) == "both" else ""
                                 for h, c in zip(hyp["hypothesis"], hyp["condition"], strict=True)]
        first = ["hypothesis", "condition", "model", "estimand", "estimate", "ci_low", "ci_high",
                 "p_value", "n", "verdict", "thesis verdict"]
        cols = [c for c in first if c in hyp.columns]
        parts.append(h3("Tests (stats/hypotheses.tsv)"))
        parts.append(table_block(hyp[cols], paper_columns=["thesis verdict"],
                                caption="the row with condition 'both' is the hypothesis' verdict; "
                                f"{PAPER_LABEL} verdict shaded"))
        detail = [c for c in ("hypothesis", "condition", "model", "test", "alternative",
                              "statistic", "shapiro_p", "assumptions", "detail") if c in hyp.columns]
        if len(detail) > 3:
            parts.append(details("Tests, assumption checks and details", table_block(hyp[detail])))
        overall = hyp[hyp["condition"].astype(str) == "both"] if "condition" in hyp else hyp
        if overall.empty:
            overall = hyp
        summary = (overall.groupby("hypothesis")["verdict"]
                   .apply(lambda v: "/".join(sorted(set(map(str, v))))))
        verdict = "; ".join(
            f"{h} {v} (thesis: {thesis.get(str(h), NOT_TRANSCRIBED)})" for h, v in summary.items())
        kind = OUTCOME_STYLE[worst(judge_verdict(str(v), thesis.get(str(h)))
                                   for h, v in summary.items())]
    mixed = ctx.table("stats/mixed_model")
    if mixed is not None:
        parts.extend([h3("Linear mixed model for H2 (stats/mixed_model.tsv)"), table_block(mixed)])
    parts.append(paper_section_details(ctx, "hypotheses"))
    return make_section("hypotheses", assemble(verdict, kind, parts, ctx.figures.get("hypotheses", []), section="hypotheses", optional=True))


def thesis_verdicts(df: pd.DataFrame | None) -> dict[str, str]:
    """Hypothesis -> the thesis' verdict (``hypotheses_verdicts.tsv``, condition 'both')."""
    if df is None or not {"hypothesis", "verdict"} <= set(df.columns):
        return {}
    if "condition" in df.columns:
        both = df[df["condition"].astype(str) == "both"]
        df = both if not both.empty else df
    return {str(h): str(v) for h, v in zip(df["hypothesis"], df["verdict"], strict=True)}


def table4_compare(corr: pd.DataFrame, paper: pd.DataFrame | None) -> pd.DataFrame:
    """Table 4 rows of stats/correlations.tsv with the thesis' r (resources/paper names mapped)."""
    out = corr.copy()
    if paper is None or not {"row_variable", "column_variable", "condition", "r"} <= set(paper):
        out["thesis r (Table 4)"] = NOT_TRANSCRIBED
        return out
    key = {(TABLE4_NAMES.get(str(a), str(a)), TABLE4_NAMES.get(str(b), str(b)), str(c)): r
           for a, b, c, r in zip(paper["row_variable"], paper["column_variable"],
                                 paper["condition"], paper["r"], strict=True)}
    if not {"x", "y", "condition"} <= set(out.columns):
        out["thesis r (Table 4)"] = NOT_TRANSCRIBED
        return out
    keys = zip(out["x"].astype(str), out["y"].astype(str), out["condition"].astype(str),
               strict=True)
    out["thesis r (Table 4)"] = [fmt_paper(key[k]) if k in key else NOT_TRANSCRIBED for k in keys]
    return out


def paper_r(paper: pd.DataFrame | None, row: str, column: str) -> str:
    """The thesis' Table 4 r of (row, column) per condition, e.g. '0.77 HOR, 0.67 VER'."""
    if paper is None or "row_variable" not in paper.columns:
        return NOT_TRANSCRIBED
    sel = paper[(paper["row_variable"] == row) & (paper["column_variable"] == column)]
    if sel.empty:
        return NOT_TRANSCRIBED
    return ", ".join(f"{fmt_paper(r)} {c}" for r, c in zip(sel["r"], sel["condition"], strict=True))


def section_validation(ctx: ReportContext) -> Section | None:
    """Simulated cohorts: the recovery summary, the only truth-derived content."""
    rec = ctx.table("validation/recovery_summary")
    if not ctx.simulated or rec is None:
        return None
    blocks = [recovery_flag(rec),
              note("Errors and their tails are against the truth: the noise-free Eq. 5 "
                   "projection of the simulated dynamics onto Eq. 4. The standard errors are "
                   "checked (coverage, median |z|) against the pseudo-true value, the Eq. 4 set "
                   "that the Eq. 5 estimator targets at each run's noise level "
                   "(validation.pseudo_truth). With model mismatch the two differ: "
                   "coverage_of_truth is the share of intervals that contain the truth itself, "
                   "and median_abs_mismatch_bias_z the size of that difference in standard "
                   "errors, a bias no standard error includes (docs/statistics.md, section 4)."),
              table_block(rec, max_rows=80)]
    runs = ctx.table("validation/recovery")
    gross = gross_failure_rows(runs)
    if gross is not None:
        blocks += explained_table(
            "Gross failures that entered an average",
            "|error| beyond validation.gross_error and not explained by the run's own interval "
            "(|z| above validation.gross_z, or no SE: a parameter at a bound). They fail the "
            "check above; validation.stop_on_gross_failure makes them stop the workflow instead.",
            gross, max_rows=50, empty="none")
    calibration = ctx.table("validation/calibration")
    if calibration is not None:
        from bdft.calibration import BUILT_IN_NOTE

        # rows without a band (e.g. a value the thesis gives no range for) are not counted
        judged = calibration[calibration["in_band"].notna()] if "in_band" in calibration \
            else None
        inside = _as_bool(judged["in_band"]) if judged is not None else None
        blocks += [h3("What is built in, and what is therefore not independent evidence"),
                   *[para(p.replace("*", "").replace("`", ""))
                     for p in BUILT_IN_NOTE.split("\n\n") if p.strip()],
                   h3("Calibration: the thesis bands the simulator's inputs were tuned to"),
                   para(f"{int(inside.sum())} of {len(judged)} bands reached "
                        "(validation/calibration.tsv; docs/simulator.md)." if inside is not None
                        else "validation/calibration.tsv"),
                   long_table("Every calibration band: target, range, reached", calibration)]
    return Section("validation", "Simulator check: parameter recovery and calibration",
                   blocks=blocks, template="sections/validation.html.j2", nav="Simulator check")


def gross_failure_rows(runs: pd.DataFrame | None) -> pd.DataFrame | None:
    """The runs of validation/recovery.tsv whose gross failure entered an SA/OSFA average: keys,
    the failed parameters, and estimate, truth, SE and z of each parameter that failed."""
    if runs is None or "gross_failure" not in runs:
        return None
    failed = runs["gross_failure"].fillna("").astype(str)
    bad = runs[(failed != "") & _as_bool(runs["in_average"])]
    keys = ["participant_id", "session", "run", "condition"]
    rows = []
    for row in bad.to_dict("records"):
        for p in str(row["gross_failure"]).split(", "):
            rows.append({**{k: row[k] for k in keys}, "parameter": p,
                         "estimate": row[f"{p}_estimate"], "truth": row[f"{p}_true"],
                         "se": row[f"se_{p}"], "z": row[f"{p}_z"]})
    return pd.DataFrame(rows, columns=keys + ["parameter", "estimate", "truth", "se", "z"])


def recovery_flag(rec: pd.DataFrame) -> dict | None:
    """A flag naming the rows of the recovery summary that fail their threshold (``pass``)."""
    if "pass" not in rec.columns:
        return None
    failed = rec[~_as_bool(rec["pass"])]
    if failed.empty:
        return para("Every recovery statistic is within its threshold.")
    params = failed[failed.get("parameter", pd.Series("", index=failed.index)) != "all"] \
        if "parameter" in failed else failed
    reasons = [f"{row['parameter']}: {'; '.join(recovery_reasons(row))}"
               for row in params.to_dict("records")] if "parameter" in failed else []
    what = ", ".join(reasons) if reasons else ", ".join(str(v) for v in failed.index)
    return flag(f"{len(params)} of {int((rec.get('parameter') != 'all').sum())} parameters "
                f"outside a recovery threshold: {what}.")


def recovery_reasons(row: dict) -> list[str]:
    """Why a recovery summary row fails, with its numbers, e.g. 'coverage 131/135 = 97.04 %
    outside 92-97 %'."""
    def failed(key):
        return key in row and not _as_bool(pd.Series([row[key]])).iloc[0]

    out = []
    if failed("pass_p95"):
        out.append(f"95th pct |error| {row['p95_abs_error']:.3g} {row['unit']} above "
                   f"{row['p95_limit']:.3g}")
    if failed("pass_coverage"):
        n = row.get("n_with_se")
        count = (f"{int(round(row['coverage'] * n))}/{int(n)} = "
                 if n is not None and np.isfinite(n) and np.isfinite(row["coverage"]) else "")
        ci = (f" (binomial 95 % CI {100 * row['coverage_ci_low']:.1f}-"
              f"{100 * row['coverage_ci_high']:.1f} %)"
              if np.isfinite(row.get("coverage_ci_low", np.nan)) else "")
        chance = ""
        nominal = row.get("coverage_nominal", np.nan)
        if ci and np.isfinite(nominal) and row["coverage_ci_low"] <= nominal \
                <= row["coverage_ci_high"]:
            chance = (f", which contains the nominal {100 * nominal:.0f} %: consistent with "
                      "calibrated SEs and a binomial draw of which runs miss")
        out.append(f"SE coverage {count}{100 * row['coverage']:.2f} %{ci} outside "
                   f"{100 * row['coverage_low']:.0f}-{100 * row['coverage_high']:.0f} %{chance}")
    if failed("pass_gross"):
        out.append(f"{int(row['n_gross_in_average'])} gross failure(s) in an average")
    return out or ["fails"]


def section_estimation(ctx: ReportContext) -> Section:
    """Estimation checks (issue 13, docs/statistics.md): failed fits left out of the averages,
    verdicts the decision rules changed, disturbance lines hit by target harmonics, and on a
    simulated cohort the comparison of the two costs (fit.cost)."""
    blocks: list[dict | None] = []
    left = ctx.table("identification/excluded_fits")
    if left is not None:
        blocks += explained_table(
            "Failed fits and the models they would have entered",
            "Degenerate (one line fitted, the others not) or at a bound with a low VAF; kept "
            "out of the SA/OSFA means unless fit.include_failed_in_averages (column "
            "in_average). SA_<p>: the model used; SA_<p>_other: had this run been treated the "
            "other way.", left, max_rows=100, empty="none: every fit is sound")
    hyp = ctx.table("stats/hypotheses")
    if hyp is not None and "verdict_previous_rule" in hyp:
        changed = (hyp[_as_bool(hyp["verdict_changed"])] if "verdict_changed" in hyp
                   else hyp.iloc[0:0])
        blocks += [h3("Verdicts the decision rules changed"),
                   note("The rules of docs/statistics.md against the withdrawn ones "
                        "(stats/hypotheses.tsv, columns verdict_previous_rule, verdict)."),
                   table_block(changed, ["hypothesis", "condition", "model", "estimate",
                                         "statistic", "p_value", "p_adjusted",
                                         "verdict_previous_rule", "verdict"],
                               empty="none: every verdict is the same under the previous rules")]
    grid = ctx.table("identification/frequency_grid")
    if grid is not None:
        hit = grid[_as_bool(grid["coincides"])] if "coincides" in grid else grid
        blocks += [h3("Disturbance lines on target harmonics or intermodulation products"),
                   note("A nonlinearity of the target-following biases the FRF at these lines, "
                        "unseen by the remnant; the remnant skips the target harmonics "
                        "(identification/frequency_grid.tsv)."),
                   table_block(hit, ["condition", "axis", "k", "n", "products", "remnant_bins"],
                               headers={"k": "line", "n": "bin", "products": "products",
                                        "remnant_bins": "remnant bins"})]
    costs = ctx.table("validation/cost_comparison") if ctx.simulated else None
    if costs is not None:
        blocks += [h3("Simulator check: Eq. 5 against the variance-weighted (ML) cost"),
                   note("Both costs fitted to the same FRFs (validation/cost_comparison.tsv): "
                        "errors against the simulator's truth, coverage and |z| against the "
                        "value each cost targets at the run's noise level (its pseudo-true "
                        "value; coverage of truth beside it). Not a result of the experiment."),
                   table_block(costs, max_rows=20)]
    if not blocks:
        blocks = [para("No estimation tables for this cohort.")]
    blocks.insert(0, note("How the run parameters, their standard errors and the H1-H3 "
                          "decision rules are computed: docs/statistics.md (not in the thesis)."))
    return Section("estimation", "Estimation checks", blocks=blocks, nav="Estimation checks")


POOLING_MODELS = ("SA", "PP", "OSFA")


def section_pooling(ctx: ReportContext) -> Section:
    """Extension (issue 15): partially pooled (PP) models and the identification-run budget.

    PP shrinks each participant's SA model towards the OSFA model by a one-way random-effects
    model per parameter (docs/partial_pooling.md). Shown: the variance components and the
    estimator of each, the median own-run weights, the VAF in sample and leave one run out,
    the pursuit reduction and H2b (PP at least as good as SA) when there is an evaluation
    session, and the run budget with the n at which each model comes within the tolerance of
    its all-runs value.
    """
    parts: list[dict] = []
    bits: list[str] = []
    kind = ""
    comp = ctx.table("identification/pp_components")
    models_table = ctx.table("identification/models")
    if comp is not None and not comp.empty:
        parts.append(h3("Variance components of the PP models (pooling scale: log G, log ω, "
                        "log ζ, τ)"))
        parts.append(table_block(
            comp, ["condition", "parameter", "scale", "method", "between_var", "within_var",
                   "n_participants", "n_runs", "n_runs_left_out", "reason"],
            decimals={"between_var": 5, "within_var": 5},
            headers={"between_var": "between-participant variance",
                     "within_var": "within-participant variance"},
            caption="MixedLM (REML) from enough participants, else the method of moments; "
                    "weight of a participant's own runs λ = s_b² / (s_b² + s_w² / n)"))
    else:
        kind = "bad"
        bits.append("identification/pp_components.tsv not available")
    if models_table is not None and "weight_G" in models_table:
        pp = models_table[models_table["level"] == "PP"]
        weights = [c for c in pp.columns if c.startswith("weight_")]
        if not pp.empty and weights:
            w = pp.groupby("condition")[weights].median().reset_index()
            w.columns = ["condition", *[f"median λ {c.removeprefix('weight_')}" for c in weights]]
            parts.append(details("Median own-run weight λ of the participants' PP models "
                                 "(1 = SA, 0 = OSFA)",
                                 table_block(w, decimals=dict.fromkeys(w.columns[1:], 3))))
    vaf = ctx.table("identification/model_vaf")
    if vaf is not None and not vaf.empty:
        keep = [*POOLING_MODELS, *[f"{m}_loro" for m in POOLING_MODELS]]
        v = vaf[vaf["model"].isin(keep)].copy()
        if not v.empty:
            v["validation"] = np.where(v["model"].str.endswith("_loro"), "leave one run out",
                                       "in sample")
            v["model"] = v["model"].str.removesuffix("_loro")
            med = v.groupby(["condition", "validation", "model"])["vaf"].median().unstack()
            med = med[[m for m in POOLING_MODELS if m in med]].reset_index()
            parts.append(h3("VAF [%] of the runs (median), in sample and leave one run out"))
            parts.append(table_block(med, decimals=dict.fromkeys(POOLING_MODELS, 1),
                                     caption="leave one run out: the model fitted without the "
                                             "run it is evaluated on"))
    pursuit = ctx.table("cancellation/pursuit") if ctx.has_evaluation else None
    if pursuit is not None and not pursuit.empty and (pursuit["model"] == "PP").any():
        per = (pursuit[pursuit["model"].isin(POOLING_MODELS)]
               .groupby(["condition", "model", "participant_id"])["reduction_pct"].mean()
               .groupby(["condition", "model"]).median().unstack())
        per = per[[m for m in POOLING_MODELS if m in per]]
        parts.insert(0, table_block(
            per.reset_index(), decimals=dict.fromkeys(POOLING_MODELS, 1),
            caption="Eq. 6 on the evaluation session [%]: median over participants of their "
                    "mean over runs"))
        parts.insert(0, h3("Pursuit cancellation of SA, PP and OSFA"))
        for cond, row in per.iterrows():
            bits.append(f"{cond}: PP {fmt_value(row.get('PP'), 'reduction_pct')} %, "
                        f"SA {fmt_value(row.get('SA'), 'reduction_pct')} %, "
                        f"OSFA {fmt_value(row.get('OSFA'), 'reduction_pct')} %")
    hyp = ctx.table("stats/hypotheses")
    if hyp is not None and not hyp.empty and (hyp["hypothesis"] == "H2b").any():
        h = hyp[hyp["hypothesis"] == "H2b"]
        both = h[h["condition"] == "both"]
        if len(both):
            bits.append(f"H2b (PP at least as good as SA): {both['verdict'].iloc[0]}")
        parts.append(h3("H2b: PP cancels at least as well as SA (non-inferiority)"))
        parts.append(table_block(
            h, ["condition", "estimate", "ci_low", "ci_high", "p_value", "p_adjusted",
                "verdict", "test", "detail"],
            decimals={"estimate": 2, "ci_low": 2, "ci_high": 2},
            headers={"estimate": "median PP − SA [pp]"}))
    budget = ctx.table("cancellation/run_budget")
    summary = ctx.table("cancellation/run_budget_summary")
    if summary is not None and not summary.empty:
        where = ("evaluation session" if str(summary["evaluation"].iloc[0]) == "session"
                 else "held-out identification runs")
        parts.append(h3(f"Identification-run budget (Eq. 6 on the {where})"))
        parts.append(table_block(
            summary, ["condition", "model", "n_runs_all", "reduction_all_pct",
                      "n_runs_within_tolerance", "reduction_at_n_pct", "tolerance_pp"],
            decimals={"reduction_all_pct": 1, "reduction_at_n_pct": 1, "tolerance_pp": 1},
            headers={"n_runs_all": "runs (all)", "reduction_all_pct": "reduction, all runs [%]",
                     "n_runs_within_tolerance": "first n within tolerance",
                     "reduction_at_n_pct": "reduction at that n [%]",
                     "tolerance_pp": "tolerance [pp]"}))
        for cond, g in summary.groupby("condition", sort=False):
            reach = ", ".join(f"{r.model} n = {int(r.n_runs_within_tolerance)}"
                              for r in g.itertuples())
            bits.append(f"{cond} within {g['tolerance_pp'].iloc[0]:g} pp of all runs: {reach}")
    if budget is not None and not budget.empty:
        parts.append(details("cancellation/run_budget.tsv: every n (mean over draws of the "
                             "cohort median, spread across draws)",
                             table_block(budget, max_rows=120, decimals={
                                 "reduction_pct": 2, "sd_across_draws_pp": 2, "q05_pct": 2,
                                 "q95_pct": 2})))
    verdict = "; ".join(bits) if bits else "no PP models in this cohort's tables"
    if not bits:
        kind = "bad"
    return make_section("pooling", assemble(verdict, kind, parts,
                                            ctx.figures.get("pooling", []), main=2,
                                            section="pooling"))


#: The builders of the page's sections in page order; each returns a :class:`Section` (or
#: None to leave it out). To add a section: write a builder here (data only) and, if the
#: generic ``section.html.j2`` does not fit, a template ``templates/sections/<id>.html.j2``.
SECTION_BUILDERS = (
    "section_scorecard", "section_provenance", "section_validation", "section_identification", "section_pursuit",
    "section_step", "section_gain_sweep", "section_between_subject", "section_hypotheses",
    "section_estimation",
    "section_pooling",
)


def build_sections(ctx: ReportContext) -> list[Section]:
    """The page's sections in page order (:data:`SECTION_BUILDERS`)."""
    sections = [globals()[name](ctx) for name in SECTION_BUILDERS]
    for s in sections:
        if s is not None:
            s.blocks = [b for b in s.blocks if b is not None]
    return [s for s in sections if s is not None]


def render_report(ctx: ReportContext) -> str:
    """The whole report as one self-contained HTML document (``templates/report.html.j2``)."""
    template, data = _report_page(ctx)
    return template.render(**data)


def _report_page(ctx: ReportContext):
    title = f"BDFT reproduction report: {ctx.cohort}"
    intro = ("Reproduction of Khoshnewiszadeh (2020), Part I Section IV, for this cohort. "
             f"Values marked “{PAPER_LABEL}” are transcribed from the thesis (resources/paper/).")
    return environment().get_template("report.html.j2"), dict(
        title=title, intro=intro, sections=build_sections(ctx), generated=ctx.generated,
        config_digest=ctx.config_digest)


def write_report(ctx: ReportContext, path: str | os.PathLike) -> int:
    """Write :func:`render_report`'s page to ``path`` streaming (the page is never one string
    in memory, figures are read one at a time); returns the number of bytes."""
    template, data = _report_page(ctx)
    template.stream(**data).dump(str(path), encoding="utf-8")
    return os.path.getsize(path)


def render_gallery(ctx: ReportContext) -> str:
    """The gallery page beside index.html: every per-participant figure as a thumbnail that
    opens at full size on click (``templates/gallery.html.j2``). The images are linked, not
    inlined, so neither this page nor index.html grows with the figures' bytes."""
    groups = []
    for section in SECTION_IDS:
        groups += gallery_groups(ctx.figures.get(section, []), section)
    return environment().get_template("gallery.html.j2").render(
        title=f"Per-participant figures: {ctx.cohort}", groups=groups, generated=ctx.generated)


# --------------------------------------------------------------------------------------------
# I/O helpers used by the rule script
# --------------------------------------------------------------------------------------------


def file_digest(path: str | os.PathLike) -> str:
    """sha256 of a file's bytes (the lock file of the software, shown under provenance)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def config_digest(config: dict) -> str:
    """sha256 of the canonical JSON of the config (sorted keys, compact separators)."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str,
                      ensure_ascii=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def software_versions(distribution: str = DISTRIBUTION) -> dict[str, str]:
    """Versions of python, of ``distribution`` (shown as ``bdft``, from its installed metadata,
    i.e. pyproject's version) and of every dependency it declares (pyproject
    ``dependencies``: numpy, scipy, pandas, statsmodels, matplotlib, seaborn, jinja2, ...)."""
    import platform

    out = {"python": platform.python_version()}
    try:
        out["bdft"] = metadata.version(distribution)
        requires = metadata.requires(distribution) or []
    except metadata.PackageNotFoundError:
        out["bdft"], requires = "not installed", []
    names = {re.split(r"[\s<>=!~;\[(]", r, maxsplit=1)[0] for r in requires if "extra ==" not in r}
    for name in sorted(names | set(VERSIONED), key=str.lower):
        try:
            out[name.lower()] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name.lower()] = "not installed"
    return out


def report_date(environ: dict | None = None, inputs: Iterable[str | os.PathLike] = ()) -> str:
    """Generation date (UTC): SOURCE_DATE_EPOCH when set (reproducible-builds.org), else the
    modification time of the newest of ``inputs`` (files, or directories: their newest file),
    else now.

    The date is the only part of the page that depends on when it was made; with either of the
    first two the page is byte-identical for the same inputs.
    """
    environ = os.environ if environ is None else environ
    epoch = environ.get("SOURCE_DATE_EPOCH")
    if epoch:
        moment = _dt.datetime.fromtimestamp(int(epoch), tz=_dt.UTC)
    else:
        newest = newest_mtime(inputs)
        moment = (_dt.datetime.fromtimestamp(newest, tz=_dt.UTC) if newest is not None
                  else _dt.datetime.now(tz=_dt.UTC))
    return moment.strftime("%Y-%m-%d %H:%M UTC")


def newest_mtime(paths: Iterable[str | os.PathLike]) -> float | None:
    """The newest modification time of ``paths`` (a directory: of the files below it)."""
    times = []
    for p in paths:
        p = Path(p)
        if p.is_dir():
            times += [f.stat().st_mtime for f in p.rglob("*") if f.is_file()]
        elif p.exists():
            times.append(p.stat().st_mtime)
    return max(times) if times else None


def read_tsv(path: str | os.PathLike) -> pd.DataFrame:
    """A TSV with identifiers kept as text."""
    return pd.read_csv(path, sep="\t", dtype={"participant_id": str, "session": str,
                                              "condition": str, "model": str})


def load_tables(paths: dict[str, str | os.PathLike | Sequence]) -> dict[str, pd.DataFrame]:
    """Read ``{key: path}``; a key with a list of paths is their concatenation; missing files
    are left out."""
    out: dict[str, pd.DataFrame] = {}
    for key, p in paths.items():
        files = [p] if isinstance(p, str | os.PathLike) else list(p)
        frames = [read_tsv(f) for f in files if os.path.exists(f)]
        if frames:
            out[key] = pd.concat(frames, ignore_index=True)
    return out


#: Figure names in the thesis' order within a section (substring of the file name).
FIGURE_ORDER = ("fig6", "vaf", "param", "spread", "psd", "reduction", "bdft_sessions", "delay",
                "cross_run", "step_trace", "endpoint", "gain", "bdft_identification",
                "bdft_evaluation", "parameters", "session_change")

#: Readable captions of the figures the stage rules write (substring of the name -> caption).
FIGURE_CAPTIONS = (
    ("identification:parameters", "Fig. 12: SA parameters (boxes) and OSFA values (red diamonds)"),
    ("fig6_bode", "Fig. 6: Bode plot of the FRF with the SA and OSFA models"),
    ("bode", "Bode plot of the FRF with the participant's SA model"),
    ("run_budget", "Identification-run budget: Eq. 6 reduction of SA, PP and OSFA against the "
                   "identification runs per participant (extension)"),
    ("vaf", "Fig. 11: VAF of the SA, PP and OSFA models on every identification run, in sample "
            "and leave one run out"),
    ("psd", "Fig. 13: PSD of the screen input, raw and cancelled"),
    ("reduction", "Fig. 14: BDFT reduction (Eq. 6) per participant"),
    ("bdft_sessions", "Fig. 15: BDFT share in the identification and evaluation sessions"),
    ("delay", "Sensitivity of the reduction to a delay mismatch"),
    ("cross_run", "Cross-run cancellation matrices (Tables 5-4 to 5-11)"),
    ("step_trace", "Fig. 16: step-task time trace"),
    ("endpoint_sd", "Fig. 17: endpoint SD of the step task"),
    ("gain_sweep", "Fig. 18: endpoint SD against the OSFA gain"),
    ("bdft_identification", "App. C: identification-day BDFT share vs anthropometrics"),
    ("bdft_evaluation", "App. C: evaluation-day BDFT share vs anthropometrics"),
    ("session_change", "App. C: BDFT change vs days between sessions"),
    ("parameters", "App. C: SA parameters vs BDFT share and anthropometrics"),
)


def figure_section(stage_dir: str, name: str) -> str:
    """Section of a figure from its stage directory and its file name."""
    if stage_dir == "identification":
        return "identification"
    lower = Path(name).stem.lower()
    for word, section in FIGURE_KEYWORDS:
        if word in lower:
            if stage_dir == "cancellation" and section == "hypotheses":
                continue
            return section
    return "pursuit" if stage_dir == "cancellation" else "between-subject"


def figure_sort_key(name: str) -> tuple:
    """Thesis order, then name, then condition (HOR before VER: side by side in the grid)."""
    stem = Path(name).stem.lower()
    rank = next((i for i, w in enumerate(FIGURE_ORDER) if w in stem), len(FIGURE_ORDER))
    return (rank, Path(name).name, str(Path(name).parent))


def stage_and_name(path: Path) -> tuple[str, str]:
    """(stage, name) of ``.../<stage>/figures/[sub/]file.png``: name keeps the subdirectory."""
    parts = path.parts
    if "figures" in parts:
        i = len(parts) - 1 - parts[::-1].index("figures")
        return (parts[i - 1] if i > 0 else "", "/".join(parts[i + 1:]))
    return (path.parent.name, path.name)


def load_figures(paths: Iterable[str | os.PathLike], page_dir: str | os.PathLike | None = None
                 ) -> dict[str, list[Figure]]:
    """PNG files (or directories of them) under ``<stage>/figures/`` grouped by section.

    A figure's name is its path below ``figures/`` (e.g. ``HOR/psd.png``). No file is read
    here: figures shown on index.html are inlined while the page is written, per-participant
    figures are linked from the gallery page. ``page_dir``: the report page's directory, for
    the links to the PNG and SVG files.
    """
    files: list[Path] = []
    for p in paths:
        p = Path(p)
        if p.is_dir():
            files += sorted(p.rglob("*.png"))
        elif p.suffix.lower() == ".png" and p.exists():
            files.append(p)
    out: dict[str, list[Figure]] = {}
    named = {stage_and_name(f): f for f in files}

    def rel(path: Path) -> str:
        if page_dir is None:
            return ""
        return Path(os.path.relpath(path, page_dir)).as_posix()

    for (stage, name) in sorted(named, key=lambda sn: (sn[0], figure_sort_key(sn[1]))):
        path = named[stage, name]
        svg = path.with_suffix(".svg")
        fig = Figure(name=name, path=str(path), inline=not figure_group(name), href=rel(path),
                     svg=rel(svg) if svg.exists() and page_dir is not None else "", stage=stage)
        out.setdefault(figure_section(stage, name), []).append(fig)
    return out


def load_paper(directory: str | os.PathLike) -> dict[str, pd.DataFrame]:
    """Every ``resources/paper/*.tsv`` by file stem."""
    d = Path(directory)
    if not d.is_dir():
        return {}
    return {f.stem: pd.read_csv(f, sep="\t") for f in sorted(d.glob("*.tsv"))}
