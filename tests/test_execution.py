"""Snakemake-native execution: what Snakemake tracks keeps results from going stale.

- every setting a job reads is a declared param: changing one config key of the schema makes
  exactly the rules that read it out of date ("Params have changed");
- an edited script makes its rule alone out of date ("Code has changed");
- an edit of the bdft package's code reruns the jobs whose scripts import the edited module
  (their param code, bdft.codeversion), a comment or docstring edit nothing;
- the workflow runs as a module of a host workflow;
- a user's cohorts are never analysed together with the default study by accident, and a
  user's mapping replaces the default (conditions can be narrowed);
- a job killed by a signal fails alone.
"""

from __future__ import annotations

import copy
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml
from conftest import REPO, SNAKEMAKE, TINY_CONFIG, snakemake

TINY = yaml.safe_load(TINY_CONFIG.read_text())
SCHEMA = json.loads((REPO / "workflow/schemas/config.schema.json").read_text())

# a participant's validation (its run index) and the identification of its batch, which checks
# the identification logs with the same per-log checks
ANALYSIS_OF_A_PARTICIPANT = {"analyse_participant", "identify_batch"}
# the identification's settings are also those of the validation rule that refits with both
# costs (simulated cohorts only); the Bode plots read the identification's tables
FIT = {"identify_batch", "cost_comparison"}
AVERAGING = {"build_models", "cost_comparison"}
RECOVERY = {"recovery_check", "cost_comparison"}
# Which rules read which setting: config key (dotted) -> rules whose params hold it. The
# report shows the whole config (its digest in the provenance), so every key is also
# html_report's. Keys left out: cohorts and run_cohorts (they define the DAG, not a job's
# settings) and power.* (the planning rules, not in the analysis DAG: they take the power
# block whole).
FIGURE_RULES = {"plot_bode", "plot_identification", "plot_cancellation", "plot_cross_run",
                "plot_stats", "run_budget", "recovery_check"}
