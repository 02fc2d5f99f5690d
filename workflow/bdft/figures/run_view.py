"""One run at a glance (``bdft plot-run``): its traces, the measurement window, the FRF at the
disturbance lines with its SDs and a fitted model, and the input cancelled with Eq. 1.

:func:`analyse_run` computes what the figure shows from one run's log with the package's own
functions (the FRF of Eq. 3 and its remnant SDs by :func:`bdft.frf.analyse_window`, the fit of
Eq. 4 / Eq. 5.3 with the cost of Eq. 5 by :func:`bdft.fit.fit_frf`, Eq. 1 with the causal
discrete realisation by :func:`bdft.cancel.cancelled_input_time_domain`, Eq. 6 by
:func:`bdft.cancel.feedthrough_variance_reduction`); :func:`run_view_figure` draws it and
returns the matplotlib Figure.
"""

from __future__ import annotations

from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from bdft import cancel, fit, frf, identification, io, models, signals  # noqa: E402
from bdft.figures.common import plain_log_ticks  # noqa: E402

EXCERPT_S = 10.0
"""Length [s] of the stretch of the measurement window that the cancellation panel shows."""

COLOURS = {"target": "#7f7f7f", "touch": "#1f77b4", "cancelled": "#d62728",
           "accel": "#2ca02c", "contact": "#9467bd", "model": "#ff7f0e", "window": "#fff2cc"}


@dataclass
class RunView:
    """Everything :func:`run_view_figure` draws for one run (units: s, mm, m/s^2, rad/s)."""

    title: str
    condition: str
    time: np.ndarray
    target: np.ndarray
    touch: np.ndarray
    acceleration: np.ndarray
    contact: np.ndarray
    input_column: str
    target_column: str
    acceleration_column: str
    window: tuple[float, float]
    pursuit: bool = True
    frf: pd.DataFrame | None = None  # omega, H (complex), H_sd per disturbance line
    structure: str | None = None
    params: dict | None = None
    model_label: str = ""
    vaf: float | None = None
    cancelled: np.ndarray | None = None  # Eq. 1 over the whole run (None: no model)
    line_omega: np.ndarray | None = None
    U_lines: np.ndarray | None = None  # line amplitudes of the input in the window [mm]
    U_cancelled_lines: np.ndarray | None = None
    reduction_pct: float | None = None
    note: str = ""


