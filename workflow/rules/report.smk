# Stage: report (see docs/ARCHITECTURE.md). One self-contained HTML page per cohort that a
# researcher reads instead of the thesis' results chapter: provenance, then identification,
# pursuit cancellation, step task, gain sweep, between-subject variability and hypotheses, each
# with its figures inlined, the cohort's numbers beside the thesis' (resources/paper) and a
# verdict. The page itself is also part of `snakemake --report` (category "Report").
# The script reads no config: every setting it shows comes through params (report_settings).
# The scorecard's verdicts are data: rule scorecard judges the thesis' claims on the result
# tables and writes report/scorecard.tsv, which html_report only renders. Only a replication of
# the thesis' design (common.smk replication(): forcing, window, conditions, sessions) is judged
# against the thesis; any other cohort's scorecard.tsv and page are a study report: its own
# results and H1-H3 decisions, with no thesis verdict.


rule scorecard:
    input:
        unpack(scorecard_inputs),
        validated=validated,
    output:
        scorecard=report(
            "results/{cohort}/report/scorecard.tsv",
            caption="../../report/report_scorecard.rst",
            category="Report",
            labels={"cohort": "{cohort}", "file": "scorecard.tsv"},
        ),
    log:
        "results/{cohort}/logs/scorecard/scorecard.log",
    benchmark:
        "results/{cohort}/benchmarks/scorecard.tsv"
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    params:
        cohort=lambda wildcards: wildcards.cohort,
        conditions=conditions(),
        has_evaluation=lambda wildcards: has_evaluation(wildcards.cohort),
        # the thesis scorecard for a replication of its design, else the study's own headline
        replication=lambda wildcards: replication(wildcards.cohort),
        # the thresholds the study headline's H1-H3 statements name
        hypotheses=config["hypotheses"],
        code=code_digest("../scripts/scorecard.py"),
    script:
        "../scripts/scorecard.py"


# The report folder's copies of the files its pages link (the gallery's PNGs and every figure's
# other formats, figures.formats: common.smk report_links), so that report/ works copied alone
# (`bdft bundle` zips it): each a declared output, placed (hard-linked where the file system
# allows) by one job per job of the figure rule, with its wildcards: rule report_files_<rule>
# for each rule of the figure registry REPORT_FIGURE_RULES that has such files.
for _figure_rule in REPORT_FIGURE_RULES:
    _links = report_links(_figure_rule)
    if not _links:
        continue
    # the figure rule's wildcards besides the cohort ({batch}, {condition}): one job per its job
    _each = [
        f"{{{w}}}"
        for w in getattr(rules, _figure_rule).output[0].get_wildcard_names()
        if w != "cohort"
    ]

    rule report_files:
        name:
            f"report_files_{_figure_rule}"
        input:
            **{k: source for k, (source, _) in _links.items()},
        output:
            **{k: target for k, (_, target) in _links.items()},
        log:
            f"{os.path.join('results/{cohort}/logs/report_files', _figure_rule, *_each)}.log",
        benchmark:
            f"{os.path.join('results/{cohort}/benchmarks/report_files', _figure_rule, *_each)}.tsv"
        conda:
            "../envs/bdft.yaml"
        threads: 1
        resources:
            mem_mb=200,
            runtime=5,
        params:
            code=code_digest("../scripts/report_files.py"),
        script:
            "../scripts/report_files.py"


rule html_report:
    input:
        unpack(report_inputs),
        validated=validated,
        # the verdicts of the scorecard (rule scorecard): the page renders them
        scorecard="results/{cohort}/report/scorecard.tsv",
        # the exact software of the run: its digest is in the report's provenance
        lock=LOCK_FILE,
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
    log:
        "results/{cohort}/logs/html_report/html_report.log",
    benchmark:
        "results/{cohort}/benchmarks/html_report.tsv"
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    params:
        cohort=lambda wildcards: wildcards.cohort,
        has_evaluation=lambda wildcards: has_evaluation(wildcards.cohort),
        replication=lambda wildcards: replication(wildcards.cohort),
        settings=lambda wildcards: report_settings(wildcards.cohort),
        config_digest=lambda wildcards: config_digest(report_config(wildcards)),
        # the checkout whose git commit the provenance shows (the job runs git, not the parse):
        # the directory of its requirements.lock
        workflow_root=lambda wildcards, input: os.path.dirname(input.lock),
        # the figures' other formats, which the report links in report/figures
        formats=config["figures"]["formats"],
        # the folder of the files the pages link (input files: rules report_files_*)
        files_dir=lambda wildcards: REPORT_FILES.format(cohort=wildcards.cohort),
        code=code_digest("../scripts/html_report.py"),
    script:
        "../scripts/html_report.py"
