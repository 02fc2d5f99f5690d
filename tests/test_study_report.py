"""A report that knows what it judges (issue 22, item 3): the replication decision from the
design (bdft.report.replication), the thesis scorecard only for a replication, a study report
with no word of reproducing for any other cohort, "not tested" counted apart, the first line
simulated / measured, and the hypotheses' thresholds from the config."""

from __future__ import annotations

import copy
import html
import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from bdft import io, report, stats
from bdft.report import replication, scorecard
from test_report import fake_context
from test_scorecard import (
    evaluation_paper,
    evaluation_tables,
    identification_paper,
    identification_tables,
)
from test_stats import pursuit_cohort, row, step_cohort

REPO = Path(__file__).resolve().parents[1]
SCHEMA = json.loads((REPO / "workflow/schemas/config.schema.json").read_text())


def config_of(cohorts: dict, **changes) -> dict:
    """A workflow config as Snakemake sees it: the schema's defaults filled in."""
    return io.validate_with_defaults({"cohorts": cohorts, **changes}, copy.deepcopy(SCHEMA))


THESIS_SIM = {"study": {"simulate": {"design": "khoshnewiszadeh2020", "seed": 1}}}


# --------------------------------------------------------------------------------------------
# The replication decision
# --------------------------------------------------------------------------------------------


def test_the_thesis_design_is_a_replication_whatever_the_cohort_is_called():
    for name in ("study", "my_lab_2026"):
        cohorts = {name: THESIS_SIM["study"]}
        assert replication.design_differences(config_of(cohorts), name, True) == []
        assert replication.is_replication(config_of(cohorts), name, True)
    # a measured cohort of the thesis' design (raw logs) is a replication too
    measured = config_of({"lab": {"raw_dir": "/data/lab"}})
    assert replication.replication_summary(measured, "lab", True) == {
        "replication": True, "differences": [], "simulated": False}
    # a cohort named like the thesis but of another design is not
    named = config_of({"khoshnewiszadeh2020": THESIS_SIM["study"]},
                      signals={"measurement_time_s": 40.96})
    assert not replication.is_replication(named, "khoshnewiszadeh2020", True)


@pytest.mark.parametrize(("changes", "evaluation", "expected"), [
    ({"signals": {"measurement_time_s": 40.96}}, True,
     "signals.measurement_time_s 40.96, the thesis' 81.92"),
    ({"signals": {"forcing": str(replication.REPO / "resources" / "design"
                                 / "table1_forcing_as_printed.tsv")}}, True,
     "signals.forcing "),
    ({"conditions": {"HOR": {"motion_axis": "y", "acceleration": "accel_y",
                             "input": "touch_y", "target": "target_y"}}}, True,
     "conditions HOR: not the thesis' HOR (y motion, touch_y), VER (z motion, touch_z)"),
    ({"conditions": {"HOR": {"motion_axis": "y", "acceleration": "accel_y",
                             "input": "touch_z", "target": "target_z"},
                     "VER": {"motion_axis": "z", "acceleration": "accel_z",
                             "input": "touch_z", "target": "target_z"}}}, True,
     "conditions HOR, VER: not the thesis'"),
    ({}, False, "no evaluation session (ses-2): the thesis has an identification and an "
                "evaluation session"),
])
def test_each_part_of_the_design_is_compared(changes, evaluation, expected):
    config = config_of(THESIS_SIM, **changes)
    differences = replication.design_differences(config, "study", evaluation)
    assert len(differences) == 1 and differences[0].startswith(expected), differences
    assert not replication.is_replication(config, "study", evaluation)


def test_the_same_window_written_otherwise_is_the_thesis():
    config = config_of(THESIS_SIM, signals={"measurement_time_s": 81.920000000})
    assert replication.is_replication(config, "study", True)
    # the conditions in another order are the same conditions
    conds = SCHEMA["properties"]["conditions"]["default"]
    config = config_of(THESIS_SIM, conditions={"VER": conds["VER"], "HOR": conds["HOR"]})
    assert replication.is_replication(config, "study", True)


