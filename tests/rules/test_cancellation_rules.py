"""Rules of the cancellation stage on the tiny two-participant cohort, one test per rule."""

from __future__ import annotations

import numpy as np
import pandas as pd
import yaml
from bdft import io, models, signals
from conftest import TINY_CONFIG

BASE = "results/tiny"
OUT = f"{BASE}/cancellation"
TINY = yaml.safe_load(TINY_CONFIG.read_text())
CONDITIONS = list(TINY.get("conditions") or ["HOR", "VER"])
STRUCTURE = (TINY.get("model") or {}).get("structure", "gain_msd_delay")
SWEEP_POINTS = TINY["cancellation"]["gain_sweep_points"]
PARTICIPANTS = ("sub-01", "sub-02")


# the tables of cancel_evaluation, written by one run of the rule alone (run_rule_once) that
# the pursuit and the step test both read
EVALUATION_TABLES = [f"{OUT}/{n}.tsv" for n in (
    "pursuit", "delay_sensitivity", "pursuit_psd", "bdft_sessions", "step_endpoints",
    "gain_sweep", "gain_optimum", "step_trace")]


def read(workdir, name):
    return pd.read_csv(workdir / OUT / name, sep="\t")


def test_cross_run_matrices(run_rule):
    workdir = run_rule("cross_run_matrices", [f"{OUT}/cross_run.tsv", f"{OUT}/cross_run_mean.tsv"])
    long = read(workdir, "cross_run.tsv")
    assert set(long["participant_id"]) == set(PARTICIPANTS)
    assert set(long["condition"]) == set(CONDITIONS)
    for (_, _), d in long.groupby(["participant_id", "condition"]):
        runs = d["run"].nunique()
        # every run model plus SA, OSFA and PP cancels every run
        assert len(d) == (runs + 3) * runs
        own = d[d["model"].astype(str) == d["run"].astype(str)]
        assert len(own) == runs and (own["change_pct"] < 0).all()
    mean = read(workdir, "cross_run_mean.tsv")
    assert set(mean["ordering"]) == {"run", "share"}
    assert mean["n_participants"].max() == len(PARTICIPANTS)


def test_cancel_evaluation_pursuit(run_rule_once):
    workdir = run_rule_once("cancel_evaluation", EVALUATION_TABLES)
    pursuit = read(workdir, "pursuit.tsv")
    assert set(pursuit["model"]) == {"SA", "OSFA", "PP", "adaptive"}
    fixed = pursuit[pursuit["model"] != "adaptive"]
    # the two implementations of Eq. 1 agree (issue 5 item 1): within 0.5 percentage points
    # where the cancellation helps; the realisation's response differs from the continuous
    # model by up to ~0.5 % at the highest line, so the gap may grow with the residual
    # variance (100 - reduction) on runs where a model adds power.
    gap = (fixed["reduction_pct"] - fixed["reduction_td_pct"]).abs()
    assert (gap[fixed["reduction_pct"] > 0] < 0.5).all()
    assert (gap <= 0.5 + 0.01 * (100 - fixed["reduction_pct"]).abs()).all()
    # independent recomputation from the raw logs and models.tsv (numpy FFT, Eq. 4 by hand)
    index = io.load_run_index(workdir / BASE / "qc/run_index.tsv")
    table = pd.read_csv(workdir / BASE / "identification/models.tsv", sep="\t")
    conditions = TINY.get("conditions") or {
        "HOR": {"acceleration": "accel_y", "input": "touch_y"},
        "VER": {"acceleration": "accel_z", "input": "touch_z"}}
    lines = signals.disturbance_bins()
    for _, row in fixed.iterrows():
        r = index[(index["participant_id"] == row["participant_id"]) & (index["session"] == "ses-2")
                  & (index["task"] == "pursuit") & (index["run"] == row["run"])].iloc[0]
        log = io.read_run(workdir / r["log_path"]) if not str(r["log_path"]).startswith("/") \
            else io.read_run(r["log_path"])
        w = io.window_slice(r["sampling_frequency"], (r["window_start"], r["window_end"]))
        c = conditions[row["condition"]]
        U = np.fft.rfft(log[c["input"]].to_numpy()[w])[lines]
        A = np.fft.rfft(log[c["acceleration"]].to_numpy()[w])[lines]
        # the default cancellation.centres: OSFA and PP with the participant left out
        level = {"OSFA": "OSFA_lopo", "PP": "PP_lopo"}.get(row["model"], row["model"])
        m = table[(table["level"] == level) & (table["condition"] == row["condition"])
                  & (table["participant_id"] == row["participant_id"])]
        omega = 2 * np.pi * lines / (w.stop - w.start) * r["sampling_frequency"]
        H = models.frequency_response(STRUCTURE, m.iloc[0], omega)
        expected = 100 * (1 - np.sum(np.abs(U - H * A) ** 2) / np.sum(np.abs(U) ** 2))
        assert abs(row["reduction_pct"] - expected) < 1.0
    delay = read(workdir, "delay_sensitivity.tsv")
    assert len(delay["delay_mismatch_ms"].unique()) == 11
    psd = read(workdir, "pursuit_psd.tsv")
    assert psd["is_disturbance"].sum() == 10 * len(CONDITIONS)
    sessions = read(workdir, "bdft_sessions.tsv")
    assert len(sessions) == len(PARTICIPANTS) * len(CONDITIONS)


