# Stage: identification (Part I Section III.B, Chapter 5 Section 5-3-1; docs/ARCHITECTURE.md).
#
# Per batch of participants, `identify_batch` identifies the runs (reading the identification
# logs only); per participant, `analyse_participant` validates every log and draws the Bode
# plots. The cohort-level rules read only the small per-participant tables they write, so
# adding a participant reruns its own job, its identification batch, plus the aggregates.


# The identification figures of a cohort, as patterns with {cohort} (final targets, HTML
# report): Fig. 6 (the cohort's first participant with the SA and OSFA models), Fig. 11,
# Fig. 12; and per identification batch and condition the Bode plots of its participants
# with their SA models (patterns also with {batch} and {condition}).
IDENTIFICATION_OUTPUTS = [
    "results/{cohort}/identification/figures/vaf.png",
    "results/{cohort}/identification/figures/parameters.png",
] + [f"results/{{cohort}}/identification/figures/fig6_bode_{c}.png" for c in conditions()]
IDENTIFICATION_BATCH_OUTPUTS = [
    "results/{cohort}/identification/figures/bode/{condition}/{batch}.png",
]


# One participant's validation, in one job (its steps read one participant's files only, so a
# new participant adds one job): its own entry of the cohort (its row of participants.tsv, as
# read when the jobs were built, and its sessions file), then every log, read once, fully, and
# checked against its sidecar (keys, task and axis agree with the file name, complete numeric
# columns without NaN or inf, time uniform at the sidecar's rate, the measurement window inside
# the run, positions on the screen, contact 0/1, bounded acceleration, the finger on the screen
# throughout the window, the design's lines in the acceleration and the targets). The result
# is the participant's run index; with on_invalid_run: exclude a faulty run is kept as
# 'excluded' with its reason. Of the evaluation session's valid logs the job keeps the
# features cancellation needs (window spectra, time arrays, endpoint windows), so no later
# stage reads a raw log again. Nothing is written for a participant whose checks fail.
rule analyse_participant:
    input:
        raw=participant_raw_inputs,
    output:
        index="results/{cohort}/qc/participants/{participant}.tsv",
        evaluation="results/{cohort}/qc/participants/{participant}_evaluation.npz",
    log:
        "results/{cohort}/logs/analyse_participant/{participant}.log",
    benchmark:
        "results/{cohort}/benchmarks/analyse_participant/{participant}.tsv"
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=15,
    params:
        participant_dir=lambda wc: os.path.join(raw_dir(wc.cohort), wc.participant),
        cohort_entry=lambda wc: cohort_entry(wc.cohort, wc.participant),
        on_invalid_run=config["on_invalid_run"],
        qc=config["qc"],
        signals=signal_design(),
        conditions=config["conditions"],
        sessions=config["sessions"],
        step=step_timing(),
        code=code_digest("../scripts/analyse_participant.py"),
    script:
        "../scripts/analyse_participant.py"


# A batch of participants (a cohort of more than batching.above participants; see
# batching_settings in the schema): the validation of analyse_participant for each participant
# of the batch in turn, in one job, which pays the Python start and the imports once; the
# batch's run indexes in one table (column participant_id), its evaluation features in one
# archive (bdft.cancel.batch_features_archive).
rule analyse_batch:
    input:
        raw=batch_raw_inputs,
    output:
        index="results/{cohort}/batches/{batch}_index.tsv",
        evaluation="results/{cohort}/batches/{batch}_evaluation.npz",
    log:
        "results/{cohort}/logs/analyse_batch/{batch}.log",
    benchmark:
        "results/{cohort}/benchmarks/analyse_batch/{batch}.tsv"
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=lambda wc: 15 * len(batch_members(wc)),
    params:
        participants=batch_members,
        raw_dir=lambda wc: raw_dir(wc.cohort),
        cohort_entries=lambda wc: {p: cohort_entry(wc.cohort, p) for p in batch_members(wc)},
        on_invalid_run=config["on_invalid_run"],
        qc=config["qc"],
        signals=signal_design(),
        conditions=config["conditions"],
        sessions=config["sessions"],
        step=step_timing(),
        code=code_digest("../scripts/analyse_batch.py"),
    script:
        "../scripts/analyse_batch.py"


