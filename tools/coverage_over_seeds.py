"""Calibration of the standard errors over several simulated cohorts (issue 13; not a rule).

One cohort's coverage is a share of about 140 runs: its binomial uncertainty is +-3.6 points,
so a calibrated estimator lands outside a 92-97 % band by chance in about a quarter of the
cohorts, per parameter. Whether the SEs are calibrated is therefore judged here on the runs of
several cohorts pooled: the default study simulated with each seed, analysed by the workflow
(the recovery check and the cost comparison only), and the recovery tables pooled.

    python tools/coverage_over_seeds.py --seeds 2020 2021 2022 2023 2024 2025 \\
        --workdir /tmp/seeds --out docs/coverage_over_seeds.tsv

Writes one row per seed (and ``pooled``) and parameter: runs with an SE, coverage against the
pseudo-true value with its Wilson 95 % interval, coverage of the truth, mean and SD of z,
median |z|, and the gross failures that entered an average (validation.gross_error, gross_z).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pandas as pd
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "workflow"))

from bdft import validation  # noqa: E402

COHORT = "khoshnewiszadeh2020"


def run_default_study(workdir: Path, seed: int, cores: int, targets: list[str]) -> Path:
    """The default study simulated with ``seed`` in ``workdir/seed<seed>``, analysed by the
    workflow up to ``targets`` (paths relative to that directory); returns the directory."""
    config = yaml.safe_load((REPO / "config.yaml").read_text())
    config["cohorts"][COHORT]["simulate"]["seed"] = seed
    work = workdir / f"seed{seed}"
    work.mkdir(parents=True, exist_ok=True)
    path = work / "config.yaml"
    path.write_text(yaml.safe_dump(config, sort_keys=False))
    subprocess.run([str(Path(sys.executable).parent / "snakemake"), "--snakefile",
                    str(REPO / "Snakefile"), "--directory", str(work), "--cores", str(cores),
                    *targets, "--configfile", str(path), "--quiet", "rules"], check=True)
    return work


def run_seed(workdir: Path, seed: int, cores: int) -> Path:
    """The default study simulated with ``seed`` and checked; returns its recovery.tsv."""
    base = f"results/{COHORT}/validation"
    work = run_default_study(workdir, seed, cores,
                             [f"{base}/recovery.tsv", f"{base}/cost_comparison.tsv"])
    return work / base / "recovery.tsv"


#: The columns of validation.recovery_summary this script pools over seeds.
COLUMNS = ["parameter", "n_with_se", "coverage", "coverage_ci_low", "coverage_ci_high",
           "coverage_of_truth", "mean_z", "sd_z", "median_abs_z", "n_gross_in_average"]


def validation_settings() -> dict:
    """The default study's validation settings, with the schema's defaults filled in."""
    from snakemake.utils import validate

    config = yaml.safe_load((REPO / "config.yaml").read_text())
    validate(config, str(REPO / "workflow/schemas/config.schema.json"))
    return config["validation"]


def coverage_rows(label: str, recovery: pd.DataFrame, settings: dict) -> list[dict]:
    """Per parameter: the calibration statistics of one recovery table (runs in an average),
    as the recovery check computes them (validation.recovery_summary with ``settings``, the
    config's validation section)."""
    summary = validation.recovery_summary(
        recovery, settings["recovery_p95_limits"], settings["gross_error"],
        tuple(settings["coverage_band"]), gross_z=settings["gross_z"],
        confidence=settings["confidence"])
    summary = summary[summary["parameter"].isin(validation.PARAMETERS)]
    return [{"cohort": label, **row} for row in summary[COLUMNS].to_dict("records")]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[2020, 2021, 2022, 2023, 2024])
    ap.add_argument("--workdir", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--cores", type=int, default=2)
    args = ap.parse_args(argv)
    settings = validation_settings()
    tables, rows = [], []
    for seed in args.seeds:
        recovery = pd.read_csv(run_seed(args.workdir, seed, args.cores), sep="\t",
                               dtype={"participant_id": str, "session": str})
        rows += coverage_rows(str(seed), recovery, settings)
        tables.append(recovery)
    rows += coverage_rows("pooled", pd.concat(tables, ignore_index=True), settings)
    table = pd.DataFrame(rows)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.out, sep="\t", index=False, float_format="%.4g")
    print(table.to_string(index=False))


if __name__ == "__main__":
    main()
