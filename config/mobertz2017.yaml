# Mobertz-like design (Chapter 5; issue 7 item 5): 16 participants, one identification session,
# surge (acq-x, column accel_x), sway (acq-y) and heave (acq-z), 8 runs per condition after two
# no-motion training runs. BDFT truth drawn from a population fitted to Appendix B (sway and
# heave); surge feedthrough from the simulator's surge ratios (docs/simulator.md).
#   snakemake --cores all --configfile config/mobertz2017.yaml
cohorts:
  mobertz2017:
    simulate:
      design: mobertz2017
      seed: 2017
      n_participants: 16
      runs_per_condition: 8
      evaluation_session: false
      options:
        parameter_source: population

run_cohorts: [mobertz2017]

sessions:
  identification: ses-1
  evaluation: ses-2

conditions:
  HOR: {motion_axis: y, acceleration: accel_y, input: touch_y, target: target_y}
  VER: {motion_axis: z, acceleration: accel_z, input: touch_z, target: target_z}
  SURGE_VER: {motion_axis: x, acceleration: accel_x, input: touch_z, target: target_z}
  SURGE_HOR: {motion_axis: x, acceleration: accel_x, input: touch_y, target: target_y}
