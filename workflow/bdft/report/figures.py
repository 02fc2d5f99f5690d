"""The figures of the page: the files the stages wrote, their captions and sections, inlined
(index.html) or linked (the gallery page)."""

from __future__ import annotations

import base64
import math
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from markupsafe import Markup

from ..runtime import place_file
from .blocks import render_block


@dataclass(frozen=True)
class Figure:
    """A figure file the report shows.

    ``name``: its path below ``<stage>/figures/`` (e.g. ``HOR/psd.png``); ``png`` its bytes or
    ``path`` its file (read only while the page is written, see :class:`DataURI`);
    ``inline``: inlined in index.html, else (a per-participant figure) shown on the gallery
    page by reference, so that neither the page nor the report job grows with the cohort;
    ``href`` and ``svg``: the PNG and the SVG beside it relative to the report page ('' when
    unknown / none); ``formats`` every other format of it, e.g. (("SVG", href), ("PDF", href)).
    """

    name: str
    png: bytes | None = None
    href: str = ""
    svg: str = ""
    stage: str = ""
    path: str = ""
    inline: bool = True
    #: The figure's other formats, (label, href) e.g. ("PDF", "figures/stats/x.pdf"), linked
    #: under it; the files live in the report's folder.
    formats: tuple[tuple[str, str], ...] = ()

    def read(self) -> bytes:
        """The PNG bytes (from ``png`` or the file)."""
        return self.png if self.png is not None else Path(self.path).read_bytes()

    def size(self) -> tuple[int, int]:
        """(width, height) from the PNG header."""
        if self.png is not None:
            return png_size(self.png)
        with open(self.path, "rb") as f:
            return png_size(f.read(24))

    def min_text_px(self) -> float:
        """The figure's smallest text in pixels of the PNG, as the figure module wrote it
        (bdft.figures.common.MIN_TEXT_KEY); nan when the PNG does not say."""
        if self.png is not None:
            return png_text_px(self.png)
        with open(self.path, "rb") as f:
            return png_text_px(f.read(65536))

    @property
    def anchor(self) -> str:
        """An id unique on the page (for the click-to-enlarge toggle)."""
        return "fig-" + re.sub(r"[^A-Za-z0-9]+", "-", f"{self.stage}-{self.name}").strip("-")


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


#: The PNG text chunk of a figure's smallest text (bdft.figures.common.MIN_TEXT_KEY).
MIN_TEXT_KEY = b"bdft-min-text-px"
#: The width [px] of a figure in the page's two-column grid, and across the page, at a window
#: of 1400 px (templates/report.css: main 1340 px, the grid's gaps and paddings).
HALF_WIDTH_PX, FULL_WIDTH_PX = 595, 1220
#: The smallest text a figure may show on screen [px].
MIN_SCREEN_TEXT_PX = 9.0


def png_text_px(png: bytes) -> float:
    """The value of the :data:`MIN_TEXT_KEY` text chunk before the image data; nan if none."""
    pos = 8
    while pos + 8 <= len(png):
        length = int.from_bytes(png[pos:pos + 4], "big")
        kind = png[pos + 4:pos + 8]
        if kind in (b"IDAT", b"IEND"):
            break
        if kind == b"tEXt":
            key, _, value = png[pos + 8:pos + 8 + length].partition(b"\0")
            if key == MIN_TEXT_KEY:
                try:
                    return float(value)
                except ValueError:
                    return float("nan")
        pos += 12 + length
    return float("nan")


def display_width(width: int, text_px: float) -> int:
    """The width [px] to show a figure of ``width`` pixels at, so that its smallest text
    (``text_px`` pixels of the PNG) is at least :data:`MIN_SCREEN_TEXT_PX` on screen: half the
    page when that suffices, else the width the text needs, at most the whole page (never
    above the PNG's own width)."""
    half = min(width, HALF_WIDTH_PX)
    if not (text_px > 0) or text_px * half / width >= MIN_SCREEN_TEXT_PX:
        return half
    # across the page, but no wider than the text needs (a pixel to spare for rounding), so
    # that a figure is not taller than it has to be
    needed = math.ceil(MIN_SCREEN_TEXT_PX * width / text_px) + 1
    return min(width, FULL_WIDTH_PX, max(needed, half))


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

    A figure spans the grid when it is wide (aspect > 1.9) or when its smallest text would
    be below :data:`MIN_SCREEN_TEXT_PX` at half the page (:func:`display_width`)."""
    cap = figure_caption(fig.name, section)
    w, h = fig.size() if fig.inline else (0, 0)
    text = fig.min_text_px() if fig.inline else float("nan")
    shown = display_width(w, text) if h else 0
    wide = bool(h and (w / h > 1.9 or shown > HALF_WIDTH_PX))
    return {"name": fig.name, "caption": cap, "anchor": fig.anchor,
            "src": DataURI(fig) if fig.inline else fig.href,
            "href": fig.href, "svg": fig.svg, "wide": wide,
            # a figure across the page is shown as wide as its text needs
            "width_px": shown if wide and shown > HALF_WIDTH_PX else 0,
            "text_px": f"{text:.1f}" if text == text else "",
            "formats": list(fig.formats)}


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
            # the group and the condition are the headings: the caption names the participant,
            # or the batch of participants a figure shows side by side
            stem = Path(f.name).stem
            who = stem if stem.startswith("sub-") else f"participants of batch {stem}"
            entry = {**figure_data(f, section), "caption": f"{who}, {cond}"}
            groups.setdefault(g, {}).setdefault(cond, []).append(entry)
    return [{"id": f"{section}-{g}" if section else g, "caption": figure_caption(g),
             "n": sum(len(v) for v in conds.values()),
             "conditions": [{"name": c, "figures": v} for c, v in conds.items()]}
            for g, conds in groups.items()]


#: Figures that support a section rather than show its thesis result (substring of the
#: name; a section id: all of its figures): shown, at the size they need, behind a "More
#: figures" summary, so that the page stays short.
SECONDARY_FIGURES = ("delay", "cross_run", "step_trace", "section:between-subject")


def is_secondary(name: str, section: str = "") -> bool:
    """Whether a figure goes behind the section's "More figures" (:data:`SECONDARY_FIGURES`)."""
    stem = Path(name).stem.lower()
    return any(w == f"section:{section}" if w.startswith("section:") else w in stem
               for w in SECONDARY_FIGURES)


