"""The figures of the page: the files the stages wrote, their captions and sections, inlined
(index.html) or linked (the gallery page)."""

from __future__ import annotations

import base64
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from markupsafe import Markup

from .blocks import render_block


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
