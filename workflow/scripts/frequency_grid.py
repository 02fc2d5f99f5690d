"""Rule frequency_grid: disturbance lines hit by target harmonics / intermodulation (bdft.frf)."""

import pandas as pd
from bdft import frf, io, signals
from bdft.runtime import rule_logging

with rule_logging(snakemake) as log:
    p = snakemake.params
    design, tm = p.signals["forcing"], p.signals["measurement_time_s"]
    parts = []
    for name, spec in p.conditions.items():
        # raises on off-grid lines or a bin shared by the condition's disturbance and a target
        grid = signals.frequency_grid(design, tm, spec["motion_axis"])
        axis = spec["target"][-1]
        forcing = signals.excited_bins(design, spec["motion_axis"])
        part = frf.frequency_grid_table(
            grid["disturbance"], {axis: grid[f"target_{axis}"]}, signals.base_frequency(tm),
            p.remnant_bins_each_side, forcing, p.skip_harmonics)
        part.insert(0, "condition", name)
        parts.append(part)
    table = pd.concat(parts, ignore_index=True).sort_values(["axis", "k"], kind="stable")
    io.write_tsv(table.reset_index(drop=True), snakemake.output.table)
    for row in table[table["coincides"]].itertuples():
        log.warning("%s (target %s): disturbance line %d (bin %d) = %s", row.condition, row.axis,
                    row.k, row.n, row.products)
