"""Rules between_subject_stats, test_hypotheses and plot_stats on the tiny two-participant cohort.

Two participants are too few for a correlation or a test: the rules must still write every
table, with NaN and a reason instead of a number, and "not tested" verdicts.
"""

from __future__ import annotations

import pandas as pd
import yaml
from conftest import TINY_CONFIG

STATS = "results/tiny/stats"
CONDITIONS = list(yaml.safe_load(TINY_CONFIG.read_text()).get("conditions") or ["HOR", "VER"])


def read(workdir, name):
    return pd.read_csv(workdir / STATS / name, sep="\t")


def test_between_subject_stats(run_rule):
    targets = [f"{STATS}/{name}" for name in
               ("correlations.tsv", "session_change.tsv", "between_subject.tsv")]
    workdir = run_rule("between_subject_stats", targets)
    corr = read(workdir, "correlations.tsv")
    for column in ("analysis", "condition", "x", "y", "n", "r", "p_value", "ci_low", "ci_high",
                   "p_holm", "reason"):
        assert column in corr
    assert set(corr["condition"]) == set(CONDITIONS)
    table4 = corr[corr["analysis"] == "table4"]
    assert len(table4) == 19 * len(CONDITIONS)
    # two participants: no r, and the reason says why
    assert (table4["n"] <= 2).all() and table4["r"].isna().all()
    assert table4["reason"].str.contains("Fisher-z").all()
    change = read(workdir, "session_change.tsv")
    assert len(change) == 2 * len(CONDITIONS)
    assert change["bdft_identification_pct"].between(0, 100).all()
    assert change["bdft_evaluation_pct"].between(0, 100).all()
    assert (change["days_between"] >= 0).all()
    between = read(workdir, "between_subject.tsv")
    assert {"height_cm", "weight_kg", "bmi", "G", "omega", "zeta", "tau"} <= set(between)
    assert between[["bmi", "G", "omega", "zeta", "tau"]].notna().all().all()


def test_test_hypotheses(run_rule):
    workdir = run_rule("test_hypotheses", [f"{STATS}/{name}" for name in (
        "hypotheses.tsv", "mixed_model.tsv", "decision_rules.tsv", "margin_sensitivity.tsv")])
    hyp = read(workdir, "hypotheses.tsv")
    for column in ("hypothesis", "condition", "estimate", "ci_low", "ci_high", "p_value",
                   "verdict", "model", "test", "statistic", "n", "shapiro_p", "detail"):
        assert column in hyp
    # H3 also under both endpoint SD definitions (step.endpoint_sd; docs/statistics.md)
    variants = ("H1", "H2", "H2b", "H3", "H3 (SD pooled)", "H3 (SD within-window)")
    assert set(hyp["hypothesis"]) == set(variants)
    for column in ("verdict_previous_rule", "verdict_changed", "p_adjusted"):
        assert column in hyp
    for hypothesis in variants:
        assert set(hyp.loc[hyp["hypothesis"] == hypothesis, "condition"]) == {*CONDITIONS, "both"}
    # two participants: estimates exist, tests do not
    per_condition = hyp[hyp["condition"] != "both"]
    assert per_condition["estimate"].notna().all()
    assert per_condition["p_value"].isna().all()
    assert (hyp["verdict"] == "not tested").all()
    mixed = read(workdir, "mixed_model.tsv")
    assert mixed["reason"].str.contains("not fitted").all()
    # the operating characteristics: two participants are too few, no cohort simulated
    rules = pd.read_csv(workdir / STATS / "decision_rules.tsv", sep="\t", keep_default_na=False)
    assert list(rules.columns) == ["hypothesis", "scenario", "n_cohorts", "outcome", "share"]
    assert set(rules["hypothesis"]) == {"H1", "H2", "H3"}
    assert set(rules["scenario"]) == {"null_at_margin", "alternative"}
    assert (rules["outcome"] == "not tested").all() and (rules["n_cohorts"] == 0).all()
    sens = read(workdir, "margin_sensitivity.tsv")
    assert sorted(set(sens["margin_pp"])) == [3.0, 4.0, 5.0]
    assert (sens["verdict"] == "not tested").all()


def test_plot_stats(run_rule, tiny_workflow):
    # one job of the rule (its first condition; the others are the same code with another
    # wildcard, drawn by the tiny run itself)
    condition = CONDITIONS[0]
    targets = [f"{STATS}/figures/{name}_{condition}.png"
               for name in ("bdft_identification", "bdft_evaluation", "parameters",
                            "session_change")]
    extra = ()
    if not (tiny_workflow / STATS / "between_subject.tsv").exists():
        # the default DAG did not need the figure inputs: let the table rule make them first
        extra = ("--allowed-rules", "between_subject_stats", "plot_stats")
    workdir = run_rule("plot_stats", targets, extra)
    for target in targets:
        data = (workdir / target).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, target
        # the smallest text is recorded for the report (figures.common.MIN_TEXT_KEY), and the
        # rule alone draws what the whole run drew: the same bytes
        assert b"bdft-min-text-px" in data, target
        assert data == (tiny_workflow / target).read_bytes(), target
