# Additions to workflow/profiles/slurm for the one-node test cluster of `make test-slurm`
# (tests/slurm/run_slurm_test.sh), given after it:
#   snakemake --profile workflow/profiles/slurm --profile workflow/profiles/slurm-local-test
# That cluster has no accounting database: sacct cannot report job states, so ask squeue
# (the test's slurm.conf keeps finished jobs visible for MinJobAge=600 s), submit without an
# account, and start polling after one second instead of forty. A real cluster needs none of it.
slurm-status-command: squeue
slurm-no-account: true
slurm-init-seconds-before-status-checks: 1
jobs: 4
# A job bundle of workflow/profiles/slurm must fit the test node (2 CPUs).
cores: 2
resources:
  mem_mb: 4000
latency-wait: 5
retries: 0
