"""Figures of the cancellation stage (Part I Fig. 13-18, Tables 5-4..5-11 as heat maps).

Every function draws one condition and returns the matplotlib Figure; callers save it.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.colors import LinearSegmentedColormap, Normalize, TwoSlopeNorm  # noqa: E402

from bdft.figures.common import no_data, participant_label, place_labels  # noqa: E402

COLOURS = {
    "raw": "#2ca02c", "SA": "#1f77b4", "OSFA": "#ff7f0e", "PP": "#d62728", "adaptive": "#7f7f7f",
    "target": "#9467bd", "off": "#bcbd22", "nomotion": "#8c564b",
}
LABELS = {
    "raw": "raw input u", "SA": "cancelled, SA", "OSFA": "cancelled, OSFA", "PP": "cancelled, PP",
    "adaptive": "cancelled, adaptive (RLS)", "off": "motion, cancellation off",
    "nomotion": "no motion",
}
MODELS = ("SA", "OSFA", "PP", "adaptive")
SHORT = {"off": "cancellation off", "nomotion": "no motion", "adaptive": "adaptive (extension)"}


def _finish(fig, ax, title):
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


NO_PURSUIT = "no evaluation pursuit run of this condition"


def psd_figure(psd: pd.DataFrame, condition: str):
    """Fig. 13: subject-averaged power of raw and cancelled input per DFT bin."""
    d = psd[psd["condition"] == condition].sort_values("omega")
    d = d.reset_index(drop=True)
    fig, ax = plt.subplots(figsize=(8, 5.6))
    if d.empty:
        return no_data(fig, ax, f"{condition}: input power (evaluation)", NO_PURSUIT)
    lines = d[d["is_disturbance"].astype(bool)]
    targets = d[d["is_target"].astype(bool)]
    # each series' continuous spectrum (line) and its disturbance lines (marker) under one
    # legend entry; the markers differ in shape and size, and the SA markers (drawn last,
    # hollow) stay visible where PP and OSFA sit on the same power
    names = ("raw", *[m for m in ("OSFA", "PP", "adaptive", "SA") if m in d])
    marker = {"raw": ("o", 6), "OSFA": ("s", 6), "PP": ("D", 5), "adaptive": ("v", 6),
              "SA": ("o", 9)}
    for name in names:
        shape, size = marker.get(name, ("o", 5))
        hollow = name == "SA"
        ax.plot(d["omega"], d[name], color=COLOURS[name], lw=0.7, alpha=0.6, zorder=2,
                marker=shape, ms=size, markevery=lines.index.map(d.index.get_loc).tolist(),
                mfc="none" if hollow else COLOURS[name], mew=1.5 if hollow else 0.8,
                label=LABELS[name] + " (line: spectrum, marker: disturbance line)"
                if name == "raw" else LABELS[name])
    ax.plot(targets["omega"], targets["raw"], "^", color=COLOURS["target"], ms=8, zorder=5,
            label="raw input at target lines")
    for w in lines["omega"]:
        ax.axvline(w, color="k", lw=0.4, ls=":", alpha=0.5)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("frequency ω [rad/s] (dotted: disturbance lines)")
    ax.set_ylabel("power per DFT bin [mm²]")
    n = int(d["n_participants"].max()) if "n_participants" in d and len(d) else 0
    # below the axes: a legend inside would cover the low-frequency power or the targets
    ax.legend(fontsize=8.5, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2,
              frameon=False)
    return _finish(fig, ax, f"{condition}: input power, mean of {n} participants (evaluation)")


def reduction_figure(pursuit: pd.DataFrame, condition: str,
                     thesis: dict[str, float] | None = None):
    """Fig. 14: per-participant mean reduction (Eq. 6) with the across-run SD band.

    ``thesis``: model -> the thesis' median [%] (Fig. 14's text), drawn as dashed lines."""
    d = pursuit[pursuit["condition"] == condition]
    fig, ax = plt.subplots(figsize=(8, 4.5))
    if d.empty:
        return no_data(fig, ax, f"{condition}: BDFT reduction (Eq. 6)", NO_PURSUIT)
    pids = sorted(d["participant_id"].unique())
    x = np.arange(len(pids))
    for model in [m for m in MODELS if m in set(d["model"])]:
        g = d[d["model"] == model].groupby("participant_id")["reduction_pct"]
        mean = g.mean().reindex(pids)
        sd = g.std(ddof=1).reindex(pids).fillna(0.0)
        median = float(np.median(mean.dropna()))
        ax.plot(x, mean, "o-", color=COLOURS[model], ms=4,
                label=f"{SHORT.get(model, model)} (median of participant means {median:.1f} %)")
        ax.fill_between(x, mean - sd, mean + sd, color=COLOURS[model], alpha=0.2)
    for model, v in (thesis or {}).items():
        if v is not None and model in COLOURS:
            ax.axhline(v, color=COLOURS[model], ls="--", lw=1.2,
                       label=f"thesis median {model}: {v:g} %")
    ax.set_xticks(x, [participant_label(p) for p in pids], fontsize=9)
    ax.set_xlabel("participant")
    ax.set_ylabel("reduction of disturbance-line variance, Eq. 6 [%]")
    lo = np.nanmin(d["reduction_pct"]) if len(d) else 0.0
    ax.set_ylim(max(min(lo - 5, 50.0), -100.0), 100.0)
    ax.legend(fontsize=9, loc="lower left")
    return _finish(fig, ax, f"{condition}: pursuit cancellation (band: ±1 SD across runs)")


def bdft_sessions_figure(sessions: pd.DataFrame, condition: str):
    """Fig. 15: BDFT share sigma^2_u_fd/sigma^2_u, identification vs evaluation session."""
    d = sessions[sessions["condition"] == condition].dropna()
    fig, ax = plt.subplots(figsize=(5.5, 5.2))
    if d.empty:
        return no_data(fig, ax, f"{condition}: BDFT share per session", NO_PURSUIT)
    ax.scatter(d["identification_pct"], d["evaluation_pct"], color=COLOURS["SA"], zorder=3)
    vals = np.concatenate([d["identification_pct"], d["evaluation_pct"]]) if len(d) else [0, 1]
    lo, hi = float(np.min(vals)), float(np.max(vals))
    pad = 0.08 * (hi - lo or 1.0)
    ax.plot([lo - pad, hi + pad], [lo - pad, hi + pad], "k--", lw=0.8, label="equal BDFT")
    ax.set_xlim(lo - pad, hi + pad)
    ax.set_ylim(lo - pad, hi + pad)
    ax.set_aspect("equal")
    ax.set_xlabel(r"$\sigma^2_{u,fd}/\sigma^2_u$, identification session [%]")
    ax.set_ylabel(r"$\sigma^2_{u,fd}/\sigma^2_u$, evaluation session [%]")
    ax.legend(fontsize=9, loc="upper left")
    _finish(fig, ax, f"{condition}: BDFT share per participant (mean of runs)")
    # after the layout: the labels are placed in the final display coordinates
    place_labels(ax, d["identification_pct"].to_numpy(), d["evaluation_pct"].to_numpy(),
                 [participant_label(p) for p in d["participant_id"]], fontsize=8)
    return fig


def delay_figure(delay: pd.DataFrame, condition: str):
    """Pursuit reduction against the model-delay mismatch (median and IQR of participants)."""
    d = delay[delay["condition"] == condition]
    fig, ax = plt.subplots(figsize=(9, 4.5))
    if d.empty:
        return no_data(fig, ax, f"{condition}: model delay mismatch", NO_PURSUIT)
    for model in [m for m in MODELS if m in set(d["model"])]:
        per = d[d["model"] == model].groupby(["delay_mismatch_ms", "participant_id"])[
            "reduction_pct"].mean().groupby("delay_mismatch_ms")
        q = per.quantile([0.25, 0.5, 0.75]).unstack()
        ax.plot(q.index, q[0.5], "o-", color=COLOURS[model], label=f"{model}: median")
        ax.fill_between(q.index, q[0.25], q[0.75], color=COLOURS[model], alpha=0.2,
                        label=f"{model}: interquartile range")
    ax.axvline(0, color="k", lw=0.6)
    ax.set_xlabel("model delay minus identified delay [ms]")
    ax.set_ylabel("reduction, Eq. 6 [%] (participant means)")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    return _finish(fig, ax, f"{condition}: sensitivity of the pursuit cancellation to the delay")


def colour_map(scale) -> tuple[LinearSegmentedColormap, TwoSlopeNorm]:
    """The thesis' heat-map scale: dark green at min, light at mid, red at max (Tables 5-4..)."""
    lo, mid, hi = (float(v) for v in scale)
    cmap = LinearSegmentedColormap.from_list(
        "thesis", [(0.0, "#006d2c"), (0.5, "#f7fcb9"), (1.0, "#d7301f")]
    )
    return cmap, TwoSlopeNorm(vmin=lo, vcenter=mid, vmax=hi)


