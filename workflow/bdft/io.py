"""Raw-data contract of spec section 2: reading a cohort's per-run logs into tidy tables.

Validation of a cohort (every check of issue 2, item 5) lives here too; every problem is
raised as :class:`RawDataError`, whose message starts with the offending file.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd

LOG_COLUMNS = ("time", "target_y", "target_z", "accel_y", "accel_z", "touch_y", "touch_z", "contact")

RUN_FILE = re.compile(
    r"^(?P<participant>sub-[A-Za-z0-9]+)_(?P<session>ses-[A-Za-z0-9]+)_task-(?P<task>[A-Za-z0-9]+)"
    r"_acq-(?P<axis>[A-Za-z0-9]+)_run-(?P<run>[0-9]{2,})_beh\.(?P<ext>tsv\.gz|json)$"
)


class RawDataError(ValueError):
    """A problem with a cohort's raw data; ``path`` is the file, ``problem`` what is wrong."""

    def __init__(self, path, problem: str):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


def read_sidecar(path) -> dict:
    """Read a run's ``_beh.json`` sidecar."""
    try:
        with open(path) as fh:
            return json.load(fh)
    except json.JSONDecodeError as exc:
        raise RawDataError(path, f"invalid JSON ({exc.msg} at line {exc.lineno})") from None


def read_run(path) -> pd.DataFrame:
    """Read a run log (``_beh.tsv.gz``): one row per sample, the columns of spec section 2."""
    try:
        return pd.read_csv(path, sep="\t", compression="gzip")
    except (OSError, EOFError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise RawDataError(path, f"cannot read the log ({exc})") from None


def window_slice(sampling_frequency: float, window: tuple[float, float]) -> slice:
    """Samples of the half-open measurement window [start, end) s at ``sampling_frequency`` Hz."""
    start = int(round(window[0] * sampling_frequency))
    n = int(round((window[1] - window[0]) * sampling_frequency))
    return slice(start, start + n)


def measurement_window(run: pd.DataFrame, sampling_frequency: float, window) -> pd.DataFrame:
    """The rows of ``run`` inside its measurement window (8192 samples for 81.92 s at 100 Hz)."""
    return run.iloc[window_slice(sampling_frequency, tuple(window))].reset_index(drop=True)


def load_run_index(path) -> pd.DataFrame:
    """Read a run index written by validation (``qc/participants/<id>.tsv`` or ``qc/run_index.tsv``)."""
    index = pd.read_csv(path, sep="\t", dtype={"participant_id": str, "session": str})
    return index


def analysable_runs(index: pd.DataFrame, session: str, task: str) -> pd.DataFrame:
    """Runs of ``index`` that passed validation, are not training, of ``session`` and ``task``."""
    ok = (index["status"] == "ok") & (~index["training"].astype(bool))
    ok &= (index["session"] == session) & (index["task"] == task)
    return index[ok].sort_values(["participant_id", "session", "run"]).reset_index(drop=True)


def as_array(run: pd.DataFrame, column: str) -> np.ndarray:
    return run[column].to_numpy(dtype=float)


def parse_run_filename(path) -> dict | None:
    """Entities of a run file name (spec section 2), or None when it does not match."""
    match = RUN_FILE.match(Path(path).name)
    if match is None:
        return None
    entities = match.groupdict()
    entities["run"] = int(entities["run"])
    return entities
