"""The whole DAG on the two-participant tiny cohort (tests/config/tiny.yaml)."""

from __future__ import annotations

import filecmp

import pandas as pd
import pytest
from conftest import snakemake

REQUIRED = {
    "identification/run_parameters.tsv": [
        "participant_id", "session", "run", "condition", "G", "omega", "zeta", "tau", "vaf"],
    "identification/model_vaf.tsv": [
        "participant_id", "session", "run", "condition", "model", "vaf"],
    "identification/models.tsv": ["level", "participant_id", "condition", "G", "omega", "zeta", "tau"],
    "identification/relative_spread.tsv": ["condition", "parameter", "relative_spread_pct"],
    "cancellation/pursuit.tsv": [
        "participant_id", "session", "run", "condition", "model", "reduction_pct", "bdft_ratio_pct"],
    "cancellation/step_endpoints.tsv": [
        "participant_id", "run", "condition", "endpoint", "cancellation", "sd_mm"],
    "cancellation/gain_sweep.tsv": ["condition", "G", "sd_mm"],
    "stats/hypotheses.tsv": [
        "hypothesis", "condition", "estimate", "ci_low", "ci_high", "p_value", "verdict"],
}


def read(workdir, name):
    return pd.read_csv(workdir / "results" / "tiny" / name, sep="\t")


@pytest.mark.parametrize("name", sorted(REQUIRED))
def test_spec_tables_have_the_required_columns(tiny_workflow, name):
    table = read(tiny_workflow, name)
    missing = set(REQUIRED[name]) - set(table.columns)
    assert not missing, f"{name} lacks {missing}"
    assert len(table) > 0


def test_identification_covers_both_participants_and_conditions(tiny_workflow):
    runs = read(tiny_workflow, "identification/run_parameters.tsv")
    # Design of Section III.E: 4 sway and 4 heave identification runs per participant.
    counts = runs.groupby(["participant_id", "condition"]).size()
    assert counts.to_dict() == {(p, c): 4 for p in ("sub-01", "sub-02") for c in ("HOR", "VER")}
    assert set(runs["session"]) == {"ses-1"}
    models = read(tiny_workflow, "identification/models.tsv")
    assert sorted(models["level"].unique()) == ["OSFA", "OSFA_lopo", "PP", "PP_lopo", "SA"]
    assert (models["level"] == "SA").sum() == 4 and (models["level"] == "OSFA").sum() == 2
    # the centres that leave each participant out: one per participant and condition
    lopo = models[models["level"] == "OSFA_lopo"]
    assert sorted(zip(lopo["participant_id"], lopo["condition"], strict=True)) == [
        (p, c) for p in ("sub-01", "sub-02") for c in ("HOR", "VER")]


def test_pursuit_cancellation_has_every_evaluation_run_and_model(tiny_workflow):
    pursuit = read(tiny_workflow, "cancellation/pursuit.tsv")
    for model in ("SA", "OSFA"):
        sub = pursuit[pursuit["model"] == model]
        # 4 pursuit runs per motion condition in the evaluation session (Section III.E).
        assert sub.groupby(["participant_id", "condition"]).size().eq(4).all()
    assert set(pursuit["session"]) == {"ses-2"}
    assert pursuit["reduction_pct"].between(-1000, 100).all()


def test_hypotheses_cover_h1_to_h3_for_both_conditions(tiny_workflow):
    hyp = read(tiny_workflow, "stats/hypotheses.tsv")
    assert {"H1", "H2", "H3"} <= set(hyp["hypothesis"])
    for h in ("H1", "H2", "H3"):
        assert {"HOR", "VER"} <= set(hyp.loc[hyp["hypothesis"] == h, "condition"])


def test_report_is_written(tiny_workflow):
    html = (tiny_workflow / "results" / "tiny" / "report" / "index.html").read_text()
    assert "<html" in html.lower() and "data:image/png;base64," in html


def test_truth_is_beside_not_inside_the_raw_directory(tiny_workflow):
    base = tiny_workflow / "results" / "tiny"
    assert (base / "truth").is_dir() and (base / "raw").is_dir()
    assert not any("truth" in p.name for p in (base / "raw").rglob("*"))


@pytest.mark.slow
def test_same_config_and_seed_give_byte_identical_tables(tiny_workflow, module_host):
    # a second run of the same config and seed in another directory and process: the shared
    # host-workflow run (tests/shared_runs.py), of the tables only (the figure rules and the
    # report, which write no table the analysis reads, do not run)
    first = sorted(p.relative_to(tiny_workflow) for p in (tiny_workflow / "results").rglob("*.tsv")
                   if "benchmarks" not in p.parts)
    second = sorted(p.relative_to(module_host) for p in (module_host / "results").rglob("*.tsv")
                    if "benchmarks" not in p.parts)
    assert set(second) <= set(first) and len(second) > 30, sorted(set(second) - set(first))
    # every table of the analysis is in the second run (the figure jobs write none)
    assert not set(first) - set(second), sorted(set(first) - set(second))
    different = [str(p) for p in second if not filecmp.cmp(tiny_workflow / p, module_host / p,
                                                           shallow=False)]
    assert not different, f"tables differ between two runs: {different}"


def test_snakemake_report_builds_with_every_stage(tiny_workflow):
    """`snakemake --report` (issue 6, item 4) after a run: every stage's category is in it."""
    out = tiny_workflow / "results" / "tiny" / "snakemake-report.html"
    proc = snakemake(tiny_workflow, "--report", str(out), cores=1)
    assert out.exists(), proc.stderr[-2000:]
    html = out.read_text(errors="replace")
    for category in ("Identification", "Pursuit cancellation", "Step task", "Report"):
        assert category in html, category