READERS: dict[str, set[str]] = {
    "on_invalid_run": ANALYSIS_OF_A_PARTICIPANT,
    "signals.measurement_time_s": {"simulate_cohort", "analyse_participant", "identify_batch",
                                   "build_models", "cancel_evaluation",
                                   "frequency_grid", "run_budget", "scorecard"},
    # the design (its rows are the param): whatever reads a line, the simulator, and the
    # replication decision (rules scorecard and html_report)
    "signals.forcing": {"simulate_cohort", "analyse_participant", "identify_batch",
                        "build_models", "cancel_evaluation", "frequency_grid", "run_budget",
                        "scorecard"},
    "sessions.identification": {"simulate_cohort", "validate_cohort", "analyse_participant",
                                "identify_batch",
                                "cross_run_matrices", "between_subject_stats", "plot_stats"},
    "sessions.evaluation": {"simulate_cohort", "analyse_participant", "between_subject_stats",
                            "plot_stats"},
    "conditions": {"simulate_cohort", "analyse_participant", "identify_batch", "build_models",
                   "scorecard", "plot_bode",
                   "plot_identification", "cross_run_matrices", "cancel_evaluation",
                   "between_subject_stats", "test_hypotheses", "frequency_grid", "run_budget"},
    "frf.remnant_bins_each_side": {"identify_batch", "frequency_grid"},
    "frf.remnant_skip_target_harmonics": {"identify_batch", "frequency_grid"},
    "model.structure": {"plot_bode", "identify_batch", "build_models",
                        "plot_identification",
                        "cross_run_matrices", "cancel_evaluation",
                        "cost_comparison", "run_budget"},
    # the bounds: the fit's, and which parameters are at a bound for the pooled models
    "model.structures.gain_msd_delay": FIT | {"build_models", "run_budget"},
    "model.pp_min_participants": {"build_models"},
    # PP's weights for the next session and the models' intervals
    "model.pp_target": {"build_models"},
    "model.pp_change_factors": {"build_models"},
    "models.interval_confidence": {"build_models"},
    "model.structures.mass_spring_damper_delay": set(),  # not the active structure
    "fit.n_starts": FIT,
    "fit.seed": FIT,
    "fit.bound_tolerance": FIT | {"build_models", "run_budget"},
    "fit.cost": FIT,
    "fit.degenerate_median_error": FIT,
    "fit.se_mismatch": FIT,
    "fit.low_vaf_pct": AVERAGING,
    "fit.include_failed_in_averages": AVERAGING,
    "step.dwell_s": {"simulate_cohort", "analyse_participant", "plot_cancellation"},
    "step.endpoint_window_s": {"simulate_cohort", "analyse_participant"},
    "step.endpoint_sd": {"cancel_evaluation"},
    "cancellation.gain_sweep_points": {"cancel_evaluation"},
    "cancellation.gain_sweep_max_factor": {"cancel_evaluation"},
    "cancellation.delay_mismatch_ms": {"cancel_evaluation"},
    "cancellation.adaptive_forgetting": {"cancel_evaluation"},
    "cancellation.colour_scale_pct": {"plot_cross_run"},
    # which OSFA and PP centres cancel a participant (leave-one-participant-out by default)
    "cancellation.centres": {"cancel_evaluation", "cross_run_matrices", "run_budget"},
    "hypotheses.h1_expected_reduction_pct": {"test_hypotheses", "scorecard"},
    "hypotheses.h1_margin_pp": {"test_hypotheses", "scorecard"},
    "hypotheses.h2b_margin_pp": {"test_hypotheses", "scorecard"},
    "hypotheses.min_participants": {"test_hypotheses", "scorecard"},
    # the decision rules: margins, their sensitivity and the simulated cohorts
    "hypotheses.h2_margin_pp": {"test_hypotheses", "scorecard"},
    "hypotheses.h3_margin_pp": {"test_hypotheses", "scorecard"},
    "hypotheses.margin_sensitivity_pp": {"test_hypotheses", "scorecard"},
    "hypotheses.decision_cohorts": {"test_hypotheses", "scorecard"},
    "run_budget.max_draws": {"run_budget"},
    "run_budget.seed": {"run_budget"},
    "run_budget.tolerance_pp": {"run_budget"},
    "run_budget.confidence": {"run_budget"},
    "run_budget.n_bootstrap": {"run_budget"},
    "stats.alpha": {"test_hypotheses", "between_subject_stats"},
    # the bootstraps of Table 4 and Table 3 (build_models) and of the hypotheses
    "stats.n_bootstrap": {"test_hypotheses", "build_models", "between_subject_stats"},
    "stats.seed": {"test_hypotheses", "build_models", "between_subject_stats"},
    "validation.recovery_thresholds": {"recovery_check"},
    "validation.recovery_p95_limits.G": {"recovery_check"},
    "validation.recovery_p95_limits.omega": {"recovery_check"},
    "validation.recovery_p95_limits.zeta": {"recovery_check"},
    "validation.recovery_p95_limits.tau": {"recovery_check"},
    "validation.gross_error.G": RECOVERY,
    "validation.gross_error.omega": RECOVERY,
    "validation.gross_error.zeta": RECOVERY,
    "validation.gross_error.tau": RECOVERY,
    "validation.gross_z": RECOVERY,
    "validation.stop_on_gross_failure": {"recovery_check"},
    "validation.confidence": RECOVERY,
    "validation.coverage_band": {"recovery_check"},
    "validation.pseudo_truth.draws": {"pseudo_truth"},
    "validation.pseudo_truth.seed": {"pseudo_truth"},
    "qc.screen_width_mm": ANALYSIS_OF_A_PARTICIPANT,
    "qc.screen_height_mm": ANALYSIS_OF_A_PARTICIPANT,
    "qc.max_abs_accel": ANALYSIS_OF_A_PARTICIPANT,
    "qc.time_rtol": ANALYSIS_OF_A_PARTICIPANT,
    # issue 12: the tolerant QC, the plausibility checks, the OSFA of diagnosed participants
    "qc.max_liftoff_s": ANALYSIS_OF_A_PARTICIPANT,
    "qc.max_liftoff_fraction": ANALYSIS_OF_A_PARTICIPANT,
    "qc.max_edge_fraction": ANALYSIS_OF_A_PARTICIPANT,
    "qc.edge_margin_mm": ANALYSIS_OF_A_PARTICIPANT,
    "qc.min_disturbance_power_share": ANALYSIS_OF_A_PARTICIPANT,
    "models.osfa_exclude_diagnosed": {"build_models"},
    "diagnostics.flip_phase_deg": {"identify_batch"},
    "diagnostics.flip_target_correlation": {"identify_batch"},
    "diagnostics.gain_factor": {"identify_batch"},
    "diagnostics.max_tau_s": {"identify_batch"},
    "diagnostics.lowest_lines": {"identify_batch"},
    # the batches of a large cohort (tests/test_batching.py): the tiny cohort is not batched
    "batching.above": set(),
    "batching.size": set(),
    # every figure rule writes its formats and fits its print width; the report copies the
    # other formats into report/figures
    "figures.formats": FIGURE_RULES | {"html_report"},
    "figures.print_width_mm.single": FIGURE_RULES,
    "figures.print_width_mm.double": FIGURE_RULES,
    "figures.min_print_pt": FIGURE_RULES,
}
# the figure rules whose files the report's pages link (common.smk REPORT_FIGURE_RULES)
REPORT_FIGURE_RULES = {"plot_identification", "plot_bode", "plot_cross_run", "run_budget",
                       "plot_cancellation", "plot_stats"}
