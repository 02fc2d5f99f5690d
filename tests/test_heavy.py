"""Checks that must stay heavy (marker ``heavy``; ``make test-heavy``, which CI runs after
``make test``): a cohort of 90 participants, and the one-node Slurm cluster.

- 90 participants identified in their batches (identify_batch, ten participant numbers a job):
  every identification run is fitted; a participant's fits are those it gets in a cohort of
  its own (the batch does not couple participants, at the scale of a large study); the
  estimates recover the simulator's truth; a 91st participant reruns its own batch only.
- The tiny cohort through Slurm gives the same tables as a local run (tests/slurm/).
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from conftest import REPO, snakemake
from test_incremental import base_config, copy_participants, parse_dry_run

pytestmark = pytest.mark.heavy

N = 90
SIMULATE = {"seed": 90, "n_participants": N + 1, "evaluation_session": False}
KEYS = ["participant_id", "session", "run", "condition"]


def write_config(path: Path, cohorts: dict) -> Path:
    path.write_text(yaml.safe_dump({**base_config(), "cohorts": cohorts,
                                    "run_cohorts": list(cohorts)}))
    return path


def batch_targets(cohort: str, participants: list[str]) -> list[str]:
    """The identification batches of ``participants`` (ten participant numbers a batch)."""
    numbers = sorted({int(p.removeprefix("sub-")) // 10 for p in participants})
    return [f"results/{cohort}/identification/batches/n{n}_{kind}.tsv" for n in numbers
            for kind in ("frf", "fits", "diagnostics")]


def fits(workdir: Path, cohort: str) -> pd.DataFrame:
    files = sorted((workdir / "results" / cohort / "identification/batches").glob("*_fits.tsv"))
    return pd.concat([pd.read_csv(f, sep="\t") for f in files], ignore_index=True)


@pytest.fixture(scope="module")
def large(tmp_path_factory):
    """91 simulated participants; the first 90 as a raw cohort, identified in its batches."""
    tmp = tmp_path_factory.mktemp("large")
    sim_config = write_config(tmp / "sim.yaml", {"sim": {"simulate": SIMULATE}})
    snakemake(tmp / "sim", "results/sim/truth/simulation.json", configfile=sim_config)
    sim = tmp / "sim/results/sim/raw"
    everyone = sorted(p.name for p in sim.glob("sub-*"))
    assert len(everyone) == N + 1
    raw = tmp / "raw"
    copy_participants(sim, raw, everyone[:N])
    config = write_config(tmp / "large.yaml", {"large": {"raw_dir": str(raw)}})
    work = tmp / "work"
    snakemake(work, *batch_targets("large", everyone[:N]), configfile=config)
    return {"tmp": tmp, "sim": sim, "raw": raw, "config": config, "work": work,
            "everyone": everyone}


def test_ninety_participants_every_identification_run_is_fitted(large):
    table = fits(large["work"], "large")
    per_cell = table.groupby(["participant_id", "condition"]).size()
    # 4 sway and 4 heave identification runs per participant (Section III.E)
    assert set(per_cell.index.get_level_values(0)) == set(large["everyone"][:N])
    assert set(per_cell) == {4} and len(per_cell) == 2 * N
    assert np.isfinite(table[["G", "omega", "zeta", "tau", "vaf"]].to_numpy()).all()


def test_a_participants_fits_do_not_depend_on_its_batch_at_scale(large):
    """Two participants of full batches identified in a cohort of their own: the same bytes."""
    alone = ["sub-37", "sub-84"]
    raw = large["tmp"] / "alone_raw"
    copy_participants(large["raw"], raw, alone)
    config = write_config(large["tmp"] / "alone.yaml", {"alone": {"raw_dir": str(raw)}})
    work = large["tmp"] / "alone_work"
    snakemake(work, *batch_targets("alone", alone), configfile=config)
    for p in alone:
        batch = f"n{int(p.removeprefix('sub-')) // 10}"
        ours = pd.read_csv(large["work"] / f"results/large/identification/batches/{batch}_fits.tsv",
                           sep="\t", dtype=str, keep_default_na=False)
        theirs = pd.read_csv(work / f"results/alone/identification/batches/{batch}_fits.tsv",
                             sep="\t", dtype=str, keep_default_na=False)
        pd.testing.assert_frame_equal(  # the participant's rows, as text: the same bytes
            ours[ours["participant_id"] == p].reset_index(drop=True),
            theirs[theirs["participant_id"] == p].reset_index(drop=True))


def test_ninety_participants_recover_the_truth(large):
    """Median relative error of each parameter against the simulator's truth (read here, in a
    validation test, never by the analysis). Measured on this cohort (seed 90, 720 runs):
    G 3.6 %, omega 3.7 %, zeta 6.9 %, tau 4.9 %; with 720 runs a median's sampling SD is about
    0.2 %, so the bounds (G and omega 6 %, zeta 10 %, tau 8 %) leave room for a changed
    simulator draw and fail on a unit or sign error, a worse fit or a batch mixing up its
    members."""
    est = fits(large["work"], "large")
    truth = pd.read_csv(large["tmp"] / "sim/results/sim/truth/run_parameters.tsv", sep="\t")
    both = est.merge(truth, on=KEYS, suffixes=("", "_true"))
    assert len(both) == len(est)
    for p, limit in (("G", 0.06), ("omega", 0.06), ("zeta", 0.10), ("tau", 0.08)):
        error = np.median(np.abs(both[p] / both[f"{p}_true"] - 1))
        assert error < limit, (p, error)


def test_a_91st_participant_reruns_its_own_batch_only(large):
    new = large["everyone"][N]
    shutil.copytree(large["sim"] / new, large["raw"] / new)
    table = pd.read_csv(large["sim"] / "participants.tsv", sep="\t", dtype=str,
                        keep_default_na=False)
    table.to_csv(large["raw"] / "participants.tsv", sep="\t", index=False)
    targets = batch_targets("large", large["everyone"])
    jobs = parse_dry_run(snakemake(large["work"], *targets, "--dry-run",
                                   configfile=large["config"]).stdout)
    batches = {j["wildcards"]["batch"] for j in jobs if j["rule"] == "identify_batch"}
    assert batches == {f"n{int(new.removeprefix('sub-')) // 10}"}


def test_the_slurm_cluster_gives_the_same_tables_as_a_local_run():
    """tests/slurm/run_slurm_test.sh: the tiny cohort through a one-node Slurm cluster of this
    machine (installed with apt-get if missing) and locally, every table compared byte for
    byte."""
    if shutil.which("apt-get") is None and shutil.which("slurmctld") is None:
        pytest.skip("neither Slurm nor apt-get to install it on this machine")
    # a job Slurm cannot place stays pending forever: stop after 20 minutes (a pass takes 3-5)
    proc = subprocess.run(["bash", str(REPO / "tests/slurm/run_slurm_test.sh")],
                          capture_output=True, text=True, cwd=REPO, timeout=1200)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
