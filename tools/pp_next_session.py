"""Does PP predict the next session better than SA? Measured on seeded cohorts (issue 25; not a
rule).

The acceptance asked for: on the default cohort and on at least five of six seeds, PP beats SA on
the mean and on the 10th percentile over participants of the day-2 reduction (Eq. 6, each
participant's mean over their evaluation-session pursuit runs), in both conditions. This program
measures it for the PP the workflow builds (``cancellation/pursuit.tsv``, model PP: PP_lopo with
the session-change factor of ``model.pp_change_factors`` chosen by cross-validation on the
identification session) and for the alternatives considered, every one rebuilt from the cohort's
own identification fits and scored on its evaluation-session line spectra:

- (a check, not a row: SA and PP rebuilt here from the fits and ``pp_components.tsv`` must
  give the workflow's numbers to 1e-6 pp, else the program stops);
- ``pp_f_other_sessions``: s_c^2 = f s_b^2 with f chosen, for participant i, by the mean day-2
  reduction of the *other* participants (their PP_lopo from day 1, scored on their day 2): a
  lab's previous two-session cohort, never participant i's own day 2;
- ``common_lambda_log`` / ``frf_blend``: one weight lambda for all parameters on the log scale,
  or a blend of the SA and OSFA_lopo frequency responses, lambda chosen in the same way;
- ``oracle_*``: bounds only, tuned on the participant's own evaluation data (every combination
  of per-parameter factors f in {0, 0.25, 0.5, 1, 2, 4}: the best 10th percentile, and how many
  combinations beat SA on both measures). If no combination does, no weight of this family can.

    python tools/pp_next_session.py --seeds 1 2 3 4 5 6 --workdir /tmp/seeds \\
        --cohort default=results/khoshnewiszadeh2020 --out docs/pp_next_session.tsv

A seed's cohort is the default study simulated with that seed, analysed by the workflow up to
``cancellation/pursuit.tsv`` in ``<workdir>/seed<seed>`` (skipped when up to date).
"""

from __future__ import annotations

import argparse
import glob
import itertools
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "workflow"))

from bdft import budget, cancel, models, power, signals  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from coverage_over_seeds import COHORT, run_default_study  # noqa: E402

#: f of s_c^2 = f s_b^2 (the default grid of model.pp_change_factors) and the common lambdas.
FACTORS = np.round(np.arange(0.0, 3.01, 0.1), 2)
LAMBDAS = np.round(np.arange(0.3, 1.001, 0.05), 2)
#: Per-parameter factors of the oracle bound (every combination).
ORACLE_FACTORS = (0.0, 0.25, 0.5, 1.0, 2.0, 4.0)
COLUMNS = ["cohort", "condition", "method", "tuned_on_own_evaluation", "n_participants",
           "mean_pct", "q10_pct", "sa_mean_pct", "sa_q10_pct", "beats_sa_mean", "beats_sa_q10",
           "choice"]


def settings() -> dict:
    """The default study's config with the schema's defaults filled in."""
    from snakemake.utils import validate

    config = yaml.safe_load((REPO / "config.yaml").read_text())
    validate(config, str(REPO / "workflow/schemas/config.schema.json"))
    return config


def run_seed(workdir: Path, seed: int, cores: int) -> Path:
    """The default study simulated with ``seed``, analysed up to the pursuit cancellation;
    returns its results directory."""
    work = run_default_study(workdir, seed, cores,
                             [f"results/{COHORT}/cancellation/pursuit.tsv"])
    return work / "results" / COHORT


def _read(paths) -> pd.DataFrame:
    return pd.concat([pd.read_csv(p, sep="\t", dtype={"participant_id": str, "session": str})
                      for p in paths], ignore_index=True)


