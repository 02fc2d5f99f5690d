"""The report's QC repairs and plausibility diagnostics (issue 12)."""

from __future__ import annotations

import pandas as pd
from bdft import report


def _text(blocks) -> str:
    return "".join(str(report.render_block(b)) for b in blocks)


def run_index(**repairs):
    rows = []
    for run, (n, s, edge, status) in enumerate(repairs.get("runs", []), start=1):
        rows.append({"participant_id": "sub-01", "session": "ses-1", "run": run,
                     "condition": "HOR", "status": status, "n_liftoffs": n, "liftoff_s": s,
                     "edge_fraction": edge})
    return pd.DataFrame(rows)


def test_qc_repairs_lists_only_repaired_valid_runs():
    index = run_index(runs=[(0, 0.0, 0.0, "ok"), (2, 0.25, 0.0, "ok"), (0, 0.0, 0.004, "ok"),
                            (None, None, None, "excluded")])
    repairs = report.qc_repairs(index)
    assert repairs["run"].tolist() == [2, 3]
    html = _text(report.qc_repair_blocks(index, {"max_liftoff_s": 0.25,
                                                 "max_liftoff_fraction": 0.01,
                                                 "max_edge_fraction": 0.02}))
    # summarised: how many, the worst, the limit (the list collapsed)
    assert "1 run(s) with bridged lift-offs (0.250 s in all); 1 run(s) with the touch at the " \
           "screen edge, the worst 0.40 % of a window (limit 2 %)." in html
    assert "<details><summary>Every repaired or flagged run (2, qc/run_index.tsv)" in html
    clean = _text(report.qc_repair_blocks(run_index(runs=[(0, 0.0, 0.0, "ok")]), {}))
    assert "No run needed a repair" in clean


def test_diagnostics_blocks_say_who_is_diagnosed_and_what_the_osfa_does():
    table = pd.DataFrame([{"participant_id": "sub-02", "session": "ses-1", "run": 3,
                           "condition": "VER", "check": "touch_opposite_target", "value": -0.98,
                           "likely_cause": "flipped touch axis: touch_z moves opposite"}])
    flagged = pd.DataFrame([{"participant_id": "sub-02", "condition": "VER", "n_runs": 2,
                             "n_runs_diagnosed": 1, "checks": "touch_opposite_target",
                             "likely_cause": "flipped touch axis: touch_z moves opposite"}])
    tables = {"identification/diagnostics": table, "identification/diagnosed": flagged}
    for exclude, phrase in ((True, "left out of the OSFA average"),
                            (False, "averaged into the OSFA as they are")):
        ctx = report.ReportContext(cohort="c", config={"models": {"osfa_exclude_diagnosed":
                                                                  exclude}}, tables=tables)
        html = _text(report.diagnostics_blocks(ctx))
        assert f"1 participant-condition(s) diagnosed (half or more of their runs): {phrase}" in html
        assert "flipped touch axis: touch_z moves opposite" in html
    empty = report.ReportContext(cohort="c", config={}, tables={
        "identification/diagnostics": table.iloc[0:0]})
    assert "No run looks like a flipped axis" in _text(report.diagnostics_blocks(empty))
