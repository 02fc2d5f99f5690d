"""Never stale (issue 23): on a raw cohort, whatever a user changes is caught by the first run.

One raw cohort (two participants' simulated logs, copied), analysed to its tables, then changed the ways a
lab changes a cohort; after each change one run (the replaced log, the edited table and the
deleted result share theirs), then a dry run that has nothing to do:

- every result file is a declared output (``--list-untracked`` lists none under
  ``results/<cohort>/`` but logs and benchmarks);
- an evaluation log replaced and ``participants.tsv`` edited in one go: the cancellation
  tables change in that same run;
- a deleted identification table reruns the job that writes it;
- a removed participant leaves every aggregate (removed in the change that adds another to a
  copy of its own: conftest.arrival_and_departure, whose arrival test_incremental checks);
- a participant with logs but no row in participants.tsv stops the run with a message naming
  the table, and nothing is identified for its batch.
"""

from __future__ import annotations

import gzip
import hashlib
import shutil
from pathlib import Path

import pandas as pd
import pytest
from conftest import ARRIVES, LEAVES, STAYS, copy_raw_lab, copy_results, snakemake
from test_incremental import parse_dry_run

pytestmark = pytest.mark.xdist_group("never_stale")


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def nothing_to_do(work: Path, config: Path) -> list[str]:
    """The jobs a dry run would run (none when the results are up to date), with reasons."""
    jobs = parse_dry_run(snakemake(work, "tables", "--dry-run", configfile=config).stdout)
    return [f"{j['rule']} {j['wildcards']}: {j['reason']}" for j in jobs]


@pytest.fixture(scope="module")
def cohort(raw_lab_run, tmp_path_factory):
    """The shared raw cohort ``lab`` (two participants of a simulated cohort, analysed to its
    tables; tests/shared_runs.py), copied for this module's changes."""
    return copy_raw_lab(raw_lab_run, tmp_path_factory.mktemp("never_stale") / "lab")


def test_every_result_file_is_a_declared_output(cohort):
    listed = snakemake(cohort["work"], "tables", "--list-untracked",
                       configfile=cohort["config"]).stdout.split()
    results = [f for f in listed if f.startswith("results/lab/")
               and not f.startswith(("results/lab/logs/", "results/lab/benchmarks/"))]
    assert not results, f"result files no job declares: {results}"
    assert not nothing_to_do(cohort["work"], cohort["config"])


@pytest.fixture(scope="module")
def changed(cohort):
    """Three changes a lab makes, caught by one run of ``tables``: an evaluation log replaced,
    ``participants.tsv`` edited, and an identification table deleted. Returns the dry run
    before that run (its jobs), and the digests and bytes before and after it.

    The replaced log is of the evaluation day and the edited cell (age) is read by no
    identification, so the deleted fits table is missing for its own reason alone: its job
    must be scheduled as "Missing output files" and write the same bytes again (one run for
    both checks: each run of the tables costs about 15 CPU-s)."""
    raw, work, config, results = (cohort[k] for k in ("raw", "work", "config", "results"))
    pursuit = results / "cancellation/pursuit.tsv"
    fits = results / "identification/batches/n0_fits.tsv"
    state = {"pursuit_before": digest(pursuit), "fits_before": fits.read_bytes()}
    # an evaluation log replaced: the touch of a pursuit run with motion, 2 % smaller (still
    # on the screen)
    log = sorted((raw / "sub-02/ses-2/beh").glob("*task-pursuit_acq-y_run-*_beh.tsv.gz"))[0]
    table = pd.read_csv(log, sep="\t")
    table["touch_y"] = (table["touch_y"] * 0.98).round(4)
    with gzip.open(log, "wt") as fh:
        table.to_csv(fh, sep="\t", index=False)
    # and participants.tsv edited in the same go (another participant's age)
    people = pd.read_csv(raw / "participants.tsv", sep="\t", dtype=str, keep_default_na=False)
    people.loc[people["participant_id"] == "sub-01", "age"] = "41"
    people.to_csv(raw / "participants.tsv", sep="\t", index=False)
    # and a result deleted
    fits.unlink()
    dry = snakemake(work, "tables", "--dry-run", configfile=config)
    state["dry_run"], state["dry_run_text"] = parse_dry_run(dry.stdout), dry.stdout[-3000:]
    snakemake(work, "tables", configfile=config)
    state["pursuit_after"], state["fits_after"] = digest(pursuit), fits.read_bytes()
    state["left"] = nothing_to_do(work, config)
    return state


def test_a_replaced_log_and_an_edited_table_are_caught_by_the_first_run(changed):
    assert changed["pursuit_after"] != changed["pursuit_before"]
    assert not changed["left"]


def test_a_deleted_result_reruns_its_job(changed):
    target = "results/lab/identification/batches/n0_fits.tsv"
    reasons = [j["reason"] for j in changed["dry_run"]
               if (j["rule"], j["wildcards"].get("batch")) == ("identify_batch", "n0")]
    assert reasons, changed["dry_run_text"]
    # scheduled because the file is missing (not only because its inputs were rewritten)
    missing = reasons[0].partition("Missing output files: ")[2].split(";")[0].split(", ")
    assert target in missing, reasons
    assert changed["fits_after"] == changed["fits_before"]  # the same identification again
    assert not changed["left"]


