"""A small lab-style export to copy (``bdft example-import DIR``; docs/import.md section 1).

A simulated cohort (:func:`bdft.simulate.simulate_cohort`, thesis settings or a config's) is
written as a lab's own loggers would write it, together with the three documents that import it
(``bdft import``):

- per run, the motion computer's MATLAB log ``files/<stem>.mat``: a struct ``log`` holding
  ``log.motion``, an N x 5 matrix at :data:`MOTION_RATE` (250 Hz) with the columns time [s],
  sway acceleration a_y [g], heave acceleration a_z [g, positive DOWN], and the target's
  horizontal and vertical screen position [px, from the top-left corner, rows growing down];
- per run, the touch panel's own events ``files/<stem>_touch.csv`` (``t_ms, x_px, y_px, event``:
  irregular 60-120 Hz, integer pixels, down/move/up), or with ``touch="mat"`` the same events as
  an M x 4 matrix ``log.touch`` (time [s], x [px], y [px], Android's event code 0 down, 2 move,
  1 up) inside the .mat;
- ``participants.csv``: the lab's own table (``ID, gender, age, height, weight, hand,
  years_touchscreen``, gender male/female, hand right/left);
- ``runs.tsv`` (the run sheet), ``format.yaml`` (the format file, with the mapping of the
  participants table).

The motion log is the simulated 100 Hz contract log up-sampled band-limited to 250 Hz
(:func:`scipy.signal.resample_poly`, Kaiser beta 10: the multisines lie below 3 Hz), the
touch events sample the simulated touch linearly between its 100 Hz samples; importing the
export gives back the simulated cohort to within the resampling and the pixel rounding
(tests/test_example_import.py).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from bdft import io

PITCH = 0.297  # pixel pitch [mm] of the thesis' tablet
SIZE_PX = (1024, 768)
MOTION_RATE = 250.0  # the motion computer's logging rate [Hz]
G0 = 9.80665
EVENT_CODES = {"down": 0, "up": 1, "move": 2}  # Android's MotionEvent actions
SEED = 22

LAB_PARTICIPANT_COLUMNS = {  # the lab's own column -> the contract's (spec section 2)
    "ID": "participant_id", "gender": "sex", "height": "height_cm", "weight": "weight_kg",
    "hand": "handedness", "years_touchscreen": "touchscreen_years"}
LAB_TABLE = ("ID", "gender", "age", "height", "weight", "hand", "years_touchscreen")
LAB_VALUES = {"gender": {"male": "M", "female": "F"}, "hand": {"right": "R", "left": "L"}}


def to_px(y_mm, z_mm):
    """Contract screen position [mm, origin at the centre, z up] in pixels from the top-left
    corner, rows growing downwards (the thesis' tablet, :data:`PITCH`, :data:`SIZE_PX`)."""
    return y_mm / PITCH + SIZE_PX[0] / 2, SIZE_PX[1] / 2 - z_mm / PITCH


def touch_events(log: pd.DataFrame, rng, liftoffs=(), edge=None) -> pd.DataFrame:
    """Event table (t_touch_ms, touch_x_px, touch_y_px, event) of one contract run: events at
    irregular 60-120 Hz (intervals uniform in [1/120, 1/60] s) sampling the contract touch
    (linear between its samples), rounded to a pixel; ``liftoffs``: (start_s, duration_s) gaps
    (an up event, no events, a down event); ``edge``: (start_s, duration_s) with the touch held
    at x = 0 px (the left edge)."""
    t_log = log["time"].to_numpy()
    end = t_log[-1]
    intervals = rng.uniform(1 / 120, 1 / 60, size=int(end * 130) + 10)
    t = rng.uniform(0, 0.01) + np.concatenate([[0.0], np.cumsum(intervals)])
    t = t[t <= end]
    kind = np.full(t.size, "move", dtype=object)
    kind[0] = "down"
    keep = np.ones(t.size, dtype=bool)
    for start, duration in liftoffs:
        inside = (t >= start) & (t < start + duration)
        first = np.flatnonzero(t >= start)[0]
        after = np.flatnonzero(t >= start + duration)[0]
        keep[inside] = False
        keep[first] = True
        kind[first] = "up"
        kind[after] = "down"
    y = np.interp(t, t_log, log["touch_y"].to_numpy())
    z = np.interp(t, t_log, log["touch_z"].to_numpy())
    x_px, y_px = to_px(y, z)
    x_px, y_px = np.rint(x_px), np.rint(y_px)
    if edge is not None:
        x_px[(t >= edge[0]) & (t < edge[0] + edge[1])] = 0.0
    for start, _ in liftoffs:  # an up event reports where the finger left
        first = np.flatnonzero(t >= start)[0]
        x_px[first], y_px[first] = x_px[first - 1], y_px[first - 1]
    return pd.DataFrame({"t_touch_ms": np.round(t[keep] * 1000, 3), "touch_x_px": x_px[keep],
                         "touch_y_px": y_px[keep], "event": kind[keep]})


def motion_matrix(log: pd.DataFrame, fs: float, rate: float = MOTION_RATE) -> np.ndarray:
    """The motion computer's log of one contract run (sampled at ``fs``) as an N x 5 matrix at
    ``rate``: time [s], a_y [g], a_z [g, positive down], target x and y [px, top-left, rows
    down]; band-limited up-sampling (:func:`scipy.signal.resample_poly`, Kaiser beta 10)."""
    from fractions import Fraction

    from scipy.signal import resample_poly

    ratio = Fraction(rate / fs).limit_denominator(1000)
    n = int(round(len(log) * rate / fs))

    def up(column):
        x = resample_poly(log[column].to_numpy(dtype=float), ratio.numerator, ratio.denominator,
                          window=("kaiser", 10.0), padtype="line")
        return x[:n]

    tx, ty = to_px(up("target_y"), up("target_z"))
    # (+ 0.0: heave of a sway run is 0, not -0)
    return np.column_stack([np.arange(n) / rate, up("accel_y") / G0, -up("accel_z") / G0 + 0.0,
                            np.round(tx, 4), np.round(ty, 4)])


def touch_matrix(touch: pd.DataFrame) -> np.ndarray:
    """The touch events as an M x 4 matrix: time [s], x [px], y [px], event code (0 down,
    2 move, 1 up)."""
    return np.column_stack([touch["t_touch_ms"].to_numpy() / 1000.0,
                            touch["touch_x_px"].to_numpy(dtype=float),
                            touch["touch_y_px"].to_numpy(dtype=float),
                            touch["event"].map(EVENT_CODES).to_numpy(dtype=float)])


def write_mat(path, variables: dict, version: str = "5",
              header: str = "MATLAB 7.3 MAT-file, written by bdft.labexample") -> None:
    """``variables`` (nested dicts are structs, arrays in MATLAB's orientation: N x k) as a
    MATLAB file: v5 by :func:`scipy.io.savemat`; v7.3 as MATLAB writes it, HDF5 with a
    512-byte user block holding the 128-byte MAT header, structs as groups, and every array
    stored transposed (MATLAB is column-major: an N x 5 matrix is a 5 x N dataset)."""
    path = Path(path)
    if version == "5":
        import scipy.io

        scipy.io.savemat(path, variables, long_field_names=True)
        return
    import h5py

    def write(group, name, value):
        if isinstance(value, dict):
            sub = group.create_group(name)
            sub.attrs["MATLAB_class"] = np.bytes_("struct")
            for k, v in value.items():
                write(sub, k, v)
        else:
            array = np.atleast_2d(np.asarray(value, dtype=float))
            if np.ndim(value) == 1:
                array = array.T  # a vector is a MATLAB column
            dataset = group.create_dataset(name, data=array.T)
            dataset.attrs["MATLAB_class"] = np.bytes_("double")

    with h5py.File(path, "w", userblock_size=512) as fh:
        for name, value in variables.items():
            write(fh, name, value)
    with open(path, "r+b") as fh:  # text (116 bytes), subsystem offset, version 0x0200, 'IM'
        fh.write(header.encode().ljust(116) + bytes(8) + b"\x00\x02" + b"IM")


def format_document(touch: str = "csv", sidecar: dict | None = None) -> dict:
    """The format file of the example export (``touch`` "csv": touch events in their own CSV
    file; "mat": as the matrix ``log.touch`` of the run's .mat)."""
    if touch == "csv":
        touch_stream = {
            "file": "touch", "time": {"column": "t_ms", "unit": "ms"}, "resample": "hold",
            "columns": {"touch_y": {"column": "x_px", "unit": "px"},
                        "touch_z": {"column": "y_px", "unit": "px"}},
            "contact": {"column": "event",
                        "events": {"down": ["down"], "move": ["move"], "up": ["up"]}}}
    else:
        touch_stream = {
            "time": {"column": "log.touch(:,1)", "unit": "s"}, "resample": "hold",
            "columns": {"touch_y": {"column": "log.touch(:,2)", "unit": "px"},
                        "touch_z": {"column": "log.touch(:,3)", "unit": "px"}},
            "contact": {"column": "log.touch(:,4)",
                        "events": {"down": [0], "move": [2], "up": [1]}}}
    document = {
        "reader": {"type": "auto"},
        "output_rate_hz": 100,
        "screen": {"size_px": list(SIZE_PX), "pixel_pitch_mm": PITCH, "origin": "top-left",
                   "y_direction": "right", "z_direction": "down"},
        "participants": {"columns": dict(LAB_PARTICIPANT_COLUMNS), "id_prefix": "sub-",
                         "values": {k: dict(v) for k, v in LAB_VALUES.items()}},
        "streams": {
            "touch": touch_stream,
            "motion": {
                "time": {"column": "log.motion(:,1)", "unit": "s"},
                "resample": "bandlimited",
                "columns": {
                    "accel_y": {"column": "log.motion(:,2)", "unit": "g"},
                    "accel_z": {"column": "log.motion(:,3)", "unit": "g", "sign": -1},
                    "target_y": {"column": "log.motion(:,4)", "unit": "px"},
                    "target_z": {"column": "log.motion(:,5)", "unit": "px"}}}},
    }
    if sidecar:
        document["sidecar"] = sidecar
    return document


def lab_participants_table(contract: pd.DataFrame) -> pd.DataFrame:
    """The contract's participants table as the lab keeps it (:data:`LAB_PARTICIPANT_COLUMNS`,
    :data:`LAB_VALUES`; ids without ``sub-``)."""
    table = contract.rename(columns={c: lab for lab, c in LAB_PARTICIPANT_COLUMNS.items()})
    table = table[list(LAB_TABLE)].copy()
    table["ID"] = table["ID"].str.removeprefix("sub-")
    for column, values in LAB_VALUES.items():
        table[column] = table[column].map({v: k for k, v in values.items()})
    return table


def write_example_export(out_dir, config: dict, seed: int = SEED,
                         n_participants: int = 2, touch: str = "csv",
                         mat_version: str = "5") -> Path:
    """Write the example export to ``out_dir`` and return its run sheet (``runs.tsv``; beside
    it ``format.yaml``, ``participants.csv`` and ``files/``).

    ``config``: the workflow config (``bdft.cli.load_config``) whose signals, conditions,
    sessions and step settings the simulated cohort follows; one run per condition, the
    identification session only (module docstring for the files).
    """
    from bdft import simulate

    if touch not in ("csv", "mat"):
        raise ValueError(f"touch must be csv or mat, not {touch!r}")
    out_dir = Path(out_dir)
    files = out_dir / "files"
    files.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    rows, step_sidecar = [], {}
    with tempfile.TemporaryDirectory(prefix="bdft-example-") as tmp:
        raw = Path(tmp) / "raw"
        simulate.simulate_cohort({"seed": seed, "n_participants": n_participants,
                                  "runs_per_condition": 1, "evaluation_session": False},
                                 raw, Path(tmp) / "truth",
                                 {k: config[k] for k in ("signals", "conditions", "sessions",
                                                         "step")})
        for pdir in sorted(raw.glob("sub-*")):
            dates = pd.read_csv(pdir / f"{pdir.name}_sessions.tsv", sep="\t", dtype=str)
            dates = dict(zip(dates["session_id"], dates["acq_date"], strict=True))
            for run in io.list_participant_runs(pdir, pdir.name).to_dict("records"):
                log = io.read_run(run["log_path"])
                sidecar = io.read_sidecar(run["sidecar_path"])
                if sidecar["TaskName"] == "step":
                    step_sidecar = {k: sidecar[k] for k in ("StepDwell", "StepEndpoints")
                                    if k in sidecar}
                stem = f"{pdir.name[4:]}_{run['session'][4:]}_{run['task']}_{run['axis']}_" \
                       f"{run['run']:02d}"
                events = touch_events(log, rng)
                variables = {"motion": motion_matrix(log, float(sidecar["SamplingFrequency"]))}
                row = {"participant_id": run["participant_id"], "session": run["session"],
                       "task": run["task"], "axis": run["axis"], "run": run["run"],
                       "training": str(bool(sidecar["Training"])).lower(),
                       "acq_date": dates[run["session"]], "path": f"files/{stem}.mat"}
                if touch == "csv":
                    events.rename(columns={"t_touch_ms": "t_ms", "touch_x_px": "x_px",
                                           "touch_y_px": "y_px"}) \
                        .to_csv(files / f"{stem}_touch.csv", index=False)
                    row["path_touch"] = f"files/{stem}_touch.csv"
                else:
                    variables["touch"] = touch_matrix(events)
                write_mat(files / f"{stem}.mat", {"log": variables}, mat_version)
                rows.append(row)
        people = pd.read_csv(raw / "participants.tsv", sep="\t", dtype=str)
    sheet = out_dir / "runs.tsv"
    pd.DataFrame(rows).to_csv(sheet, sep="\t", index=False)
    lab_participants_table(people).to_csv(out_dir / "participants.csv", index=False)
    (out_dir / "format.yaml").write_text(format_text(format_document(touch, step_sidecar)))
    return sheet


FORMAT_COMMENTS = {
    "reader": "how to read each file: auto picks the reader by the suffix (.csv, .mat v5/v7.3)",
    "output_rate_hz": "the imported logs' uniform clock (the contract's SamplingFrequency)",
    "screen": "the tablet: pixels from the top-left corner, rows growing downwards",
    "participants": "the lab's participants table (participants.csv) onto the contract's columns",
    "sidecar": "extra keys of every run's sidecar (the step task's dwell and endpoints)",
    "streams": "each stream: its file (the sheet's column path_<file>, else path), its time, how\n"
               "it is resampled, per contract column its source column, unit and sign;\n"
               "log.motion(:,2) is column 2 of the matrix log.motion (1-based, as in MATLAB)",
}


def format_text(document: dict) -> str:
    """The format file as YAML with a comment before each section (docs/import.md)."""
    import yaml

    parts = ["# Format file of the example export (bdft example-import; docs/import.md,",
             "# schema workflow/schemas/format.schema.yaml)."]
    def dump(key, value, indent="", flow=None):
        text = yaml.safe_dump(value, sort_keys=False, default_flow_style=flow, width=96,
                              allow_unicode=True).rstrip().removesuffix("\n...")
        if "\n" not in text and not (flow is False and isinstance(value, dict)):
            return [f"{indent}{key}: {text}"]
        return [f"{indent}{key}:", *(f"{indent}  {line}" for line in text.splitlines())]

    for key, value in document.items():
        parts += [f"# {line}" for line in FORMAT_COMMENTS.get(key, "").splitlines()]
        if key == "participants":  # the column mapping one per line: the lab's: the contract's
            parts.append(f"{key}:")
            for sub, v in value.items():
                parts += dump(sub, v, "  ", False if sub == "columns" else None)
        else:
            parts += dump(key, value)
    return "\n".join(parts) + "\n"
