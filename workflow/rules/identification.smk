# Stage: identification (Part I Section III.B, Chapter 5 Section 5-3-1; docs/ARCHITECTURE.md).
#
# Per participant, `identify_participant` fits the identification-session windows that
# validation kept; the cohort-level rules read only the small per-participant tables, so adding
# a participant reruns one identification plus the aggregates.


# The identification figures of a cohort, as patterns with {cohort} (final targets, HTML
# report): Fig. 6 (the cohort's first participant with the SA and OSFA models), Fig. 11,
# Fig. 12; and per participant and condition a Bode plot of the FRF with the SA model
# (patterns also with {participant} and {condition}).
IDENTIFICATION_OUTPUTS = [
    "results/{cohort}/identification/figures/vaf.png",
    "results/{cohort}/identification/figures/parameters.png",
] + [f"results/{{cohort}}/identification/figures/fig6_bode_{c}.png" for c in conditions()]
IDENTIFICATION_PARTICIPANT_OUTPUTS = [
    "results/{cohort}/identification/figures/bode/{condition}/{participant}.png",
]


# III.B.1-2: for every non-training pursuit run of the identification session whose motion axis
# is that of a configured condition, the DFT of the 81.92 s measurement window gives the FRF of
# Eq. 3 (input over acceleration) at the ten disturbance lines, the remnant from neighbouring
# free bins gives each FRF point an SD, and Eq. 4 (or Eq. 5.3) is fitted with the cost of
# Eq. 5 within the bounds of Table 2 (Table 5-3) from several starts, the participant's runs in
# one vectorised batch. The windows come from validation; no raw log is read again.
rule identify_participant:
    input:
        validated=validated,
        index="results/{cohort}/qc/participants/{participant}.tsv",
        windows="results/{cohort}/qc/participants/{participant}_identification.npz",
    output:
        frf="results/{cohort}/identification/participants/{participant}_frf.tsv",
        fits="results/{cohort}/identification/participants/{participant}_fits.tsv",
    log:
        "results/{cohort}/logs/identify_participant/{participant}.log",
    params:
        structure=config["model"]["structure"],
        session=config["sessions"]["identification"],
    threads: 1
    resources:
        mem_mb=1000,
        runtime=15,
    run:
        run_job("identify_participant", input, output, params, wildcards, log,
                config=config)


# III.B.3: the subject-average (SA) model of a participant is the mean of their run parameters
# per condition, the one-size-fits-all (OSFA) model the mean of the SA parameters. Each run's
# VAF is computed for its own, its participant's SA and the OSFA model (Fig. 11); Table 3 is the
# relative spread of the SA parameters. Every SA and OSFA model is also written as a JSON
# document with a discrete-time realisation at the logging rate for a real-time canceller.
rule build_models:
    input:
        validated=validated,
        frf=for_each_participant(
            "results/{cohort}/identification/participants/{participant}_frf.tsv"
        ),
        fits=for_each_participant(
            "results/{cohort}/identification/participants/{participant}_fits.tsv"
        ),
    output:
        run_parameters="results/{cohort}/identification/run_parameters.tsv",
        models="results/{cohort}/identification/models.tsv",
        model_vaf="results/{cohort}/identification/model_vaf.tsv",
        relative_spread="results/{cohort}/identification/relative_spread.tsv",
        json_dir=directory("results/{cohort}/identification/models"),
    log:
        "results/{cohort}/logs/build_models/build_models.log",
    params:
        structure=config["model"]["structure"],
        conditions=config["conditions"],
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    run:
        run_script("build_models", input, output, params, wildcards, log, config, rule)


# A Bode plot per participant and condition: the FRF points of the participant's runs (error
# bars 1 SD) and their SA model. It depends on this participant's tables only, so adding a
# participant draws only that participant's plots.
rule plot_bode:
    input:
        frf="results/{cohort}/identification/participants/{participant}_frf.tsv",
        fits="results/{cohort}/identification/participants/{participant}_fits.tsv",
    output:
        **{
            c: report(
                f"results/{{cohort}}/identification/figures/bode/{c}/{{participant}}.png",
                caption="../../report/identification_bode.rst",
                category="Identification",
                subcategory=c,
                labels={"participant": "{participant}", "figure": "Bode plot, SA model"},
            )
            for c in conditions()
        },
    log:
        "results/{cohort}/logs/plot_bode/{participant}.log",
    params:
        structure=config["model"]["structure"],
        conditions=list(config["conditions"]),
        svg=config["figures"]["svg"],
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    run:
        run_script("plot_bode", input, output, params, wildcards, log, config, rule)


# Fig. 6 (the cohort's first participant: FRF points with the SA and OSFA models, per
# condition, as the thesis shows Subject 1), Fig. 11 (VAF of SA and OSFA models per condition)
# and Fig. 12 (SA parameters per condition, OSFA values as red diamonds).
rule plot_identification:
    input:
        frf=for_each_participant(
            "results/{cohort}/identification/participants/{participant}_frf.tsv"
        ),
        models="results/{cohort}/identification/models.tsv",
        model_vaf="results/{cohort}/identification/model_vaf.tsv",
        run_parameters="results/{cohort}/identification/run_parameters.tsv",
    output:
        **{
            f"fig6_{c}": report(
                f"results/{{cohort}}/identification/figures/fig6_bode_{c}.png",
                caption="../../report/identification_fig6.rst",
                category="Identification",
                subcategory=c,
                labels={"participant": "first", "figure": "Fig. 6 Bode plot, SA and OSFA"},
            )
            for c in conditions()
        },
        vaf=report(
            "results/{cohort}/identification/figures/vaf.png",
            caption="../../report/identification_vaf.rst",
            category="Identification",
            subcategory="All conditions",
            labels={"participant": "all", "figure": "Fig. 11 VAF of SA and OSFA models"},
        ),
        parameters=report(
            "results/{cohort}/identification/figures/parameters.png",
            caption="../../report/identification_parameters.rst",
            category="Identification",
            subcategory="All conditions",
            labels={"participant": "all", "figure": "Fig. 12 SA parameters"},
        ),
    log:
        "results/{cohort}/logs/plot_identification/plot_identification.log",
    params:
        structure=config["model"]["structure"],
        conditions=list(config["conditions"]),
        svg=config["figures"]["svg"],
    threads: 1
    resources:
        mem_mb=2000,
        runtime=20,
    run:
        run_script("plot_identification", input, output, params, wildcards, log, config, rule)
