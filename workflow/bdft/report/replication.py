"""Is a cohort a replication of the thesis' experiment? Decided from the cohort's design as the
workflow knows it (its config and its sessions), never from the cohort's name.

:func:`design_differences` lists how a cohort's design differs from the thesis' (Part I,
Section III; the defaults of ``workflow/schemas/config.schema.json`` are the thesis' values);
:func:`is_replication` is true when it lists nothing. A replication's report carries the thesis
scorecard (reproduced / partly / not); any other cohort gets a study report of its own results.

Standard library only: ``common.smk`` calls it when Snakemake builds the DAG (the decision is a
param of rules ``scorecard`` and ``html_report``, so a changed design reruns them).
"""

from __future__ import annotations

import csv
import functools
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path

#: The repository (``resources/`` lives here) and the config schema whose defaults are the
#: thesis' design.
REPO = Path(__file__).resolve().parents[3]
SCHEMA = REPO / "workflow" / "schemas" / "config.schema.json"
#: The simulator design that is the thesis' experiment (``simulate.design``).
THESIS_SIMULATOR_DESIGN = "khoshnewiszadeh2020"
#: Relative tolerance of a number compared with the thesis' (a value written with fewer digits).
RTOL = 1e-9


@functools.lru_cache(maxsize=1)
def _default_schema() -> Mapping:
    return json.loads(SCHEMA.read_text(encoding="utf-8"))


def _schema(schema: Mapping | None) -> Mapping:
    return schema if schema is not None else _default_schema()


def _same_number(a, b) -> bool:
    try:
        return math.isclose(float(a), float(b), rel_tol=RTOL, abs_tol=0.0)
    except (TypeError, ValueError):
        return a == b


def _resolve(path: str | os.PathLike, bases: tuple[Path, ...]) -> Path:
    """``path`` as given if absolute, else the first of ``bases``/path that exists (else the
    first base's)."""
    p = Path(path)
    if p.is_absolute():
        return p
    for base in bases:
        if (base / p).exists():
            return base / p
    return bases[0] / p


THESIS_FORCING = REPO / "resources" / "design" / "table1_forcing.tsv"
"""The thesis' design (bdft.signals.thesis_forcing_path), the default of ``signals.forcing``."""


def forcing_lines(path: str | os.PathLike) -> list[tuple]:
    """The content of a forcing TSV (``signals.forcing``: columns signal, n, amplitude, phase)
    as a sorted list of rows, each the sorted ``(column, value)`` pairs with numbers as floats:
    two files with the same lines compare equal whatever their row order, comments (lines
    starting with ``#``), blank lines, column order or number formatting (``0.5`` vs ``5e-1``).
    Raises OSError when the file cannot be read."""
    with open(path, encoding="utf-8", newline="") as fh:
        lines = [line for line in fh if line.strip() and not line.lstrip().startswith("#")]
    rows = []
    for row in csv.DictReader(lines, delimiter="\t"):
        cells = []
        for key, value in row.items():
            value = (value or "").strip()
            try:
                value = float(value)
            except ValueError:
                pass
            cells.append((str(key).strip(), value))
        rows.append(tuple(sorted(cells, key=lambda kv: kv[0])))
    return sorted(rows, key=repr)


def _same_forcing(given, default, workdir: Path) -> bool:
    """Whether the forcing file ``given`` (config) holds the same lines as ``default`` (the
    schema's default; null: the thesis' Table 1 of this repository, THESIS_FORCING)."""
    if given is None or given == default:
        return True
    if default is None:
        default = THESIS_FORCING
    try:
        a = forcing_lines(_resolve(given, (workdir, REPO)))
        b = forcing_lines(_resolve(default, (REPO, workdir)))
    except OSError:
        return False
    return a == b


def _differs(value, default) -> bool:
    if isinstance(value, Mapping) and isinstance(default, Mapping):
        return set(value) != set(default) or any(_differs(value[k], default[k]) for k in value)
    if isinstance(value, list | tuple) and isinstance(default, list | tuple):
        return len(value) != len(default) or any(_differs(a, b) for a, b in
                                                 zip(value, default, strict=True))
    if isinstance(value, bool) or isinstance(default, bool):
        return value != default
    if isinstance(value, int | float) and isinstance(default, int | float):
        return not _same_number(value, default)
    return value != default


