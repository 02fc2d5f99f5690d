"""Noise-free Fig. 11 / Fig. 14 VAF: what the simulator's truth alone gives, before any noise.

For every run the noise-free input at the disturbance lines is U_k = H_true(j w_k) A_k (no
remnant, no latency nonlinearity, no quantisation); a noise-free estimate of the run is its
truth (the Eq. 5 projection of H_true, which a noise-free fit recovers exactly, docs/simulator.md).
So the noise-free SA model of a participant is the mean of its session-1 truths, the OSFA model
the mean of the SAs, and the per-run VAF (:func:`bdft.models.variance_accounted_for`, the
pipeline's) of these models is the part of Fig. 11 (session 1) and Fig. 14 (session 2, Eq. 6 in
the frequency domain = the same expression) that is set by the truth itself.

Two truths:

* ``appendix_b``: H_true = Eq. 4 with the Appendix B run (no model mismatch); needs nothing.
* ``simulated``: H_true = the simulator's true dynamics (Eq. 4 part x arm mode) of
  ``truth/true_frf.tsv``, models from ``truth/run_parameters.tsv`` (``--truth DIR``).

A residual r common to all models (remnant, mismatch) with a share rho = sum|r|^2 / sum|U|^2
turns a VAF of 100 (1 - m) into 100 (1 - (m + rho) / (1 + rho)): it lowers the median and
compresses the IQR of m by 1 / (1 + rho). The script prints the rho that an IQR band needs.

    .venv/bin/python tools/noise_free_vaf.py [--truth results/<cohort>/truth]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "workflow"))

from bdft import fit, models, signals, simulate  # noqa: E402

P = list(simulate.PARAMS)


def _summary(rows: list[dict]) -> pd.DataFrame:
    df = pd.DataFrame(rows)
    out = []
    for (truth, ses, cond, model), g in df.groupby(["truth", "session", "condition", "model"]):
        v = g["vaf"].to_numpy()
        q25, q50, q75 = np.percentile(v, [25, 50, 75])
        out.append({"truth": truth, "session": ses, "condition": cond, "model": model,
                    "n_runs": v.size, "median": q50, "iqr": q75 - q25, "min": v.min()})
    return pd.DataFrame(out)


def appendix_b_rows() -> list[dict]:
    """Noise-free VAF of every session-1 run with H_true = Eq. 4(Appendix B run)."""
    dist = signals.disturbance_table()
    w, A = dist["omega"].to_numpy(), dist["accel_amplitude"].to_numpy()
    ab = simulate.appendix_b()
    rows = []
    for cond, grp in ab.groupby("condition"):
        sa = grp.groupby("subject")[P].mean()
        osfa = sa.mean()
        for r in grp.itertuples():
            U = models.gain_msd_delay_response(w, *(getattr(r, p) for p in P)) * A
            for level, prm in (("SA", sa.loc[r.subject]), ("OSFA", osfa)):
                rows.append({"truth": "appendix_b", "session": "ses-1", "condition": cond,
                             "model": level, "vaf": fit.variance_accounted_for(
                                 U, A, models.gain_msd_delay_response(w, *prm))})
    return rows


def simulated_rows(truth: Path) -> list[dict]:
    """Noise-free VAF of every pursuit measurement run of a simulated cohort's truth."""
    dist = signals.disturbance_table()
    A = dist["accel_amplitude"].to_numpy()
    runs = pd.read_csv(truth / "run_parameters.tsv", sep="\t")
    frf = pd.read_csv(truth / "true_frf.tsv", sep="\t")
    main = {("y", "HOR"), ("z", "VER")}
    runs = runs[(runs["task"] == "pursuit") & ~runs["training"].astype(bool)
                & np.array([(a, c) in main for a, c in zip(runs["axis"], runs["condition"],
                                                           strict=True)])]
    ses1 = sorted(runs["session"].unique())[0]
    sa = runs[runs["session"] == ses1].groupby(["participant_id", "condition"])[P].mean()
    osfa = sa.groupby("condition").mean()
    frf = frf.set_index(["participant_id", "session", "run", "condition"]).sort_index()
    rows = []
    for r in runs.itertuples():
        f = frf.loc[(r.participant_id, r.session, r.run, r.condition)].sort_values("k")
        w = f["omega"].to_numpy()
        U = (f["H_re"].to_numpy() + 1j * f["H_im"].to_numpy()) * A
        for level, prm in (("SA", sa.loc[(r.participant_id, r.condition)]),
                           ("OSFA", osfa.loc[r.condition])):
            rows.append({"truth": "simulated", "session": r.session, "condition": r.condition,
                         "model": level, "vaf": fit.variance_accounted_for(
                             U, A, models.gain_msd_delay_response(w, *prm[P]))})
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--truth", help="truth/ directory of a simulated cohort")
    ap.add_argument("--iqr-high", type=float, default=8.0, help="upper end of the IQR band [%%]")
    args = ap.parse_args(argv)
    rows = appendix_b_rows()
    if args.truth:
        rows += simulated_rows(Path(args.truth))
    table = _summary(rows)
    table["rho_for_iqr_band"] = np.where(table["model"] == "OSFA",
                                         np.maximum(table["iqr"] / args.iqr_high - 1, 0), np.nan)
    # the SA median that this rho leaves (best case: no estimation error in the SA model)
    keys = ["truth", "session", "condition"]
    sa = table[table["model"] == "SA"].set_index(keys)["median"]
    osfa = table[table["model"] == "OSFA"].set_index(keys)
    rho = osfa["rho_for_iqr_band"]
    implied = 100.0 * (1.0 - ((1.0 - sa.loc[rho.index] / 100.0) + rho) / (1.0 + rho))
    table = table.merge(implied.rename("sa_median_at_that_rho").reset_index().assign(
        model="OSFA"), on=[*keys, "model"], how="left")
    with pd.option_context("display.width", 200):
        print(table.round(3).to_string(index=False))


if __name__ == "__main__":
    main()
