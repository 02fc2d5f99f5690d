# Slurm runs with snakemake-executor-plugin-slurm (pip install -e ".[slurm]"):
#
#   snakemake --profile workflow/profiles/slurm [--configfile my-study.yaml]
#
# Run it on the login node (Snakemake submits one sbatch job per job or job group and waits).
# Resources: each rule declares what it needs (mem_mb, runtime, threads); the values below
# are only the defaults for rules that declare nothing. Nothing here names a cluster:
# no partition, no account. The plugin submits to the cluster's default partition (the one
# `sinfo` marks with `*`) and picks the account itself; to choose, add to the command line
#   --set-resources 'analyse_participant:slurm_partition="short"'   (one rule), or
#   --slurm-partition-config partitions.yaml                          (automatic choice), or
#   a site profile of your own given after this one: --profile workflow/profiles/slurm --profile mysite
# See docs/cluster.md.
executor: slurm
jobs: 100
latency-wait: 60
rerun-incomplete: true
printshellcmds: true
show-failed-logs: true
retries: 1
# Per-participant jobs are short (seconds): submitted one by one, a cohort of hundreds of
# participants would mean hundreds of sbatch jobs, each paying the queue wait and the start of
# Snakemake on the node. Bundle them: the jobs of up to 10 participants go into one Slurm job.
# A bundle asks for at most `cores` cores and `resources: mem_mb` (scoped per submission) and
# runs its jobs side by side within that.
groups:
  analyse_participant: participants
group-components:
  participants: 10
cores: 8
resources:
  mem_mb: 16000
default-resources:
  mem_mb: 2000
  runtime: 30
  # Empty: the plugin asks `sinfo` for the cluster's default partition (no environment
  # variable, no site name). Override as described above.
  slurm_partition: "''"
