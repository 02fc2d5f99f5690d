"""bdft.figures.run_view (the figure of `bdft plot-run`), checked through the returned axes."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
import yaml
from bdft import cancel, cli, fit, frf, identification, io, models, signals, simulate
from bdft.figures import run_view

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def cohort(tmp_path_factory):
    root = tmp_path_factory.mktemp("run_view")
    config = yaml.safe_load((REPO / "config.yaml").read_text())
    simulate.simulate_cohort({"seed": 11, "n_participants": 1, "evaluation_session": False},
                             root / "raw", root / "truth", config)
    truth = pd.read_csv(root / "truth" / "run_parameters.tsv", sep="\t")
    return root, truth


def _view(root: Path, run: int, condition: str | None = None, model=None):
    config = cli.load_config(None)
    settings = identification.IdentificationSettings.from_config(config)
    runs = io.list_participant_runs(root / "raw" / "sub-01", "sub-01")
    entities = runs[(runs["session"] == "ses-1") & (runs["run"] == run)].iloc[0].to_dict()
    condition = condition or io.condition_of(entities["axis"], config["conditions"])
    log = io.read_run(entities["log_path"])
    sidecar = io.read_sidecar(entities["sidecar_path"])
    view = run_view.analyse_run(log, sidecar, entities, condition,
                                config["conditions"][condition], settings, model)
    return view, log, sidecar, settings


def _hor_run(truth: pd.DataFrame) -> pd.Series:
    rows = truth[(truth["session"] == "ses-1") & ~truth["training"].astype(bool)
                 & (truth["condition"] == "HOR")]
    return rows.iloc[0]


def test_traces_window_and_labels(cohort):
    root, truth = cohort
    row = _hor_run(truth)
    view, log, sidecar, _ = _view(root, int(row["run"]))
    fig = run_view.run_view_figure(view)
    ax_tr, ax_acc, ax_mag, ax_ph, ax_ex, ax_ln, ax_ct = fig.axes
    assert fig._suptitle.get_text() == (f"sub-01 ses-1 run {int(row['run'])}: pursuit, motion y; "
                                        "HOR input touch_y")
    target, touch, cancelled = ax_tr.get_lines()
    np.testing.assert_array_equal(target.get_xdata(), log["time"].to_numpy())
    np.testing.assert_array_equal(target.get_ydata(), log["target_y"].to_numpy())
    np.testing.assert_array_equal(touch.get_ydata(), log["touch_y"].to_numpy())
    np.testing.assert_array_equal(ax_acc.get_lines()[0].get_ydata(), log["accel_y"].to_numpy())
    np.testing.assert_array_equal(ax_ct.get_lines()[0].get_ydata(), log["contact"].to_numpy())
    # the measurement window is the shaded span, on both trace panels
    for ax in (ax_tr, ax_acc):
        (span,) = ax.patches
        x0 = span.get_x()  # a Rectangle in axes-x data coordinates
        assert (x0, x0 + span.get_width()) == pytest.approx(sidecar["MeasurementWindow"])
    assert [t.get_text() for t in ax_tr.get_legend().get_texts()] == [
        "measurement window 8.08-90 s", "target (target_y)", "touch (touch_y)",
        "touch cancelled (Eq. 1)"]
    assert ax_tr.get_ylabel() == "position [mm]"
    assert ax_acc.get_ylabel() == "acceleration [m/s$^2$]" and ax_acc.get_xlabel() == "time [s]"
    assert ax_ct.get_ylabel() == "contact [0/1]"
    assert ax_mag.get_ylabel() == r"$|H_{BDFT}|$ [mm/(m/s$^2$)]"
    assert ax_ph.get_ylabel() == r"$\angle H_{BDFT}$ [deg]"
    assert ax_mag.get_xlabel() == ax_ph.get_xlabel() == ax_ln.get_xlabel() == r"$\omega$ [rad/s]"
    assert ax_ex.get_ylabel() == "position error [mm]"
    assert ax_ln.get_ylabel() == "line amplitude [mm]"
    plt.close(fig)


def test_frf_points_and_model_are_the_runs(cohort):
    """The FRF panel shows Eq. 3 at the ten disturbance lines with its SDs and the model fitted
    to this run, which recovers the simulator's truth of the run."""
    root, truth = cohort
    row = _hor_run(truth)
    view, log, sidecar, settings = _view(root, int(row["run"]))
    fig = run_view.run_view_figure(view)
    ax_mag, ax_ph = fig.axes[2], fig.axes[3]
    window = io.window_slice(100.0, tuple(sidecar["MeasurementWindow"]))
    bins = signals.disturbance_bins()
    lines, _ = frf.analyse_window(log["touch_y"].to_numpy()[window],
                                  log["accel_y"].to_numpy()[window],
                                  log["target_y"].to_numpy()[window], bins, signals.excited_bins(), 3)
    H = lines["H_re"].to_numpy() + 1j * lines["H_im"].to_numpy()
    points, model_line = ax_mag.get_lines()[0], ax_mag.get_lines()[-1]
    np.testing.assert_allclose(points.get_xdata(), bins * 2 * np.pi / 81.92)
    np.testing.assert_allclose(points.get_ydata(), np.abs(H))
    # the upper error bar is +1 SD of the point
    caps = [c for c in ax_mag.collections if c.get_segments()]
    upper = np.array([seg[1, 1] for seg in caps[0].get_segments()])
    np.testing.assert_allclose(upper, np.abs(H) + lines["H_sd"].to_numpy())
    params = view.params
    np.testing.assert_allclose(
        model_line.get_ydata(),
        np.abs(models.frequency_response("gain_msd_delay", params, model_line.get_xdata())))
    assert model_line.get_label() == "model fitted to this run"
    # phase: the points' angle (on the model's 360-degree branch) and the model's phase
    phase = ax_ph.get_lines()[0].get_ydata()
    turns = (phase - np.degrees(np.angle(H))) / 360.0
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-9)
    model_phase = np.degrees(np.angle(models.frequency_response("gain_msd_delay", params,
                                                                points.get_xdata())))
    assert np.max(np.abs(phase - model_phase - 360 * np.round((phase - model_phase) / 360))) < 30
    # the model is the Eq. 5 fit of this run's FRF (what the pipeline fits), not another one;
    # how well such fits recover the truth is the recovery check's (validation/)
    direct = fit.fit_frf(points.get_xdata(), H, lines["H_sd"].to_numpy(), settings.fit)
    np.testing.assert_allclose([params[n] for n in settings.fit.names], direct.params,
                               rtol=1e-9)
    # and it is a fit of the same run: the gain within the default cohort's 95th percentile of
    # |error| (12.4 %, validation/recovery_summary.tsv) plus a margin
    assert params["G"] == pytest.approx(row["G"], rel=0.15)
    assert ax_mag.get_title(loc="left").startswith(f"(c) FRF magnitude, VAF {view.vaf:.1f} %")
    assert view.vaf > 90.0
    plt.close(fig)


