$schema: "https://json-schema.org/draft/2020-12/schema"
title: format of a lab export
description: >
  How to read a lab's per-run files (spec section 5, docs/import.md): the reader, the screen,
  and per stream (columns on one time base) its time column, resampling and contract columns.
type: object
additionalProperties: false
required: [reader, screen, streams]
properties:
  reader:
    type: object
    additionalProperties: false
    required: [type]
    properties:
      type: {description: "csv/tsv (pandas), mat (.mat v5 via scipy.io, v7.3 via h5py), parquet (pyarrow); auto: by each file's suffix (.csv[.gz], .tsv[.gz], .mat, .parquet)", type: string, enum: [auto, csv, tsv, mat, parquet]}
      delimiter: {description: "CSV/TSV field separator (default , for csv, tab for tsv)", type: string}
      compression: {description: "CSV/TSV compression; infer from the suffix by default", type: string, enum: [infer, gzip, none], default: infer}
      mat_version: {description: "auto: HDF5 files are v7.3, others v5", type: string, enum: [auto, "5", "7.3"], default: auto}
  output_rate_hz: {description: "rate of the uniform output clock (the contract's SamplingFrequency)", type: number, exclusiveMinimum: 0, default: 100}
  screen:
    type: object
    additionalProperties: false
    required: [size_px, pixel_pitch_mm]
    properties:
      size_px: {description: "[width, height] in pixels", type: array, items: {type: number, exclusiveMinimum: 0}, minItems: 2, maxItems: 2}
      pixel_pitch_mm: {description: "size of one pixel [mm]", type: number, exclusiveMinimum: 0}
      origin: {description: "where the source's (0, 0) lies", type: string, enum: [centre, center, top-left, top-right, bottom-left, bottom-right], default: centre}
      y_direction: {description: "direction in which the horizontal coordinate grows", type: string, enum: [right, left], default: right}
      z_direction: {description: "direction in which the vertical coordinate grows (pixel rows: down)", type: string, enum: [up, down], default: up}
  participants:
    description: >
      The lab's own participants table (the file beside the run sheet, or the cohort's
      import.participants / bdft import --participants; .csv comma separated, else tab
      separated) mapped onto the contract's columns (spec section 2): columns renamed, values of
      a column mapped (every value of a mapped column must be listed), a prefix put before the
      ids. The defaults leave a table already in the contract unchanged.
    type: object
    additionalProperties: false
    default: {}
    properties:
      columns:
        description: "the lab's column -> the contract's, e.g. {ID: participant_id, gender: sex, height: height_cm}"
        type: object
        additionalProperties: {type: string}
        default: {}
      values:
        description: "per lab column, each value -> the contract's, e.g. {gender: {male: M, female: F}}"
        type: object
        additionalProperties:
          type: object
          additionalProperties: {type: [string, number]}
        default: {}
      id_prefix:
        description: "put before every participant id (sub-: the lab's 01 becomes sub-01)"
        type: string
        default: ""
  sidecar:
    description: "extra keys for every run's sidecar (e.g. StepDwell, StepEndpoints in contract mm)"
    type: object
    default: {}
  streams:
    description: "named streams; each contract column comes from exactly one"
    type: object
    minProperties: 1
    additionalProperties:
      type: object
      additionalProperties: false
      required: [time]
      properties:
        file: {description: "sheet column of this stream's file: path (default) or path_<name>", type: string, default: path}
        time:
          type: object
          additionalProperties: false
          required: [column, unit]
          properties:
            column: {description: "a column or variable; a matrix column MATLAB style, 1-based: log.motion(:,1)", type: string}
            unit: {type: string, enum: [s, ms, us, "µs"]}
            offset_s: {description: "added to this stream's time (a known clock offset)", type: number, default: 0}
        resample:
          description: "bandlimited (uniform streams, e.g. acceleration), hold (events: last event), linear"
          type: string
          enum: [bandlimited, hold, linear]
          default: linear
        max_end_gap_s:
          description: "hold only: the last event may be at most this long before the end of the other streams (else the log is taken as truncated)"
          type: number
          exclusiveMinimum: 0
          default: 0.5
        correct_hold_delay:
          description: "hold only: evaluate the hold E[d^2]/(2E[d]) later, removing its mean delay"
          type: boolean
          default: true
        columns:
          type: object
          propertyNames: {enum: [target_y, target_z, touch_y, touch_z, accel_x, accel_y, accel_z]}
          additionalProperties:
            type: object
            additionalProperties: false
            properties:
              column: {description: "a column or variable (struct fields with dots); a matrix column MATLAB style, 1-based: log.motion(:,2), log.signals.values(:,2)", type: string}
              unit: {description: "positions px, mm, m; acceleration g, m/s^2", type: string, enum: [px, mm, m, g, "m/s^2", "m/s2", "m/s²"]}
              sign: {type: number, enum: [1, -1], default: 1}
              constant: {description: "a constant value instead of a column (e.g. 0 for an axis without motion)", type: number}
            oneOf:
              - required: [column, unit]
              - required: [constant]
        contact:
          type: object
          additionalProperties: false
          required: [column]
          properties:
            column: {type: string}
            events:
              description: "the column holds touch events; the codes (text or numbers) of each kind"
              type: object
              additionalProperties: false
              required: [down, move, up]
              properties:
                down: {type: array, items: {type: [string, number]}}
                move: {type: array, items: {type: [string, number]}}
                up: {type: array, items: {type: [string, number]}}
