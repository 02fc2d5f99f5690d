# Stage: cancellation (see docs/ARCHITECTURE.md): Eq. 1, Eq. 6 and Eq. 5.8.
#
# Validation keeps each participant's evaluation-session features (qc/participants/
# <id>_evaluation.npz: window spectra, time arrays, endpoint windows); every rule here reads
# only those and the identification tables, so adding a participant reruns the aggregates only.

CANCELLATION_FIGURES = {
    # name: (report category, label, caption file)
    "psd": ("Pursuit cancellation", "Fig. 13 PSD raw vs cancelled", "cancellation_psd.rst"),
    "reduction": (
        "Pursuit cancellation",
        "Fig. 14 reduction per participant",
        "cancellation_reduction.rst",
    ),
    "bdft_sessions": (
        "Pursuit cancellation",
        "Fig. 15 BDFT share per session",
        "cancellation_bdft_sessions.rst",
    ),
    "delay": ("Pursuit cancellation", "Delay-mismatch sensitivity", "cancellation_delay.rst"),
    "step_trace": ("Step task", "Fig. 16 step time trace", "cancellation_step_trace.rst"),
    "endpoint_sd": ("Step task", "Fig. 17 endpoint SD", "cancellation_endpoint_sd.rst"),
    "gain_sweep": ("Gain sweep", "Fig. 18 OSFA gain sweep", "cancellation_gain_sweep.rst"),
}
CROSS_RUN_FIGURE = {
    "cross_run": (
        "Pursuit cancellation",
        "Cross-run matrices (Tables 5-4..5-11)",
        "cancellation_cross_run.rst",
    ),
}


# Every output of the stage, as patterns with {cohort} (e.g. for the report or rule all):
# CANCELLATION_OUTPUTS always (identification session only), CANCELLATION_EVALUATION_OUTPUTS
# when has_evaluation(cohort).
CANCELLATION_OUTPUTS = [
    "results/{cohort}/cancellation/cross_run.tsv",
    "results/{cohort}/cancellation/cross_run_mean.tsv",
] + [f"results/{{cohort}}/cancellation/figures/{c}/cross_run.png" for c in conditions()]
CANCELLATION_EVALUATION_OUTPUTS = [
    f"results/{{cohort}}/cancellation/{name}.tsv"
    for name in (
        "pursuit",
        "delay_sensitivity",
        "pursuit_psd",
        "bdft_sessions",
        "step_endpoints",
        "gain_sweep",
        "gain_optimum",
        "step_trace",
    )
] + [
    f"results/{{cohort}}/cancellation/figures/{c}/{name}.png"
    for c in conditions()
    for name in CANCELLATION_FIGURES
]


rule cross_run_matrices:
    input:
        validated=validated,
        frf=identification_tables("frf"),
        fits=identification_tables("fits"),
        models="results/{cohort}/identification/models.tsv",
    output:
        long="results/{cohort}/cancellation/cross_run.tsv",
        mean="results/{cohort}/cancellation/cross_run_mean.tsv",
    log:
        "results/{cohort}/logs/cross_run_matrices/cross_run_matrices.log",
    benchmark:
        "results/{cohort}/benchmarks/cross_run_matrices.tsv"
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    params:
        structure=config["model"]["structure"],
        conditions=list(config["conditions"]),
        session=config["sessions"]["identification"],
        centres=config["cancellation"]["centres"],
        code=code_digest("../scripts/cross_run_matrices.py"),
    script:
        "../scripts/cross_run_matrices.py"


# The evaluation session cancelled with the identified models (Eq. 1), both tasks in one job
# (one Python start and one import of scipy.signal for the two; each participant's features
# are read once per task, one participant at a time):
# - pursuit: Eq. 6 reduction of every evaluation pursuit run per model (SA, OSFA, PP and the
#   adaptive canceller), in the frequency and the time domain, its sensitivity to a delay
#   mismatch, the PSD of raw and cancelled input, and the BDFT share per session;
# - step: endpoint SDs with cancellation off, SA, OSFA, PP and adaptive, and without motion,
#   and the OSFA gain sweep (Fig. 18) with its optimum.
rule cancel_evaluation:
    input:
        validated=validated,
        features=participant_outputs(
            "results/{cohort}/qc/participants/{participant}_evaluation.npz"
        ),
        fits=identification_tables("fits"),
        models="results/{cohort}/identification/models.tsv",
    output:
        pursuit="results/{cohort}/cancellation/pursuit.tsv",
        delay="results/{cohort}/cancellation/delay_sensitivity.tsv",
        psd="results/{cohort}/cancellation/pursuit_psd.tsv",
        sessions="results/{cohort}/cancellation/bdft_sessions.tsv",
        endpoints="results/{cohort}/cancellation/step_endpoints.tsv",
        sweep="results/{cohort}/cancellation/gain_sweep.tsv",
        optimum="results/{cohort}/cancellation/gain_optimum.tsv",
        trace="results/{cohort}/cancellation/step_trace.tsv",
    log:
        "results/{cohort}/logs/cancel_evaluation/cancel_evaluation.log",
    benchmark:
        "results/{cohort}/benchmarks/cancel_evaluation.tsv"
    # the longest chain to the report (cancellation, then the statistics and their figures):
    # started before the other jobs that become ready with the SA/OSFA models
    priority: 10
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=40,
    params:
        structure=config["model"]["structure"],
        conditions=config["conditions"],
        signals=signal_design(),
        adaptive_forgetting=config["cancellation"]["adaptive_forgetting"],
        delay_mismatch_ms=config["cancellation"]["delay_mismatch_ms"],
        gain_sweep_max_factor=config["cancellation"]["gain_sweep_max_factor"],
        gain_sweep_points=config["cancellation"]["gain_sweep_points"],
        endpoint_sd=config["step"]["endpoint_sd"],
        centres=config["cancellation"]["centres"],
        code=code_digest("../scripts/cancel_evaluation.py"),
    script:
        "../scripts/cancel_evaluation.py"


