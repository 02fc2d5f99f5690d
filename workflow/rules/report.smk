# Stage: report (see docs/ARCHITECTURE.md). One self-contained HTML page per cohort that a
# researcher reads instead of the thesis' results chapter: provenance, then identification,
# pursuit cancellation, step task, gain sweep, between-subject variability and hypotheses, each
# with its figures inlined, the cohort's numbers beside the thesis' (resources/paper) and a
# verdict. The page itself is also part of `snakemake --report` (category "Report").
# The script reads no config: every setting it shows comes through params (report_settings).


def report_settings(cohort):
    """The config keys the report shows, in the shape of the config (bdft.report.ReportContext):
    the cohort's source, the conditions (order), the model structure and its fit limits, the
    VAF and bound thresholds of the fit, the H1 threshold and alpha, on_invalid_run."""
    structure = config["model"]["structure"]
    fit = config.get("fit", {})
    stats = config.get("stats", {})
    return {
        "cohorts": {cohort: config["cohorts"][cohort]},
        "conditions": {c: {} for c in config["conditions"]},
        "model": {
            "structure": structure,
            "structures": {structure: config["model"]["structures"][structure]},
        },
        "fit": {k: fit[k] for k in ("low_vaf_pct", "bound_tolerance") if k in fit},
        "stats": {k: stats[k] for k in ("alpha", "h1_expected_reduction_pct") if k in stats},
        "on_invalid_run": config.get("on_invalid_run", "error"),
    }


def report_git_commit():
    """The workflow's git commit (with a note when tracked files have uncommitted changes)."""
    import subprocess

    def git(*args):
        return subprocess.run(
            ["git", "-C", workflow.basedir, *args], capture_output=True, text=True, timeout=20
        )

    try:
        head = git("rev-parse", "HEAD")
        if head.returncode != 0:
            return ""
        dirty = git("status", "--porcelain", "--untracked-files=no").stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""
    return head.stdout.strip() + (" (with uncommitted changes)" if dirty else "")


def report_config_digest():
    """sha256 of the whole config's canonical JSON (shown under provenance)."""
    from bdft.report import config_digest

    return config_digest(config)


rule html_report:
    input:
        unpack(report_inputs),
        validated=validated,
    output:
        html=report(
            "results/{cohort}/report/index.html",
            caption="../../report/report_index.rst",
            category="Report",
            labels={"cohort": "{cohort}", "file": "index.html"},
        ),
        gallery=report(
            "results/{cohort}/report/gallery.html",
            caption="../../report/report_index.rst",
            category="Report",
            labels={"cohort": "{cohort}", "file": "gallery.html"},
        ),
    params:
        cohort=lambda wildcards: wildcards.cohort,
        has_evaluation=lambda wildcards: has_evaluation(wildcards.cohort),
        settings=lambda wildcards: report_settings(wildcards.cohort),
        config_digest=report_config_digest(),
        git_commit=report_git_commit(),
    log:
        "results/{cohort}/logs/html_report/html_report.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    run:
        run_script("html_report", input, output, params, wildcards, log, config, rule)