def fitted_colour_scale(values, scale=None, step: float = 5.0):
    """Colour map, norm and a description for the heat map of ``values`` [%].

    The thesis' ``scale`` (min, mid, max) is used when it covers every value; otherwise the
    limits are fitted to the data (rounded out to ``step``): a diverging map centred on 0 when
    the values have both signs, else a sequential one (dark green = the most negative change,
    i.e. the best cancellation), so that the map does not saturate.
    """
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if scale is not None and v.size and float(scale[0]) <= v.min() and v.max() <= float(scale[2]):
        cmap, norm = colour_map(scale)
        return cmap, norm, f"thesis scale {scale[0]:g} / {scale[1]:g} / {scale[2]:g}"
    if v.size == 0:
        v = np.array([-100.0, 0.0])
    lo = step * np.floor(v.min() / step)
    hi = step * np.ceil(v.max() / step)
    if hi <= lo:
        hi = lo + step
    if lo < 0 < hi:
        m = max(-lo, hi)
        cmap, norm = colour_map((-m, 0.0, m))
        return cmap, norm, f"fitted to the data, symmetric around 0: {-m:g} to {m:g}"
    cmap = LinearSegmentedColormap.from_list("thesis_seq", ["#00441b", "#41ab5d", "#f7fcb9"])
    if lo >= 0:
        cmap = LinearSegmentedColormap.from_list("thesis_seq_pos", ["#f7fcb9", "#fc8d59", "#b30000"])
    return cmap, Normalize(vmin=lo, vmax=hi), f"fitted to the data: {lo:g} to {hi:g}"


