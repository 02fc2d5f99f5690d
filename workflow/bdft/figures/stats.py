"""Figures of the between-subject analysis: Appendix C, Figures C-1 to C-8.

Scatter plots of Eq. C.1-normalised variables (each variable scaled to [0, 1] over the
participants of one condition), every point labelled with the participant's number, and each
panel annotated with the Pearson r of the *unnormalised* data (normalisation is affine and does
not change r) from ``stats/correlations.tsv``.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from bdft.figures.common import label_axes, participant_label  # noqa: E402
from bdft.stats import (  # noqa: E402
    ANTHROPOMETRICS,
    MIN_N_CORRELATION,
    PARAMETERS,
    min_max_normalise,
)

LABELS = {
    "bdft_identification_pct": r"BDFT $\sigma^2_{u_{fd}}/\sigma^2_u$",
    "bdft_evaluation_pct": r"BDFT $\sigma^2_{u_{fd}}/\sigma^2_u$",
    "height_cm": "height",
    "weight_kg": "weight",
    "bmi": "BMI",
    "G": r"$G_{BDFT}$",
    "omega": r"$\omega_{BDFT}$",
    "zeta": r"$\zeta_{BDFT}$",
    "tau": r"$\tau_{BDFT}$",
}
POINT_COLOUR = "#1f77b4"
#: Axes -> (x, y, labels) of points still to label (:func:`label_points`).
PENDING_LABELS: dict = {}


def label_points(fig, fontsize: float = 7) -> None:
    """Label the points of every axes of ``fig`` drawn by :func:`scatter_labelled`, each label
    placed clear of the other labels and points (:func:`bdft.figures.common.place_labels`)."""
    label_axes(fig, PENDING_LABELS, fontsize=fontsize)


@dataclass(frozen=True)
class CorrelationNote:
    """What a panel says of a pair's correlation: ``text`` (empty: the pair is not in the
    table), whether r was ``computed`` (``text`` gives r, its CI and p; else the reason why
    not) and whether it is ``significant`` after the Holm correction."""

    text: str = ""
    computed: bool = False
    significant: bool = False


def correlation_note(correlations: pd.DataFrame, condition: str, x: str, y: str
                     ) -> CorrelationNote:
    """The pair's (either order) note: 'r = 0.77 [0.47, 0.91] / p = 0.0002, Holm p = 0.007,
    n = 18', with a trailing ' *' when significant after the Holm correction; or the reason
    for a NaN r."""
    c = correlations[(correlations["condition"] == condition)
                     & (((correlations["x"] == x) & (correlations["y"] == y))
                        | ((correlations["x"] == y) & (correlations["y"] == x)))]
    if c.empty:
        return CorrelationNote()
    row = c.iloc[0]
    if np.isnan(row["r"]):
        return CorrelationNote(str(row["reason"]) if isinstance(row["reason"], str)
                               else "r not computed")
    significant = bool(row["significant_holm"])
    star = " *" if significant else ""
    return CorrelationNote(
        f"r = {row['r']:.2f} [{row['ci_low']:.2f}, {row['ci_high']:.2f}]{star}\n"
        f"p = {row['p_value']:.2g}, Holm p = {row['p_holm']:.2g}, n = {int(row['n'])}",
        computed=True, significant=significant)


def scatter_labelled(ax, x, y, labels, note: CorrelationNote = CorrelationNote()) -> None:
    """Points (x, y) in [0, 1]^2, each labelled, with ``note`` in the upper-left corner."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ok = ~(np.isnan(x) | np.isnan(y))
    ax.scatter(x[ok], y[ok], s=18, color=POINT_COLOUR, zorder=3)
    # labelled by label_points once the figure is complete (final layout: no overlaps)
    PENDING_LABELS[ax] = (x[ok], y[ok], list(np.asarray(labels)[ok]))
    ax.set_xlim(-0.08, 1.12)
    ax.set_ylim(-0.08, 1.3)
    ax.set_xticks([0, 0.5, 1])
    ax.set_yticks([0, 0.5, 1])
    ax.grid(True, alpha=0.3)
    if not ok.any():
        ax.text(0.5, 0.5, "no complete pairs", ha="center", va="center", transform=ax.transAxes)
    if note.text:
        # a reason (r not computed: one long line) is wrapped to the panel and kept out of
        # the layout: 16 of them in the layout squeezed the panels until the constrained
        # layout gave up. The r-and-p notes stay in the layout, which makes room for them.
        text = ax.text(0.02, 0.98, note.text if note.computed else textwrap.fill(note.text, 34),
                       ha="left", va="top", fontsize=7, transform=ax.transAxes,
                       fontweight="bold" if note.significant else "normal",
                       bbox={"facecolor": "#fde9e7" if note.significant else "white",
                             "edgecolor": "0.8", "alpha": 0.9, "pad": 2})
        text.set_in_layout(note.computed)


