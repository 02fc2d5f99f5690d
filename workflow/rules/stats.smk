# Stage: statistics (Part I, Sections III.G, IV.A.3 and V; Appendix C). See docs/ARCHITECTURE.md.
# Every analysis works on per-participant means across runs: one value per participant and
# condition (and model or cancellation level), the participant being the sampled unit.


# Between-subject variability (IV.A.3, Table 4). Per participant and condition, the BDFT share
# sigma^2_u_fd / sigma^2_u is the mean over the identification runs; the SA parameters come from
# identification/models.tsv; BMI = weight / height^2 [kg/m^2]. Pearson r with a two-sided p, a
# 95 % Fisher-z confidence interval and a percentile bootstrap CI over participants
# (stats.n_bootstrap, seeded by stats.seed) for every pair of Table 4, and a Holm correction
# over the table (both conditions). With an evaluation session, also the evaluation-day BDFT against the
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
        n_bootstrap=config["stats"]["n_bootstrap"],
        seed=config["stats"]["seed"],
        code=code_digest("../scripts/between_subject_stats.py"),
    script:
        "../scripts/between_subject_stats.py"


# Hypotheses H1-H3 (III.G), on per-participant means across the evaluation runs, three outcomes
# each (accepted / rejected / inconclusive per row; over the rows also partially accepted): two
# one-sided sign tests per row (the estimand is the median over participants), Holm over the
# rows of a hypothesis (bdft.decisions). H1: median pursuit reduction (Eq. 6) vs
# h1_expected_reduction_pct - h1_margin_pp. H2: median paired SA - OSFA > 0 (accept) or
# < h2_margin_pp (reject); the linear mixed model reduction ~ model * condition +
# (1 | participant) (REML) is reported. H3: median step reduction 100 (1 - (SD_model /
# SD_off)^2) < h3_margin_pp and the paired contrast pursuit - step > 0 (accept); step reduction
# > margin or contrast < 0 (reject). The operating characteristics of the rules at the cohort's
# N (stats/decision_rules.tsv: hypotheses.decision_cohorts cohorts per scenario, resampled from
# the cohort's own per-participant values, null at the margin and alternative at the observed
# effect, seeded by stats.seed) and the verdicts with the margins of
# hypotheses.margin_sensitivity_pp (stats/margin_sensitivity.tsv). The thresholds and margins
# are config hypotheses (the thesis' values by default), the significance level stats.alpha.
# Without an evaluation session every row is "not tested" (no cancellation table is needed); a
# test with fewer than hypotheses.min_participants participants is "not tested".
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
        decision_rules="results/{cohort}/stats/decision_rules.tsv",
        margin_sensitivity="results/{cohort}/stats/margin_sensitivity.tsv",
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
