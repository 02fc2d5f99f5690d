# The workflow profile: Snakemake reads it for every run of this Snakefile (it finds it as
# profiles/default, a link to this directory, next to the Snakefile), also together with
# another profile such as workflow/profiles/slurm, whose settings then override these. Only
# resource settings belong here; every rule declares its own threads and resources, these
# are the fallback for a rule that does not.
default-resources:
  mem_mb: 1000
  runtime: 10
