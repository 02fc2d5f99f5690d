"""Heavy (``make test-heavy``): the default cohort's results land in the calibration bands
taken from the thesis (resources/paper/calibration_targets.tsv).

The default cohort (config.yaml, 18 simulated participants) is run here into a temporary
directory, its tables only (``snakemake tables``); the checkout's own ``results/`` is never
read. The measures are computed from the analysis tables with :mod:`bdft.calibration` (the
same code as the rule calibration_check), so the test also holds when the rule is not part of
the run.
"""

from __future__ import annotations

import pandas as pd
import pytest
from bdft import calibration
from conftest import REPO, snakemake

pytestmark = pytest.mark.heavy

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
    ("verdict", "H1", "both"): "partially accepted under issue 25's three-outcome rule (OSFA "
                               "rows inconclusive: 13 of 18 above 84 %, Holm p = 0.096), not tuned",
    ("verdict", "H2", "both"): "inconclusive under issue 25's sign tests (HOR p = 0.24, VER "
                               "p = 0.048, Holm 0.096), not tuned",
}


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    work = tmp_path_factory.mktemp("default_cohort")
    snakemake(work, "tables", configfile=REPO / "config.yaml")
    results = work / "results" / "khoshnewiszadeh2020"
    tables = {k: pd.read_csv(results / v, sep="\t", dtype={"participant_id": str})
              for k, v in TABLES.items()}
    targets = pd.read_csv(REPO / "resources/paper/calibration_targets.tsv", sep="\t")
    return calibration.calibration_table(calibration.calibration_measures(tables), targets)


def test_every_band_measured(table):
    banded = table[table["low"].notna() | (table["measure"] == "verdict")]
    assert banded["reached"].notna().all(), banded[banded["reached"].isna()]


def test_default_cohort_in_the_calibration_bands(table):
    banded = table[table["in_band"].notna()]
    assert len(banded) >= 40
    outside = {(r.measure, r.condition, r.model): (r.reached, r.low, r.high)
               for r in banded.itertuples() if not r.in_band}
    assert set(outside) == set(KNOWN_OUTSIDE), outside
