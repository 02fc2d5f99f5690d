"""Quick calibration loop of the simulator (issue 14): simulate, analyse, measure the bands.

Simulates a cohort with the given option overrides (or reads one), analyses its pursuit runs the
way the pipeline does, with the pipeline's own functions (DFT of the 8192-sample window, FRF at
the ten disturbance lines, :func:`bdft.fit.fit_frfs` for Eq. 4 / Eq. 5, SA = mean of a
participant's run estimates, OSFA = mean of the SAs, VAF and Eq. 6 on the disturbance lines,
BDFT share) and prints the calibration measures of :mod:`bdft.calibration` against
resources/paper/calibration_targets.tsv. The step task, the stats and the verdicts need the full
pipeline (`snakemake --cores 2`, then validation/calibration.tsv).

Nothing measured here is written into the data: only the simulator's *inputs* (options) are
changed between calls. The procedure used for the defaults is in docs/simulator.md.

    .venv/bin/python tools/calibrate_simulator.py [--n 18] [--seed 2020]
        [--options '{"operator": {"remnant_rms_mm": 5}}'] [--raw DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "workflow"))

from bdft import calibration, fit, models, signals, simulate  # noqa: E402

AX = {"y": ("HOR", "touch_y", "accel_y"), "z": ("VER", "touch_z", "accel_z")}
FIT = fit.FitSettings(structure="gain_msd_delay", lower=(0.0, 0.0, 0.0, 0.0),
                      upper=(35.0, 15.0, 2.0, 2.0), initial=(20.0, 6.0, 0.6, 0.1))
"""The default config's fit (config.yaml model, schema defaults of fit)."""
LOW_VAF_PCT = 70.0
"""Schema default of fit.low_vaf_pct (a run at a bound with a lower VAF is a failed fit)."""


def pursuit_lines(raw: Path, window_start: int = 808, n: int = 8192) -> pd.DataFrame:
    """U and A at the disturbance lines and the BDFT share of every measurement pursuit run."""
    bins = signals.disturbance_bins()
    rows = []
    for js in sorted(raw.glob("sub-*/ses-*/beh/*task-pursuit*_beh.json")):
        side = json.loads(js.read_text())
        axis = side["MotionAxis"]
        if side["Training"] or axis not in AX:
            continue
        pid, ses = js.name.split("_")[:2]
        run = int(js.name.split("run-")[1][:2])
        cond, inp, acc = AX[axis]
        df = pd.read_csv(str(js).replace(".json", ".tsv.gz"), sep="\t",
                         usecols=[inp, acc]).iloc[window_start:window_start + n]
        u, a = df[inp].to_numpy(), df[acc].to_numpy()
        U, A = np.fft.rfft(u) / n, np.fft.rfft(a) / n
        P = 2 * np.abs(U) ** 2
        P[0] = 0.0
        rows.append({"participant_id": pid, "session": ses, "run": run, "condition": cond,
                     "U": U[bins], "A": A[bins],
                     "bdft_ratio_pct": 100 * P[bins].sum() / P.sum()})
    return pd.DataFrame(rows)