def cross_run_figure(mean: pd.DataFrame, condition: str, scale=None):
    """Tables 5-4..5-11 as heat maps: Eq. 5.8 averaged across participants, two orderings.

    The colour scale is the thesis' ``scale`` if it covers the data, else fitted to the data
    (:func:`fitted_colour_scale`); the colour bar says which."""
    d = mean[mean["condition"] == condition]
    cmap, norm, scale_text = fitted_colour_scale(d["change_pct"], scale)
    fig, axes = plt.subplots(1, 2, figsize=(13, 6.4), sharey=True, layout="constrained")
    titles = {"share": r"ordered by feedthrough share $\sigma^2_{e,fd}/\sigma^2_e$ (1 = highest)",
              "run": "ordered by run (1 = first run)"}
    image = None
    for k, (ax, ordering) in enumerate(zip(axes, ("share", "run"), strict=True)):
        m = d[d["ordering"] == ordering].pivot(index="row", columns="column", values="change_pct")
        level_order = {"SA": 0, "OSFA": 1, "PP": 2}
        rows = sorted(m.index, key=lambda r: (not r.isdigit(),
                                              int(r) if r.isdigit() else level_order.get(r, 3)))
        m = m.reindex(rows)
        image = ax.imshow(m.to_numpy(float), cmap=cmap, norm=norm, aspect="auto")
        for i in range(m.shape[0]):
            for j in range(m.shape[1]):
                v = m.iat[i, j]
                if np.isfinite(v):
                    r, g, b, _ = cmap(norm(v))
                    light = 0.299 * r + 0.587 * g + 0.114 * b > 0.5
                    ax.text(j, i, f"{v:.1f}", ha="center", va="center", fontsize=9,
                            color="black" if light else "white")
        ax.set_xticks(range(m.shape[1]), [str(c) for c in m.columns])
        if k == 0:
            ax.set_yticks(range(m.shape[0]),
                          [f"model {r}" if r.isdigit() else f"{r} model" for r in m.index])
        ax.set_xlabel("cancelled run" + (" (position by share)" if ordering == "share" else ""))
        ax.set_title(titles[ordering], fontsize=10)
    n = int(d["n_participants"].max()) if len(d) else 0
    fig.suptitle(f"{condition}: change of the disturbance part of the error variance, Eq. 5.8 [%]"
                 f"\n(mean of {n} participants; -100 % = perfect cancellation)")
    if image is not None:
        cb = fig.colorbar(image, ax=axes, shrink=0.85, pad=0.02)
        cb.set_label(r"$\Delta\sigma^2_{e,fd}$ [%]" + f"\n(colour scale {scale_text})")
    return fig