# III.B.1-2, the identification of a batch of participants (batch_of: the participant ids'
# batches of batching.size, which a new participant does not reshuffle), one job per batch,
# after its participants' validation (their run indexes are its inputs):
# - of each participant only the logs of the runs to identify are read (the non-training
#   pursuit runs of the identification session whose motion axis is that of a configured
#   condition), each checked with the validation's per-log checks (bdft.io; a faulty run stops
#   the job or, with on_invalid_run: exclude, is left out);
# - for every such run and condition, the DFT of the measurement window (one period T_m of
#   the design, signals.forcing) gives the FRF of Eq. 3 (input over acceleration) at the
#   disturbance lines, the remnant from neighbouring free bins gives each FRF point an SD;
# - Eq. 4 (or Eq. 5.3) is fitted with the cost of Eq. 5 within the bounds of Table 2 (Table 5-3)
#   from several starts, all runs of the batch in one vectorised call, polished participant by
#   participant (so a participant's fits do not depend on who shares its batch);
# - plausibility checks of every identified run (issue 12; bdft.diagnostics): the touch moving
#   opposite to the target or the FRF phase near 180 deg at the lowest lines (a flipped axis),
#   the low-frequency gain far outside Appendix B or G at a bound (a unit error, naming the
#   unit that would fit), the delay above diagnostics.max_tau_s or at 0 (a clock offset); one
#   row per fired check.
# The batch's FRF lines, fits and checks are one table each, with column participant_id. Each
# run is fitted here once: every later stage, the Bode plots included, reads these tables.
rule identify_batch:
    input:
        raw=identification_raw_inputs,
        validated=batch_validation,
        appendix_b=os.path.join(PAPER_DIR, "appendix_b_parameters.tsv"),
    output:
        frf="results/{cohort}/identification/batches/{batch}_frf.tsv",
        fits="results/{cohort}/identification/batches/{batch}_fits.tsv",
        diagnostics="results/{cohort}/identification/batches/{batch}_diagnostics.tsv",
    log:
        "results/{cohort}/logs/identify_batch/{batch}.log",
    benchmark:
        "results/{cohort}/benchmarks/identify_batch/{batch}.tsv"
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=lambda wc: 5 * len(batch_members(wc)),
    params:
        participants=batch_members,
        raw_dir=lambda wc: raw_dir(wc.cohort),
        on_invalid_run=config["on_invalid_run"],
        qc=config["qc"],
        signals=signal_design(),
        conditions=config["conditions"],
        identification=identification_settings(),
        diagnostics=config["diagnostics"],
        code=code_digest("../scripts/identify_batch.py"),
    script:
        "../scripts/identify_batch.py"


# The Bode plots of an identification batch's participants, per condition one figure of the
# participants side by side on shared axes: the FRF points of each run (error bars 1 SD) from
# the identification's table and the participant's SA model of models.tsv.
rule plot_bode:
    input:
        frf="results/{cohort}/identification/batches/{batch}_frf.tsv",
        models="results/{cohort}/identification/models.tsv",
    output:
        **with_formats(
            {
                f"bode_{c}": report(
                    f"results/{{cohort}}/identification/figures/bode/{c}/{{batch}}.png",
                    caption="../../report/identification_bode.rst",
                    category="Identification",
                    subcategory=c,
                    labels={
                        "participants": "batch {batch}",
                        "figure": "Bode plots, SA models",
                    },
                )
                for c in conditions()
            }
        ),
    log:
        "results/{cohort}/logs/plot_bode/{batch}.log",
    benchmark:
        "results/{cohort}/benchmarks/plot_bode/{batch}.tsv"
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    params:
        participants=batch_members,
        structure=config["model"]["structure"],
        conditions=conditions(),
        figures=figure_settings(),
        code=code_digest("../scripts/plot_bode.py"),
    script:
        "../scripts/plot_bode.py"


# The frequency grid (III.A.1, Table 1): the disturbance lines that coincide with 2nd- or
# 3rd-order harmonics or intermodulation products of the target lines of a condition's axis
# (where any nonlinearity of the target-following biases H_hat coherently, unseen by the
# remnant), and the remnant bins of every line (the target harmonics are skipped).
rule frequency_grid:
    output:
        table="results/{cohort}/identification/frequency_grid.tsv",
    log:
        "results/{cohort}/logs/frequency_grid/frequency_grid.log",
    benchmark:
        "results/{cohort}/benchmarks/frequency_grid.tsv"
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=500,
        runtime=5,
    params:
        signals=signal_design(),
        conditions=config["conditions"],
        remnant_bins_each_side=config["frf"]["remnant_bins_each_side"],
        skip_harmonics=config["frf"]["remnant_skip_target_harmonics"],
        code=code_digest("../scripts/frequency_grid.py"),
    script:
        "../scripts/frequency_grid.py"