INACTIVE = {"model.structures.mass_spring_damper_delay"}
# settings that add declared outputs (each further figure format is a file of every figure rule)
ADDS_OUTPUTS = {"figures.formats"}
# settings in the names of a simulated cohort's raw files (the session labels): the simulation
# writes other files
RENAMES_RAW_FILES = {"sessions.identification", "sessions.evaluation"}
# how the participants' analysis is divided into jobs: no result and no report depends on it
EXECUTION = {"batching.above", "batching.size"}
NOT_JOB_SETTINGS = ("cohorts", "run_cohorts", "power")


def schema_keys(schema: dict, prefix: str = "") -> list[tuple[str, dict]]:
    """Every setting of the schema as (dotted key, its schema): the leaves, and the mappings
    that are set as a whole (a default with properties of their own: conditions, structures)."""
    keys = []
    for name, sub in (schema.get("properties") or {}).items():
        key = f"{prefix}{name}"
        if not prefix and name in NOT_JOB_SETTINGS:
            continue
        if sub.get("type") == "object" and "properties" in sub and key != "validation.recovery_thresholds":
            keys += schema_keys(sub, f"{key}.")
        elif sub.get("type") == "object" and isinstance(sub.get("default"), dict) and sub["default"] \
                and key == "model.structures":
            keys += [(f"{key}.{s}", sub) for s in sub["default"]]
        else:
            keys.append((key, sub))
    return keys


def changed_value(key: str, sub: dict, current):
    """A valid value of the setting other than ``current``."""
    if key == "conditions":
        return {"HOR": current["HOR"]}
    if key == "figures.formats":
        return [*current, "svg"]
    if key == "signals.forcing":  # another design file: Table 1 with k = 6 as printed
        return str(REPO / "resources" / "design" / "table1_forcing_as_printed.tsv")
    if key.startswith("model.structures."):
        spec = copy.deepcopy(current)
        spec["upper"][-1] = 0.05 if spec["upper"][-1] != 0.05 else 0.5  # the delay's bound
        return spec
    if "enum" in sub:
        return next(v for v in sub["enum"] if v != current)
    if sub.get("type") == "boolean":
        return not current
    if sub.get("type") == "integer":
        return current + 1
    if sub.get("type") == "number":
        bounded_above = "maximum" in sub or "exclusiveMaximum" in sub
        return current * 0.999 if bounded_above else current * 1.25
    if sub.get("type") == "string":
        return "ses-9"
    if sub.get("type") == "array":
        return [*current[:-1], current[-1] + 1]
    if sub.get("type") == "object":
        return {k: v * 2 for k, v in current.items()}
    raise AssertionError(f"no changed value for {key} ({sub})")


