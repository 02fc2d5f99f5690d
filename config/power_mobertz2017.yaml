# Planning target for the Mobertz-like design (Chapter 5), cross-validated within its single
# session: per condition the first 4 of the 8 runs identify the SA model, the last 4 evaluate.
# Layer it over the design's config (which brings the surge conditions):
#   snakemake results/planning/mobertz2017_split/power.tsv --cores 2 \
#     --configfile config/mobertz2017.yaml config/power_mobertz2017.yaml
power:
  design: mobertz2017
  evaluation: split
  split_identify_runs: 4
  seed: 2017
  pool_size: 60
  n_cohorts: 500
  n_participants: [4, 6, 8, 10, 12, 16, 20, 24]
  ci_method: wilson
  target_power: 0.8
