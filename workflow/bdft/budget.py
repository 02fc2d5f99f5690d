"""Identification-run budget: how many identification runs a participant needs (issue 15).

For n = 1 ... R identification runs per participant and condition, the SA, OSFA and PP models
are rebuilt from n of each participant's run fits (no fit is rerun: the run parameters of
``identification/batches/*/<id>_fits.tsv`` are averaged) and Eq. 6 is evaluated:

- ``session``: on the evaluation session's pursuit runs (the Eq. 6 of ``cancellation/
  pursuit.tsv``, exact continuous model at the disturbance lines);
- ``held_out``: within the identification session (a design without an evaluation session,
  e.g. Mobertz' 8 runs per condition): fit on n runs, evaluate on the participant's other runs
  (n = 1 ... R - 1).

Subsets: per participant every subset of n runs once when there are at most ``max_draws`` of
them (draw d takes subset (d + s_i) mod C_i, s_i a seeded shift, so that the participants'
subsets combine differently across draws), else ``max_draws`` seeded random subsets. One draw
is one cohort: its OSFA is the mean of the participants' SA(n), its PP the shrinkage of
:func:`bdft.models.pp_estimate` with variance components by the method of moments
(:func:`bdft.models.moment_variance_components_batch`, vectorised over draws; MixedLM per draw
would cost a fit per draw, parameter and n). All draws and participants go through one
batched frequency response (:func:`bdft.models.batch_response`) per n.

A participant's value at n is their mean reduction over the evaluation runs, averaged over
every subset of n of their runs; the table gives the median over participants
(``reduction_pct``) with a bootstrap CI over participants, the mean and the 10th percentile,
and the spread of the cohort median across draws (SD and 5-95 % percentiles). PP uses the
cohort's pooled variance components (``identification/pp_components.tsv``, with its
session-change term) for every n, so PP(1) pools too.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from itertools import combinations

import numpy as np
import pandas as pd

from bdft import models

BUDGET_COLUMNS = ["condition", "model", "evaluation", "n_runs", "reduction_pct", "ci_low_pct",
                  "ci_high_pct", "mean_pct", "q10_pct", "sd_across_draws_pp", "q05_pct",
                  "q95_pct", "n_draws", "n_participants", "subsets"]
SUMMARY_COLUMNS = ["condition", "model", "evaluation", "n_runs_all", "reduction_all_pct",
                   "tolerance_pp", "n_runs_within_tolerance", "reduction_at_n_pct"]
BUDGET_MODELS = ("SA", "PP", "OSFA")
EVALUATIONS = ("session", "held_out")


def fits_from_run_parameters(run_parameters: pd.DataFrame, structure: str) -> pd.DataFrame:
    """The run fits in the structure's own parameters from ``identification/run_parameters.tsv``
    (for Eq. 5.3 its ``msd_*`` columns renamed back; the spec columns of the equivalent
    second-order system dropped)."""
    native = models.native_columns(structure)
    if all(k == v for k, v in native.items()):
        return run_parameters.copy()
    spec = [c for c in models.SPEC_PARAMETERS if c in run_parameters]
    return run_parameters.drop(columns=spec).rename(columns={v: k for k, v in native.items()})


def draw_subsets(run_counts: Sequence[int], n: int, max_draws: int, seed: int
                 ) -> tuple[np.ndarray, str]:
    """(D, N, R) boolean: the runs (slots 0..R_i-1) each of N participants fits on in each of
    D draws, n per participant (all of a participant's runs when R_i <= n), and how they were
    drawn (``all`` subsets or ``random``). Seeded by (seed, n)."""
    counts = [int(c) for c in run_counts]
    R = max(counts) if counts else 0
    rng = np.random.default_rng([int(seed), int(n)])
    sizes = [math.comb(c, min(n, c)) for c in counts]
    total = max(sizes) if sizes else 0
    if total <= max_draws:
        D = total
        out = np.zeros((D, len(counts), R), dtype=bool)
        shifts = rng.integers(0, max(total, 1), len(counts))
        for i, c in enumerate(counts):
            subsets = list(combinations(range(c), min(n, c)))
            for d in range(D):
                out[d, i, list(subsets[(d + shifts[i]) % len(subsets)])] = True
        return out, "all"
    keys = rng.random((max_draws, len(counts), R))
    keys[:, np.arange(R)[None, :] >= np.asarray(counts)[:, None]] = np.inf
    order = np.argsort(keys, axis=-1)
    out = np.zeros_like(keys, dtype=bool)
    take = np.minimum(n, np.asarray(counts))
    rank = np.empty_like(order)
    np.put_along_axis(rank, order, np.arange(R)[None, None, :].repeat(len(counts), 1)
                      .repeat(max_draws, 0), axis=-1)
    out = rank < take[None, :, None]
    return out, "random"


def subset_models(theta: np.ndarray, chosen: np.ndarray, structure: str,
                  pp_usable: np.ndarray | None = None, leave_one_out: bool = False,
                  components: tuple | None = None) -> dict[str, np.ndarray]:
    """SA, OSFA and PP parameters (D, N, P) of every draw from the chosen runs.

    ``theta`` (N, R, P) run parameters (NaN-padded; or (D, N, R, P), other participants in
    each draw, e.g. the cohorts of a power analysis), ``chosen`` (D, N, R). SA: mean of the
    chosen runs; OSFA: mean of the SA over participants; PP: :func:`bdft.models.pp_estimate`
    of the chosen runs that are ``pp_usable`` (N, R) or (D, N, R) with method-of-moments weights on the
    pooling scale (:func:`bdft.models.pp_weights`; PP = SA where no participant has a
    replicate). ``leave_one_out``: OSFA and PP's centre per participant the mean of the other
    participants' SA (:func:`bdft.models.leave_one_out_mean`), as the cancellation's
    OSFA_lopo and PP_lopo. ``components``: (between, within, change) per parameter (P,) on
    the pooling scale, the cohort's pooled variance components of ``identification/
    pp_components.tsv``, used for every draw and n (so that PP at one run, with no replicate
    in the draw, still pools: PP(1) is not SA(1)); default the method of moments per draw."""
    theta = np.asarray(theta, dtype=float)
    if theta.ndim == 3:  # the same participants in every draw
        theta = theta[None]
        if pp_usable is not None:
            pp_usable = np.asarray(pp_usable, bool)[None]
    sel = chosen & np.isfinite(theta).all(axis=-1)
    n = sel.sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        sa = np.where(sel[..., None], theta, 0.0).sum(axis=-2) / n[..., None]
    sa = np.where((n > 0)[..., None], sa, np.nan)
    osfa = (models.leave_one_out_mean(sa) if leave_one_out
            else np.broadcast_to(np.nanmean(sa, axis=-2, keepdims=True), sa.shape))
    ok = sel if pp_usable is None else sel & np.asarray(pp_usable, bool)
    if components is None:
        Z = models.to_pooling_scale(structure, np.where(np.isfinite(theta), theta, 1.0))
        counts, between, within = models.moment_variance_components_batch(
            np.broadcast_to(Z, (*ok.shape, Z.shape[-1])), ok)
        change = np.zeros_like(between)
    else:
        counts = ok.sum(axis=-1).astype(float)
        between, within, change = (np.broadcast_to(np.asarray(c, float), (*ok.shape[:-2],
                                                                          theta.shape[-1]))
                                   for c in components)
    with np.errstate(invalid="ignore", divide="ignore"):
        sa_pp = np.where(ok[..., None], theta, 0.0).sum(axis=-2) / counts[..., None]
    sa_pp = np.where((counts > 0)[..., None], sa_pp, np.nan)
    lam = models.pp_weights(counts[..., None], between[..., None, :], within[..., None, :],
                            change[..., None, :])
    pp = models.pp_estimate(sa_pp, lam, leave_one_out)
    return {"SA": sa, "OSFA": np.array(osfa), "PP": pp}


def eq6(U: np.ndarray, A: np.ndarray, H: np.ndarray) -> np.ndarray:
    """Eq. 6 [%] over the last axis (disturbance lines), broadcast over the others:
    100 (1 - sum |U - H A|^2 / sum |U|^2)."""
    U = np.asarray(U)
    return 100.0 * (1.0 - np.sum(np.abs(U - H * A) ** 2, axis=-1) / np.sum(np.abs(U) ** 2, axis=-1))


def _arrays(fits: pd.DataFrame, lines: pd.DataFrame, condition: str, names, mask, usable):
    """Per participant of the condition: run parameters (N, R, P), usable (N, R), the run
    numbers, and the lines of every run in ``lines`` (participant -> {(session, run): (U, A)})."""
    keep = (fits["condition"] == condition).to_numpy() & mask
    f = fits[keep].assign(_usable=usable[keep]).sort_values(["participant_id", "session", "run"])
    ids = sorted(set(f["participant_id"]))
    R = max((int((f["participant_id"] == p).sum()) for p in ids), default=0)
    theta = np.full((len(ids), R, len(names)), np.nan)
    ok = np.zeros((len(ids), R), dtype=bool)
    runs: list[list[tuple[str, int]]] = []
    for i, (_, g) in enumerate(f.groupby("participant_id", sort=True)):
        theta[i, : len(g)] = g[names].to_numpy(float)
        ok[i, : len(g)] = g["_usable"].to_numpy(bool)
        runs.append(list(zip(g["session"].astype(str), g["run"].astype(int), strict=True)))
    ln = lines[lines["condition"] == condition]
    spectra: dict[str, dict] = {}
    omega = None
    for (pid, session, run), g in ln.groupby(["participant_id", "session", "run"], sort=True):
        g = g.sort_values("omega")
        w = g["omega"].to_numpy(float)
        if omega is None:
            omega = w
        elif w.shape != omega.shape or not np.allclose(w, omega):
            raise ValueError(f"{pid} {condition} run {run}: disturbance lines differ from the "
                             "other runs'")
        spectra.setdefault(pid, {})[(str(session), int(run))] = (
            g["U_re"].to_numpy() + 1j * g["U_im"].to_numpy(),
            g["A_re"].to_numpy() + 1j * g["A_im"].to_numpy())
    return ids, theta, ok, runs, spectra, omega


def component_arrays(components: pd.DataFrame | None, condition: str, names: Sequence[str]
                     ) -> tuple | None:
    """(between, within, change) per parameter of one condition from a
    ``pp_components.tsv`` table (change 0 where it has none); None without the table, or when
    the condition has no pooled within variance (PP = SA there)."""
    if components is None or components.empty:
        return None
    c = components[components["condition"].astype(str) == condition].set_index("parameter")
    if not set(names) <= set(c.index):
        return None
    c = c.loc[list(names)]
    between, within = c["between_var"].to_numpy(float), c["within_var"].to_numpy(float)
    if not np.isfinite(within).all():
        return None
    change = (c["change_var"].to_numpy(float) if "change_var" in c
              else np.zeros(len(names)))
    return between, within, np.where(np.isfinite(change), change, 0.0)


def participant_ci(values: np.ndarray, n_resamples: int, seed: int, confidence: float
                   ) -> tuple[float, float]:
    """Percentile bootstrap CI over participants of the median of ``values`` (one per
    participant, NaN ignored; numpy, seeded)."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size < 2:
        return np.nan, np.nan
    idx = np.random.default_rng(seed).integers(0, v.size, (n_resamples, v.size))
    medians = np.median(v[idx], axis=1)
    a = 100 * (1 - confidence) / 2
    return float(np.percentile(medians, a)), float(np.percentile(medians, 100 - a))


def run_budget(fits: pd.DataFrame, lines: pd.DataFrame, structure: str,
               conditions: Sequence[str], evaluation: str, max_draws: int = 200, seed: int = 15,
               included=None, usable=None, log=None, leave_one_out: bool = True,
               components: pd.DataFrame | None = None, n_bootstrap: int = 2000,
               confidence: float = 0.95) -> pd.DataFrame:
    """The run-budget table (:data:`BUDGET_COLUMNS`) of a cohort.

    ``fits``: identification run fits (participant_id, session, run, condition, the
    structure's parameters); ``lines``: line spectra (participant_id, session, run, condition,
    omega, U_re, U_im, A_re, A_im) of the evaluation-session pursuit runs (``evaluation`` =
    ``session``) or of the identification runs themselves (``held_out``); ``included``: mask
    over ``fits`` of the runs the averages may use (default all); ``usable``: mask of the runs
    PP may use (default :func:`bdft.models.pp_usable_runs` without bounds);
    ``leave_one_out``: OSFA and PP with centres that leave the participant out
    (:func:`subset_models`; config ``cancellation.centres``); ``components``: the cohort's
    ``identification/pp_components.tsv`` (PP's pooled variance components for every n).

    Per n, every subset of n runs of each participant is used once (``subsets`` ``all``, when
    there are at most ``max_draws``). A participant's value is their mean reduction over
    their subsets; ``reduction_pct`` is the median over participants of it, ``ci_low_pct`` /
    ``ci_high_pct`` its ``confidence`` percentile bootstrap CI over participants
    (``n_bootstrap`` resamples, seeded), ``mean_pct`` and ``q10_pct`` the mean and the 10th
    percentile over participants; ``sd_across_draws_pp``, ``q05_pct``, ``q95_pct`` the spread
    of the cohort median across draws (the subset combinations alone).
    """
    if evaluation not in EVALUATIONS:
        raise ValueError(f"evaluation must be one of {EVALUATIONS}, not {evaluation!r}")
    names = list(models.STRUCTURES[structure])
    fits = fits.reset_index(drop=True)
    mask = np.ones(len(fits), bool) if included is None else np.asarray(included, bool)
    usable = (models.pp_usable_runs(fits, structure) if usable is None
              else np.asarray(usable, bool))
    rows = []
    for cond in conditions:
        ids, theta, ok, runs, spectra, omega = _arrays(fits, lines, cond, names, mask, usable)
        if not ids or omega is None:
            if log is not None:
                log.warning("%s: no runs for the budget", cond)
            continue
        counts = np.isfinite(theta).all(axis=-1).sum(axis=1)
        if evaluation == "session":
            E = max((len(spectra.get(p, {})) for p in ids), default=0)
            U = np.full((len(ids), E, omega.size), np.nan, complex)
            A = np.full_like(U, np.nan)
            for i, pid in enumerate(ids):
                for j, key in enumerate(sorted(spectra.get(pid, {}))):
                    U[i, j], A[i, j] = spectra[pid][key]
            n_grid = range(1, int(counts.max()) + 1)
        else:
            U = np.full((len(ids), theta.shape[1], omega.size), np.nan, complex)
            A = np.full_like(U, np.nan)
            for i, pid in enumerate(ids):
                for j, key in enumerate(runs[i]):
                    if key not in spectra.get(pid, {}):
                        raise ValueError(f"{pid} {cond} run {key[1]}: no FRF lines")
                    U[i, j], A[i, j] = spectra[pid][key]
            n_grid = range(1, int(counts.max()))
        for n in n_grid:
            chosen, how = draw_subsets(counts, n, max_draws, seed)
            built = subset_models(theta, chosen, structure, ok, leave_one_out,
                                  component_arrays(components, cond, names))
            D = chosen.shape[0]
            for level in BUDGET_MODELS:
                X = built[level].reshape(-1, len(names))
                good = np.isfinite(X).all(axis=1)
                H = np.full((X.shape[0], omega.size), np.nan, complex)
                if good.any():
                    H[good] = models.batch_response(structure, X[good], omega, jac=False)[0]
                H = H.reshape(D, len(ids), 1, omega.size)
                red = eq6(U[None], A[None], H)  # (D, N, E or R)
                valid = np.isfinite(red)
                if evaluation == "held_out":
                    valid &= ~chosen  # evaluate on the runs not fitted
                with np.errstate(invalid="ignore"):
                    per_pid = np.where(valid, red, 0.0).sum(-1) / valid.sum(-1)
                has = valid.any(-1)
                per_pid = np.where(has, per_pid, np.nan)
                cohort = np.nanmedian(per_pid, axis=1)  # (D,)
                person = np.nanmean(np.where(has, per_pid, np.nan), axis=0)  # (N,)
                low, high = participant_ci(person, n_bootstrap, seed + n, confidence)
                rows.append({
                    "condition": cond, "model": level, "evaluation": evaluation, "n_runs": n,
                    "reduction_pct": float(np.nanmedian(person)), "ci_low_pct": low,
                    "ci_high_pct": high, "mean_pct": float(np.nanmean(person)),
                    "q10_pct": float(np.nanpercentile(person, 10)),
                    "sd_across_draws_pp": float(np.std(cohort, ddof=1)) if D > 1 else 0.0,
                    "q05_pct": float(np.percentile(cohort, 5)),
                    "q95_pct": float(np.percentile(cohort, 95)),
                    "n_draws": D, "n_participants": int(has.any(0).sum()), "subsets": how,
                })
            if log is not None:
                log.info("%s n = %d: %d draws (%s)", cond, n, D, how)
    order = {m: i for i, m in enumerate(BUDGET_MODELS)}
    table = pd.DataFrame(rows, columns=BUDGET_COLUMNS)
    return table.sort_values(["condition", "model", "n_runs"],
                             key=lambda c: c.map(order) if c.name == "model" else c
                             ).reset_index(drop=True)


def budget_summary(table: pd.DataFrame, tolerance_pp: float = 2.0) -> pd.DataFrame:
    """Per condition and model: the all-runs value (largest n) and the smallest n whose
    reduction is within ``tolerance_pp`` percentage points of it (:data:`SUMMARY_COLUMNS`); no
    row for a model with no value at any n."""
    rows = []
    for (cond, model, ev), g in table.groupby(["condition", "model", "evaluation"], sort=False):
        g = g[g["reduction_pct"].notna()].sort_values("n_runs")
        if g.empty:  # no value at any n (a cohort of one has no leave-one-out centre)
            continue
        last = g.iloc[-1]
        close = g[np.abs(g["reduction_pct"] - last["reduction_pct"]) <= tolerance_pp]
        first = close.iloc[0]
        rows.append({"condition": cond, "model": model, "evaluation": ev,
                     "n_runs_all": int(last["n_runs"]),
                     "reduction_all_pct": float(last["reduction_pct"]),
                     "tolerance_pp": float(tolerance_pp),
                     "n_runs_within_tolerance": int(first["n_runs"]),
                     "reduction_at_n_pct": float(first["reduction_pct"])})
    return pd.DataFrame(rows, columns=SUMMARY_COLUMNS)


def budget_figure(table: pd.DataFrame, summary: pd.DataFrame, title: str = ""):
    """Eq. 6 reduction against the number of identification runs, one panel per condition:
    the median over participants of their mean over every subset of n runs (line), its 95 %
    bootstrap CI over participants (band), and the n at which each model comes within the
    tolerance of its all-runs value (marker)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from bdft.figures.common import no_data
    from bdft.figures.identification import COLOURS

    conds = list(dict.fromkeys(table["condition"]))
    fig, axes = plt.subplots(1, max(len(conds), 1), figsize=(3.2 + 3.4 * max(len(conds), 1), 4.4),
                             sharey=True, squeeze=False)
    offsets = {"SA": -0.08, "PP": 0.0, "OSFA": 0.08}
    if not conds:  # one identification run per condition and no evaluation session
        fig.suptitle(title or "Identification-run budget", fontsize=10)
        return no_data(fig, axes[0][0], None, "no run budget: it needs an evaluation "
                       "session\nor at least two identification runs per condition", fontsize=10)
    for ax, cond in zip(axes[0], conds, strict=True):
        d = table[table["condition"] == cond]
        for model in BUDGET_MODELS:
            g = d[d["model"] == model].sort_values("n_runs")
            if g.empty:
                continue
            x = g["n_runs"].to_numpy() + offsets[model]
            s = summary[(summary["condition"] == cond) & (summary["model"] == model)]
            reach = f", within {s['tolerance_pp'].iloc[0]:g} pp at n = " \
                    f"{int(s['n_runs_within_tolerance'].iloc[0])}" if len(s) else ""
            ax.plot(x, g["reduction_pct"], "o-", color=COLOURS[model], ms=4,
                    label=f"{model}{reach}")
            ax.fill_between(x, g["ci_low_pct"], g["ci_high_pct"], color=COLOURS[model],
                            alpha=0.15, lw=0)
            if len(s):
                n_at = int(s["n_runs_within_tolerance"].iloc[0])
                y_at = float(g.loc[g["n_runs"] == n_at, "reduction_pct"].iloc[0])
                ax.plot(n_at + offsets[model], y_at, "*", color=COLOURS[model], ms=12,
                        mec="black", mew=0.6, zorder=4)
        ax.set_xticks(sorted(d["n_runs"].unique()))
        ax.set_xlabel("identification runs per participant n")
        ax.set_title(cond, fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7.5, loc="lower right")
    ev = table["evaluation"].iloc[0] if len(table) else ""
    where = ("evaluation session" if ev == "session"
             else "held-out identification runs")
    axes[0][0].set_ylabel(f"Eq. 6 reduction on the {where} [%]\n(median over participants)")
    if ev == "held_out":
        R = int(table["n_runs"].max()) + 1
        fig.text(0.01, 0.005, f"Held out: a participant's runs not fitted, {R - 1} at n = 1 down "
                 f"to 1 at n = {R - 1}; the evaluation set changes with n, so OSFA's curve moves "
                 "too.", fontsize=7.5, color="0.35", va="bottom")
    fig.suptitle(title or "Identification-run budget. Line: median over participants of their "
                 "mean over every subset of n runs;\nband: 95 % bootstrap CI over participants; "
                 "star: first n within tolerance of all runs", fontsize=9)
    fig.tight_layout(rect=(0, 0.04 if ev == "held_out" else 0, 1, 1))
    return fig