def effective_config() -> dict:
    """The tiny config with the schema's defaults filled in (what the jobs ran with)."""
    from snakemake.utils import validate

    config = copy.deepcopy(TINY)
    validate(config, str(REPO / "workflow/schemas/config.schema.json"))
    # the schema's defaults arrive as OrderedDict (Snakemake reads JSON so): plain dicts, in order
    return json.loads(json.dumps(config))


def get_key(config: dict, key: str):
    node = config
    for part in key.split("."):
        node = node[part]
    return node


def set_key(config: dict, key: str, value) -> dict:
    config = copy.deepcopy(config)
    *path, last = key.split(".")
    node = config
    for part in path:
        node = node[part]
    node[last] = value
    return config


def rules_with_changed_params(stdout: str) -> set[str]:
    """Rules of a dry run's listing scheduled because their params changed."""
    rules, current = set(), None
    for line in stdout.splitlines():
        if line.startswith(("rule ", "localrule ")):
            current = line.split()[1].rstrip(":")
        elif line.strip().startswith("reason:") and "Params have changed" in line and current:
            rules.add(current)
    return rules


def test_every_schema_setting_has_its_readers_listed():
    keys = {k for k, _ in schema_keys(SCHEMA)}
    assert keys == set(READERS), (
        f"settings without readers in READERS: {sorted(keys - set(READERS))}; "
        f"READERS keys not in the schema: {sorted(set(READERS) - keys)}")


@pytest.fixture(scope="module")
def upstream(tiny_workflow) -> dict[str, set[str]]:
    """rule -> every rule upstream of it in the tiny workflow's rule graph."""
    dot = snakemake(tiny_workflow, "--rulegraph").stdout
    names = dict(re.findall(r'^\s*(\d+)\[label = "(\w+)"', dot, flags=re.M))
    parents: dict[str, set[str]] = {n: set() for n in names.values()}
    for a, b in re.findall(r"^\s*(\d+) -> (\d+)", dot, flags=re.M):
        parents[names[b]].add(names[a])

    def ancestors(rule, seen=None):
        seen = set() if seen is None else seen
        for p in parents.get(rule, ()):
            if p not in seen:
                seen.add(p)
                ancestors(p, seen)
        return seen

    return {rule: ancestors(rule) for rule in parents}


def changed_config(key: str) -> dict:
    """The tiny config with the schema's defaults filled in and ``key`` changed."""
    config = effective_config()
    sub = dict(schema_keys(SCHEMA))[key]
    return set_key(config, key, changed_value(key, sub, get_key(config, key)))


@pytest.fixture(scope="module")
def settings_matrix(tiny_workflow, tmp_path_factory) -> dict[str, dict]:
    """key -> the dry run (``--rerun-triggers params``) on the tiny run with that key changed.

    All dry runs in one process (tests/dry_runs.py): the same DAG and reasons as one
    ``snakemake --dry-run`` per key, without a Snakemake start for each.
    """
    folder = tmp_path_factory.mktemp("settings_matrix")
    spec = []
    for i, key in enumerate(sorted(READERS)):
        path = folder / f"changed_{i:02d}.yaml"
        # key order kept: Snakemake compares params by their text, so a reordered mapping
        # differs
        path.write_text(yaml.safe_dump(changed_config(key), sort_keys=False))
        spec.append({"workdir": str(tiny_workflow), "configfile": str(path),
                     "rerun_triggers": ["params"]})
    (folder / "spec.json").write_text(json.dumps(spec))
    proc = subprocess.run([sys.executable, str(REPO / "tests" / "dry_runs.py"),
                           str(folder / "spec.json"), str(folder / "result.json")],
                          capture_output=True, text=True,
                          env=dict(os.environ, PYTHONHASHSEED="0", MPLBACKEND="Agg"))
    assert proc.returncode == 0, proc.stderr[-6000:]
    results = json.loads((folder / "result.json").read_text())
    return dict(zip(sorted(READERS), results, strict=True))


