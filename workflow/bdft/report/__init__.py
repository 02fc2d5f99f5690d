"""The self-contained HTML reproduction report (``results/<cohort>/report/index.html``) and
its gallery of per-participant figures (``gallery.html`` beside it).

A researcher reads this page instead of the results chapter of the thesis (Part I, Section IV):
a headline scorecard (one row per claim of the thesis, reproduced yes / partly / no by
:func:`~bdft.report.scorecard.scorecard_rule`), provenance of the cohort, then one section per
stage in the thesis' order, each with a verdict styled by its outcome, its figures, and this
cohort's numbers beside the thesis' values transcribed in ``resources/paper/``. Fits at a bound,
runs with a low VAF and excluded runs are listed.

Modules (a newcomer's map):

- :mod:`.replication`: whether a cohort replicates the thesis' design (forcing, window,
  conditions, sessions; standard library only). Only a replication gets the thesis scorecard;
  any other cohort a *study report*: its own results and H1-H3 decisions, no thesis verdict.
- :mod:`.scorecard`: the scientific verdicts, one row per headline claim of the thesis (pure),
  or a study's headline rows. Rule ``scorecard`` writes them to ``report/scorecard.tsv``; the
  page only renders that file.
- :mod:`.context`: :class:`ReportContext`, everything the page shows, and reading the tables.
- :mod:`.summaries`: summaries of the cohort's tables (medians of the thesis' figures ...).
- :mod:`.paper`: the thesis' values of ``resources/paper/`` (lookup, formatting, joins).
- :mod:`.format`: how values, p-values, headers and thesis values are printed.
- :mod:`.blocks`: the plain-dict blocks of a section, :class:`Section`, the Jinja2 environment.
- :mod:`.figures`: the figure files, their captions and sections, inlined or on the gallery.
- :mod:`.sections`: one builder per section (data only; a section is a list of blocks).
- :mod:`.page`: the sections in page order, ``index.html`` and ``gallery.html``.
- :mod:`.provenance`: digests, versions, the git commit and the date (standard library only).
- :mod:`.check`: what a reader checks without a browser: tables in view, long decimals, tracker
  references, links that leave the report's folder (standard library only; ``bdft bundle``).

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
  markup, with autoescaping on; the prose is in ``templates/sections/<name>.txt.j2`` (one macro
  per text, filled in by :func:`~bdft.report.blocks.prose`). Adding a section: a
  builder listed in :data:`~bdft.report.page.SECTION_BUILDERS` (page order), and a template
  ``sections/<id>.html.j2`` only if the generic one does not fit (it gets ``section`` with
  ``section.data`` for free-form data).
- I/O (reading the tables, the figures, the versions, the date, the git commit) is in the
  ``load_*`` / ``report_date`` / ``software_versions`` / ``git_commit`` helpers, used by
  ``workflow/scripts/html_report.py``.

Thesis values are read from whatever ``resources/paper/*.tsv`` exists and are labelled
"thesis (paper)"; without the tables a value is "not transcribed", a model the thesis does
not have (run model, adaptive canceller) is "not in the thesis (extension)", anything else the
tables lack "not stated as a number in the thesis". The only content that comes from a
simulator's truth is the recovery summary, shown in a box labelled as a simulator check.

Every public name of the modules is available as ``bdft.report.<name>`` (``from bdft import
report; report.render_report(...)``). The modules are imported on first use, so that
``from bdft.report.provenance import config_digest`` (the Snakemake process, common.smk)
does not import pandas, numpy or Jinja2.
"""

from __future__ import annotations

import importlib
import types

#: The modules whose public names ``bdft.report`` offers, searched in this order.
MODULES = (
    "format", "blocks", "figures", "context", "summaries", "paper", "scorecard", "inputs",
    "provenance", "replication", "check", "sections.common", "sections.headline", "sections.identification",
    "sections.cancellation", "sections.stats", "sections.checks", "sections.pooling", "page",
)


def __getattr__(name: str):
    """``bdft.report.<name>``: the public name of one of :data:`MODULES` (imported on first use)."""
    if not name.startswith("__"):
        for sub in MODULES:
            module = importlib.import_module(f"{__name__}.{sub}")
            value = vars(module).get(name, _MISSING)
            if value is not _MISSING and not isinstance(value, types.ModuleType):
                globals()[name] = value
                return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    names = set(globals())
    for sub in MODULES:
        module = importlib.import_module(f"{__name__}.{sub}")
        names |= {n for n, v in vars(module).items() if not isinstance(v, types.ModuleType)}
    return sorted(names)


_MISSING = object()
