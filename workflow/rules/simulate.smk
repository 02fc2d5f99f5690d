# Stage: simulate (see docs/ARCHITECTURE.md and docs/simulator.md). Only simulated cohorts: the
# DAG requests results/{cohort}/raw only for cohorts whose source is `simulate:`.


# The simulated cohort in the raw-data contract (spec section 2) and, beside it, its truth
# (true parameters per run, realised design, seed and options); only validation reads truth/.
rule simulate_cohort:
    output:
        raw=directory("results/{cohort}/raw"),
        # truth/ as its files (not directory()): recovery_check reads truth/run_parameters.tsv
        truth=multiext(
            "results/{cohort}/truth/",
            "run_parameters.tsv",
            "design.tsv",
            "participants.tsv",
            "simulation.json",
        ),
    log:
        "results/{cohort}/logs/simulate_cohort/simulate_cohort.log",
    benchmark:
        "results/{cohort}/benchmarks/simulate_cohort.tsv"
    conda:
        "../envs/bdft.yaml"
    threads: 2
    resources:
        mem_mb=1500,
        runtime=20,
    params:
        simulate=lambda wc: config["cohorts"][wc.cohort]["simulate"],
        analysis=simulation_settings(),
    script:
        "../scripts/simulate_cohort.py"
