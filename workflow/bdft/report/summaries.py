"""Summaries of the cohort's tables (pure): medians and quartiles, the statistics of the
thesis' figures, fits at a bound, QC repairs, gross failures."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
import pandas as pd

from .format import _as_bool, column_decimals, fmt_value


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
        if "endpoint_sd" in optimum and len(optimum):
            # one row per definition: the configured one comes first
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
