"""Rule analyse_power_pool: SA parameters, run fits and evaluation line spectra of every pool
participant (the raw logs of pool/raw.tar)."""

import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from functools import partial

import pandas as pd
from bdft import io, power
from bdft.runtime import rule_logging


def participant_dirs(raw):
    return sorted(d for d in os.listdir(raw)
                  if d.startswith("sub-") and os.path.isdir(os.path.join(raw, d)))


with rule_logging(snakemake) as log, tempfile.TemporaryDirectory(prefix="bdft-pool-") as tmp:
    raw = str(io.extract_folder_archive(snakemake.input.raw, tmp))
    block = snakemake.params.power
    pids = participant_dirs(raw)
    analyse = partial(power.pool_participant, config=dict(snakemake.params.analysis),
                      evaluation=block["evaluation"], n_identify=block.get("split_identify_runs"),
                      with_fits=True)
    started = time.perf_counter()
    args = ([os.path.join(raw, p) for p in pids], pids)
    if snakemake.threads > 1 and len(pids) > 1:
        with ProcessPoolExecutor(max_workers=snakemake.threads) as pool:
            results = list(pool.map(analyse, *args, chunksize=4))
    else:
        results = [analyse(d, p) for d, p in zip(*args, strict=True)]
    log.info("analysed %d participants (%s evaluation) in %.1f s", len(pids),
             block["evaluation"], time.perf_counter() - started)
    sa = pd.concat([r[0] for r in results], ignore_index=True)
    lines = pd.concat([r[1] for r in results], ignore_index=True)
    fits = pd.concat([r[2] for r in results], ignore_index=True)
    io.write_tsv(sa.sort_values(["participant_id", "condition"]), snakemake.output.sa)
    io.write_tsv(lines, snakemake.output.lines)
    io.write_tsv(fits, snakemake.output.fits)
    for c, g in lines.groupby("condition"):
        log.info("%s: %d evaluation runs of %d participants", c,
                 len(g.drop_duplicates(["participant_id", "session", "run"])),
                 g["participant_id"].nunique())
