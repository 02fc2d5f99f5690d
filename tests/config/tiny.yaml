# Two simulated participants: the cohort of the end-to-end and per-rule tests.
cohorts:
  tiny:
    simulate:
      design: khoshnewiszadeh2020
      seed: 7
      n_participants: 2
run_cohorts: [tiny]
stats:
  n_bootstrap: 500
cancellation:
  gain_sweep_points: 11
