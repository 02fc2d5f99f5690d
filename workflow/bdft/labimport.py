"""Import a lab's own run logs into the raw-data contract (spec sections 2 and 5; stage io).

A lab exports one file (or one file per stream) per run, named its own way. Two small
documents describe such an export:

- the **run sheet** (TSV, ``workflow/schemas/runs.schema.yaml``): one row per run with
  ``participant_id, session, task, axis, run, training, path`` (file relative to the sheet),
  optional ``path_<stream>`` (a stream's own file), ``acq_date``, ``window_start_s`` and
  ``window_end_s`` (the measurement window on the source clock); a participants table
  beside it, ``participants.tsv`` unless the cohort source names another, in spec section 2's
  columns or the lab's own (mapped by the format file's ``participants`` block);
- the **format file** (YAML, ``workflow/schemas/format.schema.yaml``): the reader (CSV/TSV with
  delimiter and compression, MATLAB .mat v5 or v7.3, Parquet), the screen (size in pixels, pixel
  pitch, origin, axis directions), and per stream (a set of columns on one time base) its time
  column and unit, how it is brought onto the output clock, and for each contract column its
  source column or variable (a MATLAB matrix's column 1-based, ``log.motion(:,2)``), unit and
  sign; contact as a 0/1 column or as touch events.

Every stream is brought onto one uniform clock at ``output_rate_hz``:

- ``bandlimited`` (acceleration): :func:`scipy.signal.resample_poly` from the stream's own
  (uniform) rate, then the few-microsecond alignment to the output grid by a cubic spline of
  the band-limited sequence;
- ``hold`` (touch events): the last event at or before each output instant, which is what a
  logger polling the panel sees. The held value is on average E[d^2]/(2 E[d]) old (d the event
  intervals; about half an interval, 6.5 ms for events at 60-120 Hz), which adds that much
  delay to the FRF. ``correct_hold_delay`` (default on) evaluates the hold that much later, so
  the imported touch has no extra mean delay; the estimate and whether it was applied are
  written to the sidecar (``TouchHoldDelay``, ``TouchHoldDelayCorrected``).
- ``linear``: linear interpolation (smooth, densely sampled signals such as the target).

Each problem raises :class:`bdft.io.RawDataError` (``ImportError_`` below) naming the file.
"""

from __future__ import annotations

import math
import re
from fractions import Fraction
from pathlib import Path

import numpy as np
import pandas as pd

from bdft import io

SCHEMAS = Path(__file__).resolve().parent.parent / "schemas"
G0 = 9.80665  # standard gravity [m/s^2]
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6}
POSITION_UNITS = ("px", "mm", "m")
ACCEL_UNITS = {"m/s^2": 1.0, "m/s2": 1.0, "m/s²": 1.0, "g": G0}
POSITION_COLUMNS = ("target_y", "target_z", "touch_y", "touch_z")
ACCEL_COLUMNS = ("accel_x", "accel_y", "accel_z")
SHEET_COLUMNS = ("participant_id", "session", "task", "axis", "run", "training", "path")
ORIGINS = ("centre", "center", "top-left", "top-right", "bottom-left", "bottom-right")


class ImportError_(io.RawDataError):
    """A problem with a lab export (run sheet, format file or a source file)."""


# --------------------------------------------------------------------------------------------
# The two documents


def _schema(name: str) -> dict:
    import yaml

    with open(SCHEMAS / name) as fh:
        return yaml.safe_load(fh)


def _validate(document, schema: dict, path, what: str) -> None:
    import jsonschema

    validator = jsonschema.Draft202012Validator(schema)
    errors = sorted(validator.iter_errors(document), key=lambda e: list(e.absolute_path))
    if errors:
        e = errors[0]
        where = "/".join(str(p) for p in e.absolute_path) or "(top level)"
        raise ImportError_(path, f"{what} is not valid at {where}: {e.message}")


def read_format(path) -> dict:
    """The format file (YAML), validated against format.schema.yaml with defaults filled."""
    import yaml

    path = Path(path)
    try:
        document = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ImportError_(path, f"cannot read the format file as YAML ({exc})") from None
    schema = _schema("format.schema.yaml")
    _validate(document, schema, path, "the format file")
    document = io.validate_with_defaults(document, schema)
    contacts = [n for n, s in document["streams"].items() if "contact" in s]
    if len(contacts) != 1:
        raise ImportError_(path, f"exactly one stream must give contact (found: {contacts or 'none'})")
    for name, stream in document["streams"].items():
        named = {"time": stream["time"]["column"],
                 **{c: spec["column"] for c, spec in stream.get("columns", {}).items()
                    if "column" in spec},
                 **({"contact": stream["contact"]["column"]} if "contact" in stream else {})}
        for where, column in named.items():
            try:
                parse_selection(column)
            except ValueError as exc:
                raise ImportError_(path, f"streams/{name}/{where}: {exc}") from None
    mapped = [c for s in document["streams"].values() for c in s.get("columns", {})]
    for column in (*POSITION_COLUMNS, "accel_y", "accel_z"):
        if mapped.count(column) != 1:
            raise ImportError_(path, f"contract column {column} must be given by exactly one "
                                     f"stream (given {mapped.count(column)} times)")
    return document


