# Stage: statistics (Part I, Sections III.G, IV.A.3 and V; Appendix C). See docs/ARCHITECTURE.md.
# Every analysis works on per-participant means across runs: one value per participant and
# condition (and model or cancellation level), the participant being the sampled unit.


# Between-subject variability (IV.A.3, Table 4). Per participant and condition, the BDFT share
# sigma^2_u_fd / sigma^2_u is the mean over the identification runs; the SA parameters come from
# identification/models.tsv; BMI = weight / height^2 [kg/m^2]. Pearson r with a two-sided p and a
# 95 % Fisher-z confidence interval for every pair of Table 4, and a Holm correction over the
# table (both conditions). With an evaluation session, also the evaluation-day BDFT against the
# anthropometric measures (Figs. C-2, C-4) and the change of BDFT between the sessions against
# the days between them (Figs. C-7, C-8, session dates from sub-XX_sessions.tsv).
rule between_subject_stats:
    input:
        # the evaluation-session BDFT share; nothing when the cohort has no evaluation session
        unpack(
            lambda wc: (
                {"pursuit": f"results/{wc.cohort}/cancellation/pursuit.tsv"}
                if has_evaluation(wc.cohort)
                else {}
            )
        ),
        validated=validated,
        raw=cohort_raw_inputs,
        models="results/{cohort}/identification/models.tsv",
        fits=identification_tables("fits"),
    output:
        correlations="results/{cohort}/stats/correlations.tsv",
        session_change="results/{cohort}/stats/session_change.tsv",
        between="results/{cohort}/stats/between_subject.tsv",
    log:
        "results/{cohort}/logs/between_subject_stats/between_subject_stats.log",
    benchmark:
        "results/{cohort}/benchmarks/between_subject_stats.tsv"
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    params:
        raw_dir=lambda wildcards: raw_dir(wildcards.cohort),
        conditions=conditions(),
        sessions=config["sessions"],
        alpha=config["stats"]["alpha"],
        code=code_digest("../scripts/between_subject_stats.py"),
    script:
        "../scripts/between_subject_stats.py"


# Hypotheses H1-H3 (III.G), on per-participant means across the evaluation runs.
# H1: median pursuit reduction (Eq. 6) per condition and model with a seeded percentile bootstrap
# CI, one-sided sign test against config hypotheses.h1_expected_reduction_pct - h1_margin_pp.
# H2: one-sided paired Wilcoxon SA vs OSFA per condition, and a linear mixed model
# reduction ~ model * condition + (1 | participant) (REML) for the SA - OSFA difference and the
# between- vs within-participant variance. H3: step-task endpoint SD with cancellation (SA, OSFA)
# vs cancellation off: paired two-sided Wilcoxon and the median ratio SD_model / SD_off with a
# bootstrap CI. Decision rules: bdft.stats.h1_rows, h2_rows, h3_rows; their thresholds and
# margins are config hypotheses (the thesis' values by default), the significance level
# stats.alpha. Without an evaluation session every row is "not tested" (no cancellation table
# is needed); a test with fewer than hypotheses.min_participants participants is "not tested".
rule test_hypotheses:
    input:
        # the cancellation tables; nothing when the cohort has no evaluation session
        unpack(
            lambda wc: (
                {
                    "pursuit": f"results/{wc.cohort}/cancellation/pursuit.tsv",
                    "steps": f"results/{wc.cohort}/cancellation/step_endpoints.tsv",
                }
                if has_evaluation(wc.cohort)
                else {}
            )
        ),
        validated=validated,
    output:
        hypotheses="results/{cohort}/stats/hypotheses.tsv",
        mixed_model="results/{cohort}/stats/mixed_model.tsv",
    log:
        "results/{cohort}/logs/test_hypotheses/test_hypotheses.log",
    benchmark:
        "results/{cohort}/benchmarks/test_hypotheses.tsv"
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=15,
    params:
        conditions=conditions(),
        stats=config["stats"],
        hypotheses=config["hypotheses"],
        code=code_digest("../scripts/test_hypotheses.py"),
    script:
        "../scripts/test_hypotheses.py"


# Appendix C, per condition (a job per condition: the figures are the last step before the
# report, and the two conditions' run side by side): the Eq. C.1-normalised scatter plots (C-1
# to C-6), each point labelled with the participant's number and each panel with its Pearson r,
# and the change of BDFT between sessions against the days between them (C-7, C-8).
STATS_FIGURE_KINDS = {
    # name: (caption file, figure label, session)
    "bdft_identification": (
        "stats_bdft_identification.rst",
        "BDFT vs anthropometrics",
        "identification",
    ),
    "bdft_evaluation": ("stats_bdft_evaluation.rst", "BDFT vs anthropometrics", "evaluation"),
    "parameters": (
        "stats_parameters.rst",
        "SA parameters vs BDFT and anthropometrics",
        "identification",
    ),
    "session_change": (
        "stats_session_change.rst",
        "BDFT change vs days between sessions",
        "both",
    ),
}


rule plot_stats:
    input:
        between="results/{cohort}/stats/between_subject.tsv",
        correlations="results/{cohort}/stats/correlations.tsv",
    output:
        **with_formats(
            {
                name: report(
                    f"results/{{cohort}}/stats/figures/{name}_{{condition}}.png",
                    caption=f"../../report/{caption}",
                    category="Between-subject variability",
                    subcategory="{condition}",
                    labels={"figure": label, "session": session},
                )
                for name, (caption, label, session) in STATS_FIGURE_KINDS.items()
            }
        ),
    log:
        "results/{cohort}/logs/plot_stats/{condition}.log",
    benchmark:
        "results/{cohort}/benchmarks/plot_stats/{condition}.tsv"
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=1500,
        runtime=10,
    params:
        figures=figure_settings(),
        sessions=config["sessions"],
        code=code_digest("../scripts/plot_stats.py"),
    script:
        "../scripts/plot_stats.py"
