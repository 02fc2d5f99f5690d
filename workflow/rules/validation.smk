# Stage: validation (simulated cohorts only; the only stage that reads a simulator's truth).
#
# Recovery check of issue 4, item 8: the identification is run blind on the simulated logs;
# here its per-run estimates are compared with the parameters the simulator used. The
# thresholds are the issue's acceptance criteria on the default cohort: median |relative error|
# at most 5 % for G, 2 % for omega, 5 % for zeta, and median |error| at most 2 ms for tau
# (config validation.recovery_thresholds).


rule recovery_check:
    input:
        truth=simulated_truth,
        estimates="results/{cohort}/identification/run_parameters.tsv",
    output:
        recovery="results/{cohort}/validation/recovery.tsv",
        summary="results/{cohort}/validation/recovery_summary.tsv",
        figure=report(
            "results/{cohort}/validation/recovery.png",
            caption="../../report/validation_recovery.rst",
            category="Validation",
            subcategory="Parameter recovery",
            labels={"participant": "all", "figure": "Estimate vs truth"},
        ),
    log:
        "results/{cohort}/logs/recovery_check/recovery_check.log",
    benchmark:
        "results/{cohort}/benchmarks/recovery_check.tsv"
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    params:
        thresholds=config["validation"]["recovery_thresholds"],
    script:
        "../scripts/recovery_check.py"
