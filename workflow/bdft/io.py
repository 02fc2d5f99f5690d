"""Raw-data contract of spec section 2: reading and validating a cohort's per-run logs.

Validation checks every item of issue 2, item 5. Each problem is raised as a
:class:`RawDataError` whose message starts with the offending file and says in plain words
what is wrong. Two kinds:

- :class:`CohortError`: structure of the cohort (``participants.tsv``, sessions files, directory
  and file names, identifiers, participants without logs). Always stops the workflow.
- :class:`RunError`: a problem inside one run (its log or sidecar). Stops the workflow with
  ``on_invalid_run: error``; with ``exclude`` the run is kept in the run index with status
  ``excluded`` and the problem as its ``reason``.

The two entry points are :func:`scan_cohort` (cohort level, reads only the small tables and the
directory listing) and :func:`validate_participant_runs` (every log of one participant, read
fully).

Writing the contract: :func:`write_run_log` writes one run's log and sidecar, the one writer of
the simulator (:mod:`bdft.simulate`) and the lab importer (:mod:`bdft.labimport`);
:func:`format_table` and :func:`gzip_bytes` are its parts.
"""

from __future__ import annotations

import gzip
import json
import math
import re
import zlib
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path

import numpy as np
import pandas as pd

from bdft import signals

LOG_COLUMNS = ("time", "target_y", "target_z", "accel_y", "accel_z", "touch_y", "touch_z", "contact")
SIDECAR_KEYS = ("SamplingFrequency", "TaskName", "MotionAxis", "Training", "MeasurementWindow")
TASKS = ("pursuit", "step")
AXES = ("y", "z", "none", "x")  # x (surge) is the Chapter 5 extension; it needs column accel_x
PARTICIPANT_COLUMNS = (
    "participant_id", "age", "sex", "height_cm", "weight_kg", "handedness", "touchscreen_years",
)
SESSION_COLUMNS = ("session_id", "acq_date")
IDENTIFIER = re.compile(r"^[A-Za-z0-9]+$")
LOG_SUFFIX = "_beh.tsv.gz"
SIDECAR_SUFFIX = "_beh.json"

RUN_FILE = re.compile(
    r"^(?P<participant>sub-[A-Za-z0-9]+)_(?P<session>ses-[A-Za-z0-9]+)_task-(?P<task>[A-Za-z0-9]+)"
    r"_acq-(?P<axis>[A-Za-z0-9]+)_run-(?P<run>[0-9]{2,})_beh\.(?P<ext>tsv\.gz|json)$"
)
# The same shape with any characters in the entities: tells a bad identifier from a bad name.
LOOSE_RUN_FILE = re.compile(
    r"^sub-(?P<participant>.*)_ses-(?P<session>.*)_task-(?P<task>.*)"
    r"_acq-(?P<axis>.*)_run-(?P<run>.*)_beh\.(?P<ext>tsv\.gz|json)$"
)
NAME_PATTERN = "sub-<ID>_ses-<S>_task-<TASK>_acq-<AXIS>_run-<RR>_beh.tsv.gz (or .json)"

RUN_INDEX_COLUMNS = (
    "participant_id", "session", "task", "axis", "run", "condition", "training",
    "log_path", "sidecar_path", "sampling_frequency", "window_start", "window_end",
    "step_dwell", "step_endpoints", "n_samples", "status", "reason", "invalid_file",
    "n_liftoffs", "liftoff_s", "edge_fraction",
)
EXCLUDED_COLUMNS = ("participant_id", "session", "run", "file", "reason")

DEFAULT_SETTINGS = {
    "qc": {"screen_width_mm": 304.128, "screen_height_mm": 228.096, "max_abs_accel": 50.0,
           "time_rtol": 1.0e-6, "max_liftoff_s": 0.25, "max_liftoff_fraction": 0.01,
           "max_edge_fraction": 0.02, "edge_margin_mm": 0.3, "min_disturbance_power_share": 0.9},
    # the thesis' design (bdft.signals): forcing None is resources/design/table1_forcing.tsv
    "signals": {"measurement_time_s": signals.MEASUREMENT_TIME_S, "forcing": None},
    "conditions": {
        "HOR": {"motion_axis": "y", "acceleration": "accel_y", "input": "touch_y", "target": "target_y"},
        "VER": {"motion_axis": "z", "acceleration": "accel_z", "input": "touch_z", "target": "target_z"},
    },
}


class RawDataError(ValueError):
    """A problem with a cohort's raw data; ``path`` is the file, ``problem`` what is wrong."""

    def __init__(self, path, problem: str):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")

    def __reduce__(self):
        # picklable with its two arguments (a job in a worker process raises it to Snakemake)
        return type(self), (self.path, self.problem)


class CohortError(RawDataError):
    """A structural problem of the cohort: stops the workflow whatever ``on_invalid_run`` says."""


class RunError(RawDataError):
    """A problem inside one run: stops the workflow, or excludes the run with ``exclude``."""


# --------------------------------------------------------------------------------------------
# Reading


def validate_with_defaults(document: dict, schema: dict) -> dict:
    """``document`` validated against a JSON schema, the schema's ``default`` values filled in
    where a property is missing (in place, like ``snakemake.utils.validate(set_default=True)``;
    the jsonschema FAQ's extended validator). Raises jsonschema.ValidationError; returns
    ``document``."""
    import copy

    import jsonschema

    base = jsonschema.Draft202012Validator
    validate_properties = base.VALIDATORS["properties"]

    def set_defaults(validator, properties, instance, sub):
        if isinstance(instance, dict):
            for name, prop in properties.items():
                if "default" in prop:
                    instance.setdefault(name, copy.deepcopy(prop["default"]))
        yield from validate_properties(validator, properties, instance, sub)

    jsonschema.validators.extend(base, {"properties": set_defaults})(schema).validate(document)
    return document


class ConfigError(ValueError):
    """An invalid workflow config, in a few lines a person reads (:func:`config_error_text`)."""


def _schema_at(schema: dict, path) -> dict:
    """The part of ``schema`` that describes the config value at ``path`` (keys)."""
    node = schema
    for key in path:
        props = node.get("properties", {})
        if key in props:
            node = props[key]
        elif isinstance(node.get("additionalProperties"), dict):
            node = node["additionalProperties"]
        else:
            return {}
    return node


def _defined_in(path, files) -> str:
    """The first of the YAML ``files`` that sets the config key ``path``, else ''."""
    import yaml

    for f in files:
        try:
            with open(f) as fh:
                node = yaml.safe_load(fh) or {}
        except (OSError, yaml.YAMLError):
            continue
        for key in path:
            if not isinstance(node, dict) or key not in node:
                break
            node = node[key]
        else:
            return str(f)
    return ""


def config_error_text(error, schema: dict, files=(), schema_file: str = "") -> str:
    """A jsonschema error of a workflow config as at most three lines: the key, what is wrong
    and what is allowed, the file that sets it (of ``files``, else "--config"), and the schema
    that documents every setting."""
    path = [str(p) for p in error.absolute_path]
    if error.validator == "additionalProperties":
        allowed = sorted(_schema_at(schema, path).get("properties", {}))
        extra = sorted(set(error.instance) - set(allowed)) if isinstance(error.instance, dict) \
            else []
        key_path = path + extra[:1]
        where = ".".join(path) or "the top level"
        what = (f"{'.'.join(key_path)}: unknown setting"
                + (f" (and {', '.join(extra[1:])})" if len(extra) > 1 else "")
                + f"; {where} allows: {', '.join(allowed)}")
    else:
        key_path = path
        node = _schema_at(schema, path)
        allowed = (f"; allowed: {', '.join(map(str, node['enum']))}" if "enum" in node
                   else f"; expected: {node['type']}" if "type" in node else "")
        message = error.message if len(error.message) <= 160 else error.message[:157] + "..."
        what = f"{'.'.join(path) or 'the config'}: {message}{allowed}"
    source = _defined_in(key_path[:1] and key_path, files) or "--config or the defaults"
    lines = [f"invalid config: {what}", f"  set in {source}"]
    if schema_file:
        lines.append(f"  every setting is documented in {schema_file}")
    return "\n".join(lines)