def step_trace_figure(trace: pd.DataFrame, condition: str, dwell_s: float, n_windows: int = 3):
    """Fig. 16: a typical step run: target, raw and cancelled input, shaded endpoint windows."""
    d = trace[trace["condition"] == condition].sort_values("time")
    fig, ax = plt.subplots(figsize=(11.5, 4.5))
    if d.empty:
        return _finish(fig, ax, f"{condition}: no step runs")
    t = d["time"].to_numpy()
    marker = d["endpoint"].to_numpy()
    inside = marker > 0
    starts = np.flatnonzero(inside & ~np.concatenate([[False], inside[:-1]]))
    stops = np.flatnonzero(inside & ~np.concatenate([inside[1:], [False]]))
    first = min(1, max(len(starts) - n_windows, 0))
    chosen = list(zip(starts, stops, strict=True))[first:first + n_windows]
    t0 = t[chosen[0][0]] - dwell_s / 2 - 0.25 if chosen else t[0]
    t1 = t[chosen[-1][1]] + 0.25 if chosen else t[-1]
    sel = (t >= t0) & (t <= t1)
    ax.plot(t[sel], d["target"].to_numpy()[sel], color=COLOURS["target"], lw=1.5, label="target")
    ax.plot(t[sel], d["raw"].to_numpy()[sel], color=COLOURS["off"], lw=1.2, label="raw input u")
    for name, style in (("SA", "-"), ("OSFA", "--"), ("PP", "-.")):
        if name in d:
            ax.plot(t[sel], d[name].to_numpy()[sel], style, color=COLOURS[name], lw=1.0,
                    label=f"cancelled input, {name}")
    for k, (a, b) in enumerate(chosen):
        ax.axvspan(t[a], t[b], color="grey", alpha=0.2, label="endpoint window" if k == 0 else None)
        # every window ends at a dwell end, i.e. a target jump (possibly in the other axis only)
        ax.axvline(t[min(b + 1, t.size - 1)], color="k", lw=0.6, ls=":",
                   label="end of dwell (target jumps, in either axis)" if k == 0 else None)
    ax.set_xlim(t0, t1)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("screen position [mm]")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    pid, run = d["participant_id"].iloc[0], int(d["run"].iloc[0])
    return _finish(fig, ax, f"{condition}: step task, {pid} run {run} (typical participant)")


def endpoint_sd_figure(endpoints: pd.DataFrame, condition: str,
                       thesis: dict[str, float] | None = None):
    """Fig. 17: endpoint SD per location (participant means over runs), per cancellation.

    ``thesis``: cancellation -> the thesis' median SD [mm] (Fig. 17's text), dashed lines."""
    d = endpoints[endpoints["condition"] == condition]
    per = d.groupby(["cancellation", "endpoint", "participant_id"])["sd_mm"].mean().reset_index()
    order = [c for c in ("nomotion", "off", "SA", "OSFA", "PP", "adaptive")
             if c in set(per["cancellation"])]
    locations = sorted(per["endpoint"].unique())
    fig, ax = plt.subplots(figsize=(11, 4.8))
    if d.empty:
        return no_data(fig, ax, f"{condition}: step-task endpoint variation", "no step run of this condition")
    width = 0.8 / max(len(order), 1)
    for i, c in enumerate(order):
        data = [per[(per["cancellation"] == c) & (per["endpoint"] == e)]["sd_mm"].to_numpy()
                for e in locations]
        pos = np.arange(len(locations)) + (i - (len(order) - 1) / 2) * width
        colour = COLOURS["raw" if c == "off" else c] if c != "nomotion" else COLOURS["nomotion"]
        bp = ax.boxplot(data, positions=pos, widths=width * 0.85, patch_artist=True,
                        medianprops={"color": "k"}, flierprops={"markersize": 3})
        for box in bp["boxes"]:
            box.set_facecolor(colour)
            box.set_alpha(0.7)
        med = np.median(np.concatenate(data)) if data else np.nan
        ax.plot([], [], "s", color=colour, label=f"{LABELS.get(c, c)} (median {med:.2f} mm)")
    names = {}
    if {"endpoint_y_mm", "endpoint_z_mm"} <= set(d):
        pos = d.drop_duplicates("endpoint").set_index("endpoint")
        names = {e: f"\ny {pos.at[e, 'endpoint_y_mm']:.0f}, z {pos.at[e, 'endpoint_z_mm']:.0f}"
                 for e in pos.index if np.isfinite(pos.at[e, "endpoint_y_mm"])}
    ax.set_xticks(range(len(locations)), [f"endpoint {e}{names.get(e, '')}" for e in locations])
    if names:
        ax.set_xlabel("endpoint (position y, z [mm])")
    by_value: dict[float, list[str]] = {}
    for c, v in (thesis or {}).items():
        if v is not None:
            by_value.setdefault(float(v), []).append(c)
    for v, cs in by_value.items():
        colour = COLOURS.get("raw" if cs[0] == "off" else cs[0], "k")
        ax.axhline(v, color=colour, ls="--", lw=1.2,
                   label=f"thesis ≈ {v:g} mm ({' and '.join(SHORT.get(c, c) for c in cs)})")
    ax.set_ylabel("SD of the input in the endpoint windows [mm]")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    return _finish(fig, ax, f"{condition}: step-task endpoint variation (participant means)")