@pytest.mark.xdist_group("settings_matrix")
@pytest.mark.parametrize("key", sorted(READERS))
def test_a_changed_setting_reruns_exactly_the_rules_that_read_it(settings_matrix, upstream, key):
    """A dry run gives a job the reason "Params have changed" unless an upstream job reruns
    anyway (then the reason is its updated input): so the rules so marked must be exactly the
    readers of the key that have no other reader upstream."""
    result = settings_matrix[key]
    assert result["error"] is None, result["error"]
    if key in ADDS_OUTPUTS:
        # another format is another declared output: every figure rule reruns for its
        # missing files, and so do the report folder's copies of them (rules
        # report_files_<figure rule>) and the report, which links them
        missing = {job["rule"] for job in result["jobs"]
                   if "Missing output files" in job["reason"]}
        copies = {r for r in missing if r.startswith("report_files_")}
        assert missing - copies == READERS[key] - {"html_report"} & set(upstream), result["jobs"]
        assert copies == {f"report_files_{r}" for r in READERS[key] & REPORT_FIGURE_RULES}, copies
        assert "html_report" in {job["rule"] for job in result["jobs"]}
        return
    marked = {job["rule"] for job in result["jobs"] if "Params have changed" in job["reason"]}
    # the report shows every setting but the inactive model structure's (only the active
    # structure's bounds are in its provenance)
    readers = READERS[key] | ({"html_report"} if key not in INACTIVE | EXECUTION else set())
    in_dag = {r for r in readers if r in upstream}
    if key in RENAMES_RAW_FILES:
        # the simulation's files have other names: it reruns for them (missing), and there is
        # no record of them whose params could be compared, so the readers below it are the
        # first whose params changed
        missing = {job["rule"] for job in result["jobs"]
                   if "Missing output files" in job["reason"]}
        assert "simulate_cohort" in missing, result["jobs"]
        in_dag -= {"simulate_cohort"}
    first = {r for r in in_dag if not (upstream[r] & in_dag)}
    assert marked == first
    assert in_dag or not readers, f"no reader of {key} in the tiny workflow"


@pytest.mark.xdist_group("settings_matrix")  # the matrix's worker: it is computed once
def test_the_settings_matrix_sees_what_the_command_line_sees(tiny_workflow, tmp_path,
                                                             settings_matrix):
    """The one-process dry runs mark the same rules as ``snakemake --dry-run`` (one key)."""
    key = "fit.n_starts"
    path = tmp_path / "changed.yaml"
    path.write_text(yaml.safe_dump(changed_config(key), sort_keys=False))
    proc = snakemake(tiny_workflow, "--dry-run", "--rerun-triggers", "params", configfile=path)
    marked = {job["rule"] for job in settings_matrix[key]["jobs"]
              if "Params have changed" in job["reason"]}
    assert rules_with_changed_params(proc.stdout) == marked
    assert marked  # fit.n_starts has readers in the tiny workflow


def repository_copy(destination: Path) -> Path:
    """The tracked files of this working tree (as a clean clone would have them)."""
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=REPO,
                           capture_output=True, text=True, check=True).stdout.split()
    for name in files:
        if (REPO / name).is_file():
            (destination / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / name, destination / name)
    return destination


def run(cmd: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONHASHSEED="0", MPLBACKEND="Agg", SOURCE_DATE_EPOCH="1700000000")
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, env=env)


@pytest.mark.slow
def test_an_edited_script_makes_its_rule_alone_out_of_date(tiny_workflow, tmp_path):
    copy_dir = repository_copy(tmp_path / "repo")
    script = copy_dir / "workflow/scripts/cancel_evaluation.py"
    script.write_text(script.read_text() + "\n# an edit\n")
    proc = run([SNAKEMAKE, "--snakefile", str(copy_dir / "Snakefile"), "--directory",
                str(tiny_workflow), "--configfile", str(TINY_CONFIG), "--list-changes", "code"],
               tiny_workflow)
    assert proc.returncode == 0, proc.stderr
    changed = {line.strip() for line in proc.stdout.splitlines() if line.startswith("results/")}
    assert changed == {f"results/tiny/cancellation/{name}.tsv"
                       for name in ("pursuit", "delay_sensitivity", "pursuit_psd",
                                    "bdft_sessions", "step_endpoints", "gain_sweep",
                                    "gain_optimum", "step_trace")}


