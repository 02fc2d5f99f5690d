"""What the report shows: :class:`ReportContext` (the cohort's tables, figures, thesis tables
and provenance), the sections in the thesis' order, and reading the tables."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field

import pandas as pd

from .figures import Figure

#: Sections in the thesis' order: (id, title, thesis section).
SECTIONS: tuple[tuple[str, str, str], ...] = (
    ("identification", "BDFT identification", "IV.A.1-2, Fig. 11-12, Table 3"),
    ("pursuit", "Cancellation: pursuit task", "IV.B, Fig. 13-15"),
    ("step", "Cancellation: step task", "IV.C.1, Fig. 16-17"),
    ("gain-sweep", "Step task: gain sweep", "IV.C.2, Fig. 18"),
    ("between-subject", "Between-subject variability", "IV.A.3, Table 4, App. C"),
    ("hypotheses", "Hypotheses H1-H3", "III.G, V"),
    ("pooling", "Extension: partially pooled models and the identification-run budget", ""),
)


SECTION_IDS = tuple(s[0] for s in SECTIONS)


EVALUATION_SECTIONS = ("pursuit", "step", "gain-sweep", "hypotheses")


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
    #: The scorecard's rows (``report/scorecard.tsv``, bdft.report.scorecard.read_scorecard);
    #: None: computed from ``tables`` when the page is rendered.
    scorecard: list[dict] | None = None
    #: Whether the cohort replicates the thesis' design (bdft.report.replication): its page is
    #: a reproduction report with the thesis scorecard; else a study report of its own results,
    #: with no thesis verdict. ``design_differences``: how its design differs from the thesis'.
    replication: bool = True
    design_differences: list[str] = field(default_factory=list)

    def table(self, key: str) -> pd.DataFrame | None:
        """The table ``key`` or None when it was not produced."""
        return self.tables.get(key)

    @property
    def source(self) -> dict:
        return self.config.get("cohorts", {}).get(self.cohort, {})

    @property
    def simulated(self) -> bool:
        """Whether the workflow built the cohort's logs (a ``simulate:`` section in the config);
        never read from a simulator's truth files."""
        return "simulate" in self.source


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
