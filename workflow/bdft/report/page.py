"""The pages: the sections in page order, index.html (rendered or streamed) and gallery.html."""

from __future__ import annotations

import os

from .blocks import Section, environment
from .context import SECTION_IDS, ReportContext
from .figures import gallery_groups
from .format import PAPER_LABEL
from .sections.cancellation import section_gain_sweep, section_pursuit, section_step
from .sections.checks import section_estimation, section_validation
from .sections.headline import section_provenance, section_scorecard
from .sections.identification import section_identification
from .sections.pooling import section_pooling
from .sections.stats import section_between_subject, section_hypotheses

#: The builders of the page's sections in page order; each returns a :class:`Section` (or
#: None to leave it out). To add a section: write a builder here (data only) and, if the
#: generic ``section.html.j2`` does not fit, a template ``templates/sections/<id>.html.j2``.
SECTION_BUILDERS = (
    section_scorecard, section_provenance, section_validation, section_identification,
    section_pursuit, section_step, section_gain_sweep, section_between_subject,
    section_hypotheses, section_estimation, section_pooling,
)


def build_sections(ctx: ReportContext) -> list[Section]:
    """The page's sections in page order (:data:`SECTION_BUILDERS`)."""
    sections = [build(ctx) for build in SECTION_BUILDERS]
    for s in sections:
        if s is not None:
            s.blocks = [b for b in s.blocks if b is not None]
    return [s for s in sections if s is not None]


def render_report(ctx: ReportContext) -> str:
    """The whole report as one self-contained HTML document (``templates/report.html.j2``)."""
    template, data = _report_page(ctx)
    return template.render(**data)


def _report_page(ctx: ReportContext):
    # a replication of the thesis' design is a reproduction report; any other cohort a study
    # report of its own results (bdft.report.replication)
    kind = "reproduction" if ctx.replication else "study"
    return environment().get_template("report.html.j2"), dict(
        title=f"BDFT {kind} report: {ctx.cohort}", replication=ctx.replication,
        paper_label=PAPER_LABEL, sections=build_sections(ctx), generated=ctx.generated,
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
