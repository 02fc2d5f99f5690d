"""Figures of the identification stage: Fig. 6 (Bode plot), Fig. 11 (VAF), Fig. 12 (parameters),
and the recovery scatter of the validation stage.

Every function returns a matplotlib Figure; callers save it. Colours as in the thesis: SA blue,
OSFA orange, OSFA parameter markers red diamonds.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.ticker import LogLocator, NullLocator  # noqa: E402

from bdft import models  # noqa: E402
from bdft.figures.common import plain_log_ticks  # noqa: E402

COLOURS = {"SA": "#1f77b4", "OSFA": "#ff7f0e", "PP": "#d62728", "run": "#7f7f7f"}
#: The parameters' names in a panel title (mathtext, as in the axis labels).
PARAMETER_NAMES = {"G": r"$G_{BDFT}$", "omega": r"$\omega_{BDFT}$", "zeta": r"$\zeta_{BDFT}$",
                   "tau": r"$\tau_{BDFT}$"}

PARAMETER_LABELS = {
    "G": r"$G_{BDFT}$ [mm/(m/s$^2$)]",
    "omega": r"$\omega_{BDFT}$ [rad/s]",
    "zeta": r"$\zeta_{BDFT}$ [-]",
    "tau": r"$\tau_{BDFT}$ [s]",
}


def _draw_bode(ax_m, ax_p, frf: pd.DataFrame, curves_params: dict, structure: str,
               marker_size: float = 4) -> list[str]:
    """FRF points of a participant's runs in one condition (error bars +-1 SD) and the model
    responses of ``curves_params`` (level -> parameters, None to skip) on a magnitude axis
    (log-log) and a phase axis [deg]; returns the levels drawn."""
    runs = sorted(frf["run"].unique())
    cmap = plt.get_cmap("Greys")
    omega_all = frf["omega"].to_numpy(dtype=float)
    w = np.logspace(np.log10(omega_all.min() / 1.5), np.log10(omega_all.max() * 1.5), 400)
    curves = {level: models.frequency_response(structure, params, w)
              for level, params in curves_params.items() if params is not None}
    # the phase of the data is unwrapped along frequency and placed on the branch of the SA
    # model (or OSFA), so that points and curves are comparable
    ref_level = "SA" if "SA" in curves else ("OSFA" if curves else None)
    ref_phase = {lvl: np.unwrap(np.angle(h)) for lvl, h in curves.items()}
    for i, run in enumerate(runs):
        d = frf[frf["run"] == run].sort_values("omega")
        om = d["omega"].to_numpy(dtype=float)
        H = d["H_re"].to_numpy() + 1j * d["H_im"].to_numpy()
        sd = d["H_sd"].to_numpy(dtype=float)
        mag = np.abs(H)
        phase = np.unwrap(np.angle(H))
        if ref_level is not None:
            ref = np.interp(om, w, ref_phase[ref_level])
            phase = phase - 2 * np.pi * np.round(np.median(phase - ref) / (2 * np.pi))
        # +-1 SD of the complex point: radius sd around H in magnitude, asin(sd/|H|) in phase.
        # Where sd >= |H| the lower bar would reach 0 (minus infinity on the log axis) and squash
        # the plot: it is cut at a quarter of the point (such a point's phase is undetermined).
        lo = np.maximum(mag - sd, mag * 0.25)
        dphase = np.degrees(np.arcsin(np.clip(sd / mag, 0.0, 1.0)))
        colour = cmap(0.45 + 0.5 * i / max(len(runs) - 1, 1))
        om = om * (1.0 + 0.025 * (i - (len(runs) - 1) / 2))  # small offset: runs side by side
        ax_m.errorbar(om, mag, yerr=[mag - lo, sd], fmt="o", ms=marker_size, color=colour,
                      capsize=2, lw=0.8, label=f"FRF run {run}")
        ax_p.errorbar(om, np.degrees(phase), yerr=dphase, fmt="o", ms=marker_size,
                      color=colour, capsize=2, lw=0.8)
    for level, h in curves.items():
        ls = "--" if level == "PP" else "-"  # PP often lies on SA: dashed, on top
        ax_m.plot(w, np.abs(h), color=COLOURS[level], lw=2, ls=ls, label=f"{level} model",
                  zorder=2 if level == "PP" else 1)
        ax_p.plot(w, np.degrees(ref_phase[level]), color=COLOURS[level], lw=2, ls=ls,
                  zorder=2 if level == "PP" else 1)
    ax_m.set_xscale("log")
    ax_m.set_yscale("log")
    plain_log_ticks(ax_m.xaxis, ax_m.yaxis)
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
    return list(curves)


def bode_figure(
    frf: pd.DataFrame,
    sa_params: dict | None,
    osfa_params: dict | None,
    structure: str,
    participant_id: str,
    condition: str,
    pp_params: dict | None = None,
):
    """Fig. 6: FRF points of a participant's runs in one condition (error bars: +-1 SD) with
    the SA, OSFA (and PP, when given) model responses; magnitude (log-log) and phase [deg]."""
    fig, (ax_m, ax_p) = plt.subplots(2, 1, figsize=(7.5, 6.6), sharex=True)
    if frf.empty:  # every run of the condition excluded: say so instead of an empty frame
        ax_m.set_axis_off()
        ax_p.set_axis_off()
        ax_m.text(0.5, 0.5, f"{participant_id}, {condition}: no identification run",
                  ha="center", va="center", transform=ax_m.transAxes)
        return fig
    curves = _draw_bode(ax_m, ax_p, frf, {"SA": sa_params, "OSFA": osfa_params,
                                          "PP": pp_params}, structure)
    ax_m.set_ylabel(r"$|H_{BDFT}|$ [mm/(m/s$^2$)]")
    ax_p.set_ylabel(r"$\angle H_{BDFT}$ [deg]")
    ax_p.set_xlabel(r"$\omega$ [rad/s]")
    ax_m.legend(fontsize=9, ncol=2, loc="lower left")
    ax_m.set_title(f"{participant_id}, {condition}: FRF (error bars 1 SD) and "
                   f"{' and '.join(curves) or 'no'} model{'s' if len(curves) != 1 else ''}")
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.08, top=0.95, hspace=0.08)
    return fig


def bode_limits(sa_models: dict, structure: str, omega: np.ndarray) -> tuple[tuple, tuple]:
    """Axis limits ((mag_lo, mag_hi), (phase_lo, phase_hi) [deg]) that hold the SA model of
    every participant of ``sa_models`` over ``omega`` with a margin (x 1.6 in magnitude, 30
    deg in phase): the same for every batch figure of a cohort, so that the gallery's Bode
    plots compare across batches."""
    mags, phases = [], []
    for params in sa_models.values():
        if params is None:
            continue
        h = models.frequency_response(structure, params, omega)
        mags.append(np.abs(h))
        phases.append(np.degrees(np.unwrap(np.angle(h))))
    if not mags:
        return (None, None), (None, None)
    mag, ph = np.concatenate(mags), np.concatenate(phases)
    return ((float(mag.min()) / 1.6, float(mag.max()) * 1.6),
            (float(ph.min()) - 30.0, float(ph.max()) + 30.0))


def bode_grid_figure(frf: pd.DataFrame, sa_models: dict, structure: str, condition: str,
                     participants: list[str], columns: int = 5,
                     limits: tuple[tuple, tuple] | None = None):
    """The Bode plots of several participants in one condition, side by side on shared axes
    (so that participants compare at a glance): per participant its runs' FRF points (error
    bars 1 SD) and its SA model (``sa_models``: participant -> parameters or None).
    ``limits``: the magnitude and phase limits (:func:`bode_limits` of the whole cohort, so
    that every batch's figure has the same axes); default: this batch's data."""
    n = max(len(participants), 1)
    ncols = min(columns, n)
    nrows = -(-n // ncols)
    # per row of participants: magnitude, phase, and a thin spacer that keeps a title off the
    # phase axis above it
    ratios = ([1.4, 1.0, 0.3] * nrows)[:-1]
    fig, grid = plt.subplots(len(ratios), ncols, figsize=(2.9 * ncols + 0.9, 4.4 * nrows + 0.4),
                             sharex=True, squeeze=False, gridspec_kw={"height_ratios": ratios})
    for spacer in grid[2::3].ravel():
        spacer.set_axis_off()
    mag_axes, phase_axes = grid[0::3].ravel(), grid[1::3].ravel()
    for ax in mag_axes[1:]:
        ax.sharey(mag_axes[0])
    for ax in phase_axes[1:]:
        ax.sharey(phase_axes[0])
    drew = set()
    for i, (ax_m, ax_p) in enumerate(zip(mag_axes, phase_axes, strict=True)):
        if i >= len(participants):
            ax_m.set_axis_off()
            ax_p.set_axis_off()
            continue
        pid = participants[i]
        points = frf[frf["participant_id"] == pid] if len(frf) else frf
        ax_m.set_title(pid, fontsize=10)
        if points.empty:
            ax_m.text(0.5, 0.5, "no identification run", ha="center", va="center",
                      transform=ax_m.transAxes, fontsize=9)
            continue
        drew.update(_draw_bode(ax_m, ax_p, points, {"SA": sa_models.get(pid)}, structure,
                               marker_size=3))
        if i % ncols == 0:
            ax_m.set_ylabel(r"$|H_{BDFT}|$ [mm/(m/s$^2$)]")
            ax_p.set_ylabel(r"$\angle H_{BDFT}$ [deg]")
        if i >= len(participants) - ncols:  # the lowest panel of its column
            ax_p.set_xlabel(r"$\omega$ [rad/s]")
            ax_p.tick_params(which="both", labelbottom=True)
    for i, (ax_m, ax_p) in enumerate(zip(mag_axes, phase_axes, strict=True)):
        # ticks at 1, 2, 5 of each decade and no minor ticks: each tick is an artist, and
        # the eight minor ticks of every decade on every panel made most of the drawing time
        for axis in (ax_m.xaxis, ax_m.yaxis, ax_p.xaxis):
            axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
            axis.set_minor_locator(NullLocator())
        ax_p.yaxis.set_minor_locator(NullLocator())
        if i % ncols:  # shared axes: the values once, on the left of each row
            ax_m.tick_params(which="both", labelleft=False)
            ax_p.tick_params(which="both", labelleft=False)
    if limits is not None:
        (m_lo, m_hi), (p_lo, p_hi) = limits
        if m_lo is not None:
            mag_axes[0].set_ylim(m_lo, m_hi)
            phase_axes[0].set_ylim(p_lo, p_hi)
    fig.suptitle(f"{condition}: FRF of each run (grey, error bars 1 SD)"
                 + (" and SA model (blue)" if "SA" in drew else ""), fontsize=11)
    width, height = fig.get_size_inches()
    # margins in inches, so that labels fit a grid of any size
    fig.subplots_adjust(left=0.8 / width, right=1 - 0.1 / width, bottom=0.6 / height,
                        top=1 - 0.75 / height, hspace=0.1, wspace=0.06)
    return fig


def _box(ax, data, positions, colour, width=0.3):
    # every observation is drawn as a dot on top, so outliers are not drawn a second time
    bp = ax.boxplot(data, positions=positions, widths=width, patch_artist=True,
                    showfliers=False, medianprops={"color": "black"})
    for patch in bp["boxes"]:
        patch.set_facecolor(colour)
        patch.set_alpha(0.6)
    return bp


VAF_LEVELS = ("SA", "PP", "OSFA")


def vaf_figure(model_vaf: pd.DataFrame, conditions: list[str]):
    """Fig. 11: VAF of the SA, PP and OSFA models on every identification run, per condition;
    left in sample, right leave-one-run-out (models ``<level>_loro``: fitted without the run)."""
    loro = model_vaf["model"].str.endswith("_loro").any()
    panels = [("in sample", "")] + ([("leave one run out", "_loro")] if loro else [])
    fig, axes = plt.subplots(1, len(panels), figsize=(1.5 + 2.4 * len(conditions) * len(panels),
                                                      4.6), sharey=True, squeeze=False)
    rng = np.random.default_rng(0)
    shown = model_vaf[model_vaf["model"].isin([f"{lv}{sfx}" for lv in VAF_LEVELS
                                               for _, sfx in panels])]["vaf"]
    # the model levels the table has (a cohort without the pooled models draws SA and OSFA)
    levels = [lv for lv in VAF_LEVELS if (model_vaf["model"] == lv).any()] or list(VAF_LEVELS)
    for ax, (title, suffix) in zip(axes[0], panels, strict=True):
        for j, level in enumerate(levels):
            offset = (j - (len(levels) - 1) / 2) * 0.27
            data, pos = [], []
            for i, cond in enumerate(conditions):
                v = model_vaf[(model_vaf["condition"] == cond)
                              & (model_vaf["model"] == f"{level}{suffix}")]
                data.append(v["vaf"].to_numpy(dtype=float))
                pos.append(i + offset)
            _box(ax, data, pos, COLOURS[level], width=0.24)
            for p, d in zip(pos, data, strict=True):
                ax.scatter(p + rng.uniform(-0.05, 0.05, d.size), d, s=5, color="black",
                           alpha=0.35, zorder=3)
                if d.size:  # the median above the plot area, clear of the whiskers
                    ax.annotate(f"{np.median(d):.1f}", (p, 1.0), xycoords=("data", "axes fraction"),
                                xytext=(0, 3), textcoords="offset points", ha="center",
                                va="bottom", fontsize=8, color="black",
                                bbox={"boxstyle": "square,pad=0.1", "fc": COLOURS[level],
                                      "alpha": 0.25, "ec": "none"})
            ax.plot([], [], "s", color=COLOURS[level], alpha=0.6, ms=10, label=f"{level} model")
        ax.set_xticks(range(len(conditions)), conditions)
        ax.set_xlim(-0.6, len(conditions) - 0.4)
        ax.grid(True, axis="y", alpha=0.3)
        ax.set_title(f"{title} (medians above the boxes)", fontsize=9, pad=22)
    axes[0][0].set_ylabel("VAF [%]")
    if len(shown):
        axes[0][0].set_ylim(max(min(shown.min() - 3, 80.0), -100.0), 102.5)
    axes[0][0].legend(loc="lower left", fontsize=8)
    fig.suptitle("Model validation: VAF of the disturbance-frequency part of the input, every "
                 "identification run", fontsize=10)
    fig.tight_layout()
    return fig


def parameter_figure(model_table: pd.DataFrame, conditions: list[str]):
    """Fig. 12: box plots of the SA parameters per condition, OSFA values as red diamonds."""
    fig, axes = plt.subplots(1, 4, figsize=(12, 3.8))
    osfa = model_table[model_table["level"] == "OSFA"].set_index("condition")
    levels = [lv for lv in ("SA", "PP") if (model_table["level"] == lv).any()]
    rng = np.random.default_rng(0)
    for ax, p in zip(axes, models.SPEC_PARAMETERS, strict=True):
        for k, level in enumerate(levels):
            t = model_table[model_table["level"] == level]
            shift = (k - (len(levels) - 1) / 2) * 0.36
            data = [t[t["condition"] == c][p].to_numpy(dtype=float) for c in conditions]
            _box(ax, data, [i + shift for i in range(len(conditions))], COLOURS[level],
                 width=0.5 / len(levels))
            for i, d in enumerate(data):
                ax.scatter(i + shift + rng.uniform(-0.06, 0.06, d.size), d, s=7, color="black",
                           alpha=0.4, zorder=3)
        for i, c in enumerate(conditions):
            if c in osfa.index:
                ax.plot(i, osfa.at[c, p], "D", color="red", ms=8, zorder=4,
                        label="OSFA" if i == 0 else None)
        ax.set_xticks(range(len(conditions)), conditions)
        ax.set_ylabel(PARAMETER_LABELS[p])
        ax.grid(True, axis="y", alpha=0.3)
    for level in levels:
        axes[0].plot([], [], "s", color=COLOURS[level], alpha=0.6, ms=10,
                     label=f"{level} models (dots: participants)")
    fig.suptitle("SA" + (" and PP" if "PP" in levels else "")
                 + " model parameters (boxes) and OSFA values (red diamonds)", fontsize=10)
    handles, labels = axes[0].get_legend_handles_labels()
    # the legend below the axes, in the layout (constrained: it makes room for it)
    fig.set_layout_engine("constrained")
    fig.legend(handles, labels, loc="outside lower center", ncol=3, fontsize=8, frameon=False)
    return fig


def _recovery_verdict(row) -> str:
    """'pass', or 'FAIL' and what failed, in the words of bdft.selfcheck.recovery_failures
    (the report's headline prints the same)."""
    from bdft.selfcheck import recovery_failures

    why = recovery_failures(dict(row))
    return "FAIL: " + "; ".join(why) if why else "pass"


def _coverage_text(row) -> str:
    """'131/135 = 97.04 %': the count as well, so a share at a band's edge reads exactly."""
    n = row.get("n_with_se", np.nan)
    if not np.isfinite(n) or not np.isfinite(row["coverage"]):
        return f"{100 * row['coverage']:.2f} %"
    return f"{int(round(row['coverage'] * n))}/{int(n)} = {100 * row['coverage']:.2f} %"


def recovery_figure(recovery: pd.DataFrame, summary: pd.DataFrame):
    """Estimate vs truth per parameter, one point per run, coloured by condition; the titles
    give the 95th percentile of |error| against the truth and the SE coverage of the
    pseudo-true value (bdft.validation.recovery_summary) with their limits; a red ring marks a
    gross failure of that parameter (column ``gross_failure``, where present)."""
    # a double-column figure (7.2 in): 2 x 2 panels
    fig, axes = plt.subplots(2, 2, figsize=(7.2, 7.4))
    axes = axes.ravel()
    conds = sorted(recovery["condition"].unique())
    colours = plt.get_cmap("tab10")
    summ = summary.set_index("parameter")
    for ax, p in zip(axes, models.SPEC_PARAMETERS, strict=True):
        t = recovery[f"{p}_true"].to_numpy(dtype=float)
        e = recovery[f"{p}_estimate"].to_numpy(dtype=float)
        kept = (recovery["in_average"].astype(str).str.lower() == "true").to_numpy() \
            if "in_average" in recovery else np.ones(len(recovery), dtype=bool)
        for i, c in enumerate(conds):
            sel = (recovery["condition"] == c).to_numpy()
            ax.scatter(t[sel & kept], e[sel & kept], s=10, color=colours(i), alpha=0.7, label=c)
            ax.scatter(t[sel & ~kept], e[sel & ~kept], s=30, color=colours(i), marker="x",
                       label=f"{c}, failed fit (not averaged)" if (sel & ~kept).any() else None)
        if "gross_failure" in recovery:
            gross = recovery["gross_failure"].fillna("").astype(str).str.contains(
                rf"\b{p}\b", regex=True).to_numpy()
            ax.scatter(t[gross], e[gross], s=70, facecolors="none", edgecolors="red", lw=1.2,
                       label="gross failure" if gross.any() else None)
        lo = np.nanmin(np.r_[t, e])
        hi = np.nanmax(np.r_[t, e])
        pad = 0.05 * (hi - lo if hi > lo else 1.0)
        ax.plot([lo - pad, hi + pad], [lo - pad, hi + pad], "k--", lw=1)
        ax.set_xlim(lo - pad, hi + pad)
        ax.set_ylim(lo - pad, hi + pad)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel(f"true {PARAMETER_LABELS[p]}")
        ax.set_ylabel("estimate")
        if p in summ.index:
            row = summ.loc[p]
            band = (f" [{100 * row['coverage_low']:.0f}-{100 * row['coverage_high']:.0f}]"
                    if "coverage_low" in row else "")
            verdict = _recovery_verdict(row)
            passed = verdict == "pass"
            # one line of title: the parameter and its state; the numbers in a box below
            short = [] if passed else [
                next((k for k in ("95th pct |error|", "SE coverage", "gross failure") if k in w),
                     "threshold") for w in verdict.removeprefix("FAIL: ").split("; ")]
            ax.set_title(f"{PARAMETER_NAMES[p]}: "
                         + ("pass" if passed else f"FAIL ({', '.join(short)})"), fontsize=9,
                         color="#1b5e20" if passed else "#b03a2e", fontweight="bold")
            ax.text(0.98, 0.02,
                    f"95th pct |error| {row['p95_abs_error']:.3g} {row['unit']} "
                    f"(limit {row['p95_limit']:.3g})\nSE coverage {_coverage_text(row)}{band}",
                    transform=ax.transAxes, ha="right", va="bottom", fontsize=7,
                    bbox={"boxstyle": "round,pad=0.3", "fc": "white", "ec": "0.7", "alpha": 0.9})
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7.5, loc="upper left")
    for ax in axes[1:]:
        # another panel's legend only for its gross-failure ring (bottom right: the rings lie
        # off the diagonal, where an estimate ran far above its truth, e.g. to a bound)
        rings = [(h, lab) for h, lab in zip(*ax.get_legend_handles_labels(), strict=True)
                 if lab == "gross failure"]
        if rings:
            ax.legend(*zip(*rings, strict=True), fontsize=8, loc="upper left")
    from bdft.selfcheck import recovery_state

    passed, state = recovery_state(summary)
    # the overall state, in the words of the report's headline (without the reasons, which
    # the panels give)
    fig.suptitle(f"Parameter recovery against the simulator's truth:\n{state.split(' (')[0]}",
                 fontsize=10, color="#1b5e20" if passed else "#b03a2e")
    fig.tight_layout()
    return fig
