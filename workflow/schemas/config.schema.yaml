$schema: "https://json-schema.org/draft/2020-12/schema"
title: bdft-repro configuration
description: >
  Configuration of the bdft-repro workflow. Every analysis setting has the thesis' value as
  default; unknown keys are errors.
type: object
additionalProperties: false
required: [cohorts]
properties:
  cohorts:
    description: >-
      Mapping from a cohort name to its source (raw_dir or simulate). The cohorts of a config
      given with --configfile replace those of config.yaml: the default cohort is not added to
      them.
    type: object
    minProperties: 1
    propertyNames: {pattern: "^[A-Za-z0-9][A-Za-z0-9_.-]*$"}
    additionalProperties:
      type: object
      additionalProperties: false
      properties:
        raw_dir:
          description: Directory of existing per-run logs in the layout of spec section 2.
          type: string
        simulate:
          $ref: "#/$defs/simulate"
        import:
          $ref: "#/$defs/import"
        description: {type: string}
      oneOf:
        - required: [raw_dir]
        - required: [simulate]
        - required: [import]
  run_cohorts:
    description: >-
      Names of the cohorts to analyse, each a key of cohorts; default: every cohort in
      cohorts (after a --configfile with cohorts, those of that file).
    type: array
    items: {type: string}
  on_invalid_run:
    description: error stops the run; exclude drops the run and lists it in qc/excluded_runs.tsv.
    type: string
    enum: [error, exclude]
    default: error
  signals:
    type: object
    additionalProperties: false
    default: {}
    properties:
      measurement_time_s: {type: number, exclusiveMinimum: 0, default: 81.92}
      disturbance_k6_amplitude_m: {type: number, exclusiveMinimum: 0, default: 7.568e-3}
  sessions:
    type: object
    additionalProperties: false
    default: {}
    properties:
      identification: {type: string, pattern: "^ses-[A-Za-z0-9]+$", default: ses-1}
      evaluation: {type: string, pattern: "^ses-[A-Za-z0-9]+$", default: ses-2}
  conditions:
    description: Analysed conditions; each maps a motion axis to the screen input along it.
    type: object
    default:
      HOR: {motion_axis: y, acceleration: accel_y, input: touch_y, target: target_y}
      VER: {motion_axis: z, acceleration: accel_z, input: touch_z, target: target_z}
    additionalProperties:
      type: object
      additionalProperties: false
      required: [motion_axis, acceleration, input, target]
      properties:
        motion_axis: {type: string, enum: [x, y, z]}
        acceleration: {type: string, enum: [accel_x, accel_y, accel_z]}
        input: {type: string, enum: [touch_y, touch_z]}
        target: {type: string, enum: [target_y, target_z]}
  frf:
    type: object
    additionalProperties: false
    default: {}
    properties:
      remnant_bins_each_side:
        description: Neighbouring non-excited bins on each side of a line used to estimate the remnant.
        type: integer
        minimum: 1
        default: 3
      remnant_skip_target_harmonics:
        description: >
          The remnant estimate skips the 2nd and 3rd harmonics of the condition's target lines
          (they carry target-following power under any nonlinearity).
        type: boolean
        default: true
  model:
    type: object
    additionalProperties: false
    default: {}
    properties:
      structure:
        type: string
        enum: [gain_msd_delay, mass_spring_damper_delay]
        default: gain_msd_delay
      pp_min_participants:
        description: >-
          Partially pooled (PP) models: fewest participants of a condition for which the
          random-effects variance components are fitted by REML (statsmodels MixedLM); with fewer,
          the method-of-moments (ANOVA) estimator is used. The choice is recorded per condition.
        type: integer
        minimum: 2
        default: 5
      structures:
        type: object
        default:
          gain_msd_delay:
            parameters: [G, omega, zeta, tau]
            lower: [0.0, 0.0, 0.0, 0.0]
            upper: [35.0, 15.0, 2.0, 2.0]
            initial: [20.0, 6.0, 0.6, 0.1]
          mass_spring_damper_delay:
            parameters: [G, m, b, k, tau]
            lower: [0.0, 0.0, 0.0, 0.0, 0.0]
            upper: [30.0, 4.0, 12.0, 40.0, 2.0]
            initial: [15.0, 2.0, 2.0, 30.0, 0.1]
        additionalProperties:
          type: object
          additionalProperties: false
          required: [parameters, lower, upper, initial]
          properties:
            parameters: {type: array, items: {type: string}}
            lower: {type: array, items: {type: number}}
            upper: {type: array, items: {type: number}}
            initial: {type: array, items: {type: number}}
  fit:
    type: object
    additionalProperties: false
    default: {}
    properties:
      n_starts:
        description: >-
          Random starts of the multi-start optimiser, drawn uniformly inside the bounds. They
          come on top of the Table 2 initial values and a grid of 3 natural frequencies x 4
          delays, so a run is fitted from 1 + 12 + n_starts points (25 by default), the number
          that n_starts in run_parameters.tsv reports.
        type: integer
        minimum: 1
        default: 12
      seed: {type: integer, default: 0}
      bound_tolerance:
        description: A parameter within this fraction of its range from a bound is flagged as at the bound.
        type: number
        default: 0.001
      low_vaf_pct:
        description: >
          Runs whose own-model VAF [%] is below this are listed in the report; a run with a
          parameter at a bound and a VAF below this is a failed fit (kept out of the SA/OSFA means).
        type: number
        default: 70.0
      cost:
        description: >
          Cost minimised per run. eq5: the thesis' sum of |relative errors| (Eq. 5, standard
          errors from the M-estimator sandwich); ml: variance-weighted sum |H_hat - H|^2 / sigma_H^2
          (maximum likelihood, standard errors from the weighted least-squares sandwich).
        type: string
        enum: [eq5, ml]
        default: eq5
      degenerate_median_error:
        description: >
          A fit is degenerate (one line fitted, the others not) when the median |relative error|
          of its other lines is at least this (the degenerate minimum of Eq. 5 gives 1).
        type: number
        exclusiveMinimum: 0
        default: 0.5
      se_mismatch:
        description: >
          eq5 standard errors that allow for model mismatch (bdft.fit.m_estimator_covariance):
          at the lines whose residual the FRF noise does not explain (family-wise 5 % over the
          lines), the Rice-distribution moments of the residual; false: every line taken as
          noise-dominated (the correct-model sandwich), whose omega intervals covered 0.918 of
          the runs on six seeds of the default cohort (docs/statistics.md).
        type: boolean
        default: true
      include_failed_in_averages:
        description: Average failed fits (degenerate, or at a bound with low VAF) into the SA/OSFA models too.
        type: boolean
        default: false
  step:
    type: object
    additionalProperties: false
    default: {}
    properties:
      dwell_s: {type: number, exclusiveMinimum: 0, default: 3.0}
      endpoint_window_s: {description: Last part of each dwell used for the endpoint SD., type: number, exclusiveMinimum: 0, default: 1.5}
      endpoint_sd:
        description: >
          Endpoint SD of the step task (sd_mm): pooled = SD over all samples of a location's
          endpoint windows in a run (the thesis' "split into the four endpoint locations");
          within_window = mean of each window's own SD. Both are always in the tables.
        type: string
        enum: [pooled, within_window]
        default: pooled
  cancellation:
    type: object
    additionalProperties: false
    default: {}
    properties:
      gain_sweep_points: {type: integer, minimum: 3, default: 41}
      gain_sweep_max_factor:
        description: The sweep runs from G = 0 to this factor times the OSFA gain.
        type: number
        minimum: 1.0
        default: 1.25
      delay_mismatch_ms:
        type: array
        items: {type: number}
        default: [-50, -40, -30, -20, -10, 0, 10, 20, 30, 40, 50]
      adaptive_forgetting:
        description: Forgetting factor of the recursive least-squares adaptive canceller.
        type: number
        exclusiveMinimum: 0
        maximum: 1
        default: 0.999
      colour_scale_pct:
        description: Heat-map colour scale of Tables 5-4 to 5-11 (min, mid, max), used when it covers every value of the map; otherwise the scale is fitted to the data (the colour bar says which).
        type: array
        items: {type: number}
        default: [-80, -60, 20]
  run_budget:
    description: >-
      Identification-run budget (rule run_budget): SA, PP and OSFA rebuilt from n of each
      participant's identification runs, n = 1 ... runs per condition.
    type: object
    additionalProperties: false
    default: {}
    properties:
      max_draws:
        description: >-
          Every subset of n runs is used when a participant has at most this many; otherwise
          this many seeded random draws per n.
        type: integer
        minimum: 1
        default: 200
      seed: {description: Seed of the subset draws., type: integer, default: 15}
      tolerance_pp:
        description: >-
          run_budget_summary.tsv gives the smallest n whose reduction is within this many
          percentage points of the all-runs value.
        type: number
        exclusiveMinimum: 0
        default: 2.0
  figures:
    description: Figure files the plot rules write.
    type: object
    additionalProperties: false
    default: {}
    properties:
      svg:
        description: Also write an SVG beside every PNG (same name, .svg); the report links it.
        type: boolean
        default: false
  stats:
    type: object
    additionalProperties: false
    default: {}
    properties:
      h1_expected_reduction_pct: {type: number, default: 88.0}
      h1_margin_pp:
        description: >
          H1 margin delta [percentage points]: accepted when the one-sided 95 % sign-test lower
          bound of the median reduction is at least h1_expected_reduction_pct - delta. Default 4:
          one between-subject SD (3.92 %) of the Mobertz SA VAF behind the 88 % (docs/statistics.md).
        type: number
        minimum: 0
        default: 4.0
      h2b_margin_pp:
        description: >-
          H2b (PP cancels at least as well as SA): non-inferiority margin of the paired
          one-sided Wilcoxon test of PP - SA [percentage points of Eq. 6].
        type: number
        minimum: 0
        default: 2.0
      alpha: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.05}
      n_bootstrap: {type: integer, minimum: 100, default: 5000}
      seed: {type: integer, default: 1}
  validation:
    description: Checks of the pipeline on simulated cohorts (the only settings that meet the truth).
    type: object
    additionalProperties: false
    default: {}
    properties:
      recovery_thresholds:
        description: >
          Issue 4's median |relative error| [%] of G, omega, zeta and median |error| [ms] of tau:
          reported next to the medians, no longer a pass rule (withdrawn, issue 14).
        type: object
        additionalProperties: false
        default: {G: 5.0, omega: 2.0, zeta: 5.0, tau: 2.0}
        properties:
          G: {type: number}
          omega: {type: number}
          zeta: {type: number}
          tau: {type: number}
      recovery_p95_limits:
        description: >
          Largest 95th percentile of |relative error| [%] of G, omega, zeta and of |error| [ms]
          of tau over the runs that entered the averages.
        type: object
        additionalProperties: false
        default: {G: 20.0, omega: 10.0, zeta: 30.0, tau: 10.0}
        properties:
          G: {type: number}
          omega: {type: number}
          zeta: {type: number}
          tau: {type: number}
      gross_error:
        description: >
          A run's estimate is a gross failure when its |relative error| [%] (G, omega, zeta) or
          |error| [ms] (tau) exceeds this; one that entered an SA/OSFA average fails the check.
        type: object
        additionalProperties: false
        default: {G: 40.0, omega: 25.0, zeta: 100.0, tau: 40.0}
        properties:
          G: {type: number}
          omega: {type: number}
          zeta: {type: number}
          tau: {type: number}
      gross_z:
        description: >
          A large error is a gross failure only when the run's own interval does not explain
          it: |estimate - pseudo-true value| / SE above this (an estimate without an SE, at a
          bound, always counts). 4 is beyond the 99.99th percentile of a calibrated |z|, and
          beyond the largest |z| of the default cohort's sound fits (3.8).
        type: number
        exclusiveMinimum: 0
        default: 4.0
      stop_on_gross_failure:
        description: >
          true: a gross failure that entered an SA/OSFA average stops the recovery check with an
          error (for a CI of the pipeline). false (default): the check records it (pass false,
          the runs listed in validation/recovery.tsv and in the report) and the workflow goes
          on, so that a simulated cohort of another seed or design still gets its report.
        type: boolean
        default: false
      confidence:
        description: Nominal coverage of the intervals estimate +- z SE checked against the truth.
        type: number
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        default: 0.95
      pseudo_truth:
        description: >
          The pseudo-true parameters the standard errors are checked against: the minimiser of
          the Eq. 5 cost of the true dynamics in expectation over the run's FRF noise, the
          expectation a mean over this many seeded draws (bdft.validation.pseudo_true_parameters).
        type: object
        additionalProperties: false
        default: {draws: 200, seed: 0}
        properties:
          draws: {type: integer, minimum: 10, default: 200}
          seed: {type: integer, minimum: 0, default: 0}
      coverage_band:
        description: Share of runs whose interval covers the pseudo-true value (validation.pseudo_truth) that passes, per parameter (low, high).
        type: array
        items: {type: number}
        minItems: 2
        maxItems: 2
        default: [0.92, 0.97]
  power:
    description: >
      Power analysis of H2 (planning target, docs/planning.md): a pool of simulated participants,
      cohorts of N drawn from it, the H2 test of bdft.stats per cohort.
    type: object
    additionalProperties: false
    default: {}
    properties:
      name:
        description: Output directory results/planning/<name>/ (default the design, plus _split for evaluation split).
        type: string
        pattern: "^[A-Za-z0-9][A-Za-z0-9_.-]*$"
      design: {type: string, enum: [khoshnewiszadeh2020, mobertz2017], default: khoshnewiszadeh2020}
      evaluation:
        description: >
          session = evaluate on the design's evaluation session (simulated for the pool);
          split = identify on the first runs of each condition of the identification session,
          evaluate on the others (cross-validation; the pool has no evaluation session).
        type: string
        enum: [session, split]
        default: session
      split_identify_runs:
        description: With evaluation split, runs per condition that identify (default half).
        type: integer
        minimum: 1
      runs_per_condition:
        description: Measurement runs per condition of the pool's design (default the design's).
        type: integer
        minimum: 1
      seed: {description: Seed of the pool and of the cohort draws., type: integer, minimum: 0, default: 2024}
      pool_size: {description: Simulated participants P in the pool., type: integer, minimum: 3, default: 120}
      n_cohorts: {description: Cohorts R drawn per N., type: integer, minimum: 1, default: 1000}
      n_participants:
        description: The grid of cohort sizes N (each at most pool_size).
        type: array
        items: {type: integer, minimum: 3}
        minItems: 1
        default: [4, 6, 8, 10, 12, 16, 20, 24, 30]
      ci_method:
        description: Binomial CI of the power (statsmodels proportion_confint; beta = Clopper-Pearson).
        type: string
        enum: [wilson, beta]
        default: wilson
      target_power: {description: Power drawn as the reference line., type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.8}
      models:
        description: >-
          Models whose power of beating OSFA power_runs.tsv gives against N and the number of
          identification runs (SA, PP: partially pooled).
        type: array
        items: {type: string, enum: [SA, PP]}
        minItems: 1
        default: [SA, PP]
      n_runs:
        description: >-
          Identification runs per participant and condition of power_runs.tsv (null: 1 up to
          the fewest runs a pool participant has in a condition).
        type: [array, "null"]
        items: {type: integer, minimum: 1}
        default: null
      options:
        description: >
          Simulator options of the pool over bdft.power.BASE_SIMULATOR_OPTIONS (parameter_source
          population, no sub-18 override); keys as in the simulate block's options.
        type: object
        default: {}
  qc:
    type: object
    additionalProperties: false
    default: {}
    properties:
      screen_width_mm: {description: "1024 px x 0.297 mm/px", type: number, default: 304.128}
      screen_height_mm: {description: "768 px x 0.297 mm/px", type: number, default: 228.096}
      max_abs_accel:
        description: "Largest plausible logged cabin acceleration [m/s^2]."
        type: number
        default: 50.0
      time_rtol: {description: Relative tolerance on the sampling interval., type: number, default: 1.0e-6}
      max_liftoff_s:
        description: >
          Longest lift-off (contact 0) inside a measurement window that is bridged by linear
          interpolation of the touch and recorded (qc/run_index.tsv n_liftoffs, liftoff_s); a
          longer one makes the run invalid. 0 = any lift-off is invalid (docs/import.md).
        type: number
        minimum: 0
        default: 0.25
      max_liftoff_fraction:
        description: Largest share of the measurement window that all bridged lift-offs together may cover.
        type: number
        minimum: 0
        maximum: 1
        default: 0.01
      max_edge_fraction:
        description: >
          Largest share of the measurement window with the touch held at a screen edge
          (clipping, qc/run_index.tsv edge_fraction); more makes the run invalid.
        type: number
        minimum: 0
        maximum: 1
        default: 0.02
      edge_margin_mm:
        description: A touch within this distance of an edge counts as at the edge (about one pixel).
        type: number
        minimum: 0
        default: 0.3
  models:
    type: object
    additionalProperties: false
    default: {}
    properties:
      osfa_exclude_diagnosed:
        description: >
          Leave participants with a plausibility diagnostic (identification/diagnostics.tsv:
          flipped axis, unit error, clock offset) out of the OSFA average (true, default), or
          average them in and only flag them (false).
        type: boolean
        default: true
  diagnostics:
    description: Plausibility checks after identification (identification/diagnostics.tsv, docs/import.md).
    type: object
    additionalProperties: false
    default: {}
    properties:
      flip_phase_deg:
        description: "|phase| of the FRF at the lowest disturbance lines above which an axis is taken as flipped."
        type: number
        default: 135.0
      flip_target_correlation:
        description: Correlation of touch and target below which the touch moves opposite to the target.
        type: number
        default: -0.5
      gain_factor:
        description: A low-frequency FRF gain more than this factor outside the Appendix B range is a unit error.
        type: number
        minimum: 1
        default: 3.0
      max_tau_s:
        description: A delay above this [s] (or at the lower bound 0) points to a clock offset between streams.
        type: number
        default: 0.3
      lowest_lines:
        description: Disturbance lines (from the lowest) used for the phase and gain checks.
        type: integer
        minimum: 1
        default: 2
  batching:
    description: >
      Very large cohorts: the analysis of each participant's logs (validation, identification,
      plausibility checks, Bode plots) runs in jobs of several participants instead of one job
      per participant, which saves a Python start and its imports per participant. A batch is
      fixed by the participant ids alone (sub-0137 with size 10 is in the batch of sub-0130 to
      sub-0139; an id without a trailing number is a batch of its own), so a new participant
      reruns its own batch only. Results are the same either way (docs/ARCHITECTURE.md).
    type: object
    additionalProperties: false
    default: {}
    properties:
      above:
        description: Cohorts with more participants than this are batched (0 batches every cohort).
        type: integer
        minimum: 0
        default: 100
      size:
        description: Participants per batch (the span of participant numbers a batch covers).
        type: integer
        minimum: 1
        default: 10
