"""bdft.figures: what each figure shows, read from the matplotlib objects the figure functions
return (plotted data per axis, titles, axis labels with units, legend entries), on small
tables with known values. The PNG files themselves are checked by the rule tests."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402
from bdft import models  # noqa: E402
from bdft.figures import cancellation, common, identification  # noqa: E402
from bdft.figures import stats as stats_figures  # noqa: E402
from matplotlib.colors import Normalize, TwoSlopeNorm  # noqa: E402


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def legend_texts(ax_or_fig) -> list[str]:
    legend = ax_or_fig.get_legend() if hasattr(ax_or_fig, "get_legend") else None
    if legend is None and hasattr(ax_or_fig, "legends") and ax_or_fig.legends:
        legend = ax_or_fig.legends[0]
    return [t.get_text() for t in legend.get_texts()] if legend else []


def line_by_label(ax, start: str):
    return next(line for line in ax.get_lines() if line.get_label().startswith(start))


# --- Fig. 14 ---------------------------------------------------------------------------------


def pursuit_table() -> pd.DataFrame:
    rows = []
    for p, (sa, osfa) in {"sub-01": (90.0, 80.0), "sub-02": (94.0, 86.0),
                          "sub-03": (80.0, 70.0)}.items():
        for run, d in ((2, -1.0), (3, 1.0)):
            rows += [dict(participant_id=p, condition="HOR", model="SA", run=run,
                          reduction_pct=sa + d),
                     dict(participant_id=p, condition="HOR", model="OSFA", run=run,
                          reduction_pct=osfa + d)]
    return pd.DataFrame(rows)


def test_reduction_figure_plots_participant_means_and_thesis_lines():
    fig = cancellation.reduction_figure(pursuit_table(), "HOR", {"SA": 90.0, "OSFA": 88.0})
    ax = fig.axes[0]
    sa = line_by_label(ax, "SA (median")
    # participant means over the two runs, in participant order
    np.testing.assert_allclose(sa.get_ydata(), [90.0, 94.0, 80.0])
    assert "median of participant means 90.0 %" in sa.get_label()
    osfa = line_by_label(ax, "OSFA (median")
    np.testing.assert_allclose(osfa.get_ydata(), [80.0, 86.0, 70.0])
    thesis = line_by_label(ax, "thesis median SA")
    assert set(thesis.get_ydata()) == {90.0} and thesis.get_linestyle() == "--"
    assert "thesis median OSFA: 88 %" in legend_texts(ax)
    assert ax.get_title().startswith("HOR: pursuit cancellation")
    assert "[%]" in ax.get_ylabel() and "participant" in ax.get_xlabel()
    # participants by number, as in every figure (bdft.figures.common.participant_label)
    assert [t.get_text() for t in ax.get_xticklabels()] == ["1", "2", "3"]


def test_reduction_figure_without_thesis_values_has_no_thesis_line():
    ax = cancellation.reduction_figure(pursuit_table(), "HOR").axes[0]
    assert not any(t.startswith("thesis") for t in legend_texts(ax))


# --- Fig. 15: labels do not overlap ----------------------------------------------------------


def test_bdft_sessions_labels_do_not_overlap():
    rng = np.random.default_rng(4)
    n = 18
    # a tight cluster, as in the VER condition of the default cohort
    ident = np.r_[rng.normal(1.2, 0.08, 12), rng.uniform(0.5, 2.6, n - 12)]
    sessions = pd.DataFrame({"participant_id": [f"sub-{i:02d}" for i in range(1, n + 1)],
                             "condition": "VER", "identification_pct": ident,
                             "evaluation_pct": ident + rng.normal(0, 0.08, n)})
    fig = cancellation.bdft_sessions_figure(sessions, "VER")
    ax = fig.axes[0]
    np.testing.assert_allclose(ax.collections[0].get_offsets()[:, 0], ident)
    texts = [t for t in ax.texts if t.get_text().isdigit()]
    assert sorted(t.get_text() for t in texts) == sorted(str(i) for i in range(1, n + 1))
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    boxes = [t.get_window_extent(renderer) for t in texts]
    overlaps = [(texts[i].get_text(), texts[j].get_text())
                for i in range(n) for j in range(i + 1, n) if boxes[i].overlaps(boxes[j])]
    assert not overlaps, f"overlapping point labels: {overlaps}"
    assert "[%]" in ax.get_xlabel() and "[%]" in ax.get_ylabel()
    assert legend_texts(ax) == ["equal BDFT"]


def test_place_labels_separates_coincident_points():
    fig, ax = plt.subplots(figsize=(3, 3))
    ax.scatter([1, 1, 1], [1, 1, 1])
    ax.set_xlim(0, 2)
    ax.set_ylim(0, 2)
    anns = common.place_labels(ax, np.array([1.0, 1.0, 1.0]), np.array([1.0, 1.0, 1.0]),
                               ["a", "b", "c"])
    fig.canvas.draw()
    boxes = [a.get_window_extent(fig.canvas.get_renderer()) for a in anns]
    assert not any(boxes[i].overlaps(boxes[j]) for i in range(3) for j in range(i + 1, 3))


def test_place_labels_keeps_clear_of_a_note_in_the_axes():
    # a note in the upper-left corner and a point just below and right of it: the first
    # offset (up and right) would run into the note; the label must take a free one
    fig, ax = plt.subplots(figsize=(3, 3))
    ax.set_xlim(0, 2)
    ax.set_ylim(0, 2)
    note = ax.text(0.02, 0.98, "a note of some width\nin two lines", ha="left", va="top",
                   transform=ax.transAxes, fontsize=7, bbox={"pad": 2})
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    box = note.get_bbox_patch().get_window_extent(renderer)
    x, y = ax.transData.inverted().transform((box.x0 + 20, box.y0 - 4))
    ax.scatter([x], [y])
    (ann,) = common.place_labels(ax, np.array([x]), np.array([y]), ["12"])
    fig.canvas.draw()
    assert not ann.get_window_extent(renderer).overlaps(
        note.get_bbox_patch().get_window_extent(renderer))


# --- cross-run heat map ----------------------------------------------------------------------


def cross_run_table(values) -> pd.DataFrame:
    rows = []
    for ordering in ("share", "run"):
        for i, r in enumerate(("1", "2", "SA", "OSFA")):
            for j, c in enumerate((1, 2)):
                rows.append(dict(condition="HOR", ordering=ordering, row=r, column=c,
                                 change_pct=values[i][j], n_participants=5))
    return pd.DataFrame(rows)


def test_cross_run_scale_is_fitted_when_the_thesis_scale_saturates():
    values = [[-99.0, -95.0], [-93.0, -97.5], [-96.0, -91.0], [-88.0, -76.0]]
    fig = cancellation.cross_run_figure(cross_run_table(values), "HOR", (-80, -60, 20))
    left, right = fig.axes[0], fig.axes[1]
    image = left.get_images()[0]
    np.testing.assert_allclose(image.get_array(), values)  # rows in order 1, 2, SA, OSFA
    norm = image.norm
    assert isinstance(norm, Normalize) and not isinstance(norm, TwoSlopeNorm)
    assert (norm.vmin, norm.vmax) == (-100.0, -75.0)  # data range rounded out to 5 %
    # every cell has its own colour: not saturated at one end
    colours = {tuple(np.round(image.cmap(norm(v)), 3)) for row in values for v in row}
    assert len(colours) == 8
    colourbar = fig.axes[-1]
    assert "fitted to the data: -100 to -75" in colourbar.get_ylabel()
    # y labels only on the left panel: no "OSFA model" label over the left map
    assert [t.get_text() for t in left.get_yticklabels()][-1] == "OSFA model"
    assert not any(t.get_text() for t in right.get_yticklabels() if t.get_visible())
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    fig_box = fig.bbox
    label_box = colourbar.yaxis.label.get_window_extent(renderer)
    assert fig_box.x0 <= label_box.x0 and label_box.x1 <= fig_box.x1, "colour-bar label clipped"


def test_cross_run_keeps_the_thesis_scale_when_it_covers_the_data():
    values = [[-79.0, -65.0], [-70.0, -60.0], [-50.0, 0.0], [10.0, 19.0]]
    fig = cancellation.cross_run_figure(cross_run_table(values), "HOR", (-80, -60, 20))
    norm = fig.axes[0].get_images()[0].norm
    assert isinstance(norm, TwoSlopeNorm) and (norm.vmin, norm.vcenter, norm.vmax) == (-80, -60, 20)
    assert "thesis scale -80 / -60 / 20" in fig.axes[-1].get_ylabel()


def test_fitted_scale_is_symmetric_when_values_change_sign():
    _, norm, text = cancellation.fitted_colour_scale([-42.0, 13.0])
    assert (norm.vmin, norm.vcenter, norm.vmax) == (-45.0, 0.0, 45.0) and "symmetric" in text


# --- Fig. 17 and Fig. 18 ---------------------------------------------------------------------


def endpoint_table() -> pd.DataFrame:
    rows = []
    for p in ("sub-01", "sub-02", "sub-03"):
        for e in (1, 2):
            for k, sd in (("nomotion", 2.0), ("off", 3.0), ("SA", 6.0), ("OSFA", 7.0)):
                for run, d in ((2, -0.5), (3, 0.5)):
                    rows.append(dict(participant_id=p, condition="HOR", endpoint=e, run=run,
                                     cancellation=k, sd_mm=sd + d + 0.1 * e))
    return pd.DataFrame(rows)


def test_endpoint_sd_figure_boxes_legend_and_thesis_lines():
    fig = cancellation.endpoint_sd_figure(endpoint_table(), "HOR",
                                          {"off": 3.5, "SA": 7.0, "OSFA": 7.0})
    ax = fig.axes[0]
    labels = legend_texts(ax)
    # medians of the participant × endpoint means (run offsets cancel): 3.15 for off
    assert "motion, cancellation off (median 3.15 mm)" in labels
    assert "cancelled, SA (median 6.15 mm)" in labels
    assert "thesis ≈ 7 mm (SA and OSFA)" in labels
    assert "thesis ≈ 3.5 mm (cancellation off)" in labels
    thesis = line_by_label(ax, "thesis ≈ 7")
    assert set(thesis.get_ydata()) == {7.0}
    assert "[mm]" in ax.get_ylabel() and ax.get_ylim()[0] == 0
    assert [t.get_text() for t in ax.get_xticklabels()] == ["endpoint 1", "endpoint 2"]


def gain_tables():
    g = np.linspace(0.0, 20.0, 21)
    sd = 3.0 + 0.01 * (g - 4.0) ** 2
    sweep = pd.DataFrame({"condition": "HOR", "G": g, "G_factor": g / 16.0, "sd_mm": sd,
                          "sd_across_runs_mm": 0.1, "n_participants": 3})
    optimum = pd.DataFrame({"condition": ["HOR"], "G_opt": [4.0], "sd_opt_mm": [3.0],
                            "sd_off_mm": [sd[0]], "change_vs_off_pct": [-100 * 0.16 / 3.16]})
    return sweep, optimum


def test_gain_sweep_figure_marks_cohort_and_thesis_optimum():
    sweep, optimum = gain_tables()
    fig = cancellation.gain_sweep_figure(sweep, optimum, "HOR", {"G": 5.0, "decrease_pct": 12.0})
    ax = fig.axes[0]
    curve = line_by_label(ax, "mean endpoint SD")
    np.testing.assert_allclose(curve.get_xdata(), sweep["G"])
    np.testing.assert_allclose(curve.get_ydata(), sweep["sd_mm"])
    opt = line_by_label(ax, "optimum G = 4.00")
    assert (opt.get_xdata()[0], opt.get_ydata()[0]) == (4.0, 3.0)
    thesis = line_by_label(ax, "thesis optimum G = 5 (12 % below off)")
    assert set(thesis.get_xdata()) == {5.0}
    point = line_by_label(ax, "thesis optimum (decrease")
    assert point.get_xdata()[0] == 5.0
    assert point.get_ydata()[0] == pytest.approx(3.16 * 0.88)
    assert "identified OSFA G = 16.00" in legend_texts(ax)  # G at factor 1
    assert "[mm/(m/s²)]" in ax.get_xlabel() and "[mm]" in ax.get_ylabel()


# --- identification --------------------------------------------------------------------------


def test_vaf_figure_boxes_per_model_and_condition():
    rows = [dict(participant_id="sub-01", run=r, condition=c, model=m, vaf=v + r)
            for c in ("HOR", "VER") for m, v in (("SA", 90.0), ("OSFA", 80.0)) for r in (1, 2, 3)]
    fig = identification.vaf_figure(pd.DataFrame(rows), ["HOR", "VER"])
    ax = fig.axes[0]
    # one scatter of the runs per box: SA HOR, SA VER, OSFA HOR, OSFA VER (no PP rows: no PP)
    ys = [sorted(c.get_offsets()[:, 1]) for c in ax.collections]
    assert ys == [[91, 92, 93], [91, 92, 93], [81, 82, 83], [81, 82, 83]]
    assert legend_texts(ax) == ["SA model", "OSFA model"]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["HOR", "VER"]
    # the report's caption numbers the figure; the figure itself carries no "Fig. 11:"
    assert "VAF [%]" in ax.get_ylabel() and "Fig." not in fig.get_suptitle()


def test_bode_figure_plots_the_model_response():
    params = {"G": 20.0, "omega": 7.0, "zeta": 0.7, "tau": 0.08}
    w = np.array([1.0, 3.0, 9.0])
    h = models.frequency_response("gain_msd_delay", params, w)
    frf = pd.DataFrame({"run": 1, "omega": w, "H_re": h.real, "H_im": h.imag, "H_sd": 0.5})
    fig = identification.bode_figure(frf, params, None, "gain_msd_delay", "sub-01", "HOR")
    ax_m, ax_p = fig.axes
    model = line_by_label(ax_m, "SA model")
    np.testing.assert_allclose(np.interp(w, model.get_xdata(), model.get_ydata()), np.abs(h),
                               rtol=2e-3)  # the curve's 400-point grid, linear interpolation
    assert "[mm/(m/s$^2$)]" in ax_m.get_ylabel() and "[deg]" in ax_p.get_ylabel()
    assert "[rad/s]" in ax_p.get_xlabel() and ax_m.get_title().startswith("sub-01, HOR")
    assert "FRF run 1" in legend_texts(ax_m)


# --- App. C ----------------------------------------------------------------------------------


def test_session_change_figure_points_and_correlation_note():
    between = pd.DataFrame({"participant_id": ["sub-01", "sub-02", "sub-03", "sub-04"],
                            "condition": "HOR", "days_between": [3, 7, 10, 14],
                            "bdft_change_pct": [0.5, 0.1, -0.2, 0.3]})
    corr = pd.DataFrame([dict(condition="HOR", x="days_between", y="bdft_change_pct", r=-0.4,
                              ci_low=-0.9, ci_high=0.7, p_value=0.6, p_holm=1.0,
                              significant_holm=False, n=4, reason="")])
    fig = stats_figures.session_change(between, corr, "HOR", ("ses-1", "ses-2"))
    ax = fig.axes[0]
    np.testing.assert_allclose(ax.collections[0].get_offsets(),
                               [[3, 0.5], [7, 0.1], [10, -0.2], [14, 0.3]])
    assert any(t.get_text().startswith("r = -0.40 [-0.90, 0.70]") for t in ax.texts)
    assert "[d]" in ax.get_xlabel() and "percentage points" in ax.get_ylabel()
    assert legend_texts(ax) == ["least-squares line"]


# --- saving ----------------------------------------------------------------------------------


def test_save_figure_writes_svg_beside_png_only_when_asked(tmp_path):
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    assert common.save_figure(fig, tmp_path / "a.png") == [tmp_path / "a.png"]
    assert not (tmp_path / "a.svg").exists()
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    written = common.save_figure(fig, tmp_path / "b.png", svg=True)
    assert written == [tmp_path / "b.png", tmp_path / "b.svg"]
    assert (tmp_path / "b.svg").read_text().lstrip().startswith("<?xml")
    assert (tmp_path / "b.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not plt.get_fignums()  # closed


def test_thesis_value_prefers_the_condition_row():
    na = float("nan")
    rep = pd.DataFrame({"quantity": ["q", "q", "r"], "condition": ["both", "VER", "both"],
                        "model": ["SA", "SA", "SA"], "value": [5.0, 3.0, na]})
    assert common.thesis_value(rep, "q", "HOR", "SA") == 5.0
    assert common.thesis_value(rep, "q", "VER", "SA") == 3.0
    assert common.thesis_value(rep, "r", "HOR", "SA") is None  # a range, no single value
    assert common.thesis_value(None, "q", "HOR") is None


def test_appendix_c_grid_labels_do_not_overlap():
    rng = np.random.default_rng(2)
    n = 18
    between = pd.DataFrame({"participant_id": [f"sub-{i:02d}" for i in range(1, n + 1)],
                            "condition": "HOR",
                            "bdft_identification_pct": rng.normal(1.5, 0.3, n),
                            "height_cm": rng.normal(180, 7, n), "weight_kg": rng.normal(78, 12, n),
                            "bmi": rng.normal(24, 3, n), "G": rng.normal(25, 4, n),
                            "omega": rng.normal(7, 1, n), "zeta": rng.normal(0.7, 0.1, n),
                            "tau": rng.normal(0.1, 0.01, n)})
    fig = stats_figures.parameters_vs_bdft(between, pd.DataFrame(
        columns=["condition", "x", "y", "r", "reason"]), "HOR")
    assert len(fig.axes) == 16 and not stats_figures.PENDING_LABELS
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        texts = [t for t in ax.texts if t.get_text().isdigit()]
        assert sorted(int(t.get_text()) for t in texts) == list(range(1, n + 1))
        boxes = [t.get_window_extent(renderer) for t in texts]
        clash = [(texts[i].get_text(), texts[j].get_text()) for i in range(n)
                 for j in range(i + 1, n) if boxes[i].overlaps(boxes[j])]
        assert not clash, f"{ax.get_ylabel()} / {ax.get_xlabel()}: overlapping labels {clash}"


def test_appendix_c_grids_of_one_participant_are_one_note():
    # Eq. C.1 of a single value is undefined: instead of 16 (or 3) panels that each say "no
    # complete pairs", one note that says why and where the values are
    between = pd.DataFrame({"participant_id": ["sub-01"], "condition": "HOR",
                            "bdft_identification_pct": [1.2], "bdft_evaluation_pct": [np.nan],
                            "height_cm": [170], "weight_kg": [70], "bmi": [24.2], "G": [20],
                            "omega": [6], "zeta": [0.6], "tau": [0.09]})
    correlations = pd.DataFrame(columns=["condition", "x", "y", "r", "reason"])
    grids = [stats_figures.parameters_vs_bdft(between, correlations, "HOR"),
             stats_figures.bdft_vs_anthropometrics(between, correlations, "HOR",
                                                   "bdft_identification_pct", "ses-1")]
    for fig in grids:
        assert not fig.axes
        texts = [t.get_text() for t in fig.texts]
        assert any("needs at least 2, and condition HOR has 1" in t for t in texts), texts
        plt.close(fig)
    # no BDFT of the session says so first, whatever the cohort's size
    fig = stats_figures.bdft_vs_anthropometrics(between, correlations, "HOR",
                                                "bdft_evaluation_pct", "ses-2")
    assert [t.get_text() for t in fig.texts][-1] == "No ses-2 BDFT for this cohort"
    plt.close(fig)
    # a condition without participants says so
    fig = stats_figures.parameters_vs_bdft(between, correlations, "VER")
    assert "condition VER has none." in fig.texts[-1].get_text()
    plt.close(fig)
    # two participants keep the grid (test below)
    two = pd.concat([between, between.assign(participant_id="sub-02", G=30)])
    fig = stats_figures.parameters_vs_bdft(two, correlations, "HOR")
    assert len(fig.axes) == 16
    plt.close(fig)


def test_appendix_c_grid_keeps_its_panels_when_r_is_not_computed():
    # a pilot of two participants: every panel says why r is missing. The reason is wrapped to
    # its panel and kept out of the layout (a one-line note ran across the next panels, and in
    # the layout it made the constrained layout give up)
    n = 2
    between = pd.DataFrame({"participant_id": ["sub-01", "sub-02"], "condition": "HOR",
                            "bdft_identification_pct": [1.2, 1.8], "height_cm": [170, 185],
                            "weight_kg": [70, 85], "bmi": [24.2, 24.8], "G": [20, 30],
                            "omega": [6, 8], "zeta": [0.6, 0.8], "tau": [0.09, 0.11]})
    reason = "r not computed: n = 2 < 4 (Fisher-z CI needs n > 3)"
    pairs = [(x, y) for y in ("G", "omega", "zeta", "tau")
             for x in ("bdft_identification_pct", "height_cm", "weight_kg", "bmi")]
    correlations = pd.DataFrame({"condition": "HOR", "x": [x for x, _ in pairs],
                                 "y": [y for _, y in pairs], "r": np.nan, "n": n,
                                 "reason": reason})
    fig = stats_figures.parameters_vs_bdft(between, correlations, "HOR")
    fig.canvas.draw()
    widths = [ax.get_position().width for ax in fig.axes]
    assert min(widths) > 0.15, widths  # four columns of about 0.2 each
    notes = [t for ax in fig.axes for t in ax.texts if t.get_text().startswith("r not")]
    assert len(notes) == 16
    renderer = fig.canvas.get_renderer()
    for ax, note in zip(fig.axes, notes, strict=True):  # each note inside its own panel
        box, panel = note.get_window_extent(renderer), ax.get_window_extent(renderer)
        assert box.x1 <= panel.x1 + 1, (box, panel)


def test_recovery_figure_rings_the_gross_failures():
    """Two runs per condition, one omega estimate run to its bound (a gross failure): the omega
    panel rings exactly that point and names the ring in its legend; the other panels have
    no ring and no legend of their own."""
    rows = []
    for i, (c, failed) in enumerate([("HOR", ""), ("HOR", ""), ("VER", "omega"), ("VER", "")]):
        row = {"condition": c, "in_average": "True", "gross_failure": failed}
        for p, (true, est) in {"G": (20.0, 20.5), "omega": (8.0, 15.0 if failed else 8.1),
                               "zeta": (0.8, 0.82), "tau": (0.09, 0.091)}.items():
            row[f"{p}_true"], row[f"{p}_estimate"] = true + i, est + i
        rows.append(row)
    summary = pd.DataFrame([{"parameter": p, "p95_abs_error": 1.0, "unit": "%", "p95_limit": 10.0,
                             "coverage": 1.0, "n_with_se": 4, "coverage_low": 0.92,
                             "coverage_high": 0.97, "pass": True}
                            for p in models.SPEC_PARAMETERS])
    fig = identification.recovery_figure(pd.DataFrame(rows), summary)
    omega_ax = fig.axes[1]
    rings = [c for c in omega_ax.collections if c.get_label() == "gross failure"]
    assert len(rings) == 1
    np.testing.assert_allclose(rings[0].get_offsets(), [[10.0, 17.0]])
    assert legend_texts(omega_ax) == ["gross failure"]
    for ax in (fig.axes[2], fig.axes[3]):
        assert not [c for c in ax.collections if c.get_label() == "gross failure"]
        assert ax.get_legend() is None


def test_a_condition_without_evaluation_runs_gets_a_figure_that_says_so():
    """A lab's design whose evaluation session covers one condition only, and whose step runs
    are without motion (tests/cohort_factory's cohort): every cancellation figure of the other
    condition is drawn, saying what is missing, from the tables with their columns and no row
    (bdft.cancel.step_tables); before, psd_figure stopped the rule (log axes without data)."""
    from bdft import cancel

    tables = {
        "psd": pd.DataFrame(columns=["condition", "k", "omega", "is_disturbance", "is_target",
                                     "raw", "SA", "OSFA", "PP", "adaptive", "target",
                                     "n_participants"]),
        "pursuit": pd.DataFrame(columns=["participant_id", "run", "condition", "model",
                                         "reduction_pct"]),
        "sessions": pd.DataFrame(columns=["participant_id", "condition", "session",
                                          "bdft_share_pct"]),
        "delay": pd.DataFrame(columns=["participant_id", "condition", "model",
                                       "delay_mismatch_ms", "reduction_pct"]),
        "endpoints": pd.DataFrame(columns=list(cancel.ENDPOINT_COLUMNS)),
        "sweep": pd.DataFrame(columns=list(cancel.SWEEP_COLUMNS)),
        "optimum": pd.DataFrame(columns=list(cancel.OPTIMUM_COLUMNS)),
    }
    figures = [
        cancellation.psd_figure(tables["psd"], "VER"),
        cancellation.reduction_figure(tables["pursuit"], "VER"),
        cancellation.bdft_sessions_figure(tables["sessions"], "VER"),
        cancellation.delay_figure(tables["delay"], "VER"),
        cancellation.endpoint_sd_figure(tables["endpoints"], "VER"),
        cancellation.gain_sweep_figure(tables["sweep"], tables["optimum"], "VER"),
    ]
    for fig in figures:
        texts = [t.get_text() for t in fig.axes[0].texts]
        assert any(t.startswith("no ") and "of this condition" in t for t in texts), texts
        assert fig.axes[0].get_title().startswith("VER:")
        plt.close(fig)


def test_correlation_note_says_whether_r_was_computed():
    correlations = pd.DataFrame({
        "condition": "HOR", "x": ["height_cm", "bmi"], "y": ["G", "G"], "r": [0.7712, np.nan],
        "ci_low": [0.4711, np.nan], "ci_high": [0.9102, np.nan], "p_value": [0.000213, np.nan],
        "p_holm": [0.00711, np.nan], "significant_holm": [True, False], "n": [18, 2],
        "reason": ["", "r not computed: n = 2 < 4 (Fisher-z CI needs n > 3)"]})
    note = stats_figures.correlation_note(correlations, "HOR", "G", "height_cm")  # either order
    assert note == stats_figures.CorrelationNote(
        "r = 0.77 [0.47, 0.91] *\np = 0.00021, Holm p = 0.0071, n = 18", computed=True,
        significant=True)
    reason = stats_figures.correlation_note(correlations, "HOR", "bmi", "G")
    assert reason == stats_figures.CorrelationNote(
        "r not computed: n = 2 < 4 (Fisher-z CI needs n > 3)")
    assert stats_figures.correlation_note(correlations, "VER", "bmi", "G") == \
        stats_figures.CorrelationNote()
