# Stage: report (see docs/ARCHITECTURE.md). One self-contained HTML page per cohort that a
# researcher reads instead of the thesis' results chapter: provenance, then identification,
# pursuit cancellation, step task, gain sweep, between-subject variability and hypotheses, each
# with its figures inlined, the cohort's numbers beside the thesis' (resources/paper) and a
# verdict. The page itself is also part of `snakemake --report` (category "Report").
import glob as _glob

# Tables the report shows, relative to results/{cohort}/ (a table that no rule of this workflow
# can produce and that does not exist is left out; the page says "not available" instead).
REPORT_TABLES = [
    "qc/run_index.tsv",
    "qc/excluded_runs.tsv",
    "identification/run_parameters.tsv",
    "identification/model_vaf.tsv",
    "identification/models.tsv",
    "identification/relative_spread.tsv",
    "stats/correlations.tsv",
    "stats/session_change.tsv",
    "stats/hypotheses.tsv",
    "stats/mixed_model.tsv",
]
REPORT_EVALUATION_TABLES = [
    "cancellation/pursuit.tsv",
    "cancellation/step_endpoints.tsv",
    "cancellation/gain_sweep.tsv",
    "cancellation/gain_optimum.tsv",
    "cancellation/delay_sensitivity.tsv",
    "cancellation/cross_run_mean.tsv",
]
REPORT_SIMULATED_TABLES = ["validation/recovery_summary.tsv"]
REPORT_FIGURE_STAGES = ("identification", "cancellation", "stats")


def _producible(path):
    """Whether a rule of this workflow (other than html_report) can write ``path``."""
    return any(r.name != "html_report" and r.is_producer(path) for r in workflow.rules)


def _expand_figure_pattern(pattern, cohort):
    """A rule's figure output pattern for one cohort: {condition} and {participant} expanded.

    Patterns with other wildcards are skipped (their values are not known here).
    """
    names = set(re.findall(r"{(\w+)", pattern))
    if not names <= {"cohort", "condition", "participant"}:
        return []
    values = {
        "cohort": [cohort],
        "condition": conditions(),
        "participant": participants(cohort),
    }
    return expand(pattern, **{n: values[n] for n in names})


def _published_figures(stage, cohort):
    """The figures a stage publishes as pattern lists with {cohort}, or None if it publishes none.

    Looked up: ``<STAGE>_OUTPUTS``, ``<STAGE>_EVALUATION_OUTPUTS`` (only for a cohort with an
    evaluation session) and ``<STAGE>_FIGURES`` (e.g. ``STATS_FIGURES``).
    """
    g = globals()
    names = [f"{stage.upper()}_OUTPUTS", f"{stage.upper()}_FIGURES"]
    if has_evaluation(cohort):
        names.append(f"{stage.upper()}_EVALUATION_OUTPUTS")
    lists = [g[n] for n in names if isinstance(g.get(n), list | tuple)]
    if not lists:
        return None
    prefix = f"results/{cohort}/{stage}/figures/"
    files = [str(p).format(cohort=cohort) for lst in lists for p in lst]
    return [f for f in files if f.startswith(prefix) and f.endswith(".png")]


def _strip_constraints(pattern):
    """``results/{cohort,[a-z]+}/x`` -> ``results/{cohort}/x`` (rules store constrained patterns)."""
    out, depth, skipping = [], 0, False
    for ch in pattern:
        if ch == "{":
            depth += 1
            if depth == 1:
                out.append(ch)
                continue
        elif ch == "}":
            depth -= 1
            if depth == 0:
                skipping = False
                out.append(ch)
                continue
        elif ch == "," and depth == 1:
            skipping = True
        if not skipping:
            out.append(ch)
    return "".join(out)


def _rule_figures(stage, cohort):
    """Figure outputs of the workflow's rules under results/{cohort}/<stage>/figures/."""
    files = []
    for r in workflow.rules:
        for o in r.output:
            pattern = _strip_constraints(str(o))
            if pattern.startswith(f"results/{{cohort}}/{stage}/figures/") and (
                pattern.endswith(".png") or o.is_directory
            ):
                files += _expand_figure_pattern(pattern, cohort)
    return files


def report_figures(cohort):
    """Every PNG the stage rules write under results/<cohort>/<stage>/figures/.

    A stage's published pattern lists (:func:`_published_figures`) win; otherwise the figure
    outputs of the workflow's rules are used (evaluation stages skipped for a cohort without
    an evaluation session).
    """
    files = []
    for stage in REPORT_FIGURE_STAGES:
        published = _published_figures(stage, cohort)
        if published is not None:
            files += published
        elif stage != "cancellation" or has_evaluation(cohort):
            files += _rule_figures(stage, cohort)
    return sorted(set(files))


def report_inputs(wildcards):
    """Named inputs of html_report: the stage tables, the per-run fits, figures, thesis tables."""
    cohort = wildcards.cohort
    base = f"results/{cohort}"
    names = list(REPORT_TABLES)
    if has_evaluation(cohort):
        names += REPORT_EVALUATION_TABLES
    if is_simulated(cohort):
        names += REPORT_SIMULATED_TABLES
    tables = [f"{base}/{n}" for n in names]
    fits = [
        f"{base}/identification/participants/{p}_fits.tsv" for p in participants(cohort)
    ]
    return {
        "tables": [t for t in tables if _producible(t) or os.path.exists(t)],
        "fits": [f for f in fits if _producible(f) or os.path.exists(f)],
        "figures": report_figures(cohort),
        "paper": sorted(_glob.glob(os.path.join(workflow.basedir, "resources", "paper", "*.tsv"))),
    }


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
    params:
        cohort=lambda wildcards: wildcards.cohort,
        has_evaluation=lambda wildcards: has_evaluation(wildcards.cohort),
    log:
        "results/{cohort}/logs/html_report/html_report.log",
    benchmark:
        "results/{cohort}/benchmarks/html_report/html_report.tsv"
    threads: 1
    conda:
        "../envs/bdft.yaml"
    resources:
        mem_mb=1000,
        runtime=10,
    script:
        "../scripts/html_report.py"
