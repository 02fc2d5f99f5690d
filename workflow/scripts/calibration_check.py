"""Rule calibration_check: the simulator's calibration bands, target and reached (issue 14)."""

import pandas as pd
from bdft import calibration, io
from bdft.runtime import rule_logging

with rule_logging(snakemake) as log:
    tables = {name: pd.read_csv(path, sep="\t", dtype={"participant_id": str})
              for name, path in snakemake.input.items() if name != "targets"}
    targets = pd.read_csv(snakemake.input.targets, sep="\t")
    table = calibration.calibration_table(calibration.calibration_measures(tables), targets)
    io.write_tsv(table, snakemake.output.table)
    with open(snakemake.output.note, "w") as fh:
        fh.write(calibration.BUILT_IN_NOTE)
    banded = table[table["in_band"].notna()]
    log.info("%d of %d calibration bands reached", int(banded["in_band"].astype(bool).sum()),
             len(banded))
    for r in banded[~banded["in_band"].astype(bool)].itertuples():
        log.info("outside its band: %s %s %s reached %s (band %s-%s, target %s)", r.measure,
                 r.condition, r.model, r.reached, r.low, r.high, r.target)