# --- the package's code (bdft.codeversion; every script rule's param code) ------------------

RULE_LINE = re.compile(r"^( *)rule (\w+):$")


def rule_blocks(text: str) -> list[tuple[str, str]]:
    """(name, body) of every ``rule NAME:`` of a rule file, also of a rule defined in a loop
    (indented): its body the lines indented deeper, with the rule's own indent removed."""
    lines = text.splitlines()
    blocks = []
    for i, line in enumerate(lines):
        m = RULE_LINE.match(line)
        if m is None:
            continue
        indent = len(m.group(1))
        body = []
        for following in lines[i + 1:]:
            if following.strip() and len(following) - len(following.lstrip()) <= indent:
                break
            body.append(following[indent:])
        blocks.append((m.group(2), "\n".join(body) + "\n"))
    return blocks


def rule_scripts() -> dict[str, str]:
    """rule -> its script (``script:``) for every rule of workflow/rules; asserts that each
    such rule declares the param ``code=code_digest(<the same script>)``."""
    scripts = {}
    for path in sorted((REPO / "workflow/rules").glob("*.smk")):
        for name, body in rule_blocks(path.read_text()):
            script = re.search(r'^    script:\n\s+"([^"]+)"', body, flags=re.M)
            if script is None:
                continue
            code = re.findall(r'^        code=code_digest\("([^"]+)"\),$', body, flags=re.M)
            assert code == [script.group(1)], f"rule {name} ({path.name}): no param code of its script"
            scripts[name] = script.group(1)
    return scripts


def test_every_script_rule_declares_its_code():
    scripts = rule_scripts()
    assert {"identify_batch", "analyse_participant", "cost_comparison", "html_report",
            "validation_complete", "simulate_cohort", "import_participant",
            "report_files"} <= set(scripts)


# An edit of bdft/fit.py that changes its code, and one that changes only comments, a docstring
# and the formatting.
FIT_EDITS = {
    "code": lambda text: text + "\n\ndef _added_by_a_test():\n    return 1\n",
    "comment": lambda text: "# an added comment\n" + text.replace('"""', '"""Edited: ', 1)
    + "\n\n# a trailing comment\n",
}


def package_overlay(destination: Path, edit) -> Path:
    """A tree shaped as this repository whose workflow/bdft is a copy of the package with
    ``edit`` applied to fit.py, everything else linked to the repository (the package reads
    resources/ and workflow/schemas/ relative to itself); returns its workflow/, to put first
    on PYTHONPATH: then the Snakefile (the repository's) imports that bdft, and its code
    digests are of it. The repository's fit.py is never written."""
    (destination / "workflow").mkdir(parents=True)
    for entry in REPO.iterdir():
        if entry.name not in ("workflow", ".git"):
            (destination / entry.name).symlink_to(entry)
    for entry in (REPO / "workflow").iterdir():
        if entry.name != "bdft":
            (destination / "workflow" / entry.name).symlink_to(entry)
    shutil.copytree(REPO / "workflow/bdft", destination / "workflow/bdft",
                    ignore=shutil.ignore_patterns("__pycache__"))
    fit = destination / "workflow/bdft/fit.py"
    fit.write_text(edit(fit.read_text()))
    return destination / "workflow"