def test_a_removed_participant_leaves_every_aggregate(arrival_and_departure):
    # sub-02 leaves in the same change as sim3's sub-03 arrives (conftest.arrival_and_departure;
    # test_incremental checks the arrival)
    lab = arrival_and_departure
    assert lab["participants"] == [STAYS, LEAVES]
    assert not lab["left"]
    for table in ("qc/run_index.tsv", "identification/run_parameters.tsv",
                  "identification/models.tsv", "identification/batches/n0_fits.tsv",
                  "cancellation/pursuit.tsv"):
        ids = set(pd.read_csv(lab["results"] / table, sep="\t", dtype=str)["participant_id"])
        assert LEAVES not in ids, table
        assert {STAYS, ARRIVES} <= ids, (table, ids)  # models.tsv also has the cohort's "all"


def test_an_unlisted_participant_stops_the_run_before_its_batch_is_identified(cohort,
                                                                               sim3_raw):
    raw, work, config, results = (cohort[k] for k in ("raw", "work", "config", "results"))
    shutil.copytree(sim3_raw / ARRIVES, raw / ARRIVES)  # its logs, but no table row
    fits = results / "identification/batches/n0_fits.tsv"
    before = fits.stat().st_mtime_ns
    proc = snakemake(work, "tables", configfile=config, check=False)
    assert proc.returncode != 0
    log = (results / f"logs/analyse_participant/{ARRIVES}.log").read_text()
    assert f"participant {ARRIVES} has logs but is not listed in" in log
    assert "participants.tsv" in log
    assert not (results / f"qc/participants/{ARRIVES}.tsv").exists()
    assert fits.stat().st_mtime_ns == before  # its batch was not identified again


# --- a simulated cohort: its raw logs and the report's figure copies are declared outputs ---


def test_no_file_of_a_simulated_cohort_is_untracked(tiny_workflow):
    """The whole DAG of the shared tiny run (its raw logs, truth, tables, figures and the
    report's folder): ``--list-untracked`` lists nothing under results/tiny/ but logs and
    benchmarks."""
    listed = snakemake(tiny_workflow, "--list-untracked").stdout.split()
    results = [f for f in listed if f.startswith("results/tiny/")
               and not f.startswith(("results/tiny/logs/", "results/tiny/benchmarks/"))]
    assert not results, f"result files no job declares: {results[:20]}"
    # the files the gallery links are there, as declared outputs of their own rule
    gallery = sorted((tiny_workflow / "results/tiny/report/figures").rglob("*.png"))
    assert gallery, "no figure in report/figures"


def test_a_deleted_raw_log_reruns_the_simulation(tiny_workflow, tmp_path):
    """A raw log of a simulated cohort deleted (in a copy of the tiny run): the simulation is
    scheduled for it, and run (for that file alone: the simulation's job only) it writes the
    same bytes again; then that target has nothing to do."""
    copy_results(tiny_workflow, tmp_path)
    rel = "results/tiny/raw/sub-02/ses-2/beh"
    log = sorted((tmp_path / rel).glob("*_task-step_acq-y_run-*_beh.tsv.gz"))[0]
    original = (tiny_workflow / rel / log.name).read_bytes()
    log.unlink()
    target = str(log.relative_to(tmp_path))
    jobs = parse_dry_run(snakemake(tmp_path, target, "--dry-run").stdout)
    assert [(j["rule"], j["reason"]) for j in jobs] == [
        ("simulate_cohort", f"Missing output files: {target}")], jobs
    # the whole default target: the simulation and everything downstream of it
    everything = parse_dry_run(snakemake(tmp_path, "--dry-run").stdout)
    assert "simulate_cohort" in {j["rule"] for j in everything}
    assert "html_report" in {j["rule"] for j in everything}
    snakemake(tmp_path, target)
    assert log.read_bytes() == original
    assert not parse_dry_run(snakemake(tmp_path, target, "--dry-run").stdout)


def test_a_deleted_report_copy_reruns_its_copy_job(tiny_workflow, tmp_path):
    """A file of report/figures deleted (in a copy of the tiny run): the job of the rule that
    places it is scheduled for it."""
    copy_results(tiny_workflow, tmp_path)
    copy = sorted((tmp_path / "results/tiny/report/figures").rglob("*.png"))[0]
    copy.unlink()
    jobs = parse_dry_run(snakemake(tmp_path, "--dry-run").stdout)
    missing = [j for j in jobs if j["reason"].startswith("Missing output files")]
    assert [j["rule"] for j in missing] == ["report_files_plot_bode"], missing
    assert str(copy.relative_to(tmp_path)) in missing[0]["reason"]
    assert "html_report" in {j["rule"] for j in jobs}