def analyse_run(log: pd.DataFrame, sidecar: dict, entities: dict, condition: str, spec: dict,
                settings: identification.IdentificationSettings, model: dict | None = None) -> RunView:
    """The contents of the run view of one run.

    ``log``: the run's samples (spec section 2); ``sidecar``: its ``_beh.json``; ``entities``:
    participant_id, session, run, task, axis (from the file name); ``condition`` and ``spec``:
    the config condition whose input, target and acceleration columns are shown. For a
    pursuit run with motion on the condition's axis the FRF is computed and ``settings.fit``
    fitted to it (the run's own model). ``model`` (``structure``, ``parameters``, ``label``,
    e.g. an SA model document of ``bdft identify``), if given, replaces the run's own model in
    the FRF panel and in the cancellation.
    """
    fs = float(sidecar["SamplingFrequency"])
    window = (float(sidecar["MeasurementWindow"][0]), float(sidecar["MeasurementWindow"][1]))
    samples = io.window_slice(fs, window)
    u = io.as_array(log, spec["input"])
    a = io.as_array(log, spec["acceleration"]) if spec["acceleration"] in log else np.zeros_like(u)
    target = io.as_array(log, spec["target"])
    training = " (training)" if sidecar.get("Training") else ""
    title = (f"{entities['participant_id']} {entities['session']} run {int(entities['run'])}: "
             f"{entities['task']}, motion {entities['axis']}{training}; {condition} input "
             f"{spec['input']}")
    view = RunView(title=title, condition=condition, time=io.as_array(log, "time"),
                   target=target, touch=u, acceleration=a,
                   contact=io.as_array(log, "contact"), input_column=spec["input"],
                   target_column=spec["target"], acceleration_column=spec["acceleration"],
                   window=window, pursuit=entities["task"] == "pursuit")
    duration = (samples.stop - samples.start) / fs
    moving = entities["axis"] == spec["motion_axis"]
    periodic = abs(duration - settings.measurement_time_s) <= 0.5 / fs
    if not moving:
        view.note = "no motion on this axis in this run: no FRF, nothing to cancel"
        model = None
    elif entities["task"] != "pursuit":
        view.note = "step task: no FRF (the identification uses pursuit runs)"
    elif not periodic:
        view.note = (f"measurement window of {duration:g} s, but the forcing functions have "
                     f"period {settings.measurement_time_s:g} s: no FRF")
    else:
        design, motion = settings.forcing, spec["motion_axis"]
        bins = signals.disturbance_bins(design, motion)
        lines, _ = frf.analyse_window(u[samples], a[samples], target[samples], bins,
                                      signals.excited_bins(design, motion),
                                      settings.remnant_bins_each_side)
        omega = bins * 2.0 * np.pi / duration
        H = lines["H_re"].to_numpy() + 1j * lines["H_im"].to_numpy()
        view.frf = pd.DataFrame({"omega": omega, "H": H, "H_sd": lines["H_sd"].to_numpy()})
        if model is None:
            result = fit.fit_frf(omega, H, view.frf["H_sd"].to_numpy(), settings.fit,
                                 identification.remnant_dof(lines))
            model = {"structure": settings.fit.structure,
                     "parameters": dict(zip(settings.fit.names, map(float, result.params),
                                            strict=True)),
                     "label": "model fitted to this run"}
        U_line = lines["U_re"].to_numpy() + 1j * lines["U_im"].to_numpy()
        A_line = lines["A_re"].to_numpy() + 1j * lines["A_im"].to_numpy()
        H_model = models.frequency_response(model["structure"], _vector(model), omega)
        view.vaf = fit.variance_accounted_for(U_line, A_line, H_model)
    if model is not None:
        view.structure = model["structure"]
        view.params = dict(model["parameters"])
        view.model_label = model.get("label", "model")
        omega_m = signals.base_frequency(settings.measurement_time_s)
        motion_bins = signals.disturbance_bins(settings.forcing, spec["motion_axis"])
        realisation = models.discretise(view.structure, _vector(model), fs,
                                        band=(motion_bins.min() * omega_m,
                                              motion_bins.max() * omega_m))
        view.cancelled = cancel.cancelled_input_time_domain(u, a, realisation)
        if moving and periodic:
            N = samples.stop - samples.start
            line_bins = motion_bins
            U = cancel.window_spectrum(u, samples)[line_bins]
            U_can = cancel.window_spectrum(view.cancelled, samples)[line_bins]
            view.line_omega = cancel.bin_omega(N, fs)[line_bins]
            # one-sided DFT normalised by N: a line's amplitude is 2 |X|
            view.U_lines, view.U_cancelled_lines = 2 * np.abs(U), 2 * np.abs(U_can)
            view.reduction_pct = cancel.feedthrough_variance_reduction(U, U_can)
    elif not view.note:
        view.note = "no model (give one with --model): no cancellation"
    return view


def _vector(model: dict) -> np.ndarray:
    return models.parameter_vector(model["structure"], model["parameters"])


SYMBOLS = {"omega": "ω", "zeta": "ζ", "tau": "τ"}


def _model_text(view: RunView) -> str:
    """The model's parameters with units, two per line."""
    names = models.STRUCTURES[view.structure]
    parts = [f"{SYMBOLS.get(n, n)} = {view.params[n]:.3g} {models.UNITS[n]}".removesuffix(" -")
             .replace("s^2", "s²") for n in names]
    return "\n".join(", ".join(parts[i:i + 2]) for i in range(0, len(parts), 2))


def _shade_window(ax, view: RunView) -> None:
    ax.axvspan(*view.window, color=COLOURS["window"], zorder=0,
               label=f"measurement window {view.window[0]:g}-{view.window[1]:g} s")


def _blank(ax, text: str) -> None:
    ax.set_xticks([])
    ax.set_yticks([])
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, wrap=True)


