# Stage: report (see docs/ARCHITECTURE.md). One self-contained HTML page per cohort that a
# researcher reads instead of the thesis' results chapter: provenance, then identification,
# pursuit cancellation, step task, gain sweep, between-subject variability and hypotheses, each
# with its figures inlined, the cohort's numbers beside the thesis' (resources/paper) and a
# verdict. The page itself is also part of `snakemake --report` (category "Report").
# The script reads no config: every setting it shows comes through params (report_settings).


rule html_report:
    input:
        unpack(report_inputs),
        validated=validated,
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
        settings=lambda wildcards: report_settings(wildcards.cohort),
        config_digest=lambda wildcards: config_digest(report_config(wildcards)),
        git_commit=report_git_commit(),
        svg=config["figures"]["svg"],
    script:
        "../scripts/html_report.py"
