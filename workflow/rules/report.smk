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
        # the files the two pages link: the gallery's PNGs and every figure's other formats
        # (figures.formats), so that report/ works copied alone (`bdft bundle` zips it)
        files=directory("results/{cohort}/report/figures"),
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
        # the figures' other formats, which the report puts in report/figures and links
        formats=config["figures"]["formats"],
        code=code_digest("../scripts/html_report.py"),
    script:
        "../scripts/html_report.py"
