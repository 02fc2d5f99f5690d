"""Rules validate_cohort, analyse_participant (its validation) and validation_complete on a raw_dir
cohort.

The cohort is the synthetic one of tests/cohort_factory.py (independent of the simulator),
analysed as a user's own data: `cohorts: {fixture: {raw_dir: ...}}`.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import cohort_factory as factory
import numpy as np
import pandas as pd
import pytest
from bdft import io
from conftest import snakemake

TARGET = "results/fixture/qc/validation.ok"


@pytest.fixture(scope="module")
def valid_raw(tmp_path_factory) -> Path:
    return factory.write_cohort(tmp_path_factory.mktemp("qc_rules") / "raw")


def setup(tmp_path: Path, valid_raw: Path, on_invalid: str = "error") -> tuple[Path, Path]:
    """A work directory with a copy of the cohort and a config naming it; returns (raw, config)."""
    raw = Path(shutil.copytree(valid_raw, tmp_path / "raw"))
    config = tmp_path / "fixture.yaml"
    config.write_text(f"cohorts:\n  fixture:\n    raw_dir: {raw}\nrun_cohorts: [fixture]\n"
                      f"on_invalid_run: {on_invalid}\n")
    return raw, config


def qc(workdir: Path, name: str) -> pd.DataFrame:
    return pd.read_csv(workdir / "results" / "fixture" / "qc" / name, sep="\t")


def written_dirs(workdir: Path) -> set[str]:
    return {p.name for p in (workdir / "results" / "fixture").iterdir()}


def test_valid_cohort_is_indexed(tmp_path, valid_raw):
    raw, config = setup(tmp_path, valid_raw)
    snakemake(tmp_path, TARGET, configfile=config)

    cohort = qc(tmp_path, "cohort.tsv")
    assert list(cohort["participant_id"]) == list(factory.PARTICIPANTS)
    assert list(cohort["n_logs"]) == [len(factory.DESIGN)] * len(factory.PARTICIPANTS)

    index = io.load_run_index(tmp_path / "results/fixture/qc/run_index.tsv")
    assert list(index.columns[: len(io.RUN_INDEX_COLUMNS)]) == list(io.RUN_INDEX_COLUMNS)
    assert len(index) == len(factory.DESIGN) * len(factory.PARTICIPANTS)
    assert (index["status"] == "ok").all()
    expected = sorted((p, s, r) for p in factory.PARTICIPANTS for s, _, _, r, _ in factory.DESIGN)
    assert list(index[["participant_id", "session", "run"]].itertuples(index=False, name=None)) == expected
    assert set(index["condition"]) == {"HOR", "VER", "none"}
    assert all(Path(p).is_file() and Path(p).is_relative_to(raw) for p in index["log_path"])
    for participant in factory.PARTICIPANTS:
        own = io.load_run_index(tmp_path / f"results/fixture/qc/participants/{participant}.tsv")
        assert own.equals(index[index["participant_id"] == participant].reset_index(drop=True))
        log = (tmp_path / f"results/fixture/logs/analyse_participant/{participant}.log").read_text()
        assert f"{participant}: {len(factory.DESIGN)} runs validated" in log and " s\n" in log

    excluded = qc(tmp_path, "excluded_runs.tsv")
    assert excluded.empty and list(excluded.columns) == list(io.EXCLUDED_COLUMNS)
    flag = (tmp_path / TARGET).read_text()
    assert "runs\t10" in flag and "excluded\t0" in flag
    # validation is each participant's job (analyse_participant): nothing else is written
    assert written_dirs(tmp_path) == {"qc", "logs", "benchmarks"}


def _nan_in_touch(raw: Path) -> Path:
    log, _ = factory.run_files(raw, "sub-02", "ses-1", "pursuit", "z", 3)
    factory.edit_log(log, lambda df: df.assign(touch_z=np.where(df.index == 4321, np.nan, df["touch_z"])))
    return log


def _not_in_participants(raw: Path) -> Path:
    factory.edit_table(raw / "participants.tsv", lambda t: t[t["participant_id"] != "sub-02"])
    return raw / "sub-02"


@pytest.mark.parametrize("fault, phrase", [
    (_nan_in_touch, "column touch_z has 1 NaN value(s) (first at time 43.21 s)"),
    (_not_in_participants, "participant sub-02 has logs but is not listed"),
])
def test_faulty_cohort_stops_before_any_result(tmp_path, valid_raw, fault, phrase):
    raw, config = setup(tmp_path, valid_raw)
    broken = fault(raw)
    proc = snakemake(tmp_path, TARGET, configfile=config, check=False)
    assert proc.returncode != 0
    assert broken.name in proc.stderr and phrase in proc.stderr
    # No partial output: the failed participant job's outputs are removed (Snakemake may leave
    # their empty directories), no flag, no run index.
    assert written_dirs(tmp_path) <= {"qc", "logs", "benchmarks", "identification"}
    broken_participant = "sub-02"
    assert not list((tmp_path / "results/fixture").rglob(f"{broken_participant}*_f*.tsv"))
    assert not (tmp_path / "results/fixture/qc/validation.ok").exists()
    assert not (tmp_path / "results/fixture/qc/run_index.tsv").exists()


def test_exclude_mode_lists_the_run_and_completes(tmp_path, valid_raw):
    raw, config = setup(tmp_path, valid_raw, on_invalid="exclude")
    broken = _nan_in_touch(raw)
    snakemake(tmp_path, TARGET, configfile=config)
    excluded = qc(tmp_path, "excluded_runs.tsv")
    assert list(excluded.columns) == list(io.EXCLUDED_COLUMNS)
    assert excluded[["participant_id", "session", "run", "file"]].values.tolist() == [
        ["sub-02", "ses-1", 3, broken.name]]
    assert "1 NaN value(s)" in excluded["reason"].iloc[0]
    index = qc(tmp_path, "run_index.tsv")
    assert (index["status"] == "excluded").sum() == 1
    assert "excluded\t1" in (tmp_path / TARGET).read_text()


def test_cohort_problem_stops_even_in_exclude_mode(tmp_path, valid_raw):
    raw, config = setup(tmp_path, valid_raw, on_invalid="exclude")
    broken = _not_in_participants(raw)
    proc = snakemake(tmp_path, TARGET, configfile=config, check=False)
    assert proc.returncode != 0 and broken.name in proc.stderr
    assert not (tmp_path / "results/fixture/qc/validation.ok").exists()
