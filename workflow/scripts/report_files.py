"""Rules report_files_*: the report folder's copies of the files its pages link."""

from bdft.runtime import place_file, rule_logging

with rule_logging(snakemake) as log:
    for name, target in snakemake.output.items():
        place_file(snakemake.input[name], target)
        log.info("%s -> %s", snakemake.input[name], target)
