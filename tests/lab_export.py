"""Writer of a lab-style export of a cohort that the project's simulator wrote in the contract.

What a lab's own logger would produce for the same experiment (issue 12):

- touch events at an irregular 60-120 Hz (intervals uniform in [1/120, 1/60] s) in integer
  pixels, origin top-left, rows growing downwards; event types down/move/up (text in CSV and
  Parquet, Android's codes 0/2/1 in .mat); the position at an event is the contract touch at
  that instant (linear between its 100 Hz samples), rounded to a pixel;
- the motion computer's log at 250 Hz: acceleration in g (heave positive DOWN, the format
  file says sign -1) and the target in (fractional) pixels, both computed exactly from Table 1
  at the 250 Hz instants (checked against the contract's 100 Hz values);
- per run one of: two CSV files (touch.csv, motion.csv), one .mat v5 (scipy.io), one .mat
  v7.3 (h5py), one Parquet table holding both streams as sparse rows;
- optional brief lift-offs (an up event, no events for the gap, a down event; position held)
  and edge clipping (the touch held at the left screen edge, x = 0 px).

``write_lab_export(raw, out)`` returns the run sheet path; ``FORMAT`` is the matching format file.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import yaml
from bdft import io, signals
from bdft.labexample import PITCH, SIZE_PX, touch_events
from bdft.labexample import to_px as _to_px

MOTION_RATE = 250.0
KINDS = ("csv", "mat5", "mat73", "parquet")

FORMAT = {
    "reader": {"type": "auto"},
    "output_rate_hz": 100,
    "screen": {"size_px": list(SIZE_PX), "pixel_pitch_mm": PITCH, "origin": "top-left",
               "y_direction": "right", "z_direction": "down"},
    "sidecar": {},
    "streams": {
        "touch": {
            "file": "touch", "time": {"column": "t_touch_ms", "unit": "ms"}, "resample": "hold",
            "columns": {"touch_y": {"column": "touch_x_px", "unit": "px"},
                        "touch_z": {"column": "touch_y_px", "unit": "px"}},
            "contact": {"column": "event",
                        "events": {"down": ["down", 0], "move": ["move", 2], "up": ["up", 1]}},
        },
        "motion": {
            "file": "motion", "time": {"column": "t_motion_s", "unit": "s"},
            "resample": "bandlimited",
            "columns": {"accel_y": {"column": "acc_sway_g", "unit": "g"},
                        "accel_z": {"column": "acc_heave_g", "unit": "g", "sign": -1},
                        "target_y": {"column": "target_x_px", "unit": "px"},
                        "target_z": {"column": "target_y_px", "unit": "px"}},
        },
    },
}
EVENT_CODES = {"down": 0, "up": 1, "move": 2}


def motion_log(log: pd.DataFrame, sidecar: dict, axis: str, forcing=None):
    """The motion computer's 250 Hz log (t_motion_s, acc_sway_g, acc_heave_g, target px)."""
    duration = len(log) / 100.0  # the logger runs as long as the contract run (90 s)
    t = np.arange(int(round(duration * MOTION_RATE))) / MOTION_RATE
    accel = signals.disturbance_acceleration(t, signals.disturbance_table(forcing))
    acc = {a: accel if axis == a else np.zeros(t.size) for a in ("y", "z")}
    if sidecar["TaskName"] == "pursuit":
        mirror = tuple(float(v) for v in sidecar.get("TargetMirror", (1.0, 1.0)))
        realisation = [tuple(m) for m in signals.MIRROR_SIGNS].index(mirror)
        target = {a: signals.target_signal(t, a, realisation) for a in ("y", "z")}
    else:  # the step target dwells: hold the contract's 100 Hz value
        idx = np.minimum(np.floor(t * 100 + 1e-9).astype(int), len(log) - 1)
        target = {a: log[f"target_{a}"].to_numpy()[idx] for a in ("y", "z")}
    # the exact synthesis is the simulator's signal: check it at the contract's instants
    common = np.arange(0, t.size, int(MOTION_RATE / 50))[: len(log) // 2]
    for a in ("y", "z"):
        contract = log[f"accel_{a}"].to_numpy()[::2][: common.size]
        assert np.max(np.abs(acc[a][common] - contract)) < 2e-6, "accel synthesis differs"
        contract_t = log[f"target_{a}"].to_numpy()[::2][: common.size]
        assert np.max(np.abs(target[a][common] - contract_t)) < 2e-3, "target differs"
    tx, ty = _to_px(target["y"], target["z"])
    return pd.DataFrame({"t_motion_s": t, "acc_sway_g": acc["y"] / 9.80665,
                         "acc_heave_g": -acc["z"] / 9.80665,
                         "target_x_px": np.round(tx, 4), "target_y_px": np.round(ty, 4)})


def _write_mat(path: Path, touch: pd.DataFrame, motion: pd.DataFrame, version: str) -> None:
    variables = {c: motion[c].to_numpy(dtype=float) for c in motion.columns}
    variables.update({c: touch[c].to_numpy(dtype=float) for c in touch.columns if c != "event"})
    variables["event"] = touch["event"].map(EVENT_CODES).to_numpy(dtype=float)
    if version == "5":
        import scipy.io

        scipy.io.savemat(path, {k: v.reshape(-1, 1) for k, v in variables.items()})
    else:
        import h5py

        with h5py.File(path, "w", userblock_size=512) as fh:
            for k, v in variables.items():
                fh.create_dataset(k, data=v.reshape(1, -1))  # MATLAB's column vectors
        with open(path, "r+b") as fh:  # MATLAB's 7.3 header in the user block
            fh.write(b"MATLAB 7.3 MAT-file, written by tests/lab_export.py".ljust(116))


def write_lab_export(raw_dir, out_dir, seed: int = 12, kinds=KINDS, liftoff_runs=1,
                     edge_runs=1, flip_touch_z=False, accel_unit_scale=1.0,
                     faulty=None) -> Path:
    """Export every run of the contract cohort ``raw_dir`` as a lab would to ``out_dir``.

    Runs cycle through ``kinds``. The first ``liftoff_runs`` analysed identification runs get
    two lift-offs (0.10 and 0.15 s); the first ``edge_runs`` training runs a 0.3 s clip at the
    left edge. ``flip_touch_z`` writes the touch rows growing upwards while the format says
    down (a flipped axis); ``accel_unit_scale`` multiplies the logged acceleration (9.80665:
    m/s^2 written where the format says g), both for the participants in ``faulty`` (default
    all). Returns the run sheet; the format file is
    ``out_dir/format.yaml`` and the participants table ``out_dir/participants.tsv``.
    """
    raw_dir, out_dir = Path(raw_dir), Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    rows, i = [], 0
    n_lift = n_edge = 0
    for pdir in sorted(raw_dir.glob("sub-*")):
        runs = io.list_participant_runs(pdir, pdir.name)
        dates = pd.read_csv(pdir / f"{pdir.name}_sessions.tsv", sep="\t", dtype=str)
        dates = dict(zip(dates["session_id"], dates["acq_date"], strict=True))
        for run in runs.to_dict("records"):
            log = io.read_run(run["log_path"])
            sidecar = io.read_sidecar(run["sidecar_path"])
            liftoffs, edge = (), None
            analysed = (run["session"] == "ses-1" and run["task"] == "pursuit"
                        and run["axis"] != "none" and not sidecar["Training"])
            if analysed and n_lift < liftoff_runs:
                liftoffs, n_lift = ((30.0, 0.10), (60.0, 0.15)), n_lift + 1
            if sidecar["Training"] and n_edge < edge_runs:
                edge, n_edge = (40.0, 0.3), n_edge + 1
            touch = touch_events(log, rng, liftoffs, edge)
            fault = faulty is None or pdir.name in faulty
            if flip_touch_z and fault:
                touch["touch_y_px"] = SIZE_PX[1] - touch["touch_y_px"]
            motion = motion_log(log, sidecar, run["axis"])
            for c in ("acc_sway_g", "acc_heave_g"):
                motion[c] = motion[c] * (accel_unit_scale if fault else 1.0)
            kind = kinds[i % len(kinds)]
            i += 1
            stem = f"{pdir.name[4:]}_{run['session'][4:]}_{run['task']}_{run['axis']}_{run['run']}"
            row = {"participant_id": run["participant_id"], "session": run["session"],
                   "task": run["task"], "axis": run["axis"], "run": run["run"],
                   "training": str(bool(sidecar["Training"])).lower(),
                   "acq_date": dates[run["session"]],
                   "window_start_s": sidecar["MeasurementWindow"][0],
                   "window_end_s": sidecar["MeasurementWindow"][1],
                   "path_touch": "", "path_motion": ""}
            files = out_dir / "files"
            files.mkdir(exist_ok=True)
            if kind == "csv":
                touch.to_csv(files / f"{stem}_touch.csv", index=False)
                # the fastest gzip level (any level reads the same; the default 9 took a
                # third of the export's time)
                motion.to_csv(files / f"{stem}_motion.csv.gz", index=False,
                              compression={"method": "gzip", "compresslevel": 1})
                row.update(path=f"files/{stem}_touch.csv", path_touch=f"files/{stem}_touch.csv",
                           path_motion=f"files/{stem}_motion.csv.gz")
            elif kind in ("mat5", "mat73"):
                _write_mat(files / f"{stem}.mat", touch, motion, "5" if kind == "mat5" else "7.3")
                row["path"] = f"files/{stem}.mat"
            else:
                table = pd.concat([touch, motion], ignore_index=True)  # sparse rows
                table.to_parquet(files / f"{stem}.parquet", index=False)
                row["path"] = f"files/{stem}.parquet"
            if sidecar["TaskName"] == "step":
                FORMAT_STEP = {"StepDwell": sidecar["StepDwell"],
                               "StepEndpoints": sidecar["StepEndpoints"]}
                (out_dir / "step.json").write_text(json.dumps(FORMAT_STEP))
            rows.append(row)
    sheet = pd.DataFrame(rows)
    sheet_path = out_dir / "runs.tsv"
    sheet.to_csv(sheet_path, sep="\t", index=False)
    people = pd.read_csv(raw_dir / "participants.tsv", sep="\t", dtype=str)
    people.to_csv(out_dir / "participants.tsv", sep="\t", index=False)
    fmt = json.loads(json.dumps(FORMAT))
    if (out_dir / "step.json").exists():
        fmt["sidecar"] = json.loads((out_dir / "step.json").read_text())
    (out_dir / "format.yaml").write_text(yaml.safe_dump(fmt, sort_keys=False))
    return sheet_path
