# The workflow profile: Snakemake reads it for every run of this Snakefile (it finds it as
# profiles/default, a link to this directory, next to the Snakefile), also together with
# another profile such as workflow/profiles/slurm, whose settings it then overrides. So only
# settings that hold for every executor belong here.
#
# The light per-participant rules (validation, identification) are `run:` jobs calling
# bdft.jobs: with this flag they run in a worker thread of the Snakemake process, which has
# imported the package once, instead of a new `snakemake` process per job. Cluster executors
# always work this way.
force-use-threads: true
printshellcmds: true
show-failed-logs: true
rerun-incomplete: true
# the greedy job selection: the ILP scheduler optimises temporary-file deletion and priorities,
# which this workflow does not use, at some tens of milliseconds per scheduling round
scheduler: greedy