def cohort_arrays(results: Path, config: dict) -> dict[str, dict]:
    """Per condition, what PP is built from and scored on: the participants' SA over PP's runs
    (``in_average`` and :func:`bdft.models.pp_usable_runs`), their run counts, the pooled
    between and within variances of ``pp_components.tsv``, and the evaluation-session line
    spectra U, A (participants x runs x lines, NaN-padded) at the disturbance lines."""
    structure = config["model"]["structure"]
    names = list(models.STRUCTURES[structure])
    bounds = config["model"]["structures"][structure]
    fits = _read(sorted(glob.glob(str(results / "identification/batches/*_fits.tsv"))))
    chosen = _read([results / "identification/run_parameters.tsv"])
    keys = ["participant_id", "session", "run", "condition"]
    fits = fits.merge(chosen[[*keys, "in_average"]], on=keys)
    fits = fits[fits["in_average"].astype(str).str.lower() == "true"].reset_index(drop=True)
    fits = fits[models.pp_usable_runs(fits, structure, bounds["lower"], bounds["upper"],
                                      config["fit"]["bound_tolerance"])]
    components = pd.read_csv(results / "identification/pp_components.tsv", sep="\t")
    features = cancel.read_cohort_features(
        sorted(glob.glob(str(results / "qc/participants/*_evaluation.npz"))))
    conditions = config["conditions"]
    line_n = signals.condition_bins(signals.forcing_records(), conditions, "disturbance")
    lines = pd.concat([power._lines_from_features(features[p], conditions, line_n,
                                                  config["signals"]["measurement_time_s"])
                       for p in features], ignore_index=True)
    out = {}
    for cond in conditions:
        f = fits[fits["condition"] == cond]
        sa = f.groupby("participant_id")[names].mean()
        c = components[components["condition"] == cond].set_index("parameter").loc[names]
        spectra: dict[str, list] = {}
        omega = None
        for (pid, _, _), g in lines[lines["condition"] == cond].groupby(
                ["participant_id", "session", "run"], sort=True):
            g = g.sort_values("omega")
            omega = g["omega"].to_numpy(float)
            spectra.setdefault(pid, []).append(
                (g["U_re"].to_numpy() + 1j * g["U_im"].to_numpy(),
                 g["A_re"].to_numpy() + 1j * g["A_im"].to_numpy()))
        ids = [p for p in sa.index if p in spectra]
        E = max(len(spectra[p]) for p in ids)
        U = np.full((len(ids), E, omega.size), np.nan, complex)
        A = np.full_like(U, np.nan)
        for i, pid in enumerate(ids):
            for j, (u, a) in enumerate(spectra[pid]):
                U[i, j], A[i, j] = u, a
        out[cond] = {"ids": ids, "sa": sa.loc[ids].to_numpy(float),
                     "counts": f.groupby("participant_id").size().loc[ids].to_numpy(float),
                     "between": c["between_var"].to_numpy(float),
                     "within": c["within_var"].to_numpy(float),
                     "change": c["change_var"].fillna(0.0).to_numpy(float), "U": U, "A": A,
                     "omega": omega, "structure": structure}
    return out


def day2_scores(arrays: dict, theta: np.ndarray) -> np.ndarray:
    """Each participant's mean day-2 reduction (Eq. 6) [%] with the models ``theta``
    (..., N, P); shape (..., N)."""
    shape = theta.shape[:-1]
    H = models.batch_response(arrays["structure"], theta.reshape(-1, theta.shape[-1]),
                              arrays["omega"], jac=False)[0]
    H = H.reshape(*shape, 1, arrays["omega"].size)
    return np.nanmean(budget.eq6(arrays["U"], arrays["A"], H), axis=-1)


def frf_scores(arrays: dict, H: np.ndarray) -> np.ndarray:
    """As :func:`day2_scores` for frequency responses ``H`` (..., N, lines)."""
    return np.nanmean(budget.eq6(arrays["U"], arrays["A"], H[..., None, :]), axis=-1)


def pp_lopo(arrays: dict, factors: np.ndarray) -> np.ndarray:
    """PP_lopo models for each row of per-parameter factors ``factors`` (F, P):
    s_c^2 = f s_b^2 in the weights of :func:`bdft.models.pp_weights`; shape (F, N, P)."""
    sb, sw = arrays["between"], arrays["within"]
    lam = models.pp_weights(arrays["counts"][None, :, None], sb[None, None], sw[None, None],
                            factors[:, None, :] * sb[None, None])
    return models.pp_estimate(np.broadcast_to(arrays["sa"], lam.shape), lam, leave_one_out=True)


def others_choice(scores: np.ndarray) -> np.ndarray:
    """Per participant i, the index of the candidate (rows of ``scores`` (C, N)) with the
    highest mean score over the *other* participants (the smallest index on a tie)."""
    n = scores.shape[1]
    others = (scores.sum(axis=1, keepdims=True) - scores) / (n - 1)
    return np.argmax(others, axis=0)


def _log(theta):
    z = np.array(theta, float)
    z[..., :3] = np.log(z[..., :3])
    return z


def _exp(z):
    theta = np.array(z, float)
    theta[..., :3] = np.exp(theta[..., :3])
    return theta