#: Settings that were withdrawn: (section, key) -> why. A config that still sets one stays
#: valid; :func:`drop_deprecated` removes the key and says so.
DEPRECATED_SETTINGS = {
    ("hypotheses", "h3_large_reduction_pct"): (
        "the 'large' pursuit reduction of H3's withdrawn round-zero rule; no rule has used it "
        "since issue 25 (H3 is decided by the non-superiority of the step cancellation, "
        "hypotheses.h3_margin_pp, and the paired contrast with the pursuit task)"),
}


def drop_deprecated(config: dict) -> list[str]:
    """Remove the :data:`DEPRECATED_SETTINGS` that ``config`` sets (in place); returns one
    message per key removed, naming the key and why it is ignored."""
    messages = []
    for (section, key), why in DEPRECATED_SETTINGS.items():
        block = config.get(section)
        if isinstance(block, dict) and key in block:
            del block[key]
            messages.append(f"config {section}.{key} is deprecated and ignored: {why}. "
                            f"Remove it from your config.")
    return messages


def check_config(config: dict, schema_file: str, files=()) -> list[str]:
    """Raise :class:`ConfigError` (:func:`config_error_text`) when ``config`` does not follow
    the JSON schema ``schema_file``; ``files``: the YAML files it was read from. Deprecated
    settings are removed first (:func:`drop_deprecated`); returns their messages."""
    import json

    import jsonschema

    with open(schema_file) as fh:
        schema = json.load(fh)
    deprecated = drop_deprecated(config)
    error = jsonschema.exceptions.best_match(
        jsonschema.Draft202012Validator(schema).iter_errors(config))
    if error is not None:
        raise ConfigError(config_error_text(error, schema, files, schema_file))
    return deprecated