def test_cancel_evaluation_step(run_rule_once):
    workdir = run_rule_once("cancel_evaluation", EVALUATION_TABLES)
    ep = read(workdir, "step_endpoints.tsv")
    assert set(ep["cancellation"]) == {"nomotion", "off", "SA", "OSFA", "PP", "adaptive"}
    assert (ep["sd_mm"] > 0).all()
    sweep = read(workdir, "gain_sweep.tsv")
    assert sweep.groupby("condition").size().eq(SWEEP_POINTS).all()
    assert (sweep.groupby("condition")["G"].min() == 0).all()
    # G = 0 is cancellation off: the same mean endpoint SD as the off rows
    off = ep[ep["cancellation"] == "off"].groupby(["condition", "participant_id", "run"])[
        "sd_mm"].mean().groupby(["condition", "participant_id"]).mean().groupby("condition").mean()
    at_zero = sweep[sweep["G"] == 0].set_index("condition")["sd_mm"]
    np.testing.assert_allclose(at_zero.sort_index(), off.sort_index(), rtol=1e-9)
    optimum = read(workdir, "gain_optimum.tsv")
    assert set(optimum["condition"]) == set(CONDITIONS)
    assert (optimum["change_vs_off_pct"] <= 0).all()
    trace = read(workdir, "step_trace.tsv")
    assert set(trace["condition"]) == set(CONDITIONS)


def test_plot_cancellation(run_rule):
    targets = [f"{OUT}/figures/{c}/{n}.png" for c in CONDITIONS
               for n in ("psd", "reduction", "bdft_sessions", "delay", "step_trace",
                         "endpoint_sd", "gain_sweep")]
    workdir = run_rule("plot_cancellation", targets)
    for t in targets:
        assert (workdir / t).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # one job for every condition
    log = (workdir / "results/tiny/logs/plot_cancellation/plot_cancellation.log").read_text()
    assert all(f"figures of {c} written" in log for c in CONDITIONS)


def test_plot_cross_run(run_rule):
    targets = [f"{OUT}/figures/{c}/cross_run.png" for c in CONDITIONS]
    workdir = run_rule("plot_cross_run", targets)
    for t in targets:
        assert (workdir / t).stat().st_size > 10_000


def test_run_budget(run_rule):
    targets = [f"{OUT}/run_budget.tsv", f"{OUT}/run_budget_summary.tsv",
               f"{OUT}/figures/run_budget.png"]
    workdir = run_rule("run_budget", targets)
    table = read(workdir, "run_budget.tsv")
    assert set(table["model"]) == {"SA", "PP", "OSFA"}
    assert set(table["condition"]) == set(CONDITIONS)
    assert set(table["evaluation"]) == {"session"}
    fits = pd.read_csv(workdir / BASE / "identification/batches/n0_fits.tsv", sep="\t")
    pursuit = read(workdir, "pursuit.tsv")
    for cond in CONDITIONS:
        runs = fits[fits["condition"] == cond].groupby("participant_id").size().max()
        d = table[table["condition"] == cond]
        assert sorted(d["n_runs"].unique()) == list(range(1, runs + 1))
        # with all runs there is one draw, and SA and OSFA are the models of models.tsv: the
        # budget's value is pursuit.tsv's median of participant means (same Eq. 6, 1e-6 pp)
        # (OSFA and PP with the participant left out, as the cancellation; PP with the cohort's
        # pooled components of pp_components.tsv, as models.tsv)
        for model in ("SA", "OSFA", "PP"):
            last = d[(d["model"] == model) & (d["n_runs"] == runs)].iloc[0]
            assert last["n_draws"] == 1 and last["sd_across_draws_pp"] == 0
            means = pursuit[(pursuit["condition"] == cond) & (pursuit["model"] == model)] \
                .groupby("participant_id")["reduction_pct"].mean()
            assert abs(last["reduction_pct"] - float(np.median(means))) < 1e-6
        # n = 1: no replicate in a draw, but PP pools with the cohort's pooled within variance:
        # PP(1) is not SA(1)
        first = d[d["n_runs"] == 1].set_index("model")["reduction_pct"]
        assert abs(first["PP"] - first["SA"]) > 1e-6
        assert (d["ci_low_pct"] <= d["reduction_pct"]).all()
        assert (d["reduction_pct"] <= d["ci_high_pct"]).all()
    summary = read(workdir, "run_budget_summary.tsv")
    assert len(summary) == 3 * len(CONDITIONS)
    assert (summary["n_runs_within_tolerance"] <= summary["n_runs_all"]).all()