def design_differences(config: Mapping, cohort: str, has_evaluation: bool,
                       schema: Mapping | None = None,
                       workdir: str | os.PathLike | None = None) -> list[str]:
    """How the design of ``cohort`` differs from the thesis' experiment; empty: a replication.

    Compared, each against the schema's default (the thesis' value):

    - **the forcing design**: every key of the config's ``signals`` (the window
      ``measurement_time_s`` = T_m, the k = 6 disturbance amplitude, ...). A ``forcing`` key
      holds the path of a forcing TSV (signal, n, amplitude, phase): it is the thesis' design
      when it is the default path or a file with the same lines as the default file
      (:func:`forcing_lines`; a relative path is looked up in ``workdir``, then in the
      repository). A key the schema gives no default differs.
    - **the conditions**: the config's ``conditions`` are the thesis' HOR and VER, each with
      the same motion axis, acceleration, screen input and target.
    - **the sessions**: the cohort has the evaluation session (``has_evaluation``, as the
      workflow found it: the simulator's ``evaluation_session``, or the session's logs), which
      the thesis' cancellation results and H1-H3 need.
    - **a simulated cohort**: its simulator design (``simulate.design``) is the thesis'
      (``khoshnewiszadeh2020``).

    Not compared: the number of participants or runs (a small replication is a replication;
    its hypotheses may be "not tested"), analysis settings (fit, QC, statistics).

    Returns one short text per difference, e.g. ``"signals.measurement_time_s 40.96, the
    thesis' 81.92"``.
    """
    schema = _schema(schema)
    workdir = Path(workdir) if workdir is not None else Path.cwd()
    props = schema.get("properties", {})
    out: list[str] = []

    signal_props = props.get("signals", {}).get("properties", {})
    signals = dict(config.get("signals") or {})
    for key in sorted(set(signals) | set(signal_props)):
        prop = signal_props.get(key, {})
        has_default = "default" in prop
        default = prop.get("default")
        if key not in signals:
            continue  # not set: the default applies
        value = signals[key]
        if key == "forcing":
            if not _same_forcing(value, default, workdir):
                out.append(f"signals.forcing {value}: not the lines of the thesis' Table 1"
                           + (f" ({default})" if default else ""))
        elif not has_default:
            out.append(f"signals.{key} {value}: not a setting of the thesis' design")
        elif _differs(value, default):
            out.append(f"signals.{key} {value}, the thesis' {default}")

    default_conditions = props.get("conditions", {}).get("default")
    conditions = config.get("conditions")
    if conditions is not None and default_conditions is not None \
            and _differs(dict(conditions), default_conditions):
        names = ", ".join(conditions) or "none"
        out.append(f"conditions {names}: not the thesis' "
                   + ", ".join(f"{c} ({v.get('motion_axis')} motion, {v.get('input')})"
                               for c, v in default_conditions.items()))

    if not has_evaluation:
        session = (config.get("sessions") or {}).get("evaluation", "ses-2")
        out.append(f"no evaluation session ({session}): the thesis has an identification and "
                   "an evaluation session")

    source = (config.get("cohorts") or {}).get(cohort) or {}
    if "simulate" in source:
        design = (source["simulate"] or {}).get("design", THESIS_SIMULATOR_DESIGN)
        if design != THESIS_SIMULATOR_DESIGN:
            out.append(f"simulator design {design}, the thesis' {THESIS_SIMULATOR_DESIGN}")
    return out


def is_replication(config: Mapping, cohort: str, has_evaluation: bool,
                   schema: Mapping | None = None,
                   workdir: str | os.PathLike | None = None) -> bool:
    """Whether ``cohort`` replicates the thesis' experiment: the same forcing design (signals,
    forcing file, window), the same conditions and both sessions (see
    :func:`design_differences`, which lists what is compared)."""
    return not design_differences(config, cohort, has_evaluation, schema, workdir)


def replication_summary(config: Mapping, cohort: str, has_evaluation: bool,
                        schema: Mapping | None = None,
                        workdir: str | os.PathLike | None = None) -> dict:
    """The decision as rules ``scorecard`` and ``html_report`` take it (params):
    ``{"replication": bool, "differences": [text, ...], "simulated": bool}``; ``simulated``:
    the cohort has a ``simulate:`` section (the workflow built its logs)."""
    differences = design_differences(config, cohort, has_evaluation, schema, workdir)
    source = (config.get("cohorts") or {}).get(cohort) or {}
    return {"replication": not differences, "differences": differences,
            "simulated": "simulate" in source}
