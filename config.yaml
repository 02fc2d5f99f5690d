# The default study: the simulated cohort of Khoshnewiszadeh (2020), Part I. Snakemake reads
# this file only when your own config names no cohorts (see the README, "Analysing your own
# cohort"). Every analysis setting defaults to the thesis' value in
# workflow/schemas/config.schema.json; set one here or in your own config to change it, e.g.
#   fit: {n_starts: 5}
# A mapping you give replaces the default as a whole (conditions: {HOR: {...}} analyses HOR only).

cohorts:
  khoshnewiszadeh2020:
    simulate:
      design: khoshnewiszadeh2020
      seed: 2020
      n_participants: 18

run_cohorts: [khoshnewiszadeh2020]