def test_an_edit_of_the_package_reruns_the_jobs_that_import_it(tiny_workflow, upstream,
                                                               tmp_path):
    """On the up-to-date tiny run, with the package's fit.py edited (an overlay, see
    package_overlay): a code edit schedules the jobs whose scripts import bdft.fit (directly
    or through other bdft modules: identify_batch, analyse_participant, cost_comparison ...)
    and what is downstream of them, nothing else; the first of them with the reason that
    their param code changed, and every one of them has that param changed (the code alone).
    A comment and docstring edit schedules nothing. Snakemake's default rerun triggers."""
    from bdft import codeversion

    triggers = ["mtime", "params", "input", "software_env", "code"]
    procs = {}
    for name, edit in FIT_EDITS.items():
        overlay = package_overlay(tmp_path / name, edit)
        spec = [{"workdir": str(tiny_workflow), "configfile": str(TINY_CONFIG),
                 "rerun_triggers": triggers, "params_changes": True}]
        (tmp_path / f"{name}.json").write_text(json.dumps(spec))
        env = dict(os.environ, PYTHONHASHSEED="0", MPLBACKEND="Agg",
                   PYTHONPATH=os.pathsep.join([str(overlay), os.environ.get("PYTHONPATH", "")]))
        procs[name] = subprocess.Popen(
            [sys.executable, str(REPO / "tests/dry_runs.py"), str(tmp_path / f"{name}.json"),
             str(tmp_path / f"{name}.result.json")], env=env, stderr=subprocess.PIPE, text=True)
    results = {}
    for name, proc in procs.items():
        _, stderr = proc.communicate()
        assert proc.returncode == 0, stderr[-6000:]
        results[name] = json.loads((tmp_path / f"{name}.result.json").read_text())
    for result in results["code"] + results["comment"]:
        assert result["error"] is None, result["error"]

    # a comment-only edit: nothing to do, no param changed
    assert results["comment"][0]["jobs"] == []
    assert results["comment"][0]["params_changes"] == []

    dry = results["code"][0]
    scripts = rule_scripts()
    rules_dir = REPO / "workflow/rules"
    importers = {rule for rule, script in scripts.items() if rule in upstream
                 and "bdft.fit" in codeversion.imported_modules(str(rules_dir / script))}
    assert {"identify_batch", "analyse_participant", "cost_comparison"} <= importers
    scheduled = {job["rule"] for job in dry["jobs"]}
    assert importers <= scheduled
    # nothing else: whatever else is scheduled is downstream of an importer
    assert all(upstream[r] & importers for r in scheduled - importers - {"all"}), scheduled
    # the first importers (no other upstream) give the reason: the param code changed
    first = {r for r in importers if not (upstream[r] & importers)}
    marked = {}
    for job in dry["jobs"]:
        if "Params have changed" in job["reason"]:
            marked.setdefault(job["rule"], []).append(job["reason"])
    assert set(marked) == first
    # the participants' analysis, upstream of the identification (which waits for its
    # validation): the identification's own code change is in its params (below)
    assert "analyse_participant" in first
    for rule, reasons in marked.items():
        for reason in reasons:
            script = re.escape(os.path.basename(scripts[rule]))
            assert re.search(rf"now: 'code [0-9a-f]{{16}}: {script} and \d+ bdft modules'",
                             reason), reason
    # every importer's params changed (the code alone), those rerun for an updated input too
    changed = {}
    for job in dry["params_changes"]:
        changed.setdefault(job["rule"], []).append(job["change"])
    assert set(changed) == importers
    for rule, changes in changed.items():
        script = re.escape(os.path.basename(scripts[rule]))
        for change in changes:
            assert re.fullmatch(rf".*before: 'code [0-9a-f]{{16}}: {script} and \d+ bdft modules'"
                                rf" now: 'code [0-9a-f]{{16}}: {script} and \d+ bdft modules' ",
                                change), change


@pytest.mark.slow
def test_the_workflow_runs_as_a_module_of_a_host_workflow(tiny_workflow, module_host):
    """The tiny config as a module of a host workflow (tests/shared_runs.py, the module's
    tables): every table as in the plain run, the thesis' files of resources/paper found
    through the module, and the host's default target would draw the figures and the report."""
    host = module_host
    tables = sorted(p.relative_to(tiny_workflow) for p in (tiny_workflow / "results").rglob("*.tsv")
                    if "benchmarks" not in p.parts)
    assert len(tables) > 30
    for table in tables:
        assert (host / table).read_bytes() == (tiny_workflow / table).read_bytes(), table
    # the thesis values of resources/paper were found: the scorecard compares with them
    scorecard = pd.read_csv(host / "results/tiny/report/scorecard.tsv", sep="\t")
    assert scorecard["thesis_value"].notna().all()
    dry = run([SNAKEMAKE, "--cores", "2", "--nolock", "--dry-run"], host)
    assert dry.returncode == 0 and "bdft_html_report" in dry.stdout, dry.stdout[-3000:]


