# Stage: simulate (see docs/ARCHITECTURE.md and docs/simulator.md). Only simulated cohorts: the
# DAG requests results/{cohort}/raw only for cohorts whose source is `simulate:`.


# The simulated cohort in the raw-data contract (spec section 2) and, beside it, its truth
# (true parameters per run, realised design, seed and options); only validation reads truth/.
# Every file of raw/ is a declared output: participants.tsv, each participant's sessions file,
# every run's log and sidecar, named from the cohort's design (bdft.simulate.raw_files, from
# the simulate block alone, nothing simulated while the DAG is built). A cohort's file names
# are its own (the run order is drawn per participant), so each simulated cohort has a rule of
# its own: `simulate_cohort` when the config has one simulated cohort, else
# `simulate_cohort_<cohort>`. One job per cohort (the simulator is vectorised over it).
for _cohort in simulated_cohorts():

    rule simulate_cohort:
        name:
            simulate_rule_name(_cohort)
        output:
            raw=[f"results/{{cohort}}/raw/{f}" for f in simulated_raw_files(_cohort)],
            # truth/ as its files: recovery_check reads truth/run_parameters.tsv
            truth=multiext(
                "results/{cohort}/truth/",
                "run_parameters.tsv",
                "design.tsv",
                "true_frf.tsv",
                "README.md",
                "participants.tsv",
                "simulation.json",
            ),
        log:
            "results/{cohort}/logs/simulate_cohort/simulate_cohort.log",
        benchmark:
            "results/{cohort}/benchmarks/simulate_cohort.tsv"
        wildcard_constraints:
            cohort=re.escape(_cohort),
        conda:
            "../envs/bdft.yaml"
        threads: 2
        resources:
            mem_mb=1500,
            runtime=20,
        params:
            simulate=lambda wc: config["cohorts"][wc.cohort]["simulate"],
            raw_dir=lambda wc: raw_dir(wc.cohort),
            analysis=simulation_settings(),
            code=code_digest("../scripts/simulate_cohort.py"),
        script:
            "../scripts/simulate_cohort.py"


# Calibration table of the simulator (issue 14): what this run's analysis reached against the
# thesis bands the simulator's inputs were calibrated to (resources/paper/calibration_targets.tsv),
# and a note of what is built into the simulated data. Reads analysis results only, never truth/.
rule calibration_check:
    input:
        model_vaf="results/{cohort}/identification/model_vaf.tsv",
        relative_spread="results/{cohort}/identification/relative_spread.tsv",
        run_parameters="results/{cohort}/identification/run_parameters.tsv",
        pursuit="results/{cohort}/cancellation/pursuit.tsv",
        step_endpoints="results/{cohort}/cancellation/step_endpoints.tsv",
        gain_optimum="results/{cohort}/cancellation/gain_optimum.tsv",
        correlations="results/{cohort}/stats/correlations.tsv",
        hypotheses="results/{cohort}/stats/hypotheses.tsv",
        targets=os.path.join(PAPER_DIR, "calibration_targets.tsv"),
    output:
        table="results/{cohort}/validation/calibration.tsv",
        note="results/{cohort}/validation/built_in.md",
    log:
        "results/{cohort}/logs/calibration_check/calibration_check.log",
    benchmark:
        "results/{cohort}/benchmarks/calibration_check.tsv"
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    params:
        code=code_digest("../scripts/calibration_check.py"),
    script:
        "../scripts/calibration_check.py"
