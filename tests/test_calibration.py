"""Unit tests of bdft.calibration (issue 14): measures from tiny tables with exact answers."""

from __future__ import annotations

import numpy as np
import pandas as pd
from bdft import calibration

TARGETS = pd.DataFrame([
    {"measure": "fig11_vaf_median", "condition": "HOR", "model": "SA", "target": np.nan,
     "low": 88, "high": 97, "unit": "%", "source": "Fig. 11"},
    {"measure": "fig11_vaf_iqr", "condition": "HOR", "model": "SA", "target": np.nan,
     "low": 1.5, "high": 4, "unit": "%", "source": "Fig. 11"},
    {"measure": "fig14_n_sa_mean_below_80", "condition": "HOR", "model": "SA",
     "target": np.nan, "low": 0, "high": 2, "unit": "participants", "source": "Fig. 14"},
    {"measure": "verdict", "condition": "H1", "model": "both", "target": "accepted",
     "low": np.nan, "high": np.nan, "unit": "verdict", "source": "V"},
    {"measure": "table4_r_share_G", "condition": "VER", "model": "SA", "target": 0.67,
     "low": 0.47, "high": 0.87, "unit": "-", "source": "Table 4"},
])


def test_vaf_median_and_iqr():
    vaf = pd.DataFrame({"participant_id": ["sub-01"] * 5, "session": "ses-1",
                        "run": range(5), "condition": "HOR", "model": "SA",
                        "vaf": [90.0, 91.0, 92.0, 93.0, np.nan]})
    rows = {r["measure"]: r["reached"] for r in calibration.vaf_measures(vaf)}
    assert rows["fig11_vaf_median"] == 91.5      # the NaN (failed fit) is left out
    assert rows["fig11_vaf_iqr"] == 1.5          # 92.25 - 90.75


def test_pursuit_measures():
    rows = []
    for pid, sa, osfa in (("sub-01", 90, 85), ("sub-02", 70, 60), ("sub-18", 75, 90)):
        for run, d in ((1, -1.0), (2, 1.0)):
            rows += [{"participant_id": pid, "session": "ses-2", "run": run, "condition": "HOR",
                      "model": "SA", "reduction_pct": sa + d},
                     {"participant_id": pid, "session": "ses-2", "run": run, "condition": "HOR",
                      "model": "OSFA", "reduction_pct": osfa + d}]
    got = {(r["measure"], r["model"]): r["reached"]
           for r in calibration.pursuit_measures(pd.DataFrame(rows))}
    assert got[("fig14_median_participant_mean", "SA")] == 75
    assert got[("fig14_median_participant_mean", "OSFA")] == 85
    assert got[("fig14_n_sa_mean_below_80", "SA")] == 2
    assert got[("fig14_lowest_osfa_participant_mean", "OSFA")] == 60
    assert got[("fig14_sub18_sa_minus_osfa", "SA - OSFA")] == -15


def test_calibration_table_bands_and_verdicts():
    measures = pd.DataFrame([
        {"measure": "fig11_vaf_median", "condition": "HOR", "model": "SA", "reached": 98.1},
        {"measure": "fig11_vaf_iqr", "condition": "HOR", "model": "SA", "reached": 2.5},
        {"measure": "fig14_n_sa_mean_below_80", "condition": "HOR", "model": "SA",
         "reached": 3.0},
        {"measure": "verdict", "condition": "H1", "model": "both", "reached": "accepted"},
        {"measure": "extra", "condition": "HOR", "model": "SA", "reached": 1.0},
    ])
    table = calibration.calibration_table(measures, TARGETS).set_index(
        ["measure", "condition", "model"])
    assert list(table.columns) == calibration.CALIBRATION_COLUMNS[3:]
    assert table.loc[("fig11_vaf_median", "HOR", "SA"), "in_band"] is False   # 98.1 > 97
    assert table.loc[("fig11_vaf_iqr", "HOR", "SA"), "in_band"] is True
    assert table.loc[("fig14_n_sa_mean_below_80", "HOR", "SA"), "in_band"] is False
    assert table.loc[("verdict", "H1", "both"), "in_band"] is True
    assert pd.isna(table.loc[("table4_r_share_G", "VER", "SA"), "reached"])  # not measured
    assert table.loc[("table4_r_share_G", "VER", "SA"), "in_band"] is None
    assert table.loc[("extra", "HOR", "SA"), "in_band"] is None              # no band


def test_built_in_note_names_what_is_not_evidence():
    note = calibration.BUILT_IN_NOTE
    for phrase in ("Appendix B", "not* independent evidence", "calibration.tsv", "H1-H3"):
        assert phrase in note
