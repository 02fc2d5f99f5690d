"""Rule frequency_grid: disturbance lines hit by target harmonics / intermodulation (bdft.frf)."""

import numpy as np
from bdft import frf, io, signals
from bdft.runtime import rule_logging

with rule_logging(snakemake) as log:
    p = snakemake.params
    grid = signals.thesis_frequency_grid(p.measurement_time_s)  # raises on off-grid / shared bins
    axes = sorted({spec["target"][-1] for spec in p.conditions.values()})
    forcing = np.union1d(grid["disturbance"], np.concatenate([grid[f"target_{a}"] for a in ("y", "z")]))
    table = frf.frequency_grid_table(
        grid["disturbance"], {a: grid[f"target_{a}"] for a in axes},
        signals.base_frequency(p.measurement_time_s), p.remnant_bins_each_side, forcing,
        p.skip_harmonics)
    by_axis = {spec["target"][-1]: name for name, spec in p.conditions.items()}
    table.insert(0, "condition", [by_axis[a] for a in table["axis"]])
    io.write_tsv(table, snakemake.output.table)
    for row in table[table["coincides"]].itertuples():
        log.warning("%s (target %s): disturbance line %d (bin %d) = %s", row.condition, row.axis,
                    row.k, row.n, row.products)
