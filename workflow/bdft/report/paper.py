"""The thesis' values (``resources/paper/*.tsv``): looking them up, formatting them, joining
them to the cohort's tables."""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from .format import (
    EXTENSION,
    EXTENSION_MODELS,
    NOT_STATED,
    NOT_TRANSCRIBED,
    PAPER_LABEL,
    _missing,
    fmt_paper,
    is_numeric_column,
)

#: Table 4 variable names of resources/paper -> the names of stats/correlations.tsv.
TABLE4_NAMES = {"fd_variance_share": "bdft_identification_pct", "height": "height_cm",
                "weight": "weight_kg", "bmi": "bmi"}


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


def first_row(df: pd.DataFrame | None, quantity: str, condition: str | None = None,
              model: str | None = None) -> pd.Series | None:
    """The first ``reported_values.tsv`` row of a quantity (see :func:`reported_rows`)."""
    rows = reported_rows(df, quantity, condition, model)
    return None if rows.empty else rows.iloc[0]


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


def load_paper(directory: str | os.PathLike) -> dict[str, pd.DataFrame]:
    """Every ``resources/paper/*.tsv`` by file stem."""
    d = Path(directory)
    if not d.is_dir():
        return {}
    return {f.stem: pd.read_csv(f, sep="\t") for f in sorted(d.glob("*.tsv"))}


def load_paper_files(paths: Iterable[str | os.PathLike]) -> dict[str, pd.DataFrame]:
    """The thesis tables ``paths`` (``resources/paper/*.tsv``) by file stem."""
    return {Path(f).stem: pd.read_csv(f, sep="\t") for f in sorted(map(str, paths))}