# The plausibility checks of the participants' runs joined into diagnostics.tsv; diagnosed.tsv
# lists the participants and conditions flagged in half or more of their runs, which are marked
# beside their SA models (and left out of the OSFA average with models.osfa_exclude_diagnosed).
# III.B.3: the subject-average (SA) model of a participant is the mean of their run parameters
# per condition, the one-size-fits-all (OSFA) model the mean of the SA parameters; the partially
# pooled (PP) model shrinks each participant's mean of log G, log omega, log zeta and tau towards
# the population by a one-way random-effects model (issue 15; variance components in
# pp_components.tsv). Each run's VAF is computed for its own, its participant's SA, PP and the
# OSFA model, and for SA, OSFA and PP fitted without the run (Fig. 11); Table 3 is the relative
# spread of the SA parameters. Failed fits (degenerate, or a parameter at a bound with a VAF
# below fit.low_vaf_pct) stay out of the SA, OSFA and PP means unless
# fit.include_failed_in_averages; excluded_fits.tsv lists them next to the models they would
# have entered. Every SA, OSFA and PP model is also written as a JSON document with a
# discrete-time realisation at the logging rate for a real-time canceller, all in one file
# keyed <level>_<participant>_<condition> (docs/model_export.md).
rule build_models:
    input:
        validated=validated,
        frf=identification_tables("frf"),
        fits=identification_tables("fits"),
        diagnostics=identification_tables("diagnostics"),
    output:
        diagnostics="results/{cohort}/identification/diagnostics.tsv",
        diagnosed="results/{cohort}/identification/diagnosed.tsv",
        run_parameters="results/{cohort}/identification/run_parameters.tsv",
        models="results/{cohort}/identification/models.tsv",
        model_vaf="results/{cohort}/identification/model_vaf.tsv",
        relative_spread="results/{cohort}/identification/relative_spread.tsv",
        left_out="results/{cohort}/identification/excluded_fits.tsv",
        pp_components="results/{cohort}/identification/pp_components.tsv",
        documents="results/{cohort}/identification/model_documents.json",
    log:
        "results/{cohort}/logs/build_models/build_models.log",
    benchmark:
        "results/{cohort}/benchmarks/build_models.tsv"
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    params:
        structure=config["model"]["structure"],
        conditions=config["conditions"],
        low_vaf_pct=config["fit"]["low_vaf_pct"],
        include_failed=config["fit"]["include_failed_in_averages"],
        pp_min_participants=config["model"]["pp_min_participants"],
        pp_target=config["model"]["pp_target"],
        pp_change_factors=config["model"]["pp_change_factors"],
        bounds=config["model"]["structures"][config["model"]["structure"]],
        bound_tolerance=config["fit"]["bound_tolerance"],
        osfa_exclude_diagnosed=config["models"]["osfa_exclude_diagnosed"],
        interval_confidence=config["models"]["interval_confidence"],
        n_bootstrap=config["stats"]["n_bootstrap"],
        seed=config["stats"]["seed"],
        signals=signal_design(),
        code=code_digest("../scripts/build_models.py"),
    script:
        "../scripts/build_models.py"


# Fig. 6 (the cohort's first participant: FRF points with the SA and OSFA models, per
# condition, as the thesis shows Subject 1), Fig. 11 (VAF of SA and OSFA models per condition)
# and Fig. 12 (SA parameters per condition, OSFA values as red diamonds).
rule plot_identification:
    input:
        frf=identification_tables("frf"),
        models="results/{cohort}/identification/models.tsv",
        model_vaf="results/{cohort}/identification/model_vaf.tsv",
        run_parameters="results/{cohort}/identification/run_parameters.tsv",
    output:
        **with_formats(
            {
                f"fig6_{c}": report(
                    f"results/{{cohort}}/identification/figures/fig6_bode_{c}.png",
                    caption="../../report/identification_fig6.rst",
                    category="Identification",
                    subcategory=c,
                    labels={
                        "participant": "first",
                        "figure": "Fig. 6 Bode plot, SA and OSFA",
                    },
                )
                for c in conditions()
            }
        ),
        **other_formats("vaf", "results/{cohort}/identification/figures/vaf.png"),
        **other_formats("parameters", "results/{cohort}/identification/figures/parameters.png"),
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
    benchmark:
        "results/{cohort}/benchmarks/plot_identification.tsv"
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=20,
    params:
        figures=figure_settings(),
        structure=config["model"]["structure"],
        conditions=list(config["conditions"]),
        first_participant=lambda wc: participants(wc.cohort)[0],
        code=code_digest("../scripts/plot_identification.py"),
    script:
        "../scripts/plot_identification.py"