def _no_data(fig, message: str):
    fig.text(0.5, 0.5, message, ha="center", va="center", fontsize=12, wrap=True)
    return fig


#: Eq. C.1 scales each variable over the participants of a condition: fewer than this many
#: leave every normalised value undefined (max x = min x).
MIN_N_NORMALISED = 2


def note_figure(title: str, message: str, width: float = 11):
    """A figure ``width`` inches wide of ``title`` and one ``message``, no axes: what an
    Appendix C grid shows when it has nothing to plot."""
    fig = plt.figure(figsize=(width, 3.2))
    fig.suptitle(title)
    return _no_data(fig, message)


def too_few_to_normalise(data: pd.DataFrame, condition: str, title: str):
    """A :func:`note_figure` instead of a grid of empty panels, when the condition has fewer
    than :data:`MIN_N_NORMALISED` participants (Eq. C.1 is undefined for every variable);
    None when it has enough."""
    n = data["participant_id"].nunique()
    if n >= MIN_N_NORMALISED:
        return None
    where = ("\nThe values of the one participant are in stats/between_subject.tsv."
             if n == 1 else "")
    return note_figure(title, f"Eq. C.1 normalises each variable over the participants: it "
                              f"needs at least {MIN_N_NORMALISED}, and condition {condition} "
                              f"has {n or 'none'}.{where}")


def bdft_vs_anthropometrics(between: pd.DataFrame, correlations: pd.DataFrame, condition: str,
                            bdft: str, session_label: str):
    """Figures C-1 to C-4: normalised BDFT share (``bdft`` column) against height, weight, BMI."""
    data = between[between["condition"] == condition].sort_values("participant_id")
    title = (f"BDFT share vs anthropometric measures, {session_label}, condition "
             f"{condition}\n(Eq. C.1-normalised)")
    if data[bdft].isna().all():
        return note_figure(title, f"No {session_label} BDFT for this cohort")
    # one participant: a note, not three empty panels
    note = too_few_to_normalise(data, condition, title)
    if note is not None:
        return note
    fig, axes = plt.subplots(1, len(ANTHROPOMETRICS), figsize=(11, 3.9), sharey=True,
                             layout="constrained")
    fig.suptitle(title)
    labels = data["participant_id"].map(participant_label).to_numpy()
    y = min_max_normalise(data[bdft])
    for ax, measure in zip(axes, ANTHROPOMETRICS, strict=True):
        scatter_labelled(ax, min_max_normalise(data[measure]), y, labels,
                         correlation_note(correlations, condition, measure, bdft))
        ax.set_xlabel(f"normalised {LABELS[measure]} [-]")
    axes[0].set_ylabel(f"normalised {LABELS[bdft]} [-]")
    label_points(fig)
    return fig


