"""Rules import_participant, import_participants_table and the plausibility checks on a
lab-style export (tests/lab_export.py) of a simulated cohort, one participant with a flipped
vertical touch axis."""

from __future__ import annotations

import shutil
from pathlib import Path

import lab_export
import pandas as pd
import pytest
from bdft import cli, io, labimport, simulate
from conftest import snakemake
from test_incremental import parse_dry_run

CONFIG = cli.load_config(None)


@pytest.fixture(scope="module")
def export(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("import_rules")
    simulate.simulate_cohort({"seed": 5, "n_participants": 2, "runs_per_condition": 2,
                              "evaluation_session": False}, root / "raw", root / "truth",
                             {k: CONFIG[k] for k in ("signals", "conditions", "sessions", "step")})
    return lab_export.write_lab_export(root / "raw", root / "lab", flip_touch_z=True,
                                       faulty=["sub-02"])


def config(tmp_path: Path, sheet: Path, exclude: bool = True) -> Path:
    path = tmp_path / "lab.yaml"
    path.write_text(f"cohorts:\n  lab:\n    import: {{runs: {sheet}, format: "
                    f"{sheet.parent / 'format.yaml'}}}\nrun_cohorts: [lab]\n"
                    f"models: {{osfa_exclude_diagnosed: {str(exclude).lower()}}}\n")
    return path


@pytest.fixture(scope="module")
def imported(tmp_path_factory, export) -> Path:
    """The export imported and identified to its models (read-only: copy it to change it)."""
    work = tmp_path_factory.mktemp("imported")
    snakemake(work, "results/lab/identification/models.tsv", configfile=config(work, export))
    return work


def test_import_then_identify_and_diagnose(tmp_path, imported, export):
    raw = imported / "results/lab/raw"
    # the rules wrote what `bdft import` writes, byte for byte
    labimport.import_cohort(export, export.parent / "format.yaml", tmp_path / "direct")
    written = sorted(p.relative_to(raw) for p in raw.rglob("*") if p.is_file())
    assert written == sorted(p.relative_to(tmp_path / "direct")
                             for p in (tmp_path / "direct").rglob("*") if p.is_file())
    for rel in written:
        assert (raw / rel).read_bytes() == (tmp_path / "direct" / rel).read_bytes(), rel
    # every imported file is a declared output: none untracked, and a deleted log is imported
    # again by its participant's job (and only that job has it missing) in a run of the tables
    # (on a copy: the shared import stays whole)
    work = tmp_path / "work"
    shutil.copytree(imported, work, symlinks=True)
    cfg = config(work, export)
    listed = snakemake(work, "tables", "--list-untracked", configfile=cfg).stdout.split()
    assert not [f for f in listed if f.startswith("results/lab/raw/")], listed
    log = sorted((work / "results/lab/raw/sub-01").rglob("*_beh.tsv.gz"))[0]
    log.unlink()
    jobs = parse_dry_run(snakemake(work, "tables", "--dry-run", configfile=cfg).stdout)
    # (the tables beyond models.tsv were never built: their jobs have missing outputs too)
    missing = [j for j in jobs if j["reason"].startswith("Missing output files: results/lab/raw/")]
    assert [j["rule"] for j in missing] == ["import_participant_lab_sub_01"], missing
    assert str(log.relative_to(work)) in missing[0]["reason"]
    # tolerant QC: the export's lift-offs bridged and recorded, the edge clip counted
    index = io.load_run_index(imported / "results/lab/qc/run_index.tsv")
    assert (index["status"] == "ok").all()
    lifted = index[index["n_liftoffs"] > 0]
    assert len(lifted) == 1 and lifted["n_liftoffs"].iloc[0] == 2
    assert lifted["liftoff_s"].iloc[0] == pytest.approx(0.25, abs=0.02)  # events at 60-120 Hz
    clipped = index[index["training"]].sort_values(["participant_id", "run"]).iloc[0]
    assert clipped["edge_fraction"] == pytest.approx(0.3 / 81.92, abs=0.03 / 81.92)
    # the flipped participant is diagnosed, named with the cause, and left out of the OSFA
    diag = pd.read_csv(imported / "results/lab/identification/diagnostics.tsv", sep="\t")
    assert set(diag["participant_id"]) == {"sub-02"}
    assert set(diag["condition"]) == {"VER"}
    flips = diag[diag["check"] == "touch_opposite_target"]
    assert flips["likely_cause"].str.startswith("flipped touch axis: touch_z").all()
    models = pd.read_csv(imported / "results/lab/identification/models.tsv", sep="\t",
                         keep_default_na=False)
    sa = models[models["level"] == "SA"].set_index(["participant_id", "condition"])
    assert sa["diagnosed"].astype(str).tolist().count("True") == 1
    assert sa.loc[("sub-02", "VER"), "likely_cause"].startswith("flipped touch axis")
    osfa = models[models["level"] == "OSFA"].set_index("condition")
    assert osfa.loc["VER", "excluded_participants"] == "sub-02"
    assert int(osfa.loc["VER", "n_participants"]) == 1
    # the tables hold 10 significant digits
    assert osfa.loc["VER", "G"] == pytest.approx(sa.loc[("sub-01", "VER"), "G"], rel=1e-9)
    assert int(osfa.loc["HOR", "n_participants"]) == 2


def test_osfa_keeps_diagnosed_participants_when_configured(tmp_path, imported, export):
    # the imported cohort with the other setting: only the models are built again
    shutil.copytree(imported, tmp_path, dirs_exist_ok=True, symlinks=True)
    proc = snakemake(tmp_path, "results/lab/identification/models.tsv",
                     configfile=config(tmp_path, export, exclude=False))
    listing = proc.stdout + proc.stderr
    assert "rule build_models:" in listing and "rule import_participant_" not in listing
    models = pd.read_csv(tmp_path / "results/lab/identification/models.tsv", sep="\t",
                         keep_default_na=False)
    osfa = models[models["level"] == "OSFA"].set_index("condition")
    sa = models[models["level"] == "SA"]
    assert int(osfa.loc["VER", "n_participants"]) == 2
    assert osfa.loc["VER", "diagnosed_in"] == "sub-02"
    # the mean of the SA gains as written (10 significant digits)
    assert osfa.loc["VER", "G"] == pytest.approx(sa[sa["condition"] == "VER"]["G"].mean(),
                                                 rel=1e-9)


def test_corrupt_source_stops_the_import_naming_the_file(tmp_path, export):
    sheet = pd.read_csv(export, sep="\t", dtype=str, keep_default_na=False)
    first = sheet[(sheet["participant_id"] == "sub-01") & sheet["path"].str.endswith(".mat")].iloc[0]
    bad = export.parent / first["path"]
    original = bad.read_bytes()
    try:
        bad.write_bytes(original[: len(original) // 3])  # truncated
        proc = snakemake(tmp_path, "results/lab/raw/sub-01/sub-01_sessions.tsv", configfile=config(tmp_path, export),
                         check=False)
        assert proc.returncode != 0
        log = (tmp_path / "results/lab/logs/import_participant/sub-01.log").read_text()
        assert str(bad.resolve()) in log
        assert not (tmp_path / "results/lab/raw/sub-01").exists()
    finally:
        bad.write_bytes(original)
