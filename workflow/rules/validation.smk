# Stage: validation (simulated cohorts only; the only stage that reads a simulator's truth).
#
# Recovery check of issue 4, item 8: the identification is run blind on the simulated logs;
# here its per-run estimates are compared with the parameters the simulator used. The
# thresholds are the issue's acceptance criteria on the default cohort: median |relative error|
# at most 5 % for G, 2 % for omega, 5 % for zeta, and median |error| at most 2 ms for tau.
RECOVERY_THRESHOLDS = {"G": 5.0, "omega": 2.0, "zeta": 5.0, "tau": 2.0}


def simulated_truth(wildcards):
    """The simulator's per-run truth; an error for a cohort that was not simulated."""
    if not is_simulated(wildcards.cohort):
        raise ValueError(
            f"cohort {wildcards.cohort} is not simulated: it has no truth to check against"
        )
    return f"{truth_dir(wildcards.cohort)}/run_parameters.tsv"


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
    params:
        thresholds=RECOVERY_THRESHOLDS,
    threads: 1
    conda:
        "../envs/bdft.yaml"
    resources:
        mem_mb=1000,
        runtime=10,
    script:
        "../scripts/recovery_check.py"