def parameters_vs_bdft(between: pd.DataFrame, correlations: pd.DataFrame, condition: str):
    """Figures C-5/C-6: normalised SA parameters against BDFT share and anthropometric measures."""
    data = between[between["condition"] == condition].sort_values("participant_id")
    columns = ["bdft_identification_pct", *ANTHROPOMETRICS]
    title = (f"SA model parameters vs BDFT share (identification session) and "
             f"anthropometric measures,\ncondition {condition} (Eq. C.1-normalised)")
    # one participant: a note, not sixteen empty panels
    note = too_few_to_normalise(data, condition, title)
    if note is not None:
        return note
    fig, axes = plt.subplots(len(PARAMETERS), len(columns), figsize=(11, 10.5), sharex=True,
                             sharey=True, layout="constrained")
    fig.suptitle(title)
    labels = data["participant_id"].map(participant_label).to_numpy()
    for i, parameter in enumerate(PARAMETERS):
        y = min_max_normalise(data[parameter])
        for j, column in enumerate(columns):
            ax = axes[i, j]
            scatter_labelled(ax, min_max_normalise(data[column]), y, labels,
                             correlation_note(correlations, condition, column, parameter))
            if i == len(PARAMETERS) - 1:
                ax.set_xlabel(f"normalised {LABELS[column]} [-]")
            if j == 0:
                ax.set_ylabel(f"normalised {LABELS[parameter]} [-]")
    label_points(fig)
    return fig


def session_change(between: pd.DataFrame, correlations: pd.DataFrame, condition: str,
                   sessions: tuple[str, str]):
    """Figures C-7/C-8: BDFT change between sessions [percentage points] vs days between them.

    Positive: more feedthrough on the identification day (``sessions[0]``) than on the
    evaluation day (``sessions[1]``).
    """
    data = between[between["condition"] == condition].sort_values("participant_id")
    fig, ax = plt.subplots(figsize=(6.4, 4.6), layout="constrained")
    ax.set_title(f"Change of BDFT between sessions vs days between them, condition {condition}",
                 fontsize=10)
    if data["bdft_change_pct"].isna().all():
        ax.set_axis_off()
        return _no_data(fig, "No evaluation session (or no session dates) in this cohort")
    x, y = data["days_between"].to_numpy(float), data["bdft_change_pct"].to_numpy(float)
    ok = ~(np.isnan(x) | np.isnan(y))
    ax.axhline(0.0, color="0.4", lw=0.8, zorder=1)
    ax.scatter(x[ok], y[ok], s=22, color=POINT_COLOUR, zorder=3)
    for xi, yi, label in zip(x[ok], y[ok], data["participant_id"].map(participant_label)[ok],
                             strict=True):
        ax.annotate(label, (xi, yi), xytext=(4, 2), textcoords="offset points", fontsize=8)
    if ok.sum() >= MIN_N_CORRELATION and np.ptp(x[ok]) > 0:  # no line through 2-3 points
        slope, intercept = np.polyfit(x[ok], y[ok], 1)
        grid = np.linspace(x[ok].min(), x[ok].max(), 2)
        ax.plot(grid, intercept + slope * grid, color="C1", lw=1.2, label="least-squares line")
        ax.legend(loc="upper right", fontsize=8)
    note = correlation_note(correlations, condition, "days_between", "bdft_change_pct").text
    ax.text(0.02, 0.98, note, ha="left", va="top", fontsize=8, transform=ax.transAxes,
            bbox={"facecolor": "white", "edgecolor": "0.8", "alpha": 0.9, "pad": 2})
    low, high = np.nanmin(y), np.nanmax(y)
    span = max(high - low, 1e-9)
    ax.set_ylim(min(low, 0) - 0.1 * span, max(high, 0) + 0.45 * span)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel(f"days between {sessions[0]} and {sessions[1]} [d]")
    ax.set_ylabel(r"$\Delta$ BDFT $\sigma^2_{u_{fd}}/\sigma^2_u$" f" = {sessions[0]} - {sessions[1]}"
                  "\n[percentage points; > 0: more feedthrough in " f"{sessions[0]}]")
    ax.grid(True, alpha=0.3)
    return fig


def save(fig, path) -> None:
    """Write ``fig`` as PNG (150 dpi, fixed metadata for reproducible bytes) and close it."""
    fig.savefig(path, dpi=150, metadata={"Software": None})
    plt.close(fig)