def run_view_figure(view: RunView):
    """The run view: (a) target, touch and cancelled touch [mm] over the run, the measurement
    window shaded; (b) acceleration [m/s^2] and contact; (c, d) FRF magnitude and phase at the
    disturbance lines (error bars 1 SD) with the model; (e) touch minus target with and without
    cancellation over a stretch of the window; (f) the input's line amplitudes at the
    disturbance lines with and without cancellation (Eq. 6 in the title).

    A run without an FRF (no motion on the axis) has one line saying why in place of (c)-(d),
    a run without a cancellation no (e)-(f): no empty panels. Log axes are ticked 1, 2, 5.

    Returns the Figure; ``fig.axes`` are a, b, c, d, e, f (those drawn) and then the contact
    axis of b.
    """
    # no empty panels: a run without an FRF gets one line saying why instead of (c)-(d), a run
    # without a cancellation no (e)-(f)
    has_frf, has_cancel = view.frf is not None, view.cancelled is not None
    ratios = [1.2, 0.8, 1.1 if has_frf else 0.25] + ([1.1] if has_cancel else [])
    fig = plt.figure(figsize=(11.0, 11.5 * sum(ratios) / 4.2 + 0.4 * (not has_cancel)))
    grid = fig.add_gridspec(len(ratios), 2, height_ratios=ratios, hspace=0.6, wspace=0.25,
                            left=0.08, right=0.92, top=1 - 0.7 / fig.get_figheight(),
                            bottom=0.55 / fig.get_figheight())
    fig.suptitle(view.title, fontsize=12)
    ax_tr = fig.add_subplot(grid[0, :])
    ax_acc = fig.add_subplot(grid[1, :], sharex=ax_tr)
    if has_frf:
        ax_mag = fig.add_subplot(grid[2, 0])
        ax_ph = fig.add_subplot(grid[2, 1], sharex=ax_mag)
    else:
        ax_mag, ax_ph = fig.add_subplot(grid[2, :]), None
    ax_ex = fig.add_subplot(grid[3, 0]) if has_cancel else None
    ax_ln = fig.add_subplot(grid[3, 1]) if has_cancel else None
    t = view.time

    _shade_window(ax_tr, view)
    ax_tr.plot(t, view.target, color=COLOURS["target"], lw=1.0, label=f"target ({view.target_column})")
    ax_tr.plot(t, view.touch, color=COLOURS["touch"], lw=0.8, label=f"touch ({view.input_column})")
    if view.cancelled is not None:
        ax_tr.plot(t, view.cancelled, color=COLOURS["cancelled"], lw=0.6,
                   label="touch cancelled (Eq. 1)")
    ax_tr.set_ylabel("position [mm]")
    ax_tr.set_title("(a) target and touch", fontsize=10, loc="left")
    ax_tr.legend(fontsize=7, ncol=4, loc="lower right", bbox_to_anchor=(1.0, 1.0),
                 frameon=False)
    ax_tr.grid(True, alpha=0.3)

    _shade_window(ax_acc, view)
    ax_acc.plot(t, view.acceleration, color=COLOURS["accel"], lw=0.6,
                label=f"acceleration ({view.acceleration_column})")
    ax_acc.set_ylabel(r"acceleration [m/s$^2$]")
    ax_acc.set_xlabel("time [s]")
    ax_acc.set_title("(b) cabin acceleration and finger contact", fontsize=10, loc="left")
    ax_acc.grid(True, alpha=0.3)
    ax_ct = ax_acc.twinx()
    ax_ct.step(t, view.contact, where="post", color=COLOURS["contact"], lw=0.8, label="contact")
    ax_ct.set_ylim(-0.1, 1.6)
    ax_ct.set_yticks([0, 1])
    ax_ct.set_ylabel("contact [0/1]")
    handles = ax_acc.get_legend_handles_labels()[0] + ax_ct.get_legend_handles_labels()[0]
    ax_acc.legend(handles, [h.get_label() for h in handles], fontsize=7, ncol=3,
                  loc="lower right", bbox_to_anchor=(1.0, 1.0), frameon=False)

    if not has_frf:
        _blank(ax_mag, view.note or "no FRF")
        ax_mag.set_title("(c) FRF and cancellation", fontsize=10, loc="left")
    else:
        _frf_panels(ax_mag, ax_ph, view)
        plain_log_ticks(ax_mag.xaxis, ax_mag.yaxis, ax_ph.xaxis)
        if not has_cancel:
            ax_mag.text(0.0, -0.32, view.note or "no model: no cancellation",
                        transform=ax_mag.transAxes, fontsize=9, color="0.3")

    if has_cancel:
        _cancel_panels(ax_ex, ax_ln, view)
        plain_log_ticks(ax_ln.xaxis, ax_ln.yaxis)
    return fig


