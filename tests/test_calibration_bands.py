"""Slow: the default cohort's results (``make all`` / ``snakemake --cores 2``) land in the
calibration bands of issue 14 (resources/paper/calibration_targets.tsv).

Reads ``results/khoshnewiszadeh2020/`` of the working tree; skipped when that run is missing or
older than the simulator (run ``snakemake --cores 2`` first). The bands are the issue's, taken
from the thesis; the measures are computed here from the analysis tables with
:mod:`bdft.calibration` (the same code as the rule calibration_check), so the test also holds
when the rule is not part of the run.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
from bdft import calibration

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results" / "khoshnewiszadeh2020"
TABLES = {
    "model_vaf": "identification/model_vaf.tsv",
    "relative_spread": "identification/relative_spread.tsv",
    "run_parameters": "identification/run_parameters.tsv",
    "pursuit": "cancellation/pursuit.tsv",
    "step_endpoints": "cancellation/step_endpoints.tsv",
    "gain_optimum": "cancellation/gain_optimum.tsv",
    "correlations": "stats/correlations.tsv",
    "hypotheses": "stats/hypotheses.tsv",
}

# Bands the default cohort does not reach with the calibrated defaults (docs/simulator.md,
# "Calibration"): listed, with the reason, so that the test fails if one of them starts to pass
# unnoticed or another one stops passing.
KNOWN_OUTSIDE: dict[tuple[str, str, str], str] = {
    ("fig11_vaf_iqr", "HOR", "OSFA"): "8.3 %: noise-free truth gives 8.4 %, expected 8.1 +- 0.8 %",
    ("fig11_vaf_iqr", "VER", "OSFA"): "10.4 %: unreachable with Appendix B (noise-free 9.1-9.5 %)",
    ("verdict", "H2", "both"): "accepted (HOR p = 0.041) under issue 13's rules, not tuned",
}


@pytest.fixture(scope="module")
def table():
    paths = {k: RESULTS / v for k, v in TABLES.items()}
    missing = [str(p) for p in paths.values() if not p.exists()]
    if missing:
        pytest.skip(f"run `snakemake --cores 2` first; missing {missing[0]}")
    sim = ROOT / "workflow" / "bdft" / "simulate.py"
    if paths["model_vaf"].stat().st_mtime < sim.stat().st_mtime:
        pytest.skip("results/ older than bdft/simulate.py: rerun `snakemake --cores 2`")
    tables = {k: pd.read_csv(p, sep="\t", dtype={"participant_id": str})
              for k, p in paths.items()}
    targets = pd.read_csv(ROOT / "resources/paper/calibration_targets.tsv", sep="\t")
    return calibration.calibration_table(calibration.calibration_measures(tables), targets)


@pytest.mark.slow
def test_every_band_measured(table):
    banded = table[table["low"].notna() | (table["measure"] == "verdict")]
    assert banded["reached"].notna().all(), banded[banded["reached"].isna()]


@pytest.mark.slow
def test_default_cohort_in_the_calibration_bands(table):
    banded = table[table["in_band"].notna()]
    assert len(banded) >= 40
    outside = {(r.measure, r.condition, r.model): (r.reached, r.low, r.high)
               for r in banded.itertuples() if not r.in_band}
    assert set(outside) == set(KNOWN_OUTSIDE), outside