def gain_sweep_figure(sweep: pd.DataFrame, optimum: pd.DataFrame, condition: str,
                      thesis: dict[str, float] | None = None):
    """Fig. 18: mean endpoint SD against the OSFA gain G, band: SD across runs.

    ``thesis``: ``{"G": optimal gain, "decrease_pct": SD decrease vs off}`` of Fig. 18's text,
    marked as a vertical line and (with the decrease) a point below this cohort's 'off' SD."""
    d = sweep[sweep["condition"] == condition].sort_values("G")
    fig, ax = plt.subplots(figsize=(7, 4.5))
    if d.empty:  # a design without step runs under motion (cancellation/gain_sweep.tsv empty)
        return no_data(fig, ax, f"{condition}: step task, OSFA gain sweep",
                        "no step run under motion of this condition:\nno gain to sweep")
    ax.plot(d["G"], d["sd_mm"], color=COLOURS["OSFA"], lw=1.5, label="mean endpoint SD")
    band = d["sd_across_runs_mm"].fillna(0.0)
    ax.fill_between(d["G"], d["sd_mm"] - band, d["sd_mm"] + band, color=COLOURS["OSFA"],
                    alpha=0.2, label="±1 SD across runs")
    opt = optimum[optimum["condition"] == condition]
    if len(opt):
        o = opt.iloc[0]
        ax.plot(o["G_opt"], o["sd_opt_mm"], "kv", ms=8,
                label=f"optimum G = {o['G_opt']:.2f} ({o['change_vs_off_pct']:+.1f} % vs off)")
        ax.axhline(o["sd_off_mm"], color=COLOURS["raw"], ls="--", lw=0.8,
                   label=f"cancellation off ({o['sd_off_mm']:.2f} mm)")
    osfa_g = d.loc[(d["G_factor"] - 1.0).abs().idxmin(), "G"] if len(d) else np.nan
    ax.axvline(osfa_g, color="grey", ls=":", label=f"identified OSFA G = {osfa_g:.2f}")
    g_thesis = (thesis or {}).get("G")
    if g_thesis is not None:
        dec = (thesis or {}).get("decrease_pct")
        ax.axvline(g_thesis, color="k", ls="--", lw=1.0,
                   label=f"thesis optimum G = {g_thesis:g}"
                   + (f" ({dec:g} % below off)" if dec is not None else ""))
        if dec is not None and len(opt):
            ax.plot(g_thesis, opt.iloc[0]["sd_off_mm"] * (1 - dec / 100), "D", mfc="none",
                    mec="k", ms=8, label="thesis optimum (decrease applied to this cohort's off SD)")
    ax.set_xlabel("G of the OSFA model [mm/(m/s²)]")
    ax.set_ylabel("mean endpoint SD [mm]")
    ax.legend(fontsize=8, loc="upper left")
    return _finish(fig, ax, f"{condition}: step task, OSFA gain sweep")
