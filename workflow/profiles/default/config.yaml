# Local runs: `snakemake --profile workflow/profiles/default` (used by `make all`).
cores: all
printshellcmds: true
show-failed-logs: true
rerun-incomplete: true
latency-wait: 5
