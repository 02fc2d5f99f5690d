"""Rules import_participant, import_participants_table and the plausibility checks on a
lab-style export (tests/lab_export.py) of a simulated cohort, one participant with a flipped
vertical touch axis."""

from __future__ import annotations

from pathlib import Path

import lab_export
import pandas as pd
import pytest
from bdft import cli, io, labimport, simulate
from conftest import snakemake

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


def test_import_then_identify_and_diagnose(tmp_path, export):
    snakemake(tmp_path, "results/lab/identification/models.tsv", configfile=config(tmp_path, export))
    raw = tmp_path / "results/lab/raw"
    # the rules wrote what `bdft import` writes, byte for byte
    labimport.import_cohort(export, export.parent / "format.yaml", tmp_path / "direct")
    # (Snakemake marks a directory output with a hidden .snakemake_timestamp)
    written = sorted(p.relative_to(raw) for p in raw.rglob("*")
                     if p.is_file() and not p.name.startswith("."))
    assert written == sorted(p.relative_to(tmp_path / "direct")
                             for p in (tmp_path / "direct").rglob("*") if p.is_file())
    for rel in written:
        assert (raw / rel).read_bytes() == (tmp_path / "direct" / rel).read_bytes(), rel
    # tolerant QC: the export's lift-offs bridged and recorded, the edge clip counted
    index = io.load_run_index(tmp_path / "results/lab/qc/run_index.tsv")
    assert (index["status"] == "ok").all()
    lifted = index[index["n_liftoffs"] > 0]
    assert len(lifted) == 1 and lifted["n_liftoffs"].iloc[0] == 2
    assert lifted["liftoff_s"].iloc[0] == pytest.approx(0.25, abs=0.02)  # events at 60-120 Hz
    clipped = index[index["training"]].sort_values(["participant_id", "run"]).iloc[0]
    assert clipped["edge_fraction"] == pytest.approx(0.3 / 81.92, abs=0.03 / 81.92)
    # the flipped participant is diagnosed, named with the cause, and left out of the OSFA
    diag = pd.read_csv(tmp_path / "results/lab/identification/diagnostics.tsv", sep="\t")
    assert set(diag["participant_id"]) == {"sub-02"}
    assert set(diag["condition"]) == {"VER"}
    flips = diag[diag["check"] == "touch_opposite_target"]
    assert flips["likely_cause"].str.startswith("flipped touch axis: touch_z").all()
    models = pd.read_csv(tmp_path / "results/lab/identification/models.tsv", sep="\t",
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


def test_osfa_keeps_diagnosed_participants_when_configured(tmp_path, export):
    snakemake(tmp_path, "results/lab/identification/models.tsv",
              configfile=config(tmp_path, export, exclude=False))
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
        proc = snakemake(tmp_path, "results/lab/raw/sub-01", configfile=config(tmp_path, export),
                         check=False)
        assert proc.returncode != 0
        log = (tmp_path / "results/lab/logs/import_participant/sub-01.log").read_text()
        assert str(bad.resolve()) in log
        assert not (tmp_path / "results/lab/raw/sub-01").exists()
    finally:
        bad.write_bytes(original)
