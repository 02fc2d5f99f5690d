# Planning target: power of H2 (SA > OSFA) against the number of participants (docs/planning.md).
#   snakemake results/planning/khoshnewiszadeh2020/power.tsv --cores 2 --configfile config/power.yaml
# Not part of `rule all`; the default cohort of config.yaml is not built by this target.
power:
  design: khoshnewiszadeh2020
  evaluation: session          # evaluate on the simulated evaluation session (ses-2)
  seed: 2024
  pool_size: 120
  n_cohorts: 1000
  n_participants: [4, 6, 8, 10, 12, 16, 20, 24, 30]
  ci_method: wilson
  target_power: 0.8
