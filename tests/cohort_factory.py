"""Writer of a small VALID synthetic cohort in the raw-data format of spec section 2.

Tests build it once, copy it, and break the copy one way at a time. The signals are plausible
(sines on the screen, a small cabin acceleration), not a simulation of the thesis' experiment;
they sit on lines of its design (Table 1, T_m = 81.92 s), as validation requires, with made-up
amplitudes.

    root = write_cohort(tmp_path / "raw")
    log, sidecar = run_files(root, "sub-01", "ses-1", "pursuit", "y", 2)
    edit_log(log, lambda df: df.drop(columns="touch_y"))
"""

from __future__ import annotations

import gzip
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

FS = 100.0
DURATION_S = 90.0
TM = 81.92  # T_m of the thesis' design [s]
WINDOW = (8.08, 90.0)  # the last 81.92 s
STEP_DWELL = 3.0
STEP_ENDPOINTS = [[-60.0, 40.0], [60.0, -40.0], [0.0, 0.0]]

# (session, task, axis, run, training): a day of identification and a day of evaluation.
DESIGN = (
    ("ses-1", "pursuit", "none", 1, True),
    ("ses-1", "pursuit", "y", 2, False),
    ("ses-1", "pursuit", "z", 3, False),
    ("ses-2", "step", "none", 1, False),
    ("ses-2", "pursuit", "y", 2, False),
)
PARTICIPANTS = ("sub-01", "sub-02")
# A surge run (the Chapter 5 extension): its log needs column accel_x.
SURGE_RUN = ("ses-2", "pursuit", "x", 3, False)


def run_stem(participant: str, session: str, task: str, axis: str, run: int) -> str:
    return f"{participant}_{session}_task-{task}_acq-{axis}_run-{run:02d}_beh"


def run_files(root, participant: str, session: str, task: str, axis: str, run: int):
    """Paths (log, sidecar) of one run of a cohort at ``root``."""
    beh = Path(root) / participant / session / "beh"
    stem = run_stem(participant, session, task, axis, run)
    return beh / f"{stem}.tsv.gz", beh / f"{stem}.json"


def make_log(axis: str, seed: int, fs: float = FS, duration_s: float = DURATION_S,
             task: str = "pursuit") -> pd.DataFrame:
    """Samples of one run: target sines (a step run: the target dwells STEP_DWELL s at each of
    STEP_ENDPOINTS in turn), touch following them, acceleration along ``axis``."""
    rng = np.random.default_rng(seed)
    n = int(round(duration_s * fs))
    time = np.arange(n) / fs
    if task == "step":
        dwell = (time // STEP_DWELL).astype(int) % len(STEP_ENDPOINTS)
        target_y, target_z = np.asarray(STEP_ENDPOINTS)[dwell].T
    else:  # on Table 1's target lines (y: n = 3, 7, 19; z: n = 2, 13, 17)
        target_y = (60.0 * np.sin(2 * np.pi * 3 / TM * time)
                    + 40.0 * np.sin(2 * np.pi * 19 / TM * time + 0.5))
        target_z = (40.0 * np.sin(2 * np.pi * 2 / TM * time + 1.0)
                    + 30.0 * np.sin(2 * np.pi * 13 / TM * time))
    accel = {a: np.zeros(n) for a in ("x", "y", "z")}
    if axis in accel:  # on two of Table 1's disturbance lines (n = 51, 101)
        accel[axis] = (1.0 * np.sin(2 * np.pi * 101 / TM * time)
                       + 0.5 * np.sin(2 * np.pi * 51 / TM * time + 1.0)
                       + 0.05 * rng.standard_normal(n))
    contact = np.ones(n)
    contact[: int(0.5 * fs)] = 0.0  # finger lands after 0.5 s, well before the window
    table = pd.DataFrame({
        "time": time, "target_y": target_y, "target_z": target_z,
        "accel_y": accel["y"], "accel_z": accel["z"],
        "touch_y": target_y + 2.0 * rng.standard_normal(n) + 3.0 * accel["y"],
        "touch_z": target_z + 2.0 * rng.standard_normal(n) + 3.0 * accel["z"],
        "contact": contact.astype(int),
    })
    if axis == "x":
        table["accel_x"] = accel["x"]
    return table


def make_sidecar(task: str, axis: str, training: bool, fs: float = FS, window=WINDOW) -> dict:
    sidecar = {
        "SamplingFrequency": fs, "TaskName": task,
        "MotionAxis": None if axis == "none" else axis, "Training": training,
        "MeasurementWindow": list(window),
    }
    if task == "step":
        sidecar["StepDwell"] = STEP_DWELL
        sidecar["StepEndpoints"] = STEP_ENDPOINTS
    sidecar["Apparatus"] = "SIMONA"  # an extra key: kept by validation
    return sidecar


def write_log(path, table: pd.DataFrame) -> None:
    """Write a log as spec section 2: tab-separated, gzip, header row."""
    with gzip.open(path, "wt", compresslevel=1) as fh:
        table.to_csv(fh, sep="\t", index=False, float_format="%.10g")


def write_sidecar(path, document) -> None:
    Path(path).write_text(json.dumps(document, indent=1))


def write_cohort(root, participants=PARTICIPANTS, design=DESIGN) -> Path:
    """Write a valid cohort (participants.tsv, sessions files, logs and sidecars) at ``root``."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    pd.DataFrame({
        "participant_id": list(participants), "age": [24 + i for i in range(len(participants))],
        "sex": ["F", "M"] * (len(participants) // 2) + ["F"] * (len(participants) % 2),
        "height_cm": 175, "weight_kg": 70, "handedness": "R", "touchscreen_years": 8,
    }).to_csv(root / "participants.tsv", sep="\t", index=False)
    sessions = sorted({d[0] for d in design})
    for p_index, participant in enumerate(participants):
        (root / participant).mkdir(parents=True, exist_ok=True)
        pd.DataFrame({
            "session_id": sessions,
            "acq_date": [f"2020-02-{10 + i:02d}" for i in range(len(sessions))],
        }).to_csv(root / participant / f"{participant}_sessions.tsv", sep="\t", index=False)
        for session, task, axis, run, training in design:
            log, sidecar = run_files(root, participant, session, task, axis, run)
            log.parent.mkdir(parents=True, exist_ok=True)
            write_log(log, make_log(axis, seed=100 * p_index + run, task=task))
            write_sidecar(sidecar, make_sidecar(task, axis, training))
    return root


def edit_log(path, change: Callable[[pd.DataFrame], pd.DataFrame]) -> None:
    """Rewrite a log with ``change`` applied to its table."""
    table = pd.read_csv(path, sep="\t", compression="gzip")
    write_log(path, change(table))


def edit_sidecar(path, change: Callable[[dict], dict | None]) -> None:
    """Rewrite a sidecar with ``change`` applied (in place or returning the new document)."""
    document = json.loads(Path(path).read_text())
    result = change(document)
    write_sidecar(path, document if result is None else result)


def edit_table(path, change: Callable[[pd.DataFrame], pd.DataFrame]) -> None:
    """Rewrite participants.tsv or a sessions file with ``change`` applied."""
    table = pd.read_csv(path, sep="\t", dtype=str, keep_default_na=False)
    change(table).to_csv(path, sep="\t", index=False)