def read_sidecar(path) -> dict:
    """Read a run's ``_beh.json`` sidecar (a JSON object)."""
    try:
        with open(path) as fh:
            document = json.load(fh)
    except json.JSONDecodeError as exc:
        raise RunError(path, f"invalid JSON ({exc.msg} at line {exc.lineno})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RunError(path, f"cannot read the sidecar ({exc})") from None
    if not isinstance(document, dict):
        raise RunError(path, "invalid sidecar: the JSON is not an object of key/value pairs")
    return document


def read_run(path) -> pd.DataFrame:
    """Read a run log (``_beh.tsv.gz``): one row per sample, the columns of spec section 2."""
    try:
        return pd.read_csv(path, sep="\t", compression="gzip", engine="c")
    except pd.errors.EmptyDataError:
        raise RunError(path, "the log is empty (no header row)") from None
    except (OSError, EOFError, zlib.error, pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise RunError(path, f"cannot read the log as gzip-compressed TSV ({exc})") from None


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
    index = pd.read_csv(
        path, sep="\t",
        dtype={"participant_id": str, "session": str, "task": str, "axis": str,
               "condition": str, "status": str, "reason": str, "step_endpoints": str},
        keep_default_na=False, na_values=[""],
    )
    if "training" in index and index["training"].dtype != bool:
        index["training"] = index["training"].map({True: True, False: False, "True": True,
                                                   "False": False})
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


# --------------------------------------------------------------------------------------------
# File names and the directory tree


def _is_hidden(path: Path) -> bool:
    return path.name.startswith(".")


def is_run_file(path) -> bool:
    """Whether ``path`` looks like a run file (log or sidecar) by its suffix."""
    name = Path(path).name
    return name.endswith(LOG_SUFFIX) or name.endswith(SIDECAR_SUFFIX)


def check_identifier(path, kind: str, label: str) -> None:
    """Raise a :class:`CohortError` unless ``label`` (e.g. ``01`` of ``sub-01``) is letters and digits."""
    if not IDENTIFIER.match(label):
        raise CohortError(path, f"{kind} identifier '{label}' is not plain letters and digits")


def run_file_entities(path) -> dict:
    """Entities of a run file name; a :class:`CohortError` saying what is wrong with a bad name."""
    name = Path(path).name
    entities = parse_run_filename(name)
    if entities is None:
        loose = LOOSE_RUN_FILE.match(name)
        if loose is None:
            raise CohortError(path, f"file name does not match the pattern {NAME_PATTERN}")
        for kind in ("participant", "session", "task", "axis"):
            check_identifier(path, kind, loose[kind])
        raise CohortError(path, f"run number '{loose['run']}' is not two or more digits "
                                f"(file names must match {NAME_PATTERN})")
    if entities["task"] not in TASKS:
        raise CohortError(path, f"task '{entities['task']}' in the file name is not one of "
                                f"{', '.join(TASKS)}")
    if entities["axis"] not in AXES:
        raise CohortError(path, f"acq '{entities['axis']}' in the file name is not a motion axis "
                                f"({', '.join(AXES)})")
    if entities["run"] < 1:
        raise CohortError(path, "run numbers start at 01")
    return entities


def list_participant_runs(participant_dir, participant_id: str) -> pd.DataFrame:
    """The run files of one participant, paired into one row per run (structural checks only).

    Checks that every run file lies in ``<sub>/<ses>/beh/``, that its name matches the pattern
    and agrees with its directories, and that run numbers are unique within a session. Returns
    participant_id, session, task, axis, run, log_path, sidecar_path (None when missing).
    """
    root = Path(participant_dir)
    check_identifier(root, "participant", participant_id.removeprefix("sub-"))
    if not root.is_dir():
        raise CohortError(root, "participant directory does not exist")
    runs: dict[tuple, dict] = {}
    for path in sorted(p for p in root.rglob("*") if p.is_file()):
        rel = path.relative_to(root)
        if any(part.startswith(".") for part in rel.parts):
            continue
        if len(rel.parts) >= 2 and rel.parts[0].startswith("ses-"):
            check_identifier(root / rel.parts[0], "session", rel.parts[0].removeprefix("ses-"))
        if not is_run_file(path):
            if len(rel.parts) == 3 and rel.parts[1] == "beh":
                raise CohortError(path, f"file name does not match the pattern {NAME_PATTERN}")
            continue
        if len(rel.parts) != 3 or rel.parts[1] != "beh" or not rel.parts[0].startswith("ses-"):
            raise CohortError(path, f"run file is not in {participant_id}/ses-<S>/beh/")
        entities = run_file_entities(path)
        if entities["participant"] != participant_id:
            raise CohortError(path, f"file name says {entities['participant']} but the file is "
                                    f"in the directory of {participant_id}")
        if entities["session"] != rel.parts[0]:
            raise CohortError(path, f"file name says {entities['session']} but the file is in "
                                    f"the directory of {rel.parts[0]}")
        key = (entities["session"], entities["run"])
        entry = runs.setdefault(key, {"participant_id": participant_id,
                                      "session": entities["session"], "task": entities["task"],
                                      "axis": entities["axis"], "run": entities["run"],
                                      "log_path": None, "sidecar_path": None})
        if (entry["task"], entry["axis"]) != (entities["task"], entities["axis"]):
            other = entry["log_path"] or entry["sidecar_path"]
            raise CohortError(path, f"run {entities['run']:02d} of {entities['session']} "
                                    f"appears twice (also {Path(other).name})")
        slot = "log_path" if entities["ext"] == "tsv.gz" else "sidecar_path"
        entry[slot] = str(path)
    columns = ["participant_id", "session", "task", "axis", "run", "log_path", "sidecar_path"]
    table = pd.DataFrame(list(runs.values()), columns=columns)
    return table.sort_values(["session", "run"], kind="stable").reset_index(drop=True)


# --------------------------------------------------------------------------------------------
# Cohort level


def _read_table(path, required: tuple[str, ...], what: str) -> pd.DataFrame:
    """A small TSV read as text, with its required columns checked."""
    path = Path(path)
    if not path.is_file():
        raise CohortError(path, f"{what} is missing")
    try:
        table = pd.read_csv(path, sep="\t", dtype=str, keep_default_na=False)
    except (pd.errors.EmptyDataError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise CohortError(path, f"cannot read {what} as TSV ({exc})") from None
    missing = [c for c in required if c not in table.columns]
    if missing:
        raise CohortError(path, f"{what} lacks the required column(s) {', '.join(missing)} "
                                f"(it has: {', '.join(map(str, table.columns))})")
    return table


def _check_unique(path, values: pd.Series, what: str) -> None:
    dup = values[values.duplicated()]
    if len(dup):
        raise CohortError(path, f"{what} '{dup.iloc[0]}' is listed more than once")


def _check_entity_ids(path, ids: pd.Series, column: str, prefix: str, entity: str) -> None:
    """Every id of ``column`` is ``prefix`` + plain letters and digits, and none repeats."""
    for value in ids:
        if not value.startswith(prefix):
            raise CohortError(path, f"{column} '{value}' does not start with {prefix}")
        check_identifier(path, entity, value.removeprefix(prefix))
    _check_unique(path, ids, column)


def read_participants(raw_dir) -> pd.DataFrame:
    """``participants.tsv`` of a cohort, checked: required columns, identifiers, no duplicates."""
    path = Path(raw_dir) / "participants.tsv"
    table = _read_table(path, PARTICIPANT_COLUMNS, "participants.tsv")
    _check_entity_ids(path, table["participant_id"], "participant_id", "sub-", "participant")
    return table


def check_participant_entry(raw_dir, participant_id: str, entry: dict) -> None:
    """A participant's own part of the cohort-level checks (:func:`scan_cohort`), from its
    entry of ``participants.tsv`` as the workflow read it when it built the jobs: ``entry`` is
    ``{"columns": the table's header or None (no file), "row": the participant's row or
    None}``. The table has the required columns, the participant is listed, its sessions file
    is valid (:func:`read_sessions`). Raises :class:`CohortError` naming the file.

    A participant's job checks these itself, so that it writes nothing for a participant the
    cohort does not list, and an edit of another participant's row does not rerun it."""
    root = Path(raw_dir)
    table = root / "participants.tsv"
    if entry.get("columns") is None:
        raise CohortError(table, "participants.tsv is missing")
    missing = [c for c in PARTICIPANT_COLUMNS if c not in entry["columns"]]
    if missing:
        raise CohortError(table, f"participants.tsv lacks the required column(s) "
                                 f"{', '.join(missing)} (it has: {', '.join(entry['columns'])})")
    if entry.get("row") is None:
        raise CohortError(root / participant_id, f"participant {participant_id} has logs but "
                                                 f"is not listed in {table}")
    read_sessions(root / participant_id, participant_id)


def read_sessions(participant_dir, participant_id: str) -> pd.DataFrame:
    """``sub-<ID>_sessions.tsv`` of one participant, checked (columns, identifiers, dates)."""
    path = Path(participant_dir) / f"{participant_id}_sessions.tsv"
    table = _read_table(path, SESSION_COLUMNS, "the sessions file")
    _check_entity_ids(path, table["session_id"], "session_id", "ses-", "session")
    dates = table["acq_date"]
    bad = dates[(dates != "n/a") & pd.to_datetime(dates, format="%Y-%m-%d", errors="coerce").isna()]
    if len(bad):
        raise CohortError(path, f"acq_date '{bad.iloc[0]}' is not a date YYYY-MM-DD (or n/a)")
    table.insert(0, "participant_id", participant_id)
    return table


def participant_dirs(raw_dir) -> list[str]:
    """Names of the ``sub-*`` entries of a cohort; a bad identifier is a :class:`CohortError`."""
    root = Path(raw_dir)
    if not root.is_dir():
        raise CohortError(root, "cohort directory (raw_dir) does not exist")
    names = []
    for entry in sorted(root.iterdir()):
        if not entry.name.startswith("sub-"):
            continue
        check_identifier(entry, "participant", entry.name.removeprefix("sub-"))
        if not entry.is_dir():
            raise CohortError(entry, "expected a participant directory, found a file")
        names.append(entry.name)
    return names


def scan_cohort(raw_dir, sessions_required=("ses-1",)):
    """Cohort-level checks of spec section 2; returns (participants, sessions, files) tables.

    Checks ``participants.tsv`` and every sessions file (present, required columns, plain
    identifiers), that the participants with logs are exactly those of ``participants.tsv``, that
    the session directories with logs are exactly those of the sessions files, that every
    participant has the sessions in ``sessions_required``, and the names of all run files.
    Run contents are not read (see :func:`validate_participant_runs`). Every problem raises
    :class:`CohortError`.
    """
    root = Path(raw_dir)
    table = read_participants(root)
    dirs = participant_dirs(root)
    listed = set(table["participant_id"])
    for name in dirs:
        if name not in listed:
            raise CohortError(root / name, f"participant {name} has logs but is not listed in "
                                           f"{root / 'participants.tsv'}")
    for pid in table["participant_id"]:
        if pid not in dirs:
            raise CohortError(root / "participants.tsv",
                              f"participant {pid} is listed but has no directory {root / pid}")
    if not dirs:
        raise CohortError(root, "the cohort has no participant directories (sub-<ID>/)")
    sessions, files = [], []
    for pid in dirs:
        sessions_table = read_sessions(root / pid, pid)
        runs = list_participant_runs(root / pid, pid)
        if runs.empty:
            raise CohortError(root / pid, f"participant {pid} has no run logs")
        _check_sessions(root / pid, pid, sessions_table, runs, sessions_required)
        sessions.append(sessions_table)
        files.append(runs)
    sessions_df = pd.concat(sessions, ignore_index=True)
    files_df = pd.concat(files, ignore_index=True)
    participants_df = _participant_summary(table, files_df)
    return participants_df, sessions_df, files_df


def _check_sessions(participant_dir: Path, pid: str, sessions: pd.DataFrame, runs: pd.DataFrame,
                    required) -> None:
    """Sessions with logs == sessions of the sessions file; the required sessions are there."""
    path = participant_dir / f"{pid}_sessions.tsv"
    with_logs = set(runs["session"])
    listed = set(sessions["session_id"])
    for session in sorted(with_logs - listed):
        raise CohortError(participant_dir / session,
                          f"session {session} has logs but is not listed in {path.name}")
    for session in sorted(listed - with_logs):
        raise CohortError(path, f"session {session} is listed but has no logs in "
                                f"{participant_dir / session / 'beh'}")
    for session in required:
        if session not in with_logs:
            raise CohortError(participant_dir, f"participant {pid} has no logs of the required "
                                               f"session {session}")


def _participant_summary(table: pd.DataFrame, files: pd.DataFrame) -> pd.DataFrame:
    """One row per participant: participant_id, n_logs, sessions, then participants.tsv columns."""
    n_logs = files.groupby("participant_id")["log_path"].count()
    sessions = files.groupby("participant_id")["session"].agg(lambda s: ",".join(sorted(set(s))))
    summary = pd.DataFrame({
        "participant_id": table["participant_id"],
        "n_logs": table["participant_id"].map(n_logs).fillna(0).astype(int),
        "sessions": table["participant_id"].map(sessions),
    })
    extra = table.drop(columns=["participant_id"])
    out = pd.concat([summary, extra], axis=1)
    return out.sort_values("participant_id", kind="stable").reset_index(drop=True)


# --------------------------------------------------------------------------------------------
# Run level: the sidecar


@dataclass(frozen=True)
class Sidecar:
    """The checked fields of a run's sidecar."""

    sampling_frequency: float
    task_name: str
    motion_axis: str | None
    training: bool
    window: tuple[float, float]
    step_dwell: float | None
    step_endpoints: list | None
    extra: dict


def _is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def check_sidecar(path, document: dict, entities: dict) -> Sidecar:
    """Check a sidecar's keys and types and that it agrees with the file name's entities."""
    missing = [k for k in SIDECAR_KEYS if k not in document]
    if missing:
        raise RunError(path, f"missing sidecar key(s) {', '.join(missing)}")
    fs = document["SamplingFrequency"]
    if not _is_number(fs) or fs <= 0:
        raise RunError(path, f"SamplingFrequency {fs!r} is not a positive number of Hz")
    task = document["TaskName"]
    if not isinstance(task, str) or task.casefold() != entities["task"]:
        raise RunError(path, f"TaskName {task!r} contradicts the file name (task-{entities['task']})")
    axis = document["MotionAxis"]
    expected = None if entities["axis"] == "none" else entities["axis"]
    if axis != expected:
        raise RunError(path, f"MotionAxis {json.dumps(axis)} contradicts the file name "
                             f"(acq-{entities['axis']} means MotionAxis {json.dumps(expected)})")
    training = document["Training"]
    if not isinstance(training, bool):
        raise RunError(path, f"Training {training!r} is not true or false")
    window = document["MeasurementWindow"]
    if (not isinstance(window, list) or len(window) != 2
            or not all(_is_number(v) for v in window)):
        raise RunError(path, f"MeasurementWindow {json.dumps(window)} is not [start_s, end_s]")
    if not window[0] < window[1]:
        raise RunError(path, f"MeasurementWindow {json.dumps(window)} ends before it starts")
    dwell = document.get("StepDwell")
    if dwell is not None and (not _is_number(dwell) or dwell <= 0):
        raise RunError(path, f"StepDwell {dwell!r} is not a positive number of seconds")
    endpoints = document.get("StepEndpoints")
    if endpoints is not None and not (
            isinstance(endpoints, list)
            and all(isinstance(p, list) and len(p) == 2 and all(_is_number(v) for v in p)
                    for p in endpoints)):
        raise RunError(path, "StepEndpoints is not a list of [y, z] positions in mm")
    known = {*SIDECAR_KEYS, "StepDwell", "StepEndpoints"}
    extra = {k: v for k, v in document.items() if k not in known}
    return Sidecar(float(fs), task, axis, training, (float(window[0]), float(window[1])),
                   None if dwell is None else float(dwell), endpoints, extra)


# --------------------------------------------------------------------------------------------
# Run level: the samples


def _where(time: np.ndarray | None, index: int) -> str:
    """'at time 12.34 s' for a sample, or its data row when the time column is unusable."""
    if time is not None and index < len(time) and np.isfinite(time[index]):
        return f"at time {time[index]:.10g} s"
    return f"in data row {index + 1}"


def required_columns(axis: str) -> tuple[str, ...]:
    """Columns a log of motion axis ``axis`` must have (accel_x for the surge extension)."""
    return (*LOG_COLUMNS, "accel_x") if axis == "x" else LOG_COLUMNS


def check_columns(path, run: pd.DataFrame, columns) -> None:
    """Every required column present and numeric."""
    missing = [c for c in columns if c not in run.columns]
    if missing:
        raise RunError(path, f"missing column(s) {', '.join(missing)} "
                             f"(the log has: {', '.join(map(str, run.columns))})")
    if run.empty:
        raise RunError(path, "the log has no samples (only a header row)")
    dtypes = run.dtypes
    for column in columns:
        dtype = dtypes[column]
        if pd.api.types.is_numeric_dtype(dtype) and not pd.api.types.is_bool_dtype(dtype):
            continue
        values = run[column]
        bad = pd.to_numeric(values, errors="coerce").isna() & values.notna()
        first = int(np.flatnonzero(bad.to_numpy())[0]) if bad.any() else 0
        raise RunError(path, f"column {column} is not numeric: {int(bad.sum())} value(s) such "
                             f"as {str(values.iloc[first])!r} in data row {first + 1}")


def check_finite(path, data: dict[str, np.ndarray], time: np.ndarray) -> None:
    """No NaN or inf in any required column."""
    for column, values in data.items():
        finite = np.isfinite(values)
        if finite.all():
            continue
        n_nan = int(np.isnan(values).sum())
        n_inf = int((~finite).sum()) - n_nan
        first = int(np.flatnonzero(~finite)[0])
        what = " and ".join(f"{n} {label}" for n, label in ((n_nan, "NaN"), (n_inf, "inf")) if n)
        where = _where(time if column != "time" else None, first)
        raise RunError(path, f"column {column} has {what} value(s) (first {where})")


def _on_grid(time: np.ndarray, start: float, step: float, rtol: float) -> bool:
    """Whether sample i is ``start + i*step``, within ``rtol`` of the i+1 intervals elapsed."""
    k = np.arange(len(time))
    return bool(np.all(np.abs(time - (start + k * step)) <= rtol * (k + 1) * step))


def check_time(path, time: np.ndarray, fs: float, rtol: float) -> None:
    """``time`` is i/fs from 0: no duplicated or missing samples, uniform, at the sidecar's rate.

    Sample i may deviate from i/fs by ``rtol`` times the i+1 intervals elapsed (a relative
    tolerance on the mean sampling interval). When it does not, the message says why: another
    rate, an offset start, time going back, duplicated or missing samples, or jitter.
    """
    step = 1.0 / fs
    if _on_grid(time, 0.0, step, rtol):
        return
    if len(time) < 2:
        raise RunError(path, f"time starts at {time[0]:.10g} s, not at 0")
    actual = (time[-1] - time[0]) / (len(time) - 1)
    if actual > 0 and _on_grid(time, time[0], actual, rtol):  # uniform, but not as expected
        if abs(actual - step) > rtol * step:
            raise RunError(path, f"time is sampled at {1.0 / actual:.6g} Hz, not at the sidecar's "
                                 f"SamplingFrequency of {fs:.6g} Hz")
        raise RunError(path, f"time starts at {time[0]:.10g} s, not at 0")
    dt = np.diff(time)
    backwards = np.flatnonzero(dt < 0)
    if len(backwards):
        raise RunError(path, f"time is not increasing: it goes back "
                             f"{_where(time, int(backwards[0]) + 1)}")
    duplicated = np.flatnonzero(dt < 0.5 * step)
    if len(duplicated):
        raise RunError(path, f"{len(duplicated)} duplicated sample(s) (first "
                             f"{_where(time, int(duplicated[0]) + 1)})")
    gaps = np.flatnonzero(dt > 1.5 * step)
    if len(gaps):
        n_missing = int(np.round(dt[gaps] / step).sum()) - len(gaps)
        raise RunError(path, f"missing samples: {n_missing} sample(s) missing in {len(gaps)} "
                             f"gap(s) (first after time {time[gaps[0]]:.10g} s)")
    worst = int(np.argmax(np.abs(dt - step)))
    raise RunError(path, f"time is not uniform: the interval {_where(time, worst)} is "
                         f"{dt[worst]:.10g} s, not 1/SamplingFrequency = {step:.10g} s")


def check_window(log_path, sidecar_path, n_samples: int, fs: float, window: tuple[float, float],
                 task: str, measurement_time: float, rtol: float) -> slice:
    """The measurement window lies inside the run (and lasts ``measurement_time`` for pursuit).

    A truncated run names the log; a window outside the run or of the wrong length, the sidecar.
    """
    duration = n_samples / fs
    span = f"[{window[0]:.10g}, {window[1]:.10g}] s"
    if window[0] < 0 or window[0] * fs >= n_samples:
        raise RunError(sidecar_path, f"measurement window {span} lies outside the run (its log "
                                     f"spans 0 to {duration:.10g} s)")
    samples = window_slice(fs, window)
    if samples.stop > n_samples:
        raise RunError(log_path, f"run is shorter than its measurement window {span}: "
                                 f"{n_samples} samples ({duration:.10g} s)")
    length = window[1] - window[0]
    if task == "pursuit" and abs(length - measurement_time) > max(rtol * measurement_time, 0.5 / fs):
        raise RunError(sidecar_path, f"measurement window {span} lasts {length:.10g} s, but pursuit "
                             f"runs are analysed over {measurement_time:.10g} s "
                             f"(signals.measurement_time_s)")
    return samples


def design_lines(signals_settings: dict) -> dict:
    """The bins the logs must carry power at, from a config's ``signals`` section: per motion
    axis its disturbance bins, per screen axis its target bins (bdft.signals), and T_m."""
    forcing = signals.forcing_from_config(signals_settings)
    disturbance = {}
    for axis in ("x", "y", "z"):
        try:
            disturbance[axis] = signals.disturbance_bins(forcing, axis)
        except ValueError:  # no disturbance declared for this axis
            disturbance[axis] = np.array([], dtype=int)
    return {"measurement_time_s": float(signals_settings["measurement_time_s"]),
            "disturbance": disturbance,
            "target": {axis: signals.target_bins(axis, forcing) for axis in ("y", "z")}}


def line_power_share(x: np.ndarray, bins: np.ndarray) -> tuple[float, np.ndarray]:
    """Share of the power of ``x`` (one period of T_m seconds, mean removed) at DFT ``bins``,
    and the bins that hold the most power (as many as ``bins``, strongest first).

    The DFT over exactly one period puts each line of the design on its bin n, so a log that
    carries the declared multisine has nearly all its power there (Parseval over bins >= 1)."""
    X = np.fft.rfft(np.asarray(x, dtype=float) - np.mean(x))
    power = np.abs(X[1:]) ** 2
    total = float(power.sum())
    bins = np.asarray(bins, dtype=int)
    inside = bins[(bins >= 1) & (bins <= power.size)]
    share = float(power[inside - 1].sum() / total) if total > 0 else 0.0
    strongest = np.argsort(power, kind="stable")[::-1][: max(bins.size, 1)] + 1
    return share, strongest


def _design_failure(label: str, column: str, share: float, strongest: np.ndarray,
                    declared: np.ndarray, minimum: float) -> str:
    where = ""
    elsewhere = sorted(int(b) for b in strongest if b not in set(declared.tolist()))
    if elsewhere:
        where = f"; the strongest bins are n = {', '.join(map(str, elsewhere[:12]))}"
    return (f"{column} carries {100 * share:.1f} % of its power at the declared {label} lines "
            f"n = {', '.join(map(str, declared.tolist()))} (signals.forcing), less than "
            f"qc.min_disturbance_power_share = {100 * minimum:g} %{where}: the log does not carry "
            f"the declared design")


def check_design(path, data: dict[str, np.ndarray], samples: slice, fs: float, axis: str,
                 task: str, lines: dict, minimum: float) -> None:
    """The log carries the declared design: in the last T_m seconds of the measurement window,
    at least ``minimum`` of the acceleration power of a motion run is at its axis' disturbance
    lines, and of a pursuit run's target power at its targets' lines (:func:`line_power_share`).
    A window shorter than T_m is not checked. Raises :class:`RunError` naming the signal, the
    share found and the bins that hold the power instead."""
    n_period = int(round(lines["measurement_time_s"] * fs))
    if n_period < 2 or samples.stop - n_period < 0 or samples.stop - samples.start < n_period - 1:
        return
    period = slice(samples.stop - n_period, samples.stop)
    checks = []
    if axis in lines["disturbance"] and lines["disturbance"][axis].size:
        checks.append(("disturbance", f"accel_{axis}", lines["disturbance"][axis]))
    if task == "pursuit":
        checks += [("target", f"target_{a}", lines["target"][a]) for a in ("y", "z")
                   if lines["target"][a].size and f"target_{a}" in data]
    for label, column, declared in checks:
        if column not in data:
            continue
        share, strongest = line_power_share(data[column][period], declared)
        if share < minimum:
            raise RunError(path, _design_failure(label, column, share, strongest, declared,
                                                 minimum))


def check_values(path, data: dict[str, np.ndarray], time: np.ndarray, qc: dict) -> None:
    """Values a touchscreen and the motion base can produce: on screen, contact 0/1, accel bounded."""
    half = {"y": qc["screen_width_mm"] / 2.0, "z": qc["screen_height_mm"] / 2.0}
    limits = {f"{kind}_{ax}": half[ax] for kind in ("touch", "target") for ax in ("y", "z")}
    for column, limit in limits.items():
        outside = np.abs(data[column]) > limit
        if outside.any():
            first = int(np.flatnonzero(outside)[0])
            raise RunError(path, f"column {column} is off the screen (|{column}| > {limit:.10g} mm) "
                                 f"for {int(outside.sum())} sample(s) (first {_where(time, first)}: "
                                 f"{data[column][first]:.10g} mm)")
    contact = data["contact"]
    bad = (contact != 0) & (contact != 1)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise RunError(path, f"column contact has {int(bad.sum())} value(s) other than 0 or 1 "
                             f"(first {_where(time, first)}: {contact[first]:.10g})")
    for column in (c for c in data if c.startswith("accel_")):
        large = np.abs(data[column]) > qc["max_abs_accel"]
        if large.any():
            first = int(np.flatnonzero(large)[0])
            raise RunError(path, f"column {column} exceeds {qc['max_abs_accel']:.10g} m/s^2 "
                                 f"(qc.max_abs_accel) for {int(large.sum())} sample(s) "
                                 f"(first {_where(time, first)}: {data[column][first]:.10g} m/s^2)")


def check_contact_in_window(path, contact: np.ndarray, time: np.ndarray, samples: slice) -> None:
    """The finger stays on the screen (contact == 1) throughout the measurement window."""
    off = np.flatnonzero(contact[samples] == 0)
    if len(off):
        first = samples.start + int(off[0])
        raise RunError(path, f"finger off the screen (contact = 0) for {len(off)} sample(s) inside "
                             f"the measurement window (first {_where(time, first)})")


def contact_gaps(contact: np.ndarray, samples: slice) -> list[tuple[int, int]]:
    """Lift-offs touching the measurement window: (first, stop) sample ranges of contact 0,
    each extended to its whole length in the run (it may begin before the window)."""
    off = np.asarray(contact) == 0
    inside = np.zeros(off.size, dtype=bool)
    inside[samples] = True
    edges = np.flatnonzero(np.diff(np.concatenate([[0], off.astype(np.int8), [0]])))
    gaps = list(zip(edges[::2], edges[1::2], strict=True))
    return [(int(a), int(b)) for a, b in gaps if inside[a:b].any()]


def bridge_liftoffs(path, data: dict[str, np.ndarray], time: np.ndarray, samples: slice,
                    fs: float, qc: dict) -> tuple[int, float, dict[str, np.ndarray]]:
    """Tolerant contact check: brief lift-offs in the window bridged by interpolation.

    A gap of contact 0 that touches the window and lasts at most ``qc.max_liftoff_s`` is bridged:
    touch_y and touch_z are interpolated linearly between the last sample before and the first
    after it (the finger was off, the panel held or lost its position). All gaps together may
    cover at most ``qc.max_liftoff_fraction`` of the window. A longer gap, too many, or one
    without contact on both sides (at the start or end of the run) is a :class:`RunError`, as
    is any lift-off when both limits are 0 (the strict check of issue 2).
    Returns (n_liftoffs, seconds bridged inside the window, the bridged touch columns).
    """
    gaps = contact_gaps(data["contact"], samples)
    if not gaps:
        return 0, 0.0, {}
    n_window = samples.stop - samples.start
    max_len = qc["max_liftoff_s"] * fs + 1e-9
    if qc["max_liftoff_s"] <= 0 or qc["max_liftoff_fraction"] <= 0:
        check_contact_in_window(path, data["contact"], time, samples)
    bridged = {c: data[c].copy() for c in ("touch_y", "touch_z")}
    in_window = 0
    for a, b in gaps:
        length = b - a
        if length > max_len:
            raise RunError(path, f"finger off the screen (contact = 0) for {length / fs:.3g} s "
                                 f"({length} samples, first {_where(time, a)}), longer than "
                                 f"qc.max_liftoff_s = {qc['max_liftoff_s']:g} s")
        if a == 0 or b >= len(time):
            raise RunError(path, f"finger off the screen (contact = 0) from {_where(time, a)} to "
                                 f"the {'start' if a == 0 else 'end'} of the run: a lift-off "
                                 f"needs contact on both sides to be bridged")
        for values in bridged.values():
            values[a:b] = np.interp(np.arange(a, b), [a - 1, b], [values[a - 1], values[b]])
        in_window += min(b, samples.stop) - max(a, samples.start)
    if in_window > qc["max_liftoff_fraction"] * n_window + 1e-9:
        raise RunError(path, f"finger off the screen (contact = 0) in {len(gaps)} lift-off(s) "
                             f"totalling {in_window / fs:.3g} s, more than "
                             f"qc.max_liftoff_fraction = {qc['max_liftoff_fraction']:g} of the "
                             f"{n_window / fs:.4g} s measurement window")
    return len(gaps), in_window / fs, bridged


def edge_fraction(path, data: dict[str, np.ndarray], time: np.ndarray, samples: slice,
                  qc: dict) -> float:
    """Fraction of the window with the touch held at a screen edge (clipping): |touch_y| or
    |touch_z| within ``qc.edge_margin_mm`` of half the screen size. More than
    ``qc.max_edge_fraction`` is a :class:`RunError`."""
    half = {"y": qc["screen_width_mm"] / 2.0, "z": qc["screen_height_mm"] / 2.0}
    at_edge = np.zeros(samples.stop - samples.start, dtype=bool)
    for ax, limit in half.items():
        at_edge |= np.abs(data[f"touch_{ax}"][samples]) >= limit - qc["edge_margin_mm"]
    fraction = float(at_edge.mean()) if at_edge.size else 0.0
    if fraction > qc["max_edge_fraction"]:
        first = samples.start + int(np.flatnonzero(at_edge)[0])
        raise RunError(path, f"touch at the screen edge (clipped) for {100 * fraction:.3g} % of "
                             f"the measurement window, more than qc.max_edge_fraction = "
                             f"{100 * qc['max_edge_fraction']:g} % (first {_where(time, first)})")
    return fraction


# --------------------------------------------------------------------------------------------
# Run level: one run, one participant


def condition_of(axis: str, conditions: dict) -> str | None:
    """Name of the first config condition whose motion_axis is ``axis``; 'none' for no motion."""
    if axis == "none":
        return "none"
    for name, spec in conditions.items():
        if spec["motion_axis"] == axis:
            return name
    return None


def _run_row(run: dict, conditions: dict) -> dict:
    """The run index row of ``run`` before its files are read (entities and paths)."""
    row = dict.fromkeys(RUN_INDEX_COLUMNS)
    row.update({k: run[k] for k in ("participant_id", "session", "task", "axis", "run",
                                    "log_path", "sidecar_path")})
    row["condition"] = condition_of(run["axis"], conditions)
    row.update(status="ok", reason="", invalid_file="")
    return row


def _sidecar_fields(sidecar: Sidecar) -> dict:
    fields = {
        "training": sidecar.training, "sampling_frequency": sidecar.sampling_frequency,
        "window_start": sidecar.window[0], "window_end": sidecar.window[1],
        "step_dwell": sidecar.step_dwell,
        "step_endpoints": None if sidecar.step_endpoints is None else json.dumps(sidecar.step_endpoints),
    }
    for key, value in sidecar.extra.items():
        scalar = value is None or isinstance(value, str | int | float | bool)
        fields[f"sidecar_{key}"] = value if scalar else json.dumps(value)
    return fields


def validate_run(run: dict, settings: dict, row: dict, on_valid=None) -> dict:
    """Read one run (log fully, sidecar) and check it; fills and returns its index ``row``.

    ``run`` is a row of :func:`list_participant_runs`. Raises :class:`RunError` on the first
    problem found. ``on_valid(row, table)``, if given, receives the checked log, so that a
    caller can keep what it needs of it without reading the file a second time.
    """
    log_path, sidecar_path = run["log_path"], run["sidecar_path"]
    if sidecar_path is None:
        raise RunError(log_path, f"log without sidecar (expected {Path(log_path).name.removesuffix(LOG_SUFFIX)}{SIDECAR_SUFFIX})")
    if log_path is None:
        raise RunError(sidecar_path, f"sidecar without log (expected {Path(sidecar_path).name.removesuffix(SIDECAR_SUFFIX)}{LOG_SUFFIX})")
    sidecar = check_sidecar(sidecar_path, read_sidecar(sidecar_path), run)
    row.update(_sidecar_fields(sidecar))
    qc = settings["qc"]
    table = read_run(log_path)
    columns = required_columns(run["axis"])
    check_columns(log_path, table, columns)
    data = {c: table[c].to_numpy(dtype=float) for c in columns}
    time = data["time"]
    row["n_samples"] = len(time)
    check_finite(log_path, data, time)
    check_time(log_path, time, sidecar.sampling_frequency, qc["time_rtol"])
    samples = check_window(log_path, sidecar_path, len(time), sidecar.sampling_frequency, sidecar.window,
                           run["task"], settings["signals"]["measurement_time_s"], qc["time_rtol"])
    check_values(log_path, data, time, qc)
    lines = settings.get("design_lines") or design_lines(settings["signals"])
    check_design(log_path, data, samples, sidecar.sampling_frequency, run["axis"], run["task"],
                 lines, qc["min_disturbance_power_share"])
    n_liftoffs, liftoff_s, bridged = bridge_liftoffs(log_path, data, time, samples,
                                                     sidecar.sampling_frequency, qc)
    data.update(bridged)
    row["edge_fraction"] = edge_fraction(log_path, data, time, samples, qc)
    row["n_liftoffs"], row["liftoff_s"] = n_liftoffs, liftoff_s
    if bridged:  # later stages see the bridged touch
        table = table.assign(**bridged)
    if on_valid is not None:
        on_valid(row, table)
    return row


def _settings(settings: dict | None) -> dict:
    """``settings`` (config sections qc, signals, conditions) with defaults for missing keys."""
    settings = settings or {}
    return {section: {**DEFAULT_SETTINGS[section], **(settings.get(section) or {})}
            if section != "conditions" else (settings.get(section) or DEFAULT_SETTINGS[section])
            for section in DEFAULT_SETTINGS}


def validate_participant_runs(participant_dir, participant_id: str, settings: dict | None = None,
                              on_invalid: str = "error", on_valid=None,
                              select=None) -> pd.DataFrame:
    """Check every run of one participant (logs read fully); return its run index.

    ``settings`` holds the config sections ``qc``, ``signals`` and ``conditions``.
    ``on_invalid`` is ``error`` (the first run problem raises :class:`RunError`) or ``exclude``
    (the run gets status ``excluded`` and the problem as ``reason``; ``invalid_file`` names the
    file). Structural problems raise :class:`CohortError` in both modes. Rows are sorted by
    session and run. ``on_valid`` is passed to :func:`validate_run` (called for valid runs).
    ``select(run)``, if given, picks the runs to check by their file names (a row of
    :func:`list_participant_runs`: session, task, axis, run); the others are left out of the
    index (e.g. the identification stage checks the identification session's logs only).
    """
    if on_invalid not in ("error", "exclude"):
        raise ValueError(f"on_invalid must be 'error' or 'exclude', not {on_invalid!r}")
    settings = _settings(settings)
    settings["design_lines"] = design_lines(settings["signals"])  # once per participant
    runs = list_participant_runs(participant_dir, participant_id)
    if runs.empty:
        raise CohortError(participant_dir, f"participant {participant_id} has no run logs")
    listed = runs.to_dict("records")
    if select is not None:
        listed = [run for run in listed if select(run)]
    rows = []
    for run in listed:
        run = {k: (None if v is None or (isinstance(v, float) and math.isnan(v)) else v)
               for k, v in run.items()}
        row = _run_row(run, settings["conditions"])
        try:
            rows.append(validate_run(run, settings, row, on_valid))
        except RunError as exc:
            if on_invalid == "error":
                raise
            row.update(status="excluded", reason=exc.problem, invalid_file=Path(exc.path).name)
            rows.append(row)
    index = pd.DataFrame(rows, columns=None if rows else list(RUN_INDEX_COLUMNS))
    extra = sorted(c for c in index.columns if c not in RUN_INDEX_COLUMNS)
    index = index[[*RUN_INDEX_COLUMNS, *extra]]
    return index.sort_values(["participant_id", "session", "run"], kind="stable").reset_index(drop=True)


def excluded_runs(index: pd.DataFrame) -> pd.DataFrame:
    """The excluded runs of a run index: participant_id, session, run, file, reason."""
    excluded = index[index["status"] == "excluded"]
    table = pd.DataFrame({
        "participant_id": excluded["participant_id"], "session": excluded["session"],
        "run": excluded["run"], "file": excluded["invalid_file"], "reason": excluded["reason"],
    }, columns=list(EXCLUDED_COLUMNS))
    return table.sort_values(["participant_id", "session", "run"], kind="stable").reset_index(drop=True)


def write_folder_archive(folder, archive) -> None:
    """``folder`` (e.g. a simulated cohort's raw/ layout) as one uncompressed tar file
    ``archive``, its files in sorted order with fixed owners and times: the same folder gives
    the same bytes. Written beside ``archive`` first and moved into place, so a failed write
    leaves no archive. One file a job can declare as its output where the folder holds
    thousands."""
    import os
    import tarfile

    folder, archive = Path(folder), Path(archive)
    partial = archive.with_name(archive.name + ".partial")
    try:
        with tarfile.open(partial, "w", format=tarfile.PAX_FORMAT) as tar:
            for path in sorted(p for p in folder.rglob("*") if p.is_file()):
                info = tar.gettarinfo(str(path), arcname=path.relative_to(folder).as_posix())
                info.mtime, info.uid, info.gid, info.uname, info.gname = 0, 0, 0, "", ""
                info.mode = 0o644
                with open(path, "rb") as fh:
                    tar.addfile(info, fh)
        os.replace(partial, archive)
    finally:
        partial.unlink(missing_ok=True)


def extract_folder_archive(archive, folder) -> Path:
    """The files of a :func:`write_folder_archive` tar file under ``folder``; returns it. A
    member outside the folder (an absolute or ``..`` path) is refused with the archive's
    name."""
    import tarfile

    folder = Path(folder)
    with tarfile.open(archive) as tar:
        try:
            tar.extractall(folder, filter="data")
        except tarfile.FilterError as error:
            raise RawDataError(str(archive), f"unsafe member: {error}") from error
    return folder


def write_tsv(table: pd.DataFrame, path) -> None:
    """Write a table as the workflow's TSV (docs/ARCHITECTURE.md conventions)."""
    table.to_csv(path, sep="\t", index=False, float_format="%.10g")


def combine_run_indexes(indexes: list[pd.DataFrame], participants: list[str]) -> pd.DataFrame:
    """The cohort's run index: the participants' indexes joined, checked against the cohort list.

    ``participants`` are the participant_ids of ``qc/cohort.tsv``; each must have exactly its
    own index. Extra (``sidecar_*``) columns of different participants are united.
    """
    combined = pd.concat(indexes, ignore_index=True) if indexes else pd.DataFrame(
        columns=list(RUN_INDEX_COLUMNS))
    found = sorted(set(combined["participant_id"]))
    if found != sorted(participants):
        raise CohortError("qc/cohort.tsv", f"participants of the run indexes ({', '.join(found)}) "
                                           f"differ from the cohort's ({', '.join(sorted(participants))})")
    extra = sorted(c for c in combined.columns if c not in RUN_INDEX_COLUMNS)
    combined = combined[[*RUN_INDEX_COLUMNS, *extra]]
    return combined.sort_values(["participant_id", "session", "run"], kind="stable").reset_index(drop=True)


# --------------------------------------------------------------------------------------------
# A whole cohort judged at once (`bdft validate`)


def judge_cohort(raw_dir, settings: dict | None = None,
                 sessions_required=("ses-1",)) -> dict:
    """Every error and warning of a cohort in the format of spec section 2, without stopping
    at the first (as the BIDS validator does); each log is read once.

    Errors: the structural problem :func:`scan_cohort` finds first, each participant's own
    structural problem, and every run that :func:`validate_participant_runs` would exclude.
    Warnings: the repairs of the tolerant QC (bridged lift-offs, touch at the screen edge).
    Returns {"errors": [...], "warnings": [...], "summary": {...}}, each issue a dict with
    file, problem and the participant/session/run it concerns.
    """
    root = Path(raw_dir)
    errors, warnings, seen = [], [], set()
    n_runs = n_ok = 0
    qc = (settings or {}).get("qc", {})
    window = float((settings or {}).get("signals", {}).get("measurement_time_s", 0.0))

    def add(target, path, problem, **ids):
        key = (str(path), problem)
        if key not in seen:
            seen.add(key)
            target.append({"file": str(path), "problem": problem, **ids})

    try:
        scan_cohort(root, sessions_required=sessions_required)
    except CohortError as exc:
        add(errors, exc.path, exc.problem)
    try:
        dirs = participant_dirs(root)
    except CohortError as exc:
        add(errors, exc.path, exc.problem)
        dirs = []
    for pid in dirs:
        try:
            index = validate_participant_runs(root / pid, pid, settings, on_invalid="exclude")
        except CohortError as exc:
            add(errors, exc.path, exc.problem, participant_id=pid)
            continue
        for row in index.to_dict("records"):
            n_runs += 1
            ids = {"participant_id": pid, "session": row["session"], "run": int(row["run"])}
            if row["status"] != "ok":
                paths = [p for p in (row["log_path"], row["sidecar_path"]) if isinstance(p, str)]
                path = next((p for p in paths if Path(p).name == row["invalid_file"]), paths[0])
                add(errors, path, row["reason"], **ids)
                continue
            n_ok += 1
            if row["n_liftoffs"]:
                add(warnings, row["log_path"], f"{int(row['n_liftoffs'])} lift-off(s) totalling "
                                              f"{row['liftoff_s']:.3g} s bridged in the "
                                              f"measurement window", **ids,
                    kind="bridged lift-offs", value=float(row["liftoff_s"]), unit="s",
                    limit=float(qc["max_liftoff_fraction"]) * window
                    if "max_liftoff_fraction" in qc and window else None)
            if row["edge_fraction"]:
                add(warnings, row["log_path"], f"touch at the screen edge (clipped) for "
                                              f"{100 * row['edge_fraction']:.3g} % of the "
                                              f"measurement window", **ids,
                    kind="touch at the screen edge", value=100 * float(row["edge_fraction"]),
                    unit="%", limit=100 * float(qc["max_edge_fraction"])
                    if "max_edge_fraction" in qc else None)
    summary = {"raw_dir": str(root), "participants": len(dirs), "runs": n_runs, "runs_ok": n_ok,
               "errors": len(errors), "warnings": len(warnings),
               "warning_kinds": warning_summary(warnings)}
    return {"errors": errors, "warnings": warnings, "summary": summary}


def warning_summary(warnings: list[dict]) -> list[dict]:
    """The warnings of :func:`judge_cohort` by kind: how many, the worst value and the limit
    it is judged against (``{"kind", "n", "worst", "limit", "unit"}``), in order of kind."""
    kinds: dict[str, list[dict]] = {}
    for w in warnings:
        kinds.setdefault(w.get("kind", w["problem"]), []).append(w)
    out = []
    for kind, ws in kinds.items():
        values = [w["value"] for w in ws if "value" in w]
        out.append({"kind": kind, "n": len(ws), "worst": max(values) if values else None,
                    "limit": ws[0].get("limit"), "unit": ws[0].get("unit", "")})
    return out


def warning_lines(summary: list[dict]) -> list[str]:
    """:func:`warning_summary` as one line per kind, e.g. "283 run(s) with touch at the screen
    edge: worst 0.635 % of the window (limit 2 %)"."""
    lines = []
    for k in summary:
        text = f"{k['n']} run(s) with {k['kind']}"
        if k["worst"] is not None:
            text += f": worst {k['worst']:.3g} {k['unit']}"
            if k["limit"] is not None:
                text += f" (limit {k['limit']:.3g} {k['unit']})"
        lines.append(text)
    return lines


# --------------------------------------------------------------------------------------------
# Writing run logs (spec section 2): fixed-point text, gzip without a timestamp
#
# A log column is written as integers q with a number of decimals d: the value is q / 10^d in
# the column's unit (time s, positions mm, acceleration m/s^2). The text of one value is
# Python's  ("-" if q < 0 else "") + f"{abs(q) // 10**d}" + (f".{abs(q) % 10**d:0{d}d}" if d
# else "")  built for whole columns at once from tables of four-byte words; the same integers
# always give the same bytes.


def _words(texts, right: bool = False) -> np.ndarray:
    """Little-endian uint32 words of up to four ASCII characters, padded with NUL bytes on the
    left (``right``-aligned) or on the right."""
    return np.array([int.from_bytes((t.rjust if right else t.ljust)(4, "\0").encode(), "little")
                     for t in texts], dtype="<u4")


_INTEGER_LEAD = _words([str(v) for v in range(1000)] + [f"-{v}" for v in range(1000)], True)
"""The leading group of an integer part v < 1000 right-aligned; index v + 1000: with '-'."""
_INTEGER_GROUP = _words([f"{v:03d}" for v in range(1000)], True)
"""A following group of an integer part: three digits with leading zeros (one NUL first)."""
_POINT_WORDS = {n: _words([f".{v:0{n}d}" for v in range(10**n)]) for n in (1, 2, 3)}
"""The point and the first n = 1..3 decimals (NUL-padded on the right)."""
_DIGIT_WORDS = {n: _words([f"{v:0{n}d}" for v in range(10**n)]) for n in (1, 2, 3, 4)}
"""n = 1..4 further decimals with leading zeros (NUL-padded on the right)."""


def _fixed_point_chars(q: np.ndarray, decimals: int, end: str = "") -> np.ndarray:
    """The text of the fixed-point values q / 10^decimals, one fixed-width record per value.

    ``q``: integers, the value in units of 10^-``decimals`` of the column's unit (e.g. q in
    1e-3 mm with ``decimals`` 3 for mm). Returns a (len(q), width) uint8 array, width a
    multiple of 4: per value the sign and the integer part without leading zeros (at least
    one digit), then, if ``decimals`` > 0, the point and exactly ``decimals`` digits, then the
    character ``end`` (if any, e.g. a tab), with NUL bytes between and around them (filler;
    the text never contains NUL). Removing the NUL bytes of a row leaves the value's text.
    """
    q = np.asarray(q, dtype=np.int64).ravel()
    n = q.size
    a = np.abs(q)
    scale = 10**decimals
    whole = a // scale
    n_groups = max(-(-len(str(int(whole.max(initial=0)))) // 3), 1)
    neg = 1000 * (q < 0)
    words = []
    higher_zero = np.ones(n, dtype=bool)
    for g in range(n_groups):  # integer part, three digits per word, sign before the first
        v = whole // 1000 ** (n_groups - 1 - g) % 1000 if n_groups > 1 else whole
        lead = _INTEGER_LEAD[v + neg]
        if g < n_groups - 1:    # an all-zero leading group is filler; the last one shows 0
            lead = np.where(v == 0, 0, lead)
            words.append(np.where(higher_zero, lead, _INTEGER_GROUP[v]))
            higher_zero &= v == 0
        else:
            words.append(lead if n_groups == 1 else np.where(higher_zero, lead,
                                                              _INTEGER_GROUP[v]))
    width = 0  # characters in the last word
    if decimals:
        frac = a % scale
        first = min(decimals, 3)
        rest = decimals - first
        words.append(_POINT_WORDS[first][frac // 10**rest])
        width = 1 + first
        while rest:
            c = min(rest, 4)
            rest -= c
            words.append(_DIGIT_WORDS[c][frac // 10**rest % 10**c])
            width = c
    if end:
        if 0 < width < 4:       # room in the last word of the decimals
            words[-1] = words[-1] | np.uint32(ord(end) << (8 * width))
        else:
            words.append(np.full(n, ord(end), dtype="<u4"))
    return np.stack(words, axis=1).view(np.uint8)


def format_table(columns: dict) -> bytes:
    """Tab-separated text of fixed-point columns {name: (q, decimals)}, header line first.

    Every column's values as in :func:`_fixed_point_chars` (value = q / 10^decimals in the
    column's unit), columns separated by a tab, rows ended by a newline. A column may also be
    given as its records, ``_fixed_point_chars(q, decimals, end)`` with ``end`` a tab (a
    newline for the last column), to reuse the text of a column that repeats from log to log.
    Vectorised: the records of all columns side by side, row by row, and the NUL filler
    removed.
    """
    names = list(columns)
    header = ("\t".join(names) + "\n").encode()
    last = len(names) - 1
    text = [value if isinstance(value, np.ndarray)
            else _fixed_point_chars(value[0], value[1], "\n" if i == last else "\t")
            for i, value in enumerate(columns.values())]
    if not text or not text[0].shape[0]:
        return header
    text = np.concatenate(text, axis=1)
    return header + text[text != 0].tobytes()


def gzip_bytes(data: bytes, level: int) -> bytes:
    """gzip of ``data`` at compression ``level`` (1-9) with mtime 0 and no file name in the
    header: identical input gives identical bytes."""
    buf = BytesIO()
    with gzip.GzipFile(filename="", fileobj=buf, mode="wb", compresslevel=level, mtime=0) as gz:
        gz.write(data)
    return buf.getvalue()


def write_run_log(beh_dir, stem: str, columns: dict[str, tuple[np.ndarray, int]],
                  sidecar: dict, gzip_level: int = 1) -> Path:
    """Write one run of the contract: ``<stem>.tsv.gz`` and its sidecar ``<stem>.json``.

    ``columns``: {name: (q, decimals)} in the order of the log (value = q / 10^decimals in the
    column's unit: time s, target and touch mm, accel m/s^2, contact 0/1), formatted by
    :func:`format_table`; gzip at ``gzip_level`` (1: level 6 takes about 10x the time for
    15 % less space) without a timestamp, so a rerun gives identical bytes. The sidecar is
    JSON with an indent of 2 and a final newline. Creates ``beh_dir``; returns the log's path.
    """
    beh_dir = Path(beh_dir)
    beh_dir.mkdir(parents=True, exist_ok=True)
    log = beh_dir / f"{stem}.tsv.gz"
    log.write_bytes(gzip_bytes(format_table(columns), int(gzip_level)))
    (beh_dir / f"{stem}.json").write_text(json.dumps(sidecar, indent=2) + "\n")
    return log