def analyse(lines: pd.DataFrame, identification: str = "ses-1") -> dict[str, pd.DataFrame]:
    """Pipeline-like tables (model_vaf, pursuit, relative_spread, run_parameters,
    correlations) from the line table of :func:`pursuit_lines`."""
    w = signals.disturbance_table()["omega"].to_numpy()
    s1 = lines[lines["session"] == identification].reset_index(drop=True)
    P = list(simulate.PARAMS)
    est = [None] * len(s1)
    for _, idx in s1.groupby("participant_id").groups.items():  # batches as the pipeline's
        H_hat = np.stack([s1.at[i, "U"] / s1.at[i, "A"] for i in idx])
        for i, r in zip(idx, fit.fit_frfs(w, H_hat, None, FIT), strict=True):
            est[i] = r
    s1[P] = np.array([r.params for r in est])
    s1["degenerate"] = [bool(getattr(r, "degenerate", False)) for r in est]
    for j, p in enumerate(P):
        s1[f"at_bound_{p}"] = [bool(r.at_bound[j]) for r in est]
    s1["vaf"] = [fit.variance_accounted_for(r.U, r.A, models.gain_msd_delay_response(
        w, *r_.params)) for r, r_ in zip(s1.itertuples(), est, strict=True)]
    if hasattr(models, "classify_fits"):  # failed fits out of the SA/OSFA means (issue 13)
        s1 = models.classify_fits(s1, tuple(P), LOW_VAF_PCT)
        sa = models.subject_average(s1, tuple(P)).set_index(
            ["participant_id", "condition"])[P]
    else:
        sa = s1.groupby(["participant_id", "condition"])[P].mean()
    osfa = sa.groupby("condition").mean()

    def score(U, A, params):
        return fit.variance_accounted_for(U, A, models.gain_msd_delay_response(w, *params))

    vaf, pursuit = [], []
    for r in lines.itertuples():
        key = {"participant_id": r.participant_id, "session": r.session, "run": r.run,
               "condition": r.condition}
        cands = {"SA": sa.loc[(r.participant_id, r.condition)].to_numpy(),
                 "OSFA": osfa.loc[r.condition].to_numpy()}
        for level, prm in cands.items():
            value = score(r.U, r.A, prm)
            if r.session == identification:
                vaf.append({**key, "model": level, "vaf": value})
            else:
                pursuit.append({**key, "model": level, "reduction_pct": value})
    spread = models.relative_spread(sa.reset_index(), P)
    share = s1.groupby(["participant_id", "condition"])["bdft_ratio_pct"].mean()
    corr = []
    for cond in ("HOR", "VER"):
        x = share.xs(cond, level="condition")
        y = sa.xs(cond, level="condition")["G"].loc[x.index]
        corr.append({"analysis": "table4", "condition": cond, "x": "bdft_identification_pct",
                     "y": "G", "r": float(np.corrcoef(x, y)[0, 1])})
    return {"model_vaf": pd.DataFrame(vaf),
            "pursuit": pd.DataFrame(pursuit) if pursuit else None,
            "relative_spread": spread, "run_parameters": s1, "correlations": pd.DataFrame(corr)}


def measure(options: dict, n: int = 18, seed: int = 2020, raw: Path | None = None,
            n_jobs: int = 2) -> tuple[pd.DataFrame, dict]:
    """Simulate (unless ``raw``), analyse and return the calibration table and the tables."""
    tmp = None
    if raw is None:
        tmp = tempfile.TemporaryDirectory()
        raw = Path(tmp.name) / "raw"
        simulate.simulate_cohort({"seed": seed, "n_participants": n,
                                  "options": {"n_jobs": n_jobs, **options}},
                                 raw, Path(tmp.name) / "truth", {})
    tables = analyse(pursuit_lines(raw))
    if tmp:
        tmp.cleanup()
    targets = pd.read_csv(ROOT / "resources/paper/calibration_targets.tsv", sep="\t")
    table = calibration.calibration_table(calibration.calibration_measures(tables), targets)
    return table[table["reached"].notna()].reset_index(drop=True), tables