def _as_bool(value, path, row: int, column: str) -> bool:
    text = str(value).strip().lower()
    if text in ("true", "1", "yes"):
        return True
    if text in ("false", "0", "no"):
        return False
    raise ImportError_(path, f"row {row}: {column} {value!r} is not true or false")


def read_sheet_rows(path) -> list[dict]:
    """The run sheet's rows as text (empty cells left out), without the row checks."""
    path = Path(path)
    if not path.is_file():
        raise ImportError_(path, "the run sheet is missing")
    try:
        sheet = pd.read_csv(path, sep="\t", dtype=str, keep_default_na=False)
    except (pd.errors.EmptyDataError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise ImportError_(path, f"cannot read the run sheet as TSV ({exc})") from None
    missing = [c for c in SHEET_COLUMNS if c not in sheet.columns]
    if missing:
        raise ImportError_(path, f"the run sheet lacks the column(s) {', '.join(missing)}")
    return [{k: v for k, v in row.items() if v != ""} | {"sheet_row": i}
            for i, row in enumerate(sheet.to_dict("records"), start=2)]  # row 1: the header


def check_sheet_rows(rows: list[dict], path) -> pd.DataFrame:
    """Rows of a run sheet (text, as :func:`read_sheet_rows` gives them) typed and validated
    against runs.schema.yaml; paths made absolute (relative to the sheet ``path``)."""
    path = Path(path)
    schema = _schema("runs.schema.yaml")
    checked = []
    for raw in rows:
        row = dict(raw)
        i = row.get("sheet_row", "?")
        if "run" in row:
            try:
                row["run"] = int(row["run"])
            except ValueError:
                raise ImportError_(path, f"row {i}: run {raw['run']!r} is not an integer") \
                    from None
        row["training"] = _as_bool(row.get("training", ""), path, i, "training")
        for key in ("window_start_s", "window_end_s"):
            if key in row:
                try:
                    row[key] = float(row[key])
                except ValueError:
                    raise ImportError_(path, f"row {i}: {key} {row[key]!r} is not a number") \
                        from None
        _validate(row, schema, path, f"row {i} of the run sheet")
        for key in [k for k in row if k == "path" or k.startswith("path_")]:
            row[key] = str((path.parent / row[key]).resolve())
        checked.append(row)
    if not checked:
        raise ImportError_(path, "the run sheet has no runs")
    table = pd.DataFrame(checked)
    dup = table.duplicated(["participant_id", "session", "run"], keep=False)
    if dup.any():
        first = table[dup].iloc[0]
        raise ImportError_(path, f"{first['participant_id']} {first['session']} run "
                                 f"{first['run']} is listed more than once")
    return table.sort_values(["participant_id", "session", "run"], kind="stable") \
        .reset_index(drop=True)


def read_run_sheet(path) -> pd.DataFrame:
    """The run sheet (TSV), each row validated against runs.schema.yaml; paths made absolute."""
    return check_sheet_rows(read_sheet_rows(path), path)


def participants_table_path(sheet_path, participants=None) -> Path:
    """The participants table of an import: ``participants`` (relative to the sheet) or the
    sheet's neighbour ``participants.tsv``."""
    return Path(sheet_path).parent / (participants or "participants.tsv")


def sheet_participants(sheet_path) -> list[str]:
    """participant_ids of a run sheet (light: for the DAG, without the row checks)."""
    sheet = pd.read_csv(sheet_path, sep="\t", dtype=str, keep_default_na=False,
                        usecols=["participant_id"])
    return sorted(set(sheet["participant_id"]))


def sheet_sessions(sheet_path) -> list[str]:
    sheet = pd.read_csv(sheet_path, sep="\t", dtype=str, keep_default_na=False,
                        usecols=["session"])
    return sorted(set(sheet["session"]))


# --------------------------------------------------------------------------------------------
# Readers: a source file as a mapping from column/variable name to an array (.mat: its shape)


def _mat_version(path: Path) -> str:
    with open(path, "rb") as fh:
        head = fh.read(128)
    if head.startswith(b"\x89HDF") or b"MATLAB 7.3" in head:
        return "7.3"
    return "5"


def _flatten(prefix: str, value, out: dict) -> None:
    """Variables of a loaded .mat v5 file by name: struct fields joined with dots (``a.b``),
    the elements of a struct array 1-based in parentheses (``a.signals(2).values``)."""
    if isinstance(value, dict):
        for k, v in value.items():
            if not k.startswith("__"):
                _flatten(f"{prefix}.{k}" if prefix else k, v, out)
    elif (isinstance(value, list) or (isinstance(value, np.ndarray) and value.dtype == object)) \
            and len(value) > 0 and all(isinstance(v, dict) for v in np.ravel(value)):
        for i, v in enumerate(np.ravel(value), start=1):
            _flatten(f"{prefix}({i})", v, out)
    else:
        out[prefix] = np.asarray(value)


def _read_mat73(path: Path) -> dict[str, np.ndarray]:
    """Every numeric dataset of a .mat v7.3 file (HDF5), in MATLAB's orientation.

    MATLAB stores arrays column-major, so HDF5 (row-major) holds the transpose: an N x 5 matrix
    is a 5 x N dataset. Each dataset is transposed back and, as ``scipy.io.loadmat(...,
    simplify_cells=True)`` does for v5, squeezed (an N x 1 column is a vector of N values).
    Struct fields are groups (names joined with dots); MATLAB's own ``#refs#`` and
    ``#subsystem#`` groups are skipped.
    """
    import h5py

    out: dict = {}
    with h5py.File(path, "r") as fh:
        def visit(name, obj):
            if name.startswith("#") or not isinstance(obj, h5py.Dataset):
                return
            if obj.attrs.get("MATLAB_empty", 0):
                value = np.zeros(0)
            else:
                value = np.asarray(obj[()])
                value = np.squeeze(value.T) if value.dtype.kind in "fiub" else value
            out[name.replace("/", ".")] = value
        fh.visititems(visit)
    return out


def read_source(path, reader: dict) -> dict[str, np.ndarray]:
    """Every column (CSV/TSV, Parquet) or variable (.mat; struct fields as ``a.b``) of a file.

    Columns of a table are vectors; a .mat variable keeps its MATLAB shape (vectors squeezed
    to one dimension, matrices N x k as N x k in both v5 and v7.3): :func:`_column` selects a
    matrix column by the format's ``name(:,k)``.
    """
    path = Path(path)
    if not path.is_file():
        raise ImportError_(path, "source file is missing")
    kind = reader["type"]
    try:
        if kind == "auto":
            name = path.name.lower()
            kind = ("mat" if name.endswith(".mat") else "parquet" if name.endswith(".parquet")
                    else "tsv" if ".tsv" in name else "csv")
        if kind in ("csv", "tsv"):
            sep = ("\t" if kind == "tsv" else ",") if reader["type"] == "auto" else \
                (reader.get("delimiter") or ("\t" if kind == "tsv" else ","))
            compression = reader.get("compression", "infer")
            table = pd.read_csv(path, sep=sep, engine="c",
                                compression=None if compression == "none" else compression)
            return {str(c): table[c].to_numpy() for c in table.columns}
        if kind == "parquet":
            table = pd.read_parquet(path)
            return {str(c): table[c].to_numpy() for c in table.columns}
        if kind == "mat":
            version = reader.get("mat_version", "auto")
            if version == "auto":
                version = _mat_version(path)
            if version == "7.3":
                return _read_mat73(path)
            import scipy.io

            data = scipy.io.loadmat(path, simplify_cells=True)
            out: dict = {}
            _flatten("", data, out)
            return out
    except ImportError_:
        raise
    except Exception as exc:  # the readers raise many kinds: name the file and the reader
        raise ImportError_(path, f"cannot read the file as {kind} ({type(exc).__name__}: "
                                 f"{exc})") from None
    raise ImportError_(path, f"unknown reader {kind}")


# --------------------------------------------------------------------------------------------
# Units, screen frame, resampling


def position_to_mm(values: np.ndarray, unit: str, pitch_mm: float) -> np.ndarray:
    """A position in px, mm or m as mm."""
    scale = {"px": pitch_mm, "mm": 1.0, "m": 1000.0}[unit]
    return np.asarray(values, dtype=float) * scale


def screen_to_contract(y_mm: np.ndarray, z_mm: np.ndarray, screen: dict) -> tuple:
    """Screen coordinates (mm from the format's origin, along its axis directions) in the
    contract frame: origin at the screen centre, y right, z up (spec section 2).

    The centre lies at half the screen size (``size_px`` x ``pixel_pitch_mm``) from a corner;
    a source whose horizontal coordinate grows to the left (``y_direction: left``) or whose
    vertical coordinate grows downwards (``z_direction: down``, rows of pixels) is flipped.
    """
    width = screen["size_px"][0] * screen["pixel_pitch_mm"]
    height = screen["size_px"][1] * screen["pixel_pitch_mm"]
    # the schema's defaults, for a format given as a dict (tests, scripts)
    sy = 1.0 if screen.get("y_direction", "right") == "right" else -1.0
    sz = 1.0 if screen.get("z_direction", "up") == "up" else -1.0
    origin = screen.get("origin", "centre")
    # the origin's position in the contract frame [mm]
    oy = {"left": -width / 2, "right": width / 2}.get(origin.split("-")[-1], 0.0)
    oz = {"top": height / 2, "bottom": -height / 2}.get(origin.split("-")[0], 0.0)
    return oy + sy * np.asarray(y_mm, dtype=float), oz + sz * np.asarray(z_mm, dtype=float)


def hold_delay(event_times: np.ndarray) -> float:
    """Mean age [s] of the last event seen by a logger polling at random phase: E[d^2]/(2 E[d])
    of the event intervals d (renewal theory; d/2 for a constant interval)."""
    d = np.diff(np.asarray(event_times, dtype=float))
    d = d[d > 0]
    return float(np.sum(d**2) / (2.0 * np.sum(d))) if d.size else 0.0


def zero_order_hold(event_times: np.ndarray, values: np.ndarray, grid: np.ndarray):
    """Index of the last event at or before each ``grid`` instant (-1 before the first)."""
    return np.searchsorted(event_times, grid, side="right") - 1


def uniform_rate(path, time: np.ndarray, rtol: float = 1e-3) -> float:
    """The rate [Hz] of a uniformly sampled stream; an error naming ``path`` if it is not."""
    if time.size < 2:
        raise ImportError_(path, "a band-limited stream needs at least two samples")
    dt = np.diff(time)
    step = (time[-1] - time[0]) / (time.size - 1)
    if step <= 0 or np.max(np.abs(dt - step)) > rtol * step + 1e-9:
        raise ImportError_(path, f"the stream's time is not uniform (intervals from "
                                 f"{dt.min():.6g} to {dt.max():.6g} s); band-limited resampling "
                                 f"needs a uniform rate (use resample: linear)")
    return 1.0 / step


def bandlimited_resample(x: np.ndarray, t0: float, fs_in: float, grid: np.ndarray) -> np.ndarray:
    """``x`` sampled at ``t0 + i/fs_in`` on the output ``grid`` (uniform, rate fs_out).

    Polyphase resampling (scipy.signal.resample_poly; Kaiser window beta = 10, flat to 1e-5 up to
    60 % of the output Nyquist frequency where scipy's default beta = 5 ripples by 5e-4; edges
    padded by a line so the ends ring less) to the output rate, then a cubic spline of that
    band-limited sequence for the sub-sample offset between the two clocks.
    """
    from scipy.interpolate import CubicSpline
    from scipy.signal import resample_poly

    fs_out = 1.0 / (grid[1] - grid[0]) if grid.size > 1 else fs_in
    ratio = Fraction(fs_out / fs_in).limit_denominator(1000)
    if ratio == 1:
        y, fs_y = np.asarray(x, dtype=float), fs_in
    else:
        y = resample_poly(np.asarray(x, dtype=float), ratio.numerator, ratio.denominator,
                          window=("kaiser", 10.0), padtype="line")
        fs_y = fs_in * ratio.numerator / ratio.denominator
    ty = t0 + np.arange(y.size) / fs_y
    k = (grid - t0) * fs_y
    if np.allclose(k, np.round(k), atol=1e-6) and k.min() > -0.5 and k.max() < y.size - 0.5:
        return y[np.round(k).astype(int)]
    return CubicSpline(ty, y)(grid)


# --------------------------------------------------------------------------------------------
# One run


SELECTION = re.compile(r"^(?P<variable>.+?)\(\s*(?P<row>:|\d+)\s*,\s*(?P<col>:|\d+)\s*\)$")


def parse_selection(name: str) -> tuple[str, int | None, int | None]:
    """A format column as (variable, row, column): ``log.motion(:,2)`` is ``("log.motion",
    None, 2)`` (MATLAB's 1-based column 2 of the matrix), ``data(3,:)`` its row 3, a plain name
    ``(name, None, None)``. Raises ValueError for a selection that is not one row or column."""
    m = SELECTION.match(name)
    if m is None:
        return name, None, None
    row, col = m["row"], m["col"]
    if (row == ":") == (col == ":"):
        raise ValueError(f"{name!r} must select one column (name(:,k)) or one row (name(k,:))")
    index = int(col if row == ":" else row)
    if index < 1:
        raise ValueError(f"{name!r}: MATLAB indices start at 1")
    return (m["variable"], None, index) if row == ":" else (m["variable"], index, None)


def _shape(value) -> str:
    shape = np.shape(value)
    return " x ".join(map(str, shape)) if len(shape) > 1 else \
        (f"vector of {shape[0]}" if shape else "scalar")


def _column(path, data: dict, name: str, what: str) -> np.ndarray:
    """The vector ``name`` of a source file: a column or 1-D variable, or one column (row) of a
    2-D variable selected MATLAB style, 1-based, ``log.motion(:,2)`` (``log.motion(2,:)``).

    A matrix without a selection, or a selection outside the matrix, is an error naming the
    file, the variable and its shape (a matrix is never flattened into one vector)."""
    if name in data:  # a table's column may itself be called so
        variable, row, col = name, None, None
    else:
        try:
            variable, row, col = parse_selection(name)
        except ValueError as exc:
            raise ImportError_(path, f"{what}: {exc}") from None
    if variable not in data:
        listed = ", ".join(f"{k} ({_shape(data[k])})" if np.ndim(data[k]) > 1 else k
                           for k in sorted(data)[:20])
        raise ImportError_(path, f"{what}: no column or variable {variable!r} (the file has: "
                                 f"{listed})")
    value = np.asarray(data[variable])
    if value.ndim > 2:
        raise ImportError_(path, f"{what}: variable {variable} is a {_shape(value)} array; "
                                 f"only vectors and 2-D matrices can be read")
    if row is None and col is None:
        if value.ndim == 2:
            raise ImportError_(path, f"{what}: variable {variable} is a {_shape(value)} matrix; "
                                     f"select one column as {variable}(:,k), k = 1.."
                                     f"{value.shape[1]}")
        if value.ndim == 0:
            raise ImportError_(path, f"{what}: variable {variable} is a scalar, not a signal")
        return value
    if value.ndim < 2:  # a vector is an N x 1 column (or a 1 x N row): index 1 is the vector
        if (col or row) != 1:
            raise ImportError_(path, f"{what}: {name} is out of range: {variable} is a "
                                     f"{_shape(value)} values (index 1 only)")
        return np.atleast_1d(value)
    axis, index = (1, col) if col is not None else (0, row)
    if index > value.shape[axis]:
        kind = "column" if axis == 1 else "row"
        raise ImportError_(path, f"{what}: {name} is out of range: {variable} is a "
                                 f"{_shape(value)} matrix ({kind}s 1..{value.shape[axis]})")
    return value[:, index - 1] if axis == 1 else value[index - 1, :]


def _numeric(path, values: np.ndarray, name: str) -> np.ndarray:
    try:
        return np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ImportError_(path, f"column {name} is not numeric") from None


def _stream_samples(path, data: dict, stream: dict, pitch: float) -> tuple[np.ndarray, dict]:
    """(time [s], {contract column: values in contract units before the screen transform})
    of one stream, rows where any of its columns is missing dropped (sparse tables)."""
    tspec = stream["time"]
    time = _numeric(path, _column(path, data, tspec["column"], "time"), tspec["column"])
    time = time * TIME_UNITS[tspec["unit"]] + tspec.get("offset_s", 0.0)
    values = {}
    for column, spec in stream.get("columns", {}).items():
        if "constant" in spec:
            values[column] = np.full(time.shape, float(spec["constant"]))
            continue
        raw = _numeric(path, _column(path, data, spec["column"], column), spec["column"])
        if raw.shape != time.shape:
            raise ImportError_(path, f"column {spec['column']} has {raw.size} values but the "
                                     f"stream's time {tspec['column']} has {time.size}")
        unit = spec["unit"]
        if column in POSITION_COLUMNS:
            if unit not in POSITION_UNITS:
                raise ImportError_(path, f"{column}: unit {unit} is not a position unit "
                                         f"({', '.join(POSITION_UNITS)})")
            raw = position_to_mm(raw, unit, pitch)
        else:
            if unit not in ACCEL_UNITS:
                raise ImportError_(path, f"{column}: unit {unit} is not an acceleration unit "
                                         f"({', '.join(ACCEL_UNITS)})")
            raw = raw * ACCEL_UNITS[unit]
        values[column] = spec.get("sign", 1) * raw
    contact_raw = None
    if "contact" in stream:
        spec = stream["contact"]
        contact_raw = _column(path, data, spec["column"], "contact")
        if contact_raw.shape != time.shape:
            raise ImportError_(path, f"contact column {spec['column']} differs in length from "
                                     f"the stream's time")
    keep = np.isfinite(time)
    for v in values.values():
        keep &= np.isfinite(v)
    if contact_raw is not None and "events" not in stream["contact"]:
        contact_num = _numeric(path, contact_raw, stream["contact"]["column"])
        keep &= np.isfinite(contact_num)
        values["contact"] = contact_num
    elif contact_raw is not None:
        events = stream["contact"]["events"]
        names = {(f"{float(c):g}" if isinstance(c, float | int) else str(c)): state
                 for state in ("down", "move", "up") for c in events[state]}
        # the distinct codes decoded once (a run has thousands of events of a few kinds)
        codes, inverse = np.unique(np.asarray(contact_raw).astype(str), return_inverse=True)
        if contact_raw.dtype.kind in "fiu":  # numeric codes (MATLAB)
            codes = np.array([f"{float(c):g}" for c in codes])
        else:
            codes = np.char.strip(codes)
        unknown = sorted(set(codes[np.unique(inverse[keep])]) - set(names))
        if unknown:
            raise ImportError_(path, f"touch event type(s) {unknown[:5]} in column "
                                     f"{stream['contact']['column']} are none of down/move/up")
        is_up = np.array([names.get(c) == "up" for c in codes], dtype=bool)
        values["contact"] = np.where(is_up[inverse.ravel()], 0.0, 1.0)
    time = time[keep]
    values = {k: v[keep] for k, v in values.items()}
    order = np.argsort(time, kind="stable")
    if np.any(np.diff(time) < 0):  # events out of order: sort, keep the last of equal times
        time, values = time[order], {k: v[order] for k, v in values.items()}
    if time.size == 0:
        raise ImportError_(path, "the stream has no complete samples")
    return time, values


def import_run(row: dict, fmt: dict, measurement_time_s: float = 81.92) -> tuple:
    """One run of the sheet in the contract: (log table, sidecar dict).

    Reads the run's file(s), converts every stream to contract units and frame, and brings all
    streams onto the uniform output clock (module docstring). The output clock starts at the
    latest start of the non-hold streams (rounded up to a whole output sample on the source
    clock) and ends at their earliest end; the measurement window is the sheet's
    (``window_start_s``/``window_end_s`` on the source clock) or, by default, the last
    ``measurement_time_s`` of a pursuit run and the whole of a step run.
    """
    fs = float(fmt["output_rate_hz"])
    screen, pitch = fmt["screen"], float(fmt["screen"]["pixel_pitch_mm"])
    cache: dict[str, dict] = {}
    streams = {}
    for name, stream in fmt["streams"].items():
        key = stream.get("file", "path")
        key = key if key == "path" or key.startswith("path_") else f"path_{key}"
        # a row without the stream's own file column reads the stream from its `path`
        path = row.get(key) if isinstance(row.get(key), str) else row["path"]
        if path not in cache:
            cache[path] = read_source(path, fmt["reader"])
        streams[name] = (path, *_stream_samples(path, cache[path], stream, pitch))
    continuous = [n for n, s in fmt["streams"].items() if s.get("resample", "linear") != "hold"] or \
        list(fmt["streams"])
    start = max(streams[n][1][0] for n in continuous)
    end = min(streams[n][1][-1] for n in continuous)
    t0 = math.ceil(start * fs - 1e-6) / fs
    n = int(math.floor((end - t0) * fs + 1e-6)) + 1
    if n < 2:
        raise ImportError_(row["path"], "the streams do not overlap in time")
    grid = t0 + np.arange(n) / fs
    out = {"time": np.arange(n) / fs}
    sidecar_extra = {}
    for name, stream in fmt["streams"].items():
        path, time, values = streams[name]
        method = stream.get("resample", "linear")
        if method == "hold":
            if grid[-1] - time[-1] > stream.get("max_end_gap_s", 0.5):
                raise ImportError_(path, f"stream {name} ends at {time[-1]:.6g} s, "
                                         f"{grid[-1] - time[-1]:.3g} s before the other streams "
                                         f"(more than max_end_gap_s: a truncated log?)")
            delay = hold_delay(time)
            shift = delay if stream.get("correct_hold_delay", True) else 0.0
            idx = zero_order_hold(time, None, grid + shift)
            before = idx < 0
            idx = np.clip(idx, 0, None)
            for column, v in values.items():
                held = v[idx]
                if column == "contact":
                    held = np.where(before, 0.0, held)
                out[column] = held
            if "contact" in values:
                interval = np.diff(time)
                sidecar_extra.update({
                    "TouchEventRate": round(float(1.0 / np.mean(interval)), 3),
                    "TouchHoldDelay": round(delay, 6),
                    "TouchHoldDelayCorrected": bool(shift),
                })
        elif method == "linear":
            for column, v in values.items():
                out[column] = np.interp(grid, time, v)
        else:
            rate = uniform_rate(path, time)
            for column, v in values.items():
                out[column] = bandlimited_resample(v, time[0], rate, grid)
    for column in ("accel_x",):
        if column not in out and row["axis"] == "x":
            raise ImportError_(row["path"], "a surge run (axis x) needs column accel_x")
    out["touch_y"], out["touch_z"] = screen_to_contract(out["touch_y"], out["touch_z"], screen)
    out["target_y"], out["target_z"] = screen_to_contract(out["target_y"], out["target_z"],
                                                          screen)
    out["contact"] = (np.asarray(out["contact"]) > 0.5).astype(int)
    order = ["time", "target_y", "target_z", *[c for c in ACCEL_COLUMNS if c in out],
             "touch_y", "touch_z", "contact"]
    log = pd.DataFrame({c: out[c] for c in order})
    duration = n / fs
    if "window_start_s" in row and not _missing(row["window_start_s"]):
        window = [round(float(row["window_start_s"]) - t0, 6),
                  round(float(row["window_end_s"]) - t0, 6)]
    elif row["task"] == "pursuit":
        window = [round(duration - measurement_time_s, 6), round(duration, 6)]
    else:
        window = [0.0, round(duration, 6)]
    sidecar = {
        "SamplingFrequency": int(fs) if fs.is_integer() else fs,
        "TaskName": row["task"],
        "MotionAxis": None if row["axis"] == "none" else row["axis"],
        "Training": bool(row["training"]),
        "MeasurementWindow": window,
        **(fmt.get("sidecar") or {}),
        **sidecar_extra,
        "SourceFiles": sorted({Path(p).name for p in cache}),
    }
    return log, sidecar


def _missing(value) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


# --------------------------------------------------------------------------------------------
# Writing the contract


LOG_DECIMALS = {"time": 6, "target_y": 4, "target_z": 4, "touch_y": 4, "touch_z": 4,
                "accel_x": 7, "accel_y": 7, "accel_z": 7, "contact": 0}


def write_run(log: pd.DataFrame, sidecar: dict, beh_dir, stem: str) -> None:
    """The run's ``_beh.tsv.gz`` and ``_beh.json`` by :func:`bdft.io.write_run_log` (fixed
    decimals of :data:`LOG_DECIMALS`, gzip level 1 without a timestamp: byte-identical on a
    rerun)."""
    columns = {}
    for column in log.columns:
        decimals = LOG_DECIMALS.get(column, 6)
        values = log[column].to_numpy(dtype=float)
        columns[column] = (np.rint(values * 10**decimals).astype(np.int64), decimals)
    io.write_run_log(beh_dir, stem, columns, sidecar, gzip_level=1)


def import_participant(sheet, fmt: dict, participant_id: str, out_dir,
                       measurement_time_s: float = 81.92, log=None) -> list[dict]:
    """Write one participant of the run sheet to ``out_dir/<participant_id>/`` in the contract
    (sessions file and every run's log and sidecar); returns one summary row per run."""
    runs = sheet[sheet["participant_id"] == participant_id]
    if runs.empty:
        raise ImportError_("run sheet", f"participant {participant_id} has no runs in the sheet")
    root = Path(out_dir) / participant_id
    summary = []
    for row in runs.to_dict("records"):
        row = {k: v for k, v in row.items() if not _missing(v)}
        table, sidecar = import_run(row, fmt, measurement_time_s)
        stem = (f"{participant_id}_{row['session']}_task-{row['task']}_acq-{row['axis']}"
                f"_run-{int(row['run']):02d}_beh")
        write_run(table, sidecar, root / row["session"] / "beh", stem)
        summary.append({"participant_id": participant_id, "session": row["session"],
                        "run": int(row["run"]), "n_samples": len(table),
                        "source": ",".join(sidecar["SourceFiles"]),
                        "touch_event_rate_hz": sidecar.get("TouchEventRate"),
                        "touch_hold_delay_s": sidecar.get("TouchHoldDelay")})
        if log is not None:
            log.info("%s %s run %02d: %d samples from %s", participant_id, row["session"],
                     int(row["run"]), len(table), ", ".join(sidecar["SourceFiles"]))
    sessions = []
    for session, grp in runs.groupby("session", sort=True):
        dates = [d for d in grp.get("acq_date", pd.Series(dtype=str)).tolist()
                 if isinstance(d, str) and d]
        sessions.append({"session_id": session, "acq_date": dates[0] if dates else "n/a"})
    io.write_tsv(pd.DataFrame(sessions), root / f"{participant_id}_sessions.tsv")
    return summary


def read_lab_participants(source, mapping: dict | None = None) -> pd.DataFrame:
    """The lab's participants table ``source`` as the contract's (spec section 2 columns).

    ``mapping`` is the format file's ``participants`` block: ``columns`` renames the lab's
    columns (``{ID: participant_id, height: height_cm}``), ``values`` maps the values of a lab
    column (``{gender: {male: M, female: F}}``; every value of a mapped column must be listed),
    ``id_prefix`` is put before every participant id (``sub-``). A ``.csv`` table is comma
    separated, any other tab separated. Each problem is one line naming ``source``.
    """
    source = Path(source)
    mapping = mapping or {}
    columns = {str(k): str(v) for k, v in (mapping.get("columns") or {}).items()}
    values = {str(c): {str(k).strip(): str(v) for k, v in m.items()}
              for c, m in (mapping.get("values") or {}).items()}
    if not source.is_file():
        raise ImportError_(source, "the participants table is missing")
    try:
        table = pd.read_csv(source, sep="," if source.suffix.lower() == ".csv" else "\t",
                            dtype=str, keep_default_na=False)
    except (pd.errors.EmptyDataError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise ImportError_(source, f"cannot read the participants table ({exc})") from None
    table.columns = [str(c).strip() for c in table.columns]
    for column in [*columns, *values]:
        if column not in table.columns:
            raise ImportError_(source, f"the format file maps column {column}, which the "
                                       f"participants table lacks (it has: "
                                       f"{', '.join(table.columns)})")
    targets = [columns.get(c, c) for c in table.columns]
    doubled = sorted({t for t in targets if targets.count(t) > 1})
    if doubled:
        raise ImportError_(source, f"column(s) {', '.join(doubled)} would appear twice after "
                                   f"the format file's column mapping")
    for column, value_map in values.items():
        text = table[column].str.strip()
        unmapped = sorted(set(text) - set(value_map))
        if unmapped:
            raise ImportError_(source, f"column {column}: value {unmapped[0]!r} is not in the "
                                       f"format file's value map ({', '.join(value_map)})")
        table[column] = text.map(value_map)
    table = table.rename(columns=columns)
    if "participant_id" in table.columns:
        table["participant_id"] = mapping.get("id_prefix", "") + table["participant_id"].str.strip()
    missing = [c for c in io.PARTICIPANT_COLUMNS if c not in table.columns]
    if missing:
        raise ImportError_(source, f"the participants table lacks the column(s) "
                                   f"{', '.join(missing)} (after the format file's mapping it "
                                   f"has: {', '.join(table.columns)})")
    io._check_entity_ids(source, table["participant_id"], "participant_id", "sub-",
                         "participant")
    return table


def write_participants_table(sheet_path, out_dir, participants=None, wanted=None,
                             mapping: dict | None = None) -> pd.DataFrame:
    """``participants.tsv`` of the imported cohort: the table beside the sheet (or
    ``participants``, relative to it) read by :func:`read_lab_participants` (``mapping``: the
    format file's ``participants`` block), restricted to the sheet's participants (``wanted``,
    default read from the sheet; each must be listed)."""
    source = participants_table_path(sheet_path, participants)
    table = read_lab_participants(source, mapping)
    wanted = sheet_participants(sheet_path) if wanted is None else wanted
    missing = sorted(set(wanted) - set(table["participant_id"]))
    if missing:
        raise ImportError_(source, f"participant(s) {', '.join(missing)} of the run sheet are "
                                   f"not listed")
    table = table[table["participant_id"].isin(wanted)]
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    table.to_csv(Path(out_dir) / "participants.tsv", sep="\t", index=False)
    return table


def import_cohort(sheet_path, format_path, out_dir, participants=None,
                  measurement_time_s: float = 81.92, log=None) -> pd.DataFrame:
    """The whole run sheet into ``out_dir`` (``bdft import``); returns the per-run summary."""
    sheet = read_run_sheet(sheet_path)
    fmt = read_format(format_path)
    write_participants_table(sheet_path, out_dir, participants, mapping=fmt["participants"])
    rows = []
    for pid in sorted(set(sheet["participant_id"])):
        rows += import_participant(sheet, fmt, pid, out_dir, measurement_time_s, log)
    return pd.DataFrame(rows)