def figures_block(figures: Sequence[Figure], section: str = "",
                  optional: bool = False) -> dict:
    """A grid of figures, or a note when the stage wrote none (none if ``optional``).

    The section's thesis figures are shown, the others (:data:`SECONDARY_FIGURES`) behind a
    "More figures" summary. Per-participant figures (``group/<condition>/<participant>.png``)
    are not on the page: a link leads to their group on the gallery page
    (:data:`GALLERY_PAGE`).
    """
    shown = [f for f in figures if f.inline]
    main = [figure_data(f, section) for f in shown if not is_secondary(f.name, section)]
    more = [figure_data(f, section) for f in shown if is_secondary(f.name, section)]
    links = [{"caption": g["caption"], "n": g["n"], "href": f"{GALLERY_PAGE}#{g['id']}"}
             for g in gallery_groups(figures, section)]
    return {"kind": "figures", "main": main, "more": more, "optional": optional,
            "groups": links,
            "more_summary": "More figures: " + "; ".join(dict.fromkeys(
                re.sub(r" \([A-Z0-9_]+\)$", "", f["caption"]) for f in more)) if more else ""}


def figures_html(figures: Sequence[Figure], section: str = "") -> Markup:
    """:func:`figures_block` rendered to HTML."""
    return render_block(figures_block(figures, section))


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


#: Figure names in the thesis' order within a section (substring of the file name).
FIGURE_ORDER = ("fig6", "vaf", "param", "spread", "psd", "reduction", "bdft_sessions", "delay",
                "cross_run", "step_trace", "endpoint", "gain", "bdft_identification",
                "bdft_evaluation", "parameters", "session_change")


#: Readable captions of the figures the stage rules write (substring of the name -> caption).
FIGURE_CAPTIONS = (
    ("identification:parameters", "Fig. 12: SA parameters (boxes) and OSFA values (red diamonds)"),
    ("fig6_bode", "Fig. 6: Bode plot of the FRF with the SA and OSFA models"),
    ("bode", "Bode plots of the FRF with each participant's SA model"),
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


#: The formats a figure may have beside its PNG (config figures.formats), in link order.
OTHER_FORMATS = ("svg", "pdf")


def report_file(files_dir: str | os.PathLike, path: str | os.PathLike) -> Path:
    """Where the report's folder keeps its copy of the figure file ``path``
    (``.../<stage>/figures/<name>``): ``files_dir/<stage>/<name>``."""
    stage, name = stage_and_name(Path(path))
    return Path(files_dir) / stage / name


def load_figures(paths: Iterable[str | os.PathLike], page_dir: str | os.PathLike | None = None,
                 files_dir: str | os.PathLike | None = None,
                 place: bool = True) -> dict[str, list[Figure]]:
    """PNG files (or directories of them) under ``<stage>/figures/`` grouped by section.

    A figure's name is its path below ``figures/`` (e.g. ``HOR/psd.png``). No PNG is read
    here: figures shown on index.html are inlined while the page is written, per-participant
    figures are linked from the gallery page. ``page_dir``: the report page's directory, for
    the links. ``files_dir`` (inside ``page_dir``): where the files the pages link are put,
    ``<stage>/<name>``: every per-participant PNG and every figure's other formats
    (:data:`OTHER_FORMATS` beside its PNG), so that the report's folder copied alone keeps
    every image and link (:func:`place_file`). Without it the links lead to the files where
    the stages wrote them. ``place``: put the files there; else they are there already
    (the workflow's rules report_files_*, :func:`report_file`), and a missing one is an error.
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

    def linked(path: Path, stage: str, name: str) -> str:
        if files_dir is None:
            return rel(path)
        target = Path(files_dir) / stage / Path(name).with_suffix(path.suffix)
        if place:
            place_file(path, target)
        elif not target.is_file():
            raise FileNotFoundError(f"{target}: the report's copy of {path} is missing")
        return rel(target)

    for (stage, name) in sorted(named, key=lambda sn: (sn[0], figure_sort_key(sn[1]))):
        path = named[stage, name]
        inline = not figure_group(name)
        others = tuple((ext.upper(), linked(path.with_suffix(f".{ext}"), stage, name))
                       for ext in OTHER_FORMATS if path.with_suffix(f".{ext}").exists()
                       and page_dir is not None)
        href = rel(path) if inline or page_dir is None else linked(path, stage, name)
        fig = Figure(name=name, path=str(path), inline=inline, href=href,
                     svg=next((h for k, h in others if k == "SVG"), ""), stage=stage,
                     formats=others)
        out.setdefault(figure_section(stage, name), []).append(fig)
    return out