def variants(arrays: dict) -> dict[str, tuple[np.ndarray, bool, str]]:
    """name -> (per-participant day-2 reductions, tuned on the participant's own evaluation
    data, the choice made) for SA and every alternative of the module docstring."""
    P = arrays["sa"].shape[1]
    N = arrays["sa"].shape[0]
    sa = day2_scores(arrays, arrays["sa"])
    out = {"SA_rebuilt": (sa, False, "")}
    change = arrays["change"] / np.where(arrays["between"] > 0, arrays["between"], 1.0)
    out["PP_rebuilt"] = (day2_scores(arrays, pp_lopo(arrays, change[None])[0]), False, "")
    grid = np.repeat(FACTORS[:, None], P, axis=1)
    S = day2_scores(arrays, pp_lopo(arrays, grid))
    k = others_choice(S)
    out["pp_f_other_sessions"] = (S[k, np.arange(N)], False,
                                  f"f {FACTORS[k].min():g}-{FACTORS[k].max():g}")
    osfa = models.leave_one_out_mean(arrays["sa"])
    lam = LAMBDAS[:, None, None]
    blend = _exp(lam * _log(arrays["sa"])[None] + (1 - lam) * _log(osfa)[None])
    S = day2_scores(arrays, blend)
    k = others_choice(S)
    out["common_lambda_log"] = (S[k, np.arange(N)], False,
                                f"lambda {LAMBDAS[k].min():g}-{LAMBDAS[k].max():g}")
    structure, omega = arrays["structure"], arrays["omega"]
    H_sa = models.batch_response(structure, arrays["sa"], omega, jac=False)[0]
    H_osfa = models.batch_response(structure, osfa, omega, jac=False)[0]
    S = frf_scores(arrays, lam * H_sa[None] + (1 - lam) * H_osfa[None])
    k = others_choice(S)
    out["frf_blend"] = (S[k, np.arange(N)], False,
                        f"lambda {LAMBDAS[k].min():g}-{LAMBDAS[k].max():g}")
    combos = np.array(list(itertools.product(ORACLE_FACTORS, repeat=P)))
    S = day2_scores(arrays, pp_lopo(arrays, combos))
    q10 = np.percentile(S, 10, axis=1)
    both = (q10 > np.percentile(sa, 10)) & (S.mean(axis=1) > sa.mean())
    best = int(np.argmax(q10))
    out["oracle_best_q10"] = (S[best], True,
                              f"f {combos[best].tolist()}; {int(both.sum())} of {len(combos)} "
                              "combinations beat SA on mean and q10")
    return out


def cohort_rows(label: str, results: Path, config: dict) -> list[dict]:
    """The rows of one cohort: SA and PP as the workflow made them (cancellation/pursuit.tsv)
    and every variant, per condition."""
    pursuit = pd.read_csv(results / "cancellation/pursuit.tsv", sep="\t")
    means = pursuit.groupby(["condition", "model", "participant_id"])["reduction_pct"].mean()
    rows = []
    for cond, arrays in cohort_arrays(results, config).items():
        sa = means[cond]["SA"].loc[arrays["ids"]].to_numpy(float)
        sa_m, sa_q = float(np.mean(sa)), float(np.percentile(sa, 10))
        table = {"SA": (sa, False, "workflow"),
                 "PP": (means[cond]["PP"].loc[arrays["ids"]].to_numpy(float), False,
                        "workflow")}
        rebuilt = variants(arrays)
        for level in ("SA", "PP"):
            gap = np.max(np.abs(rebuilt.pop(f"{level}_rebuilt")[0] - table[level][0]))
            if not gap < 1e-6:
                raise RuntimeError(f"{label} {cond}: {level} rebuilt from the fits differs from "
                                   f"cancellation/pursuit.tsv by {gap:.3g} pp")
        table.update(rebuilt)
        for method, (v, own, choice) in table.items():
            m, q = float(np.mean(v)), float(np.percentile(v, 10))
            rows.append({"cohort": label, "condition": cond, "method": method,
                         "tuned_on_own_evaluation": own, "n_participants": int(v.size),
                         "mean_pct": m, "q10_pct": q, "sa_mean_pct": sa_m, "sa_q10_pct": sa_q,
                         "beats_sa_mean": m > sa_m + 1e-9, "beats_sa_q10": q > sa_q + 1e-9,
                         "choice": choice})
    return rows


def summary(table: pd.DataFrame) -> pd.DataFrame:
    """Per method: in how many cohorts it beats SA on both measures in every condition."""
    ok = table.assign(both=table["beats_sa_mean"] & table["beats_sa_q10"])
    per = ok.groupby(["method", "cohort"], sort=False)["both"].all()
    return per.groupby(level=0, sort=False).agg(["sum", "size"]).rename(
        columns={"sum": "cohorts_passing", "size": "cohorts"}).reset_index()


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="*", default=[1, 2, 3, 4, 5, 6])
    ap.add_argument("--workdir", type=Path, required=True)
    ap.add_argument("--cohort", action="append", default=[],
                    help="LABEL=RESULTS_DIR of an analysed cohort (e.g. the default one)")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--cores", type=int, default=2)
    args = ap.parse_args(argv)
    config = settings()
    cohorts = [tuple(c.split("=", 1)) for c in args.cohort]
    cohorts += [(f"seed {s}", run_seed(args.workdir, s, args.cores)) for s in args.seeds]
    rows = []
    for label, results in cohorts:
        rows += cohort_rows(label, Path(results), config)
    table = pd.DataFrame(rows, columns=COLUMNS)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.out, sep="\t", index=False, float_format="%.4f")
    pd.set_option("display.width", 200)
    print(table.drop(columns=["sa_mean_pct", "sa_q10_pct"]).to_string(index=False))
    print(summary(table).to_string(index=False))


if __name__ == "__main__":
    main()