def line_level_realisations(truth: Path, options: dict, seeds=range(6)) -> pd.DataFrame:
    """Mean and SD of the pursuit bands over remnant realisations, at the line level.

    Keeps a simulated cohort's true dynamics (``truth/true_frf.tsv``, its arm modes and
    operators) and replaces the time-domain synthesis by its line-level equivalent:
    U_k = H_true(j w_k) A_k + R_k with R_k complex Gaussian of the remnant spectrum of
    :func:`bdft.simulate.simulate_participant` (filter x closed-loop sensitivity, the rms of
    ``options``; no latency nonlinearity, quantisation or screen edge, which add 5-30 % to the
    line residual). Each seed is another realisation of the remnant (and of the per-participant
    remnant level); the analysis is :func:`analyse`. Shows how far one cohort's bands move with
    the noise alone, for the same inputs (docs/simulator.md, Calibration).
    """
    op = simulate.resolve_options({"operator": options.get("operator", {})})["operator"]
    runs = pd.read_csv(truth / "run_parameters.tsv", sep="\t")
    frf = pd.read_csv(truth / "true_frf.tsv", sep="\t").set_index(
        ["participant_id", "session", "run", "condition"]).sort_index()
    runs = runs[(runs["task"] == "pursuit") & ~runs["training"].astype(bool)]
    runs = runs[np.array([AX.get(a, ("",))[0] == c
                          for a, c in zip(runs["axis"], runs["condition"], strict=True)])]
    stats = simulate.population_statistics().set_index(["condition", "parameter"])
    g1 = runs[runs["session"] == sorted(runs["session"].unique())[0]].groupby(
        ["participant_id", "condition"])["G"].mean()
    dist = signals.disturbance_table()
    w = dist["omega"].to_numpy()
    A = -dist["accel_amplitude"].to_numpy() / 2 * np.exp(1j * dist["phase"].to_numpy())
    n, fs = 8192, 100.0
    wk = 2 * np.pi * np.arange(1, n // 2 + 1) * fs / n
    targets = pd.read_csv(ROOT / "resources/paper/calibration_targets.tsv", sep="\t")
    out = []
    for seed in seeds:
        rng = np.random.default_rng([int(seed), 99])
        level, rows = {}, []
        for r in runs.itertuples():
            if r.participant_id not in level:
                o = {**op, "crossover_rad_s": r.crossover_rad_s,
                     "visual_delay_s": r.visual_delay_s}
                shape = np.abs(simulate.operator_loop(np.r_[w, wk], o, 0.073)["sensitivity"]
                               / (1j * np.r_[w, wk] / op["remnant_break_rad_s"] + 1))
                unit = shape[:w.size] ** 2 / (2 * np.sum(shape[w.size:] ** 2))
                level[r.participant_id] = (unit, float(simulate._lognormal(
                    rng, op["remnant_rms_mm"], op["remnant_rms_cv"])))
            unit, rms = level[r.participant_id]
            axis = "y" if r.condition == "HOR" else "z"
            rms = rms * simulate.remnant_axis_level(op, axis, g1[(r.participant_id, r.condition)],
                                                    stats.at[(r.condition, "G"), "mean"])
            f = frf.loc[(r.participant_id, r.session, r.run, r.condition)].sort_values("k")
            H = f["H_re"].to_numpy() + 1j * f["H_im"].to_numpy()
            R = rms * np.sqrt(unit / 2) * (rng.standard_normal(w.size)
                                           + 1j * rng.standard_normal(w.size))
            rows.append({"participant_id": r.participant_id, "session": r.session, "run": r.run,
                         "condition": r.condition, "U": H * A + R, "A": A,
                         "bdft_ratio_pct": np.nan})
        tables = analyse(pd.DataFrame(rows))
        tables.pop("correlations")
        tab = calibration.calibration_table(calibration.calibration_measures(tables), targets)
        tab = tab[tab["reached"].notna() & (tab["measure"] != "table5_2_share")]
        out.append(tab.set_index(["measure", "condition", "model"])["reached"].astype(float))
    df = pd.concat(out, axis=1)
    return pd.DataFrame({"mean": df.mean(axis=1), "sd": df.std(axis=1, ddof=1)}).reset_index()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=18)
    ap.add_argument("--seed", type=int, default=2020)
    ap.add_argument("--raw", help="analyse this raw directory instead of simulating")
    ap.add_argument("--options", default="{}", help="JSON overrides of simulate.DEFAULTS")
    ap.add_argument("--participants", action="store_true",
                    help="also print the per-participant Fig. 14 means")
    ap.add_argument("--line-level", metavar="TRUTH_DIR",
                    help="instead: mean and SD over remnant realisations at the line level, "
                         "keeping this truth/ directory's true dynamics")
    ap.add_argument("--realisations", type=int, default=6)
    args = ap.parse_args(argv)
    t0 = time.time()
    if args.line_level:
        res = line_level_realisations(Path(args.line_level), json.loads(args.options),
                                      range(args.realisations))
        with pd.option_context("display.width", 200, "display.max_rows", 200):
            print(res.round(2).to_string(index=False))
        print(f"{time.time() - t0:.1f} s")
        return
    table, tables = measure(json.loads(args.options), args.n, args.seed,
                            Path(args.raw) if args.raw else None)
    with pd.option_context("display.width", 200, "display.max_rows", 200):
        print(table.drop(columns=["source"]).to_string())
        if args.participants and tables["pursuit"] is not None:
            print(calibration.participant_reduction_means(tables["pursuit"]).round(1)
                  .to_string())
    print(f"{time.time() - t0:.1f} s")


if __name__ == "__main__":
    main()