def dry_run_targets(config: dict, tmp_path: Path) -> tuple[str, str]:
    path = tmp_path / "user.yaml"
    path.write_text(yaml.safe_dump(config))
    proc = snakemake(tmp_path / "work", "--dry-run", configfile=path)
    return proc.stdout, proc.stderr


def test_a_users_cohort_is_analysed_alone(tmp_path, tiny_workflow):
    raw = tiny_workflow / "results/tiny/raw"
    stdout, stderr = dry_run_targets({"cohorts": {"mine": {"raw_dir": str(raw)}}}, tmp_path)
    assert "results/mine/report/index.html" in stdout
    assert "khoshnewiszadeh2020" not in stdout + stderr
    assert "bdft: cohorts mine from your config" in stdout + stderr


def test_settings_without_cohorts_apply_to_the_default_study(tmp_path):
    stdout, stderr = dry_run_targets({"fit": {"n_starts": 5}}, tmp_path)
    assert "results/khoshnewiszadeh2020/report/index.html" in stdout
    assert "bdft: cohorts khoshnewiszadeh2020 from the default study of config.yaml" in stdout + stderr


def test_a_users_conditions_replace_the_default(tmp_path, tiny_workflow):
    raw = tiny_workflow / "results/tiny/raw"
    config = {"cohorts": {"mine": {"raw_dir": str(raw)}},
              "conditions": {"HOR": TINY.get("conditions", {}).get("HOR") or {
                  "motion_axis": "y", "acceleration": "accel_y", "input": "touch_y",
                  "target": "target_y"}}}
    stdout, _ = dry_run_targets(config, tmp_path)
    assert "figures/HOR/" in stdout and "figures/VER/" not in stdout
    assert "fig6_bode_VER" not in stdout


@pytest.mark.slow
def test_a_killed_job_fails_alone(tiny_workflow, tmp_path):
    """kill -9 of one participant's job: that job fails with its signal, the other
    participant's job completes (--keep-going), and Snakemake names the failed job."""
    work = tmp_path / "work"
    shutil.copytree(tiny_workflow / "results/tiny/raw", work / "raw")
    config = tmp_path / "kill.yaml"
    config.write_text(yaml.safe_dump({"cohorts": {"k": {"raw_dir": str(work / "raw")}}}))
    cmd = [SNAKEMAKE, "--snakefile", str(REPO / "Snakefile"), "--directory", str(work),
           "--configfile", str(config), "--cores", "2", "--keep-going", "--nolock",
           "results/k/qc/participants/sub-01.tsv", "results/k/qc/participants/sub-02.tsv"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, MPLBACKEND="Agg"))
    # the job of sub-01 is the process that has sub-01's job log open (it opens it first)
    log = work / "results/k/logs/analyse_participant/sub-01.log"
    victim, deadline = None, time.monotonic() + 120
    while victim is None and time.monotonic() < deadline and proc.poll() is None:
        for pid in filter(str.isdigit, os.listdir("/proc")):
            if _opens(pid, log):
                victim = int(pid)
                break
        time.sleep(0.01)
    assert victim is not None, "the job of sub-01 was not seen running"
    os.kill(victim, signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode != 0
    assert (work / "results/k/qc/participants/sub-02.tsv").exists()
    assert not (work / "results/k/qc/participants/sub-01.tsv").exists()
    assert "Error in rule analyse_participant" in stderr and "participant=sub-01" in stderr
    assert "-9" in stderr or "SIGKILL" in stderr or "signal 9" in stderr


def _opens(pid: str, path: Path) -> bool:
    """Whether process ``pid`` has ``path`` open."""
    try:
        return any(os.readlink(f"/proc/{pid}/fd/{fd}") == str(path)
                   for fd in os.listdir(f"/proc/{pid}/fd"))
    except OSError:
        return False
