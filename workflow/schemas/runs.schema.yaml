$schema: "https://json-schema.org/draft/2020-12/schema"
title: run sheet of a lab export (one row)
description: >
  One row of the run sheet of an `import:` cohort source (spec section 5, docs/import.md):
  one run of one participant. Values are read from the TSV as text; run is an integer,
  training true/false (or 1/0), window_start_s and window_end_s numbers. Extra columns are kept
  out of the contract. Paths are relative to the sheet.
type: object
required: [participant_id, session, task, axis, run, training, path]
properties:
  participant_id: {description: "as in participants.tsv, e.g. sub-01", type: string, pattern: "^sub-[A-Za-z0-9]+$"}
  session: {description: "e.g. ses-1", type: string, pattern: "^ses-[A-Za-z0-9]+$"}
  task: {type: string, enum: [pursuit, step]}
  axis: {description: "motion axis: y (sway), z (heave), x (surge) or none", type: string, enum: [x, y, z, none]}
  run: {description: "run order within the session, from 1", type: integer, minimum: 1}
  training: {description: "training runs are never analysed", type: boolean}
  path: {description: "the run's source file, relative to the sheet", type: string, minLength: 1}
  acq_date: {description: "date of the session, YYYY-MM-DD", type: string, pattern: "^[0-9]{4}-[0-9]{2}-[0-9]{2}$"}
  window_start_s: {description: "start of the measurement window on the source clock [s]", type: number}
  window_end_s: {description: "end of the measurement window on the source clock [s]", type: number}
  sheet_row: {type: integer}
patternProperties:
  "^path_[A-Za-z0-9_]+$": {description: "a stream's own source file (stream key `file`)", type: string, minLength: 1}
dependentRequired:
  window_start_s: [window_end_s]
  window_end_s: [window_start_s]
