"""Helpers shared by the figure modules: saving (PNG, optional SVG), point labels that do not
overlap, and the thesis' values (resources/paper/reported_values.tsv) to mark on a figure."""

from __future__ import annotations

import math
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.layout_engine import PlaceHolderLayoutEngine  # noqa: E402

#: Offsets (points) tried in turn for a point label: right-up first, then around the point.
LABEL_OFFSETS = ((3, 3), (3, -9), (-10, 3), (-10, -9), (6, -3), (-14, -3), (0, 7), (0, -12),
                 (8, 8), (-16, 8), (8, -14), (-16, -14), (12, -3), (-20, -3))


def participant_label(participant_id: str) -> str:
    """'sub-07' -> '7': the participant number every figure labels a participant with (the
    thesis' way); other ids unchanged."""
    tail = re.sub(r"^sub-", "", str(participant_id))
    return str(int(tail)) if tail.isdigit() else tail


def without_layout_engine(fig):
    """``fig`` without the placeholder layout engine ``Figure.tight_layout`` leaves behind.

    The layout is done and fixed by then, but ``savefig`` treats any layout engine as one to
    run and draws the whole figure once more before it renders it (ticks, text and mathtext
    laid out twice: a third of a figure's saving time), to the same pixels. Returns ``fig``."""
    if isinstance(fig.get_layout_engine(), PlaceHolderLayoutEngine):
        with matplotlib.rc_context({"figure.autolayout": False,
                                    "figure.constrained_layout.use": False}):
            fig.set_layout_engine(None)
    return fig


def no_data(fig, ax, title: str | None, message: str, fontsize: float = 11):
    """``fig`` with ``message`` in place of the data of ``ax`` (e.g. a condition the cohort has
    no run of for this figure), titled ``title`` (None: the caller titles it), laid out."""
    ax.text(0.5, 0.5, message, ha="center", va="center", transform=ax.transAxes,
            fontsize=fontsize)
    ax.set_xticks([])
    ax.set_yticks([])
    if title is not None:
        ax.set_title(title)
    fig.tight_layout()
    return fig


def plain_log_ticks(*axes) -> None:
    """Tick labels of log-scaled ``axes`` (matplotlib Axis objects) as plain numbers: the
    decades and the 2 and 5 of each (0.2, 0.5, 1, 2, 5, 10, 20), instead of powers of ten
    (2×10⁰); a Bode plot spans one to three decades."""
    from matplotlib.ticker import FuncFormatter

    def label(value, _position):
        mantissa = value / 10 ** math.floor(math.log10(value) + 1e-9)
        return f"{value:g}" if any(abs(mantissa - m) < 1e-6 for m in (1, 2, 5)) else ""

    for axis in axes:
        axis.set_major_formatter(FuncFormatter(label))
        axis.set_minor_formatter(FuncFormatter(label))


#: The PNG text chunk that holds a figure's smallest text in pixels of the PNG
#: (:func:`min_text_px`): the report sizes a figure so that this text is readable on screen.
MIN_TEXT_KEY = "bdft-min-text-px"


def min_text_pt(fig) -> float:
    """The size [pt] of the smallest visible, non-empty text of ``fig`` (titles, labels, tick
    labels, legends, annotations); nan without text."""
    from matplotlib.text import Text

    sizes = [t.get_fontsize() for t in fig.findobj(Text)
             if t.get_visible() and t.get_text().strip()
             and (t.axes is None or t.axes.get_visible())]
    return float(min(sizes)) if sizes else float("nan")


def min_text_px(fig, dpi: float) -> float:
    """:func:`min_text_pt` in pixels of an image written at ``dpi``."""
    return min_text_pt(fig) * dpi / 72.0


#: The print settings when a caller gives none (the config's defaults, figures: in
#: workflow/schemas/config.schema.json).
DEFAULT_FIGURE_SETTINGS = {"formats": ["png"], "print_width_mm": {"single": 89, "double": 183},
                           "min_print_pt": 7}


def print_text_pt(fig, width_mm: float) -> float:
    """The smallest text of ``fig`` [pt] when the figure is printed ``width_mm`` wide."""
    return min_text_pt(fig) * (width_mm / 25.4) / fig.get_figwidth()


def fit_print_size(fig, preset: str, settings: dict | None = None) -> float:
    """Raise every text of ``fig`` that, printed at the width of ``preset`` ("single" or
    "double" column, ``settings["print_width_mm"]``), would be below
    ``settings["min_print_pt"]`` to that size (larger texts, e.g. titles, are kept); a figure
    laid out by tight_layout is laid out again. Returns the factor of its smallest text
    (1: unchanged)."""
    from matplotlib.text import Text

    settings = {**DEFAULT_FIGURE_SETTINGS, **(settings or {})}
    width = float(settings["print_width_mm"][preset])
    smallest = print_text_pt(fig, width)
    if not np.isfinite(smallest) or smallest >= settings["min_print_pt"]:
        return 1.0
    # the size on the figure that prints at min_print_pt
    floor = float(settings["min_print_pt"]) * fig.get_figwidth() / (width / 25.4) * 1.001
    factor = floor / min_text_pt(fig)
    for t in fig.findobj(Text):
        if t.get_fontsize() < floor:
            t.set_fontsize(floor)
    # a figure laid out by tight_layout is laid out again (a constrained layout redoes itself
    # when drawn; a figure placed by hand keeps its placement)
    if isinstance(fig.get_layout_engine(), PlaceHolderLayoutEngine):
        fig.tight_layout()
    return factor