def _frf_panels(ax_mag, ax_ph, view: RunView) -> None:
    d = view.frf
    om = d["omega"].to_numpy()
    H = d["H"].to_numpy()
    sd = d["H_sd"].to_numpy()
    mag = np.abs(H)
    phase = np.unwrap(np.angle(H))
    curve = None
    if view.structure is not None:
        w = np.logspace(np.log10(om.min() / 1.5), np.log10(om.max() * 1.5), 300)
        curve = (w, models.frequency_response(view.structure, view.params, w))
        ref = np.interp(om, w, np.unwrap(np.angle(curve[1])))
        phase = phase - 2 * np.pi * np.round(np.median(phase - ref) / (2 * np.pi))
    # +-1 SD of the complex point, as in Fig. 6: radius sd in magnitude (the lower bar cut at
    # a quarter of the point), asin(sd/|H|) in phase
    lo = np.maximum(mag - sd, mag * 0.25)
    dphase = np.degrees(np.arcsin(np.clip(sd / mag, 0.0, 1.0)))
    ax_mag.errorbar(om, mag, yerr=[mag - lo, sd], fmt="o", ms=4, color="black", capsize=2,
                    lw=0.8, label="FRF (Eq. 3), 1 SD")
    ax_ph.errorbar(om, np.degrees(phase), yerr=dphase, fmt="o", ms=4, color="black",
                   capsize=2, lw=0.8, label="FRF (Eq. 3), 1 SD")
    if curve is not None:
        w, h = curve
        ax_mag.plot(w, np.abs(h), color=COLOURS["model"], lw=2, label=view.model_label)
        ax_ph.plot(w, np.degrees(np.unwrap(np.angle(h))), color=COLOURS["model"], lw=2,
                   label=view.model_label)
    ax_mag.set_xscale("log")
    ax_mag.set_yscale("log")
    ax_mag.set_xlabel(r"$\omega$ [rad/s]")
    ax_ph.set_xlabel(r"$\omega$ [rad/s]")
    ax_mag.set_ylabel(r"$|H_{BDFT}|$ [mm/(m/s$^2$)]")
    ax_ph.set_ylabel(r"$\angle H_{BDFT}$ [deg]")
    vaf = "" if view.vaf is None else f", VAF {view.vaf:.1f} %"
    ax_mag.set_title(f"(c) FRF magnitude{vaf}", fontsize=10, loc="left")
    ax_ph.set_title("(d) FRF phase", fontsize=10, loc="left")
    for ax in (ax_mag, ax_ph):
        ax.grid(True, which="both", alpha=0.3)
    ax_mag.legend(fontsize=7, loc="lower left")
    if view.structure is not None:
        ax_ph.text(0.03, 0.04, _model_text(view), transform=ax_ph.transAxes, fontsize=7.5,
                   ha="left", va="bottom")


def _cancel_panels(ax_ex, ax_ln, view: RunView) -> None:
    t = view.time
    start = view.window[0]
    sel = (t >= start) & (t < min(start + EXCERPT_S, view.window[1]))
    if view.pursuit:  # the error shows the feedthrough; the target would dwarf it
        ax_ex.plot(t[sel], view.touch[sel] - view.target[sel], color=COLOURS["touch"], lw=0.9,
                   label="touch - target")
        ax_ex.plot(t[sel], view.cancelled[sel] - view.target[sel], color=COLOURS["cancelled"],
                   lw=0.9, label="cancelled touch - target")
        ax_ex.set_ylabel("position error [mm]")
    else:  # step task: positions, the endpoint holds are what Fig. 17 measures
        ax_ex.plot(t[sel], view.target[sel], color=COLOURS["target"], lw=0.9, label="target")
        ax_ex.plot(t[sel], view.touch[sel], color=COLOURS["touch"], lw=0.9, label="touch")
        ax_ex.plot(t[sel], view.cancelled[sel], color=COLOURS["cancelled"], lw=0.9,
                   label="cancelled touch")
        ax_ex.set_ylabel("position [mm]")
    ax_ex.set_xlabel("time [s]")
    ax_ex.set_title(f"(e) Eq. 1, {view.model_label}: first {EXCERPT_S:g} s of the window",
                    fontsize=10, loc="left")
    ax_ex.grid(True, alpha=0.3)
    ax_ex.legend(fontsize=7, loc="upper right")
    if view.U_lines is None:
        _blank(ax_ln, "no motion on this axis: nothing to cancel")
        ax_ln.set_title("(f) input at the disturbance lines", fontsize=10, loc="left")
        return
    om = view.line_omega
    ax_ln.plot(om, view.U_lines, "o-", color=COLOURS["touch"], ms=4, lw=0.8, label="touch")
    ax_ln.plot(om, view.U_cancelled_lines, "s-", color=COLOURS["cancelled"], ms=4, lw=0.8,
               label="cancelled touch")
    ax_ln.set_xscale("log")
    ax_ln.set_yscale("log")
    ax_ln.set_xlabel(r"$\omega$ [rad/s]")
    ax_ln.set_ylabel("line amplitude [mm]")
    ax_ln.set_title(f"(f) input at the disturbance lines: Eq. 6 reduction "
                    f"{view.reduction_pct:.1f} %", fontsize=10, loc="left")
    ax_ln.grid(True, which="both", alpha=0.3)
    ax_ln.legend(fontsize=7, loc="lower left")
