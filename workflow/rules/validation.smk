# Stage: validation (simulated cohorts only; the only stage that reads a simulator's truth).
#
# Recovery check: the identification is run blind on the simulated logs; here its per-run
# estimates are compared with the parameters the simulator used. Judged by calibration and
# tails (issue 13; issue 4's fixed median limits are withdrawn, issue 14, and only reported):
# 95th percentile of |error| (validation.recovery_p95_limits), coverage of the nominal
# validation.confidence intervals within validation.coverage_band, median |z|, and gross
# failures (|error| beyond validation.gross_error that the run's interval does not explain,
# validation.gross_z). A gross failure that entered an SA/OSFA average fails the check; with
# validation.stop_on_gross_failure it also stops the rule with an error. The errors are against
# the truth (the noise-free Eq. 5 projection of the true dynamics); the standard errors are
# checked against the pseudo-true value the estimator targets at each run's noise level (rule
# pseudo_truth), and the difference between the two, the model-mismatch bias, is reported
# beside them.


# What the standard errors are checked against: per run and cost (config fit.cost's choices),
# the Eq. 4 set the estimator converges to at that run's noise level, the pseudo-true value of
# an M-estimator under model mismatch (Huber 1967; White 1982). For Eq. 5 the minimiser of the
# cost of the registered true dynamics in expectation over validation.pseudo_truth.draws seeded
# draws of the run's FRF noise (Eq. 3's sigma_H per line); for the ML cost the weighted fit of
# those dynamics themselves. One job for the recovery check and the cost comparison.
rule pseudo_truth:
    input:
        truth=simulated_truth,
        true_frf=simulated_true_frf,
        frf=identification_tables("frf"),
    output:
        table="results/{cohort}/validation/pseudo_truth.tsv",
    log:
        "results/{cohort}/logs/pseudo_truth/pseudo_truth.log",
    benchmark:
        "results/{cohort}/benchmarks/pseudo_truth.tsv"
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    params:
        pseudo_truth=config["validation"]["pseudo_truth"],
        code=code_digest("../scripts/pseudo_truth.py"),
    script:
        "../scripts/pseudo_truth.py"


rule recovery_check:
    input:
        truth=simulated_truth,
        pseudo_truth="results/{cohort}/validation/pseudo_truth.tsv",
        estimates="results/{cohort}/identification/run_parameters.tsv",
    output:
        **other_formats("figure", "results/{cohort}/validation/recovery.png"),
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
        median_limits=config["validation"]["recovery_thresholds"],
        p95_limits=config["validation"]["recovery_p95_limits"],
        gross_error=config["validation"]["gross_error"],
        gross_z=config["validation"]["gross_z"],
        stop_on_gross_failure=config["validation"]["stop_on_gross_failure"],
        coverage_band=config["validation"]["coverage_band"],
        confidence=config["validation"]["confidence"],
        figures=figure_settings(),
        code=code_digest("../scripts/recovery_check.py"),
    script:
        "../scripts/recovery_check.py"


# Coverage of the model intervals (issue 25): the SA and PP rows of identification/models.tsv
# carry CIs from their runs (SA: Student t from the scatter of the runs in the average; PP:
# normal from the prediction-error SE). Per interval, does it cover the participant's mean
# truth over those runs, and the mean pseudo-truth (what the estimates converge to under model
# mismatch)? On an exact Eq. 4 cohort (simulate: options: mismatch: arm_mode_gain: 0) the two
# agree; with the default mismatch the bias of the Eq. 4 projection shows as undercoverage.
rule model_coverage:
    input:
        truth=simulated_truth,
        pseudo_truth="results/{cohort}/validation/pseudo_truth.tsv",
        estimates="results/{cohort}/identification/run_parameters.tsv",
        models="results/{cohort}/identification/models.tsv",
    output:
        intervals="results/{cohort}/validation/model_intervals.tsv",
        summary="results/{cohort}/validation/model_coverage.tsv",
    log:
        "results/{cohort}/logs/model_coverage/model_coverage.log",
    benchmark:
        "results/{cohort}/benchmarks/model_coverage.tsv"
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    params:
        levels=["SA", "PP"],
        code=code_digest("../scripts/model_coverage.py"),
    script:
        "../scripts/model_coverage.py"


# Both costs of config fit.cost (eq5: Eq. 5, the thesis' method; ml: the variance-weighted
# sum |H_hat - H|^2 / sigma_H^2) fitted to the same FRFs, compared against the truth: recovery
# (median, 95th percentile, largest |error|), coverage and median |z| of their standard errors
# (each against the value its cost targets, validation.pseudo_truth), gross failures and the runs
# each flags as degenerate or failed.
rule cost_comparison:
    input:
        truth=simulated_truth,
        pseudo_truth="results/{cohort}/validation/pseudo_truth.tsv",
        frf=identification_tables("frf"),
    output:
        comparison="results/{cohort}/validation/cost_comparison.tsv",
    log:
        "results/{cohort}/logs/cost_comparison/cost_comparison.log",
    benchmark:
        "results/{cohort}/benchmarks/cost_comparison.tsv"
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=20,
    params:
        model=model_settings(),
        fit=config["fit"],
        gross_error=config["validation"]["gross_error"],
        gross_z=config["validation"]["gross_z"],
        confidence=config["validation"]["confidence"],
        code=code_digest("../scripts/cost_comparison.py"),
    script:
        "../scripts/cost_comparison.py"