def save_figure(fig, png_path, dpi: int = 120, svg: bool = False,
                settings: dict | None = None, preset: str | None = "double") -> list[Path]:
    """Write ``fig`` as PNG and the other formats of ``settings["formats"]`` (svg, pdf) beside
    it (same name), without date metadata so the same figure gives the same bytes; close it.
    The figure is first fitted to its print width (:func:`fit_print_size`, ``preset``: a
    single or double column; None: not fitted, a figure for the screen only); the PNG holds
    its smallest text in pixels (text chunk
    :data:`MIN_TEXT_KEY`). ``svg``: also an SVG (as ``formats`` with svg). Returns the files."""
    png_path = Path(png_path)
    settings = {**DEFAULT_FIGURE_SETTINGS, **(settings or {})}
    formats = [f for f in settings["formats"] if f != "png"]
    if svg and "svg" not in formats:
        formats.append("svg")
    if preset is not None:  # None: a figure for the screen only (the gallery's Bode grids)
        fit_print_size(fig, preset, settings)
    without_layout_engine(fig)
    smallest = min_text_px(fig, dpi)
    meta = {"Software": None}
    if np.isfinite(smallest):
        meta[MIN_TEXT_KEY] = f"{smallest:.1f}"
    fig.savefig(png_path, dpi=dpi, metadata=meta)
    written = [png_path]
    for fmt in formats:
        path = png_path.with_suffix(f".{fmt}")
        # fixed ids of the SVG's elements (svg.hashsalt) and no dates: the same figure gives
        # the same bytes
        with matplotlib.rc_context({"svg.hashsalt": "bdft"}):
            fig.savefig(path, format=fmt, metadata={"Creator": None, "Date": None}
                        if fmt == "svg" else {"Creator": None, "Producer": None,
                                              "CreationDate": None})
        written.append(path)
    plt.close(fig)
    return written


def _overlap(a, b) -> float:
    """Overlap area of two display-space bounding boxes (pixels²)."""
    w = min(a.x1, b.x1) - max(a.x0, b.x0)
    h = min(a.y1, b.y1) - max(a.y0, b.y0)
    return w * h if w > 0 and h > 0 else 0.0


def place_labels(ax, x, y, labels, fontsize: float = 7, draw: bool = True, **kwargs) -> list:
    """Label points without overlaps: each label takes the first offset of
    :data:`LABEL_OFFSETS` whose box overlaps no label placed before, no other point and no text
    already in the axes (a note in its corner; the least overlapping offset if every one
    collides). Returns the annotations.

    The figure is drawn first so that the boxes are in final coordinates (layout and aspect
    applied); ``draw=False`` when the caller has just drawn it (:func:`label_axes`: one draw
    for the labels of every axes of a figure, since a label does not take part in the layout).
    """
    fig = ax.figure
    if draw:
        fig.draw_without_rendering()  # the layout, without rasterising the figure
    renderer = fig.canvas.get_renderer()
    pts = ax.transData.transform(np.column_stack([np.asarray(x, float), np.asarray(y, float)]))
    r = 3.0 * fig.dpi / 72.0  # marker radius in pixels (s = 20 scatter markers)
    point_boxes = [matplotlib.transforms.Bbox([[px - r, py - r], [px + r, py + r]])
                   for px, py in pts]
    # the texts already in the axes (e.g. a panel's note in its corner) are obstacles too
    notes = [(t.get_bbox_patch() or t).get_window_extent(renderer) for t in ax.texts
             if t.get_visible()]
    placed, out = [], []
    # densest points first: they have the fewest free places
    order = np.argsort([-sum(math.dist(p, q) < 25 for q in pts) for p in pts], kind="stable")
    for i in order:
        best = None
        for dx, dy in LABEL_OFFSETS:
            ann = ax.annotate(str(labels[i]), (x[i], y[i]), xytext=(dx, dy),
                              textcoords="offset points", fontsize=fontsize, **kwargs)
            ann.set_in_layout(False)  # a label must not move the axes it was placed in
            box = ann.get_window_extent(renderer).expanded(1.05, 1.1)
            cost = sum(_overlap(box, b) for b in (*placed, *notes))
            cost += sum(_overlap(box, b) for j, b in enumerate(point_boxes) if j != i)
            if best is None or cost < best[0]:
                if best is not None:
                    best[1].remove()
                best = (cost, ann, box)
            else:
                ann.remove()
            if cost == 0:
                break
        placed.append(best[2])
        out.append(best[1])
    return out


def label_axes(fig, pending: dict, fontsize: float = 7) -> None:
    """:func:`place_labels` for every axes of ``fig`` in ``pending`` (axes -> (x, y, labels),
    removed from it), after a single draw of the figure: labels are kept out of the layout,
    so placing one axes' labels moves no other axes."""
    todo = [(ax, pending.pop(ax)) for ax in fig.axes if ax in pending]
    todo = [(ax, pts) for ax, pts in todo if len(pts[2])]
    if not todo:
        return
    fig.draw_without_rendering()
    for ax, (x, y, labels) in todo:
        place_labels(ax, x, y, labels, fontsize=fontsize, draw=False)


def thesis_value(reported: pd.DataFrame | None, quantity: str, condition: str,
                 model: str | None = None) -> float | None:
    """A single thesis value of ``reported_values.tsv`` (the condition's row, else 'both'),
    or None when the thesis gives none (or only a range)."""
    if reported is None or reported.empty:
        return None
    rows = reported[reported["quantity"].astype(str) == quantity]
    rows = rows[rows["condition"].astype(str).isin([condition, "both"])]
    if model is not None:
        rows = rows[rows["model"].astype(str) == model]
    rows = rows.iloc[np.argsort((rows["condition"].astype(str) != condition).to_numpy(),
                                kind="stable")]
    for v in rows["value"]:
        try:
            v = float(v)
        except (TypeError, ValueError):
            continue
        if np.isfinite(v):
            return v
    return None