def test_cancelled_signal_is_eq1_with_the_model(cohort):
    root, truth = cohort
    row = _hor_run(truth)
    view, log, sidecar, _ = _view(root, int(row["run"]))
    fig = run_view.run_view_figure(view)
    u, a = log["touch_y"].to_numpy(), log["accel_y"].to_numpy()
    realisation = models.discretise("gain_msd_delay", view.params, 100.0)
    expected = u - models.apply_realisation(realisation, a)
    np.testing.assert_allclose(fig.axes[0].get_lines()[2].get_ydata(), expected, atol=1e-9)
    window = io.window_slice(100.0, tuple(sidecar["MeasurementWindow"]))
    bins = signals.disturbance_bins()
    reduction = cancel.pursuit_reduction_time_domain(u, a, window, bins, realisation)
    assert view.reduction_pct == pytest.approx(reduction, rel=1e-12)
    assert fig.axes[5].get_title(loc="left") == (f"(f) input at the disturbance lines: Eq. 6 reduction "
                                       f"{reduction:.1f} %")
    before, after = fig.axes[5].get_lines()
    np.testing.assert_allclose(before.get_ydata(),
                               2 * np.abs(cancel.window_spectrum(u, window)[bins]))
    # the run's own model removes most of the feedthrough at the lines
    assert after.get_ydata().sum() < 0.5 * before.get_ydata().sum()
    # panel e: touch - target with and without cancellation over the first 10 s of the window
    e_before, e_after = fig.axes[4].get_lines()
    t = e_before.get_xdata()
    assert t[0] == pytest.approx(8.08) and t[-1] == pytest.approx(18.07)
    assert [t.get_text() for t in fig.axes[4].get_legend().get_texts()] == [
        "touch - target", "cancelled touch - target"]
    plt.close(fig)


def test_a_given_model_replaces_the_fit(cohort):
    root, truth = cohort
    row = _hor_run(truth)
    model = {"structure": "gain_msd_delay", "label": "SA model sub-01 HOR",
             "parameters": {"G": 20.0, "omega": 6.0, "zeta": 0.6, "tau": 0.1}}
    view, _, _, _ = _view(root, int(row["run"]), model=model)
    fig = run_view.run_view_figure(view)
    assert view.params == model["parameters"]
    assert fig.axes[2].get_lines()[-1].get_label() == "SA model sub-01 HOR"
    plt.close(fig)


def test_a_run_without_motion_shows_no_frf(cohort):
    root, truth = cohort
    # the identification session has no no-motion run; a training run's other axis has none
    row = _hor_run(truth)
    view, _, _, _ = _view(root, int(row["run"]), condition="VER")
    fig = run_view.run_view_figure(view)
    assert view.frf is None and view.cancelled is None
    texts = [t.get_text() for t in fig.axes[2].texts]
    assert texts == ["no motion on this axis in this run: no FRF, nothing to cancel"]
    assert not fig.axes[2].get_lines() and len(fig.axes[0].get_lines()) == 2
    plt.close(fig)