def test_a_simulator_design_other_than_the_thesis_is_not_a_replication():
    config = config_of({"m": {"simulate": {"design": "mobertz2017", "seed": 1}}})
    assert replication.design_differences(config, "m", True) == [
        "simulator design mobertz2017, the thesis' khoshnewiszadeh2020"]


TABLE1 = """# the thesis' Table 1 (a stand-in for the tests)
signal\tn\tamplitude\tphase
disturbance\t5\t0.02\t1.5
disturbance\t11\t0.01\t-0.3
target_y\t6\t40.0\t0.25
"""


@pytest.fixture()
def forcing_schema(tmp_path):
    """The schema with a ``signals.forcing`` path whose default is a stand-in Table 1."""
    default = tmp_path / "table1.tsv"
    default.write_text(TABLE1)
    schema = copy.deepcopy(SCHEMA)
    schema["properties"]["signals"]["properties"]["forcing"] = {
        "type": "string", "default": str(default)}
    return schema, default


def test_a_forcing_file_with_the_default_lines_is_the_thesis_design(forcing_schema, tmp_path):
    schema, default = forcing_schema
    cfg = {"cohorts": THESIS_SIM}
    # the default path itself
    config = io.validate_with_defaults(copy.deepcopy(cfg), copy.deepcopy(schema))
    assert config["signals"]["forcing"] == str(default)
    assert replication.design_differences(config, "study", True, schema) == []
    # a copy of its lines: reordered, columns swapped, numbers written otherwise, no comment,
    # a relative path (looked up in the working directory)
    same = tmp_path / "work" / "mine.tsv"
    same.parent.mkdir()
    same.write_text("n\tsignal\tphase\tamplitude\n6\ttarget_y\t0.25\t4e1\n"
                    "11\tdisturbance\t-0.30\t0.010\n5\tdisturbance\t1.5\t0.02\n")
    config["signals"]["forcing"] = "mine.tsv"
    assert replication.design_differences(config, "study", True, schema,
                                          workdir=same.parent) == []
    # one line one bin off: another design
    other = tmp_path / "other.tsv"
    other.write_text(TABLE1.replace("disturbance\t11", "disturbance\t12"))
    config["signals"]["forcing"] = str(other)
    differences = replication.design_differences(config, "study", True, schema)
    assert differences == [f"signals.forcing {other}: not the lines of the thesis' Table 1 "
                           f"({default})"]
    # a file that does not exist is not the thesis' design
    config["signals"]["forcing"] = str(tmp_path / "missing.tsv")
    assert not replication.is_replication(config, "study", True, schema)


def test_a_copy_of_the_shipped_table_1_is_the_thesis_design(tmp_path):
    """signals.forcing null is the shipped Table 1: a lab's copy of it, rows reversed, is the
    thesis' design; the table with k = 6 as printed is not."""
    shipped = (replication.REPO / "resources" / "design" / "table1_forcing.tsv").read_text()
    header, *rows = shipped.strip().splitlines()
    copy_ = tmp_path / "ours.tsv"
    copy_.write_text("\n".join([header, *reversed(rows)]) + "\n")
    config = config_of(THESIS_SIM, signals={"forcing": str(copy_)})
    assert replication.is_replication(config, "study", True)
    printed = replication.REPO / "resources" / "design" / "table1_forcing_as_printed.tsv"
    config = config_of(THESIS_SIM, signals={"forcing": str(printed)})
    assert replication.design_differences(config, "study", True) == [
        f"signals.forcing {printed}: not the lines of the thesis' Table 1"]


def test_forcing_lines_ignores_layout_but_not_values(tmp_path):
    a, b = tmp_path / "a.tsv", tmp_path / "b.tsv"
    a.write_text(TABLE1)
    b.write_text("\n".join(reversed(TABLE1.strip().splitlines()[2:]))
                 .replace("0.02", "2.0e-2") + "\n")
    b.write_text("signal\tn\tamplitude\tphase\n" + b.read_text())
    assert replication.forcing_lines(a) == replication.forcing_lines(b)
    b.write_text(b.read_text().replace("40.0", "40.5"))
    assert replication.forcing_lines(a) != replication.forcing_lines(b)


