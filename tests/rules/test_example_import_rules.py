"""Rules import_participant and import_participants_table on the example export of
``bdft example-import`` (bdft.labexample): MATLAB matrix columns and the lab's own
participants table mapped by the format file."""

from __future__ import annotations

import pandas as pd
from bdft import cli, io, labexample
from conftest import snakemake

CONFIG = cli.load_config(None)


def test_example_export_through_the_import_rules(tmp_path):
    sheet = labexample.write_example_export(tmp_path / "lab", CONFIG, n_participants=1,
                                            touch="mat")
    config = tmp_path / "lab.yaml"
    config.write_text(f"cohorts:\n  ex:\n    import: {{runs: {sheet}, format: "
                      f"{sheet.parent / 'format.yaml'}, participants: participants.csv}}\n"
                      f"run_cohorts: [ex]\n")
    snakemake(tmp_path, "results/ex/raw/participants.tsv",
              "results/ex/raw/sub-01/sub-01_sessions.tsv",
              configfile=config)
    raw = tmp_path / "results/ex/raw"
    table = pd.read_csv(raw / "participants.tsv", sep="\t", dtype=str)
    lab = pd.read_csv(sheet.parent / "participants.csv", dtype=str)
    assert table["participant_id"].tolist() == ["sub-01"] == ["sub-" + i for i in lab["ID"]]
    assert table["sex"].tolist() == lab["gender"].map({"male": "M", "female": "F"}).tolist()
    assert table["height_cm"].tolist() == lab["height"].tolist()
    result = io.judge_cohort(raw, {k: CONFIG[k] for k in ("qc", "signals", "conditions")},
                             ("ses-1",))
    assert result["summary"]["errors"] == 0
    assert result["summary"]["runs_ok"] == result["summary"]["runs"] == len(
        pd.read_csv(sheet, sep="\t"))
