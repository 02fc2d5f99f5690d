"""Calibration check of the simulator (issue 3, items 6-7), with plain numpy/scipy.

Simulates a cohort (or reads one), analyses it the way the pipeline does (DFT of the 8192-sample
window, FRF at the ten disturbance lines, fit of Eq. 4 with the relative cost of Eq. 5) and
prints the calibration measures: BDFT share sigma^2_u_fd / sigma^2_u, run/SA/OSFA VAF, pursuit
cancellation (Eq. 6) with SA and OSFA, step-task endpoint SD (nomotion/off/SA/OSFA) and the OSFA
gain sweep. Nothing measured here is ever written into the data.

    .venv/bin/python workflow/scripts/calibrate_simulator.py [--n 18] [--seed 2020] [--raw DIR]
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
from scipy.optimize import least_squares

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bdft import models, signals, simulate  # noqa: E402

AX = {"HOR": ("y", "touch_y", "accel_y"), "VER": ("z", "touch_z", "accel_z")}


def fit_eq4(H_hat, w):
    """Eq. 4 fitted to an FRF with the relative cost of Eq. 5 (least squares version)."""
    lo, hi = [0, 0, 0, 0], [35, 15, 2, 2]

    def res(p):
        r = (H_hat - models.gain_msd_delay_response(w, *p)) / np.abs(H_hat)
        return np.concatenate([r.real, r.imag])

    best = None
    for x0 in ([20, 6, 0.6, 0.1], [30, 7, 0.9, 0.08], [15, 8, 0.5, 0.12]):
        sol = least_squares(res, x0, bounds=(lo, hi))
        if best is None or sol.cost < best.cost:
            best = sol
    return best.x


def vaf(U, A, H):
    return 100 * (1 - np.sum(np.abs(U - H * A) ** 2) / np.sum(np.abs(U) ** 2))


def analyse(raw: Path, dwell=3.0, endpoint_window=1.5):
    bins = signals.disturbance_bins()
    w = signals.disturbance_table()["omega"].to_numpy()
    rows = []
    steps = []
    for js in sorted(raw.glob("sub-*/ses-*/beh/*_beh.json")):
        side = json.loads(js.read_text())
        if side["Training"]:
            continue
        name = js.name
        pid, ses = name.split("_")[0], name.split("_")[1]
        run = int(name.split("run-")[1][:2])
        df = pd.read_csv(str(js).replace(".json", ".tsv.gz"), sep="\t")
        axis = side["MotionAxis"]
        if side["TaskName"] == "pursuit":
            if axis not in ("y", "z"):
                continue
            cond = "HOR" if axis == "y" else "VER"
            _, inp, acc = AX[cond]
            win = df.iloc[808:808 + 8192]
            u = win[inp].to_numpy()
            a = win[acc].to_numpy()
            Uf, Af = np.fft.rfft(u), np.fft.rfft(a)
            P = 2 * np.abs(Uf) ** 2 / 8192**2
            P[0] = 0
            rows.append({"participant_id": pid, "session": ses, "run": run, "condition": cond,
                         "U": Uf[bins], "A": Af[bins], "share": 100 * P[bins].sum() / u.var()})
        else:
            t = df["time"].to_numpy()
            k = (t // dwell).astype(int)
            in_end = ((t % dwell) >= dwell - endpoint_window - 1e-9) & (t >= 9.0)
            steps.append({"participant_id": pid, "session": ses, "run": run, "axis": axis,
                          "t": t, "k": k, "mask": in_end, "df": df})
    return pd.DataFrame(rows), steps, w


def endpoint_sd(u, target, k, mask):
    """Mean over the four endpoints of the SD of the pooled endpoint-window samples."""
    out = []
    for e in np.unique(target[mask], axis=0):
        m = mask & np.all(target == e, axis=1)
        if m.sum() > 10:
            out.append(u[m].std(ddof=1))
    return float(np.mean(out))


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=18)
    ap.add_argument("--seed", type=int, default=2020)
    ap.add_argument("--raw")
    ap.add_argument("--options", default="{}", help="JSON overrides of simulate.DEFAULTS")
    args = ap.parse_args(argv)
    tmp = None
    if args.raw:
        raw = Path(args.raw)
    else:
        tmp = tempfile.TemporaryDirectory()
        raw = Path(tmp.name) / "raw"
        t0 = time.time()
        simulate.simulate_cohort({"seed": args.seed, "n_participants": args.n,
                                  "options": {"n_jobs": 2, **json.loads(args.options)}},
                                 raw, Path(tmp.name) / "truth", {})
        print(f"simulated {args.n} participants in {time.time() - t0:.1f} s")
    runs, steps, w = analyse(raw)
    fits = []
    for r in runs.itertuples():
        H_hat = r.U / r.A
        p = fit_eq4(H_hat, w)
        fits.append(p)
    runs[["G", "omega", "zeta", "tau"]] = np.array(fits)
    runs["vaf_run"] = [vaf(r.U, r.A, models.gain_msd_delay_response(w, r.G, r.omega, r.zeta,
                                                                       r.tau))
                       for r in runs.itertuples()]
    s1 = runs[runs.session == "ses-1"]
    sa = s1.groupby(["participant_id", "condition"])[["G", "omega", "zeta", "tau"]].mean()
    osfa = sa.groupby("condition").mean()
    print("OSFA:\n", osfa.round(3))
    for lvl, getp in (("SA", lambda r: sa.loc[(r.participant_id, r.condition)]),
                      ("OSFA", lambda r: osfa.loc[r.condition])):
        runs[f"vaf_{lvl}"] = [vaf(r.U, r.A, models.gain_msd_delay_response(w, *getp(r)))
                              for r in runs.itertuples()]
        runs[f"red_{lvl}"] = runs[f"vaf_{lvl}"]  # Eq. 6 on the lines equals the VAF measure
    s1 = runs[runs.session == "ses-1"]
    s2 = runs[runs.session == "ses-2"]
    print("\nsession 1 (identification):")
    print(s1.groupby("condition")[["share", "vaf_run", "vaf_SA", "vaf_OSFA"]].median().round(2))
    print("\nsession 1 BDFT share mean per condition:", s1.groupby("condition")["share"].mean()
          .round(3).to_dict())
    if len(s2):
        print("\nsession 2 (evaluation) pursuit cancellation (Eq. 6) medians:")
        print(s2.groupby("condition")[["share", "red_SA", "red_OSFA"]].median().round(2))
        sh = runs.groupby(["participant_id", "condition", "session"])["share"].mean().unstack()
        less = (sh["ses-2"] < sh["ses-1"]).groupby("condition").mean()
        print("fraction of participants with less BDFT on day 2:", less.round(2).to_dict())
        print("share day1 -> day2 (sub-18):", sh.loc["sub-18"].round(2).to_dict()
              if "sub-18" in sh.index.get_level_values(0) else "")
    # step task
    out = []
    for s in steps:
        df = s["df"]
        target = df[["target_y", "target_z"]].to_numpy()
        for cond, (ax, inp, acc) in AX.items():
            if s["axis"] not in (ax, None):
                continue
            u = df[inp].to_numpy()
            a = df[acc].to_numpy()
            res = {"participant_id": s["participant_id"], "condition": cond}
            if s["axis"] is None:
                res["nomotion"] = endpoint_sd(u, target, s["k"], s["mask"])
                out.append(res)
                continue
            res["off"] = endpoint_sd(u, target, s["k"], s["mask"])
            A = np.fft.rfft(a[808:808 + 8192])
            bins = signals.disturbance_bins()
            ph = 2 * A[bins] / 8192 * np.exp(-1j * w * 8.08) * 1j  # Im-convention phasor at t=0
            tt = df["time"].to_numpy()

            def model_out(params, ph=ph, tt=tt):
                return simulate.synthesise(tt, w, models.gain_msd_delay_response(w, *params) * ph)

            res["SA"] = endpoint_sd(u - model_out(sa.loc[(s["participant_id"], cond)]),
                                    target, s["k"], s["mask"])
            po = osfa.loc[cond].to_numpy()
            res["OSFA"] = endpoint_sd(u - model_out(po), target, s["k"], s["mask"])
            for g in np.linspace(0, 1.25 * po[0], 26):
                res[f"G{g:.2f}"] = endpoint_sd(u - model_out([g, *po[1:]]), target, s["k"],
                                               s["mask"])
            out.append(res)
    if out:
        st = pd.DataFrame(out).groupby(["participant_id", "condition"]).mean()
        print("\nstep endpoint SD [mm], median over participants:")
        print(st[["nomotion", "off", "SA", "OSFA"]].groupby("condition").median().round(2))
        sweep = st[[c for c in st.columns if c.startswith("G")]].groupby("condition").mean()
        for cond, row in sweep.iterrows():
            gs = np.array([float(c[1:]) for c in row.index])
            i = int(np.nanargmin(row.to_numpy()))
            off = st.loc[(slice(None), cond), "off"].mean()
            print(f"gain sweep {cond}: optimum G = {gs[i]:.1f} mm/(m/s^2), SD {row.iloc[i]:.2f} "
                  f"vs off {off:.2f} ({100 * (1 - row.iloc[i] / off):.1f} % less)")
    if tmp:
        tmp.cleanup()


if __name__ == "__main__":
    main()