def test_the_snakemake_process_can_decide_without_the_numeric_stack():
    import subprocess
    import sys

    code = ("import sys; from bdft.report.replication import replication_summary; "
            "print(sorted(m for m in ('pandas', 'numpy', 'jinja2') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={"PYTHONPATH": str(REPO / "workflow")})
    assert out.stdout.strip() == "[]"


# --------------------------------------------------------------------------------------------
# The scorecard / study-report switch
# --------------------------------------------------------------------------------------------


def test_a_replication_gets_the_thesis_scorecard_and_a_study_its_own_rows():
    tables, paper = evaluation_tables(), evaluation_paper()
    thesis = scorecard.compute_scorecard(tables, paper, ["HOR"], True)
    assert thesis == scorecard.compute_scorecard(tables, paper, ["HOR"], True, replication=True)
    assert len(thesis) == 14 and thesis[0]["thesis"]  # the thesis' verdict of H1
    study = scorecard.compute_scorecard(tables, paper, ["HOR"], True, replication=False,
                                        hypotheses={"h1_expected_reduction_pct": 80,
                                                    "h1_margin_pp": 5})
    got = {r["id"]: r for r in study}
    assert list(got) == ["H1", "H2", "H3", "vaf_SA", "vaf_OSFA", "relative_spread", "share_G",
                         "pursuit_SA", "pursuit_OSFA", "step_sd", "gain"]
    assert all(r["thesis"] == "" for r in study)
    # the decisions are the cohort's own (stats/hypotheses.tsv), not compared with the thesis
    assert {h: got[h]["outcome"] for h in ("H1", "H2", "H3")} == {
        "H1": "accepted", "H2": "accepted", "H3": "rejected"}
    assert got["H3"]["cohort"] == "rejected"
    assert got["H1"]["claim"].startswith("H1: the pursuit cancellation reaches 80 % ")
    assert "≥ 75 %" in got["H1"]["claim"]
    # results carry no verdict: SA 85 and OSFA 60 % (medians of participant means)
    assert (got["pursuit_SA"]["cohort"], got["pursuit_SA"]["outcome"]) == ("HOR 85.0 %", "")
    assert got["pursuit_OSFA"]["cohort"] == "HOR 60.0 %"
    assert got["step_sd"]["cohort"] == "HOR off 3.50 mm, SA 7.00 mm, OSFA 8.00 mm"
    assert got["gain"]["cohort"] == "HOR G = 5.2 mm/(m/s²), 12.0 % below off"
    text = json.dumps(study, ensure_ascii=False).lower()
    assert "reproduc" not in text and "thesis'" not in text


def test_untestable_hypotheses_are_not_tested_in_both_kinds():
    # no evaluation session
    for rep in (True, False):
        rows = scorecard.compute_scorecard(identification_tables(), identification_paper(),
                                           ["HOR", "VER"], False, replication=rep)
        hyp = [r for r in rows if r["section"] == "hypotheses"]
        assert [(r["id"], r["outcome"]) for r in hyp] == [
            ("H1", "not tested"), ("H2", "not tested"), ("H3", "not tested")]
        assert all(r["reason"] == "no evaluation session" for r in hyp)
    # an evaluation session, but two participants: stats/hypotheses.tsv says "not tested"
    tables = dict(evaluation_tables())
    pursuit = pursuit_cohort(n=2, runs=2)
    steps = step_cohort(n=2)
    tables["stats/hypotheses"], _ = stats.evaluate_hypotheses(pursuit, steps, ["HOR", "VER"],
                                                              n_bootstrap=200)
    for rep in (True, False):
        rows = scorecard.compute_scorecard(tables, evaluation_paper(), ["HOR"], True,
                                           replication=rep)
        hyp = {r["id"]: r for r in rows if r["section"] == "hypotheses"}
        for h in ("H1", "H2", "H3"):
            assert hyp[h]["outcome"] == "not tested", (rep, hyp[h])
            assert "n = 2 < 3 participants" in hyp[h]["reason"]
        counts = scorecard.headline_counts(rows)
        assert counts["not tested"] == 3
        if rep:  # scored apart: neither "no" nor part of the assessed claims
            assert counts["assessed"] == len(rows) - 3 - counts["n/a"]
    assert scorecard.worst(["not tested", "yes"]) == "yes"
    assert scorecard.worst(["not tested", "n/a"]) == "not tested"
    assert scorecard.judge_verdict_why("not tested", "accepted")[0] == "not tested"


def _headline(html_text: str) -> str:
    return re.search(r'<section id="scorecard">(.*?)</section>', html_text, re.S).group(1)


def _paragraphs(section_html: str) -> list[str]:
    return [html.unescape(re.sub(r"<[^>]+>", "", p)) for p in re.findall(r"<p[^>]*>(.*?)</p>", section_html,
                                                          re.S)]


def test_a_study_report_has_no_word_of_reproducing(tmp_path):
    for evaluation in (False, True):
        ctx = fake_context(tmp_path / str(evaluation), evaluation=evaluation)
        ctx.replication = False
        ctx.design_differences = ["signals.measurement_time_s 40.96, the thesis' 81.92"]
        html_text = report.render_report(ctx)
        assert "reproduc" not in html_text.lower()
        assert "<title>BDFT study report: fake</title>" in html_text
        head = _paragraphs(_headline(html_text))
        assert head[0].startswith("Simulated cohort")
        assert "signals.measurement_time_s 40.96, the thesis' 81.92" in head[1]
        if not evaluation:
            assert head[2] == ("Hypotheses: H1 not tested (no evaluation session), H2 not "
                               "tested (no evaluation session), H3 not tested (no evaluation "
                               "session).")
            assert html_text.count(">not tested</td>") >= 3
        else:
            assert head[2].startswith("Hypotheses: H1 ") and "not tested" not in head[2]
        # no verdict of a section is styled by a comparison with the thesis (a missing table
        # is still flagged)
        styled = re.findall(r'<p class="verdict (?:ok|partly|bad)">(.*?)</p>', html_text, re.S)
        assert all("not available" in v for v in styled), styled


def test_a_replication_counts_not_tested_apart(tmp_path):
    ctx = fake_context(tmp_path, evaluation=False)
    html_text = report.render_report(ctx)
    assert "<title>BDFT reproduction report: fake</title>" in html_text
    head = _paragraphs(_headline(html_text))
    rows = report.scorecard_rows(ctx)
    counts = scorecard.headline_counts(rows)
    assert counts["not tested"] == 3 and counts["n/a"] >= 3
    assert head[1] == (
        f"{counts['yes']} of {counts['assessed']} assessed claims reproduced, "
        f"{counts['partly']} partly, {counts['no']} not; 3 not tested (H1: no evaluation "
        "session; H2: no evaluation session; H3: no evaluation session); "
        f"{counts['n/a']} not assessable.")
    assert counts["assessed"] == len(rows) - 3 - counts["n/a"]


@pytest.mark.parametrize(("source", "first"), [
    ({"simulate": {"design": "khoshnewiszadeh2020", "seed": 11}},
     "Simulated cohort (no evaluation session; conditions HOR): its logs were built by the "
     "workflow's simulator (bdft.simulate, design khoshnewiszadeh2020, seed 11), which was "
     "calibrated to the thesis, so agreement with the thesis is not independent evidence."),
    ({"raw_dir": "/data/lab"},
     "Measured cohort (no evaluation session; conditions HOR): its logs were recorded in an "
     "experiment (raw logs in /data/lab), not simulated."),
    ({"import": {"runs": "runs.tsv", "format": "format.yaml"}},
     "Measured cohort (no evaluation session; conditions HOR): its logs were recorded in an "
     "experiment (a lab export imported with the run sheet runs.tsv), not simulated."),
])
def test_the_first_line_says_simulated_or_measured(source, first):
    """Decided from the config's source (a ``simulate:`` section), for both kinds of report."""
    from bdft.report.blocks import environment

    for rep in (True, False):
        ctx = report.ReportContext(
            cohort="c", config={"cohorts": {"c": source}, "conditions": {"HOR": {}}},
            tables=identification_tables(), paper=identification_paper(),
            has_evaluation=False, replication=rep)
        section = report.section_scorecard(ctx)
        page = environment().get_template(section.template).render(section=section)
        assert _paragraphs(_headline(page))[0] == first


# --------------------------------------------------------------------------------------------
# The hypotheses' thresholds and margins from the config
# --------------------------------------------------------------------------------------------


def test_the_hypotheses_section_defaults_are_the_thesis_values():
    defaults = config_of(THESIS_SIM)["hypotheses"]
    assert defaults == {"h1_expected_reduction_pct": 88.0, "h1_margin_pp": stats.H1_MARGIN_PP,
                        "h2b_margin_pp": stats.H2B_MARGIN_PP,
                        "h2_margin_pp": stats.H2_MARGIN_PP, "h3_margin_pp": stats.H3_MARGIN_PP,
                        "margin_sensitivity_pp": list(stats.SENSITIVITY_MARGINS_PP),
                        "decision_cohorts": 2000,
                        "min_participants": stats.MIN_N_TEST}
    assert (stats.H1_MARGIN_PP, stats.H2B_MARGIN_PP, stats.H2_MARGIN_PP, stats.H3_MARGIN_PP,
            stats.MIN_N_TEST) == (4.0, 2.0, 4.0, 4.0, 3)
    assert not {"h1_expected_reduction_pct", "h1_margin_pp", "h2b_margin_pp"} & set(
        config_of(THESIS_SIM)["stats"])


def test_min_participants_decides_what_is_tested():
    # six participants: enough for the sign test's one-sided 95 % bound (0.5^6 < 0.05)
    pursuit, steps = pursuit_cohort(n=6, sa=91.0, osfa=88.0), step_cohort(n=6)
    default, _ = stats.evaluate_hypotheses(pursuit, steps, ["HOR", "VER"], n_bootstrap=200)
    explicit, _ = stats.evaluate_hypotheses(pursuit, steps, ["HOR", "VER"], n_bootstrap=200,
                                            min_n=3)
    pd.testing.assert_frame_equal(default, explicit)  # the defaults are the thesis' rule
    assert (row(default, "H1", "HOR", "SA")["verdict"] != "not tested")
    assert row(default, "H1", "HOR", "SA")["n"] == 6
    strict, mixed = stats.evaluate_hypotheses(pursuit, steps, ["HOR", "VER"], n_bootstrap=200,
                                              min_n=7)
    for h in ("H1", "H2", "H3"):
        assert row(strict, h, "both")["verdict"] == "not tested", h
    assert "n = 6 < 7: not tested" in row(strict, "H1", "HOR", "SA")["detail"]
    assert np.isnan(row(strict, "H1", "HOR", "SA")["p_value"])
    assert "6 participants < 7" in mixed["reason"].iloc[0]


def test_the_withdrawn_h3_threshold_is_deprecated_and_dropped_with_a_message():
    """hypotheses.h3_large_reduction_pct (the round-zero H3 rule's "large" pursuit reduction)
    was inert since issue 25: an old config that sets it stays valid, the key is removed and a
    message names it; a config without it gets no message."""
    old = {"cohorts": THESIS_SIM, "hypotheses": {"h3_large_reduction_pct": 70.0,
                                                 "h1_margin_pp": 3.0}}
    schema = str(REPO / "workflow/schemas/config.schema.json")
    messages = io.check_config(old, schema)
    assert len(messages) == 1 and "hypotheses.h3_large_reduction_pct" in messages[0]
    assert "deprecated and ignored" in messages[0]
    assert old["hypotheses"] == {"h1_margin_pp": 3.0}
    assert io.check_config({"cohorts": THESIS_SIM}, schema) == []
    assert "h3_large_reduction_pct" not in config_of(THESIS_SIM)["hypotheses"]
    with pytest.raises(io.ConfigError, match="h3_large_reduction_pct"):
        # without the deprecation step the schema itself no longer knows the key
        import jsonschema
        errors = jsonschema.Draft202012Validator(SCHEMA).iter_errors(
            {"cohorts": THESIS_SIM, "hypotheses": {"h3_large_reduction_pct": 70.0}})
        raise io.ConfigError("; ".join(e.message for e in errors))


def test_the_tiny_cohort_is_a_replication_with_untested_hypotheses(tiny_workflow):
    """The tiny cohort has the thesis' design (simulated, both sessions) and two participants:
    the thesis scorecard, its first line "Simulated cohort", H1-H3 "not tested" (n = 2 < 3)
    and counted apart in the summary line, never "no"."""
    base = tiny_workflow / "results" / "tiny" / "report"
    card = pd.read_csv(base / "scorecard.tsv", sep="\t", dtype=str, keep_default_na=False)
    hyp = card[card["report_section"] == "hypotheses"].set_index("id")
    assert list(hyp.index) == ["H1", "H2", "H3"]
    assert set(hyp["verdict"]) == {"not tested"}
    assert all("n = 2 < 3 participants" in r for r in hyp["reason"])
    assert card["thesis_value"].ne("").all()  # compared with the thesis: a replication
    page = (base / "index.html").read_text(encoding="utf-8")
    assert "<title>BDFT reproduction report: tiny</title>" in page
    head = _paragraphs(_headline(page))
    assert head[0].startswith("Simulated cohort of 2 participants (sessions ses-1, ses-2")
    assert "its logs were built by the workflow's simulator (bdft.simulate, design " \
           "khoshnewiszadeh2020, seed 7)" in head[0]
    # then the self-check in the words of validation/recovery.png, then the key numbers
    assert head[1].startswith("Self-check against the simulator's truth")
    n_na = int((card["verdict"] == "n/a").sum())
    assessed = len(card) - 3 - n_na
    assert re.match(rf"\d+ of {assessed} assessed claims reproduced, \d+ partly, \d+ not; "
                    r"3 not tested \(H1: not tested in this cohort: n = 2 < 3", head[2]), head[2]


def test_a_study_through_the_workflow_gets_a_study_report(tiny_workflow, tmp_path):
    """The tiny run's tables with another window declared (signals.measurement_time_s 40.96):
    rules scorecard and html_report alone (the upstream tables kept, ``--rerun-triggers
    mtime``) write a study report: the headline names the difference, H1-H3 are "not tested"
    (two participants), and no word of reproducing is on the page."""
    import yaml
    from conftest import TINY_CONFIG, copy_results, snakemake

    config = tmp_path / "study.yaml"
    config.write_text(yaml.safe_dump({**yaml.safe_load(TINY_CONFIG.read_text()),
                                      "signals": {"measurement_time_s": 40.96}}))
    copy_results(tiny_workflow, tmp_path)
    base = tmp_path / "results" / "tiny" / "report"
    for name in ("scorecard.tsv", "index.html", "gallery.html"):
        (base / name).unlink()
    snakemake(tmp_path, str(base.relative_to(tmp_path) / "index.html"), "--allowed-rules",
              "scorecard", "html_report", "--rerun-triggers", "mtime", configfile=config)
    card = pd.read_csv(base / "scorecard.tsv", sep="\t", dtype=str, keep_default_na=False)
    assert card["thesis_value"].eq("").all()
    hyp = card[card["report_section"] == "hypotheses"]
    assert list(hyp["verdict"]) == ["not tested"] * 3
    page = (base / "index.html").read_text(encoding="utf-8")
    assert "reproduc" not in page.lower()
    assert "<title>BDFT study report: tiny</title>" in page
    head = _paragraphs(_headline(page))
    assert head[0].startswith("Simulated cohort of 2 participants")
    assert "signals.measurement_time_s 40.96, the thesis' 81.92" in head[1]
    assert head[2].startswith("Hypotheses: H1 not tested (n = 2 < 3 participants")
