"""bdft.report.scorecard: the scorecard's verdicts on small hand-made tables with known
outcomes, their reasons, and report/scorecard.tsv as the page's only source of them."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from bdft import report
from bdft.report import scorecard

REPO = Path(__file__).resolve().parents[1]
NA = float("nan")


def reported(*rows) -> pd.DataFrame:
    """reported_values.tsv rows: (quantity, condition, model, value, relation[, low, high])."""
    out = []
    for q, c, m, v, rel, *rng in rows:
        lo, hi = rng if rng else (NA, NA)
        out.append(dict(quantity=q, condition=c, model=m, value=v, value_low=lo, value_high=hi,
                        unit="", relation=rel, source="s", quote="q"))
    return pd.DataFrame(out)


def identification_tables() -> dict[str, pd.DataFrame]:
    vaf = [("HOR", "SA", v) for v in (92, 94)] + [("VER", "SA", v) for v in (80, 84)] \
        + [("HOR", "OSFA", 87), ("VER", "OSFA", 100)]
    return {
        # medians: SA HOR 93, VER 82; OSFA HOR 87, VER 100
        "identification/model_vaf": pd.DataFrame(vaf, columns=["condition", "model", "vaf"]),
        "identification/relative_spread": pd.DataFrame(
            [("HOR", "G", 20.0), ("HOR", "tau", 30.0)],
            columns=["condition", "parameter", "relative_spread_pct"]),
        "stats/correlations": pd.DataFrame(
            [("table4", "bdft_identification_pct", "G", "HOR", 0.70),
             ("table4", "bdft_identification_pct", "G", "VER", -0.10)],
            columns=["analysis", "x", "y", "condition", "r"]),
        "stats/hypotheses": pd.DataFrame(
            [("H1", "both", "accepted"), ("H2", "both", "accepted"), ("H3", "both", "rejected")],
            columns=["hypothesis", "condition", "verdict"]),
    }


def identification_paper() -> dict[str, pd.DataFrame]:
    return {
        "reported_values": reported(("vaf_median_pct", "both", "SA", 90.0, ">"),
                                    ("vaf_median_pct", "both", "OSFA", NA, "range", 85, 90)),
        "table3_relative_spread": pd.DataFrame(
            [("HOR", "G", 19.27), ("HOR", "tau", 11.71)],
            columns=["condition", "parameter", "relative_spread_pct"]),
        "table4_correlations": pd.DataFrame(
            [("fd_variance_share", "G", "HOR", 0.77), ("fd_variance_share", "G", "VER", 0.67)],
            columns=["row_variable", "column_variable", "condition", "r"]),
        "hypotheses_verdicts": pd.DataFrame(
            [("H1", "both", "accepted"), ("H2", "both", "partially accepted"),
             ("H3", "both", "accepted")], columns=["hypothesis", "condition", "verdict"]),
    }


def by_id(rows: list[dict]) -> dict[str, dict]:
    return {r["id"]: r for r in rows}


def test_verdicts_without_an_evaluation_session():
    rows = scorecard.compute_scorecard(identification_tables(), identification_paper(),
                                       ["HOR", "VER"], has_evaluation=False)
    got = by_id(rows)
    assert list(got) == ["H1", "H2", "H3", "fig11_vaf_SA", "fig11_vaf_OSFA", "table3_spread",
                         "table4_share_G", "fig14_pursuit", "fig17_sd", "fig18_gain"]
    # no evaluation session: the hypotheses are "not tested" (never "no"), the evaluation
    # claims not assessable
    for i in ("H1", "H2", "H3"):
        assert (got[i]["outcome"], got[i]["reason"]) == ("not tested", "no evaluation session")
    for i in ("fig14_pursuit", "fig17_sd", "fig18_gain"):
        assert (got[i]["outcome"], got[i]["reason"]) == ("n/a", "no evaluation session"), i
    # Fig. 11, SA "> 90": HOR 93 meets it, VER 82 misses it by 8.9 % (partly); worst: partly
    sa = got["fig11_vaf_SA"]
    assert sa["outcome"] == "partly" and sa["cohort"] == "HOR 93.0 %, VER 82.0 %"
    assert sa["thesis"] == "HOR > 90 %, VER > 90 %"
    assert sa["reason"] == ("HOR yes: 93 meets the bound > 90; VER partly: 82 misses the bound "
                            "> 90 by 8.9 % (at most 10 %)")
    # Fig. 11, OSFA 85–90: HOR 87 inside, VER 100 is 11.1 % above: no
    osfa = got["fig11_vaf_OSFA"]
    assert osfa["outcome"] == "no"
    assert "HOR yes: 87 inside the range 85–90" in osfa["reason"]
    assert "VER no: 100 is 11.1 % above the range 85–90 (more than 10 %)" in osfa["reason"]
    # Table 3: G within 25 % of 19.27, tau 30 far from 11.71: one of two, partly
    t3 = got["table3_spread"]
    assert (t3["outcome"], t3["cohort"]) == ("partly", "1 of 2 within 25 % of the thesis' value")
    assert "beyond: tau HOR 30.0 vs 11.71 %" in t3["reason"]
    # Table 4: HOR 0.70 vs 0.77 yes, VER -0.10 vs 0.67 the other sign: no
    t4 = got["table4_share_G"]
    assert t4["outcome"] == "no" and t4["cohort"] == "HOR r = 0.70, VER r = -0.10"
    assert "HOR yes: |r − r_thesis| = |0.70 − 0.77| = 0.07 ≤ 0.15" in t4["reason"]
    assert "VER no:" in t4["reason"] and "the other sign" in t4["reason"]


def evaluation_tables() -> dict[str, pd.DataFrame]:
    pursuit = [("sub-01", "HOR", "SA", v) for v in (88, 92)] \
        + [("sub-02", "HOR", "SA", v) for v in (80, 80)] \
        + [("sub-01", "HOR", "OSFA", 60), ("sub-02", "HOR", "OSFA", 60)]
    step = [(s, "HOR", "e1", c, v) for s in ("sub-01", "sub-02")
            for c, v in (("off", 3.5), ("SA", 7.0), ("OSFA", 8.0))]
    return {
        **identification_tables(),
        # medians of participant means: SA 85, OSFA 60
        "cancellation/pursuit": pd.DataFrame(
            pursuit, columns=["participant_id", "condition", "model", "reduction_pct"]),
        # median endpoint SD: off 3.5, SA 7.0, OSFA 8.0 mm
        "cancellation/step_endpoints": pd.DataFrame(
            step, columns=["participant_id", "condition", "endpoint", "cancellation", "sd_mm"]),
        # optimum G 5.2, SD 3.08 vs 3.5 off: 12 % lower
        "cancellation/gain_optimum": pd.DataFrame(
            [("HOR", 5.2, 3.08, 3.5)], columns=["condition", "G_opt", "sd_opt_mm", "sd_off_mm"]),
    }


def evaluation_paper() -> dict[str, pd.DataFrame]:
    paper = identification_paper()
    paper["reported_values"] = pd.concat([paper["reported_values"], reported(
        ("pursuit_reduction_median_pct", "HOR", "SA", 90.0, "="),
        ("pursuit_reduction_median_pct", "HOR", "OSFA", 85.0, "="),
        ("step_endpoint_sd_median_mm", "HOR", "off", 3.5, "≈"),
        ("step_endpoint_sd_median_mm", "HOR", "SA", 7.0, "≈"),
        ("step_endpoint_sd_median_mm", "HOR", "OSFA", 7.0, "≈"),
        ("step_endpoint_sd_ratio_on_over_off", "HOR", "SA", 5.0, "≈"),
        ("gain_sweep_optimal_gain", "HOR", "OSFA", 5.0, "≈"),
        ("gain_sweep_sd_decrease_vs_off_pct", "HOR", "OSFA", 12.0, "≈"),
    )], ignore_index=True)
    return paper


def test_verdicts_with_an_evaluation_session():
    rows = scorecard.compute_scorecard(evaluation_tables(), evaluation_paper(), ["HOR"],
                                       has_evaluation=True)
    got = by_id(rows)
    assert len(rows) == 14 and len(got) == 14
    assert {i: got[i]["outcome"] for i in ("H1", "H2", "H3")} == \
        {"H1": "yes", "H2": "partly", "H3": "no"}
    assert got["H2"]["reason"].startswith("“accepted” vs the thesis' “partially accepted”")
    # Fig. 14: SA 85 vs 90 (-5.6 %: yes), OSFA 60 vs 85 (-29.4 %: no)
    assert got["fig14_pursuit_SA"]["outcome"] == "yes"
    assert got["fig14_pursuit_SA"]["reason"] == "85 is -5.6 % from = 90 (at most 10 %)"
    assert got["fig14_pursuit_OSFA"]["outcome"] == "no"
    assert got["fig14_pursuit_OSFA"]["reason"] == "60 is -29.4 % from = 85 (more than 25 %)"
    # Fig. 17: off 3.5 as in the thesis; SA 7.0 yes, OSFA 8.0 (+14.3 %) partly
    assert got["fig17_sd_off"]["outcome"] == "yes"
    on = got["fig17_sd_on"]
    assert on["outcome"] == "partly" and on["cohort"] == "HOR SA 7.00 mm, HOR OSFA 8.00 mm"
    assert "HOR OSFA partly: 8 is +14.3 % from ≈ 7 (at most 25 %)" in on["reason"]
    # the ratio: 2.0 (SA) matches Fig. 17's 7 / 3.5 but not the Discussion's 5: partly;
    # 2.29 (OSFA) matches neither: no. The thesis contradicts itself: noted.
    ratio = got["fig17_ratio"]
    assert ratio["outcome"] == "no"
    assert ratio["cohort"] == "HOR SA 2.00, HOR OSFA 2.29"
    assert "HOR SA partly: Fig. 17: 2 is +0.0 % from ≈ 2 (at most 10 %)" in ratio["reason"]
    assert "contradicts itself" in ratio["note"] and "(ratio 2.0)" in ratio["note"]
    # Fig. 18: G 5.2 vs ≈ 5 (+4 %), decrease 12 % vs ≈ 12
    assert got["fig18_gain"]["outcome"] == "yes"
    assert got["fig18_gain"]["cohort"] == "HOR 5.2 mm/(m/s²)"
    assert got["fig18_decrease"]["outcome"] == "yes"
    assert got["fig18_decrease"]["cohort"] == "HOR 12.0 %"


def test_missing_tables_are_not_assessable():
    rows = scorecard.compute_scorecard({}, {}, ["HOR"], has_evaluation=True)
    assert {r["outcome"] for r in rows} == {"n/a"}
    got = by_id(rows)
    assert got["fig11_vaf_SA"]["reason"] == "no thesis value"
    assert got["H1"]["reason"] == "no thesis verdict"
    # a thesis value, but no cohort value
    rows = scorecard.compute_scorecard({}, evaluation_paper(), ["HOR"], has_evaluation=True)
    assert by_id(rows)["fig14_pursuit_SA"]["reason"] == "no value in this cohort"
    assert by_id(rows)["H1"]["reason"] == "no verdict in this cohort"


def test_the_tsv_round_trip_and_its_columns(tmp_path):
    rows = scorecard.compute_scorecard(evaluation_tables(), evaluation_paper(), ["HOR"], True)
    path = tmp_path / "scorecard.tsv"
    table = scorecard.write_scorecard(rows, path)
    assert list(table.columns) == ["id", "claim", "thesis_section", "thesis_value",
                                   "cohort_value", "verdict", "reason", "note", "report_section"]
    text = path.read_text(encoding="utf-8")
    assert text.splitlines()[0] == "\t".join(table.columns) and len(text.splitlines()) == 15
    back = scorecard.read_scorecard(path)
    assert back == rows  # "n/a" and empty notes survive the file
    with pytest.raises(ValueError, match="not a scorecard table"):
        (tmp_path / "other.tsv").write_text("a\tb\n1\t2\n")
        scorecard.read_scorecard(tmp_path / "other.tsv")


def test_the_page_renders_the_tsv_and_judges_nothing(tmp_path, monkeypatch):
    """With the rows of scorecard.tsv in the context, neither the scorecard nor the sections
    that cite it compute a verdict: what the file says is what the page shows."""
    tables, paper = evaluation_tables(), evaluation_paper()
    rows = scorecard.compute_scorecard(tables, paper, ["HOR"], True)
    edited = [dict(r) for r in rows]
    gain = next(r for r in edited if r["id"] == "fig18_gain")
    gain.update(outcome="no", reason="edited by hand")
    path = tmp_path / "scorecard.tsv"
    scorecard.write_scorecard(edited, path)

    def fail(ctx):
        raise AssertionError("the page computed the scorecard")

    monkeypatch.setattr(scorecard, "scorecard_rows", fail)
    ctx = report.ReportContext(cohort="c", config={"conditions": {"HOR": {}}}, tables=tables,
                               paper=paper, scorecard=scorecard.read_scorecard(path))
    page = report.render_report(ctx)
    assert 'title="edited by hand">no</td>' in page
    section = report.section_gain_sweep(ctx)
    assert section.blocks[0]["outcome"] == "bad" and "reproduced: no" in section.blocks[0]["text"]


def test_judges_give_reasons():
    row = pd.Series({"value": 7.0, "relation": "≈", "value_low": NA, "value_high": NA})
    assert scorecard.judge_why(7.6, row) == ("yes", "7.6 is +8.6 % from ≈ 7 (at most 10 %)")
    assert scorecard.judge_why(9.0, row) == ("no", "9 is +28.6 % from ≈ 7 (more than 25 %)")
    assert scorecard.judge_r_why(0.5, 0.77) == (
        "partly", "|r − r_thesis| = |0.50 − 0.77| = 0.27 ≤ 0.3, same sign")
    assert scorecard.judge_verdict_why("accepted", "accepted") == ("yes", "the thesis' verdict")
    assert scorecard.worst_why([("HOR", ("yes", "a")), ("VER", ("n/a", "b"))]) == (
        "yes", "HOR yes: a; VER n/a: b")


def test_git_commit_is_read_by_the_job_and_handles_no_git(tmp_path, monkeypatch):
    assert report.git_commit(tmp_path) == ""  # not a checkout
    monkeypatch.setenv("PATH", str(tmp_path))  # no git at all
    assert report.git_commit(REPO) == ""
    common = (REPO / "workflow/rules/common.smk").read_text()
    assert "subprocess" not in common and "def config_digest" not in common
    assert "from bdft.report.provenance import config_digest" in common


def test_the_snakemake_process_imports_no_numeric_stack():
    """common.smk imports config_digest and the scorecard's inputs from bdft.report: that
    imports neither pandas nor numpy nor Jinja2."""
    code = ("import sys; from bdft.report.provenance import config_digest; "
            "from bdft.report.inputs import SCORECARD_TABLES; "
            "print(sorted(m for m in ('pandas', 'numpy', 'jinja2') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"


def test_hypothesis_verdicts_show_their_decision_rule_and_margin_sensitivity():
    """Beside H1's verdict: its rows' outcomes, the operating characteristics of
    stats/decision_rules.tsv (false acceptance under the null = accepted + partially accepted)
    and the verdicts of stats/margin_sensitivity.tsv; an inconclusive verdict is no
    reproduction of an accepted one."""
    tables = evaluation_tables()
    tables["stats/hypotheses"] = pd.DataFrame(
        [("H1", "HOR", "SA", "accepted"), ("H1", "HOR", "OSFA", "inconclusive"),
         ("H1", "both", "SA, OSFA", "partially accepted")],
        columns=["hypothesis", "condition", "model", "verdict"])
    shares = {"null_at_margin": (0.0, 0.013, 0.012, 0.975),
              "alternative": (0.34, 0.65, 0.0, 0.01)}
    tables["stats/decision_rules"] = pd.DataFrame(
        [("H1", s, 2000, o, v) for s, vs in shares.items()
         for o, v in zip(("accepted", "partially accepted", "rejected", "inconclusive"), vs,
                         strict=True)],
        columns=["hypothesis", "scenario", "n_cohorts", "outcome", "share"])
    tables["stats/margin_sensitivity"] = pd.DataFrame(
        [("H1", "both", "SA, OSFA", m, v) for m, v in
         ((3.0, "inconclusive"), (4.0, "partially accepted"), (5.0, "accepted"))],
        columns=["hypothesis", "condition", "model", "margin_pp", "verdict"])
    got = by_id(scorecard.compute_scorecard(tables, evaluation_paper(), ["HOR"],
                                            has_evaluation=True))
    note = got["H1"]["note"]
    assert note.startswith("rows: HOR SA accepted, HOR OSFA inconclusive; ")
    assert ("null (effect at the margin), 2000 simulated cohorts: false acceptance 1.3 % "
            "(accepted 0.0 %, partially accepted 1.3 %, rejected 1.2 %, inconclusive 97.5 %)"
            ) in note
    assert "alternative (observed effect), 2000 simulated cohorts: accepted 34.0 %" in note
    assert note.endswith("margin δ = 3 / 4 / 5 pp: inconclusive / partially accepted / "
                         "accepted")
    assert got["H1"]["cohort"] == "partially accepted" and got["H1"]["outcome"] == "partly"
    assert scorecard.judge_verdict_why("inconclusive", "accepted")[0] == "no"
    # a study report shows the same note beside its decision
    study = by_id(scorecard.compute_scorecard(tables, {}, ["HOR"], has_evaluation=True,
                                              replication=False))
    assert study["H1"]["outcome"] == "partially accepted" and study["H1"]["note"] == note


def test_a_cohort_without_a_gain_sweep_has_no_optimum():
    """cancellation/gain_optimum.tsv without rows (no step run under motion): no optimum, no
    error (the scorecard stopped on it: the first row of an empty table)."""
    from bdft import cancel
    from bdft.report import summaries

    empty = summaries.gain_optimum(pd.DataFrame(columns=list(cancel.OPTIMUM_COLUMNS)),
                                   pd.DataFrame(columns=list(cancel.SWEEP_COLUMNS)))
    assert empty.empty and {"condition", "G", "sd_mm", "decrease_pct"} <= set(empty.columns)