$defs:
  import:
    description: >
      A lab's own export (spec section 5, docs/import.md): rule import_participant writes it to
      results/<cohort>/raw/ in the layout of spec section 2.
    type: object
    additionalProperties: false
    required: [runs, format]
    properties:
      runs: {description: "The run sheet (TSV, workflow/schemas/runs.schema.yaml).", type: string}
      format: {description: "The format file (YAML, workflow/schemas/format.schema.yaml).", type: string}
      participants:
        description: The participants table, relative to the run sheet (default participants.tsv beside it).
        type: string
        default: participants.tsv
  simulate:
    description: Design and seed of the built-in simulator of the thesis' experiment (bdft.simulate).
    type: object
    additionalProperties: false
    required: [seed]
    properties:
      design:
        type: string
        enum: [khoshnewiszadeh2020, mobertz2017]
        default: khoshnewiszadeh2020
      seed: {type: integer, minimum: 0}
      n_participants: {type: integer, minimum: 1, default: 18}
      runs_per_condition:
        description: >
          Measurement runs per condition (default 4 for khoshnewiszadeh2020, in both sessions;
          8 for mobertz2017).
        type: integer
        minimum: 1
      evaluation_session:
        description: Whether the design has the evaluation session (ses-2); false = identification only.
        type: boolean
        default: true
      options:
        description: >
          Simulator settings (parameter source, spreads, operator, apparatus, step task), each
          overriding bdft.simulate.DEFAULTS; unknown keys are errors (docs/simulator.md).
        type: object
        default: {}
