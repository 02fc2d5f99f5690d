"""Formatting of cells, values and thesis values as the page prints them (pure)."""

from __future__ import annotations

import math
import re
from collections.abc import Sequence

import numpy as np
import pandas as pd

NOT_TRANSCRIBED = "not transcribed"


PAPER_LABEL = "thesis (paper)"


SKIPPED_NO_EVALUATION = "skipped: this cohort has no evaluation session"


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


#: The one wording of a value the thesis does not give (as a number or at all).
NOT_STATED = "not in the thesis"


#: Tables longer than this are collapsed behind a one-line summary (:func:`long_table`).
LONG_TABLE_ROWS = 15
#: No table shown inline has more rows (bdft.report.check): a longer one is collapsed behind
#: a ``<details>`` (bdft.report.blocks.table_block), the first ``max_rows`` of it, the rest in
#: its TSV.
from .check import MAX_INLINE_ROWS  # noqa: E402, F401 (re-exported: bdft.report.blocks)

#: A number written as text with more digits than any column prints (e.g. a cell of a column
#: that mixes numbers and words): rounded as a number. Shorter ones ("2.2", a version) stay.
NUMBER_TEXT = re.compile(r"[-+]?\d+\.\d{5,}(?:[eE][-+]?\d+)?")


#: Column -> decimals (columns not listed: see :func:`fmt_value`).
DECIMALS = {
    "G": 2, "omega": 2, "zeta": 2, "tau": 3, "vaf": 1, "sd_mm": 2, "r": 2,
    "reduction_pct": 1, "bdft_ratio_pct": 2, "relative_spread_pct": 1,
}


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
    if isinstance(value, str) and NUMBER_TEXT.fullmatch(value.strip()):
        return fmt_value(float(value), column, decimals)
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


def _missing(v) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v)) or (isinstance(v, str) and not v)


def _as_bool(series: pd.Series) -> pd.Series:
    if pd.api.types.is_bool_dtype(series):
        return series
    return series.astype(str).str.strip().str.lower().isin(("true", "1", "yes"))


def _fmt(v: float, unit: str = "", decimals: int = 1) -> str:
    if v is None or not np.isfinite(v):
        return "–"
    return f"{v:.{decimals}f}" + (f" {unit}" if unit else "")


def _per(items: Sequence[tuple[str, str]]) -> str:
    """'HOR 90, VER > 90'."""
    return ", ".join(f"{k} {v}" for k, v in items)