rule plot_cancellation:
    input:
        validated=validated,
        pursuit="results/{cohort}/cancellation/pursuit.tsv",
        delay="results/{cohort}/cancellation/delay_sensitivity.tsv",
        psd="results/{cohort}/cancellation/pursuit_psd.tsv",
        sessions="results/{cohort}/cancellation/bdft_sessions.tsv",
        endpoints="results/{cohort}/cancellation/step_endpoints.tsv",
        sweep="results/{cohort}/cancellation/gain_sweep.tsv",
        optimum="results/{cohort}/cancellation/gain_optimum.tsv",
        trace="results/{cohort}/cancellation/step_trace.tsv",
        # the thesis' values marked on Fig. 14, 17 and 18
        paper=os.path.join(PAPER_DIR, "reported_values.tsv"),
    output:
        **with_formats(cancellation_figures(CANCELLATION_FIGURES)),
    log:
        "results/{cohort}/logs/plot_cancellation/plot_cancellation.log",
    benchmark:
        "results/{cohort}/benchmarks/plot_cancellation.tsv"
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    params:
        figures=figure_settings(),
        conditions=conditions(),
        dwell_s=config["step"]["dwell_s"],
        code=code_digest("../scripts/plot_cancellation.py"),
    script:
        "../scripts/plot_cancellation.py"


rule plot_cross_run:
    # Identification session only: cohorts without an evaluation session get it too.
    input:
        validated=validated,
        cross_run="results/{cohort}/cancellation/cross_run_mean.tsv",
    output:
        **with_formats(cancellation_figures(CROSS_RUN_FIGURE)),
    log:
        "results/{cohort}/logs/plot_cross_run/plot_cross_run.log",
    benchmark:
        "results/{cohort}/benchmarks/plot_cross_run.tsv"
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    params:
        figures=figure_settings(),
        conditions=conditions(),
        colour_scale=config["cancellation"]["colour_scale_pct"],
        code=code_digest("../scripts/plot_cancellation.py"),
    script:
        "../scripts/plot_cancellation.py"


# Identification-run budget (issue 15): for n = 1 ... runs per condition, the SA, PP and OSFA
# models rebuilt from n of each participant's run fits (every subset, or run_budget.max_draws
# seeded draws; no fit is rerun; OSFA and PP centred without the participant by default,
# cancellation.centres; PP with the cohort's pooled variance components) and Eq. 6 on the
# evaluation session, or, without one, on the participant's held-out identification runs.
# Table: the median over participants of their mean over all subsets, with a bootstrap CI over
# participants (run_budget.n_bootstrap, confidence), the mean and 10th percentile, and the
# spread across draws; summary: the n at which each model comes within run_budget.tolerance_pp
# of its all-runs value.
RUN_BUDGET_OUTPUTS = [
    "results/{cohort}/cancellation/run_budget.tsv",
    "results/{cohort}/cancellation/run_budget_summary.tsv",
    "results/{cohort}/cancellation/figures/run_budget.png",
]
CANCELLATION_OUTPUTS += RUN_BUDGET_OUTPUTS


rule run_budget:
    input:
        validated=validated,
        run_parameters="results/{cohort}/identification/run_parameters.tsv",
        # PP's pooled variance components (for every n: PP at one run pools too)
        pp_components="results/{cohort}/identification/pp_components.tsv",
        frf=identification_tables("frf"),
        # the evaluation features, for a cohort with an evaluation session (else none)
        features=lambda wc: (
            participant_outputs("results/{cohort}/qc/participants/{participant}_evaluation.npz")(
                wc
            )
            if has_evaluation(wc.cohort)
            else []
        ),
    output:
        **other_formats("figure", "results/{cohort}/cancellation/figures/run_budget.png"),
        budget="results/{cohort}/cancellation/run_budget.tsv",
        summary="results/{cohort}/cancellation/run_budget_summary.tsv",
        figure=report(
            "results/{cohort}/cancellation/figures/run_budget.png",
            caption="../../report/cancellation_run_budget.rst",
            category="Pursuit cancellation",
            subcategory="All conditions",
            labels={"figure": "Identification-run budget", "condition": "all"},
        ),
    log:
        "results/{cohort}/logs/run_budget/run_budget.log",
    benchmark:
        "results/{cohort}/benchmarks/run_budget.tsv"
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=1500,
        runtime=15,
    params:
        structure=config["model"]["structure"],
        conditions=config["conditions"],
        signals=signal_design(),
        evaluation=lambda wc: "session" if has_evaluation(wc.cohort) else "held_out",
        run_budget=config["run_budget"],
        centres=config["cancellation"]["centres"],
        bounds=config["model"]["structures"][config["model"]["structure"]],
        bound_tolerance=config["fit"]["bound_tolerance"],
        figures=figure_settings(),
        code=code_digest("../scripts/run_budget.py"),
    script:
        "../scripts/run_budget.py"
