"""The ``bdft`` console command.

    bdft identify RAW_DIR sub-01 [--config config.yaml] [--out DIR]
    bdft simulate RAW_DIR TRUTH_DIR [--design NAME] [--seed N] [--n-participants N] [--force]
    bdft plot-run RAW_DIR sub-01 ses-1 7 [--out FILE.png]
    bdft example-import DIR [--touch-in-mat] [--mat-version 7.3]
    bdft bundle results/<cohort>/report [-o report.zip]

A mistake of the user (a participant or run that is not there, a missing directory, an invalid
config or argument) is reported in one line on stderr with exit status 2; ``--debug`` shows the
traceback instead. Anything else is a bug and keeps its traceback. ``bdft identify`` exits with
status 3 when it has written a model that the workflow's plausibility checks diagnose (not fit
for a canceller).
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
SCHEMA = PACKAGE_DIR.parent / "schemas" / "config.schema.json"
REPO = PACKAGE_DIR.parents[1]
DESIGN_CONFIGS = {
    "khoshnewiszadeh2020": REPO / "config.yaml",
    "mobertz2017": REPO / "config" / "mobertz2017.yaml",
}
"""The config whose simulated cohort defines each design's defaults for ``bdft simulate``."""

EXIT_USER_ERROR = 2


class UserError(Exception):
    """A mistake in what the user asked for: reported in one line, exit status 2."""


def _user_errors() -> tuple[type[BaseException], ...]:
    """Exception types that mean a user mistake (bad raw data, config or paths)."""
    import jsonschema
    import yaml

    from bdft import io, signals

    return (UserError, io.RawDataError, io.ConfigError, signals.DesignError,
            jsonschema.ValidationError, yaml.YAMLError, OSError)


def _one_line(exc: BaseException) -> str:
    import jsonschema

    from bdft import io

    if isinstance(exc, jsonschema.ValidationError):
        where = "/".join(str(p) for p in exc.absolute_path) or "(top level)"
        return f"invalid config at {where}: {exc.message}"
    if isinstance(exc, io.ConfigError):
        return "; ".join(line.strip() for line in str(exc).splitlines() if line.strip())
    if isinstance(exc, OSError) and exc.filename is not None:
        return f"{exc.filename}: {exc.strerror or exc}"
    text = str(exc).strip() or type(exc).__name__
    return " ".join(line.strip() for line in text.splitlines() if line.strip())


def load_config(path: str | None) -> dict:
    """The workflow config from ``path`` (or empty), validated with the schema's defaults filled."""
    import yaml

    from bdft import io

    config = {}
    if path is not None:
        if not Path(path).is_file():
            raise UserError(f"config file {path} does not exist")
        with open(path) as fh:
            config = yaml.safe_load(fh) or {}
        if not isinstance(config, dict):
            raise UserError(f"config file {path} is not a YAML mapping")
    config = copy.deepcopy(config)
    config.setdefault("cohorts", {"cli": {"raw_dir": "."}})
    # a wrong setting named with what is allowed and the file (bdft.io.config_error_text)
    for message in io.check_config(config, str(SCHEMA), [path] if path else []):
        print(f"warning: {message}", file=sys.stderr)
    with open(SCHEMA) as fh:
        schema = json.load(fh)
    return io.validate_with_defaults(config, schema)


def _raw_dir(path: str) -> Path:
    raw = Path(path)
    if not raw.is_dir():
        raise UserError(f"raw data directory {path} does not exist")
    return raw


def participant_label(value: str, raw_dir: str | None = None) -> str:
    """A participant as the user may type it, as its directory name: ``sub-07`` as is, a
    number (``7``, ``07``) as the ``sub-*`` of ``raw_dir`` with that number (``sub-07`` or
    ``sub-7``), else ``sub-07`` (two digits, the layout's convention, docs/spec.md); the same
    for every command that takes a participant."""
    value = value.strip()
    if value.startswith("sub-") or not value.isdigit():
        return value
    candidates = [f"sub-{int(value):02d}", f"sub-{value}", f"sub-{int(value)}"]
    if raw_dir is not None:
        for c in candidates:
            if (Path(raw_dir) / c).is_dir():
                return c
    return candidates[0]


def session_label(value: str) -> str:
    """A session as the user may type it: ``ses-1`` as is, ``1`` as ``ses-1``; the same for
    every command that takes a session."""
    value = value.strip()
    return value if value.startswith("ses-") else f"ses-{value}"


def _participant_dir(raw_dir: str, participant: str) -> Path:
    """``raw_dir/participant``, or a user error that lists the participants there."""
    raw = _raw_dir(raw_dir)
    directory = raw / participant
    if not directory.is_dir():
        known = sorted(p.name for p in raw.glob("sub-*") if p.is_dir())
        listed = (f"{', '.join(known[:5])}{', ...' if len(known) > 5 else ''}" if known
                  else "none")
        raise UserError(f"participant {participant} is not in {raw_dir} "
                        f"(participants there: {listed})")
    return directory


# --------------------------------------------------------------------------------------------
# bdft identify


IDENTIFY_DESCRIPTION = """\
Identify one participant's subject-average (SA) BDFT models from their identification-session
logs alone, e.g. between the two sessions of an experiment.

Every non-training pursuit run of the identification session whose motion axis is that of a
configured condition is read and checked as the workflow checks it (the validation of spec
section 2), its frequency response (Eq. 3) is fitted with the cost of Eq. 5, and the SA model
of each condition (the mean of the run parameters, failed fits left out as the workflow leaves
them out) is written as the JSON document a real-time canceller loads
(SA_<participant>_<condition>.json), together with runs.tsv (one fit per run) and models.tsv
(the SA models).

The workflow's checks run on the participant's runs: the validation (a faulty run stops the
command or, with on_invalid_run: exclude, is left out), the fit classification (failed,
degenerate, at a bound) and the plausibility checks (a flipped axis, a unit error, a clock
offset; docs/import.md). Each finding is one warning line on stderr naming the run and the
likely cause. A condition with a plausibility finding in half or more of its runs is diagnosed
as the workflow diagnoses it: its JSON is still written, with "diagnosed": true and the
"causes".

The settings (sessions, conditions, qc, fit bounds, diagnostics) are those of the workflow
config given with --config; without it, the thesis' values. The outputs are written into a
temporary directory beside --out and moved there only when all are written: on an error
nothing is left behind.
"""

IDENTIFY_EPILOG = """\
exit status:
  0  the models are written, no condition is diagnosed (warnings may still name runs, e.g. a
     failed fit left out of the SA model)
  2  a user error, in one line on stderr, and nothing written: a participant, directory or
     config that is not there or not valid, a log the validation refuses (e.g. a measurement
     window that does not last signals.measurement_time_s, a time column that contradicts the
     sidecar's SamplingFrequency), runs of a condition logged at different rates
  3  the models are written, but a condition is diagnosed: its JSON has "diagnosed": true and
     the likely "causes"; the model is not fit for a canceller
"""

EXIT_DIAGNOSED = 3
"""Exit status of ``bdft identify`` when a model is written but diagnosed (not fit for a
canceller)."""


def _run_label(run: dict) -> str:
    """'sub-01 ses-1 run 07 HOR' (the run's condition, else its motion axis)."""
    condition = run.get("condition")
    if not isinstance(condition, str) or not condition:
        condition = f"acq-{run.get('axis')}"
    return f"{run['participant_id']} {run['session']} run {int(run['run']):02d} {condition}"


def validation_findings(index) -> list[str]:
    """One line per finding of the validation of the identification logs (a run index of
    :func:`bdft.io.validate_participant_runs`): excluded runs, bridged lift-offs, touch at the
    screen edge (the errors and warnings of ``bdft validate``)."""
    lines = []
    for row in index.to_dict("records"):
        label = _run_label(row)
        if row["status"] != "ok":
            lines.append(f"{label}: excluded (on_invalid_run: exclude): {row['invalid_file']}: "
                         f"{row['reason']}")
            continue
        if row.get("n_liftoffs"):
            lines.append(f"{label}: {int(row['n_liftoffs'])} lift-off(s) totalling "
                         f"{row['liftoff_s']:.3g} s bridged in the measurement window")
        if row.get("edge_fraction"):
            lines.append(f"{label}: touch at the screen edge (clipped) for "
                         f"{100 * row['edge_fraction']:.3g} % of the measurement window")
    return lines


def fit_findings(fits, parameters: tuple[str, ...], structure: str,
                 include_failed: bool) -> list[str]:
    """One line per run whose fit failed (:func:`bdft.models.classify_fits`: degenerate, or at
    a bound with a low VAF), saying whether it is left out of the SA model, and per sound fit
    with a parameter at a bound of the fit."""
    lines = []
    for row in fits.to_dict("records"):
        label = _run_label(row)
        if row["failed"]:
            if not row["in_average"]:
                fate = "left out of the SA model"
            elif include_failed:
                fate = "averaged into the SA model (fit.include_failed_in_averages)"
            else:
                fate = ("averaged into the SA model all the same: every run of the condition "
                        "failed, there is no other estimate")
            lines.append(f"{label}: fit failed: {row['failure']}: {fate}")
            continue
        bound = [p for p in parameters if str(row.get(f"at_bound_{p}", "")).lower() == "true"]
        if bound:
            lines.append(f"{label}: {', '.join(bound)} at a bound of the fit with VAF "
                         f"{row['vaf']:.1f} % (kept in the SA model): the participant's "
                         f"{', '.join(bound)} lies at or beyond the bound "
                         f"(model.structures.{structure}.lower/upper), or a unit error "
                         f"(see the plausibility checks)")
    return lines


def diagnostic_findings(checks) -> list[str]:
    """One line per fired plausibility check (:func:`bdft.diagnostics.plausibility_diagnostics`)."""
    return [f"{_run_label(row)}: {row['check']}: {row['likely_cause']}"
            for row in checks.to_dict("records")]


def sa_documents(participant: str, sa, fits, causes: dict, conditions: dict,
                 structure: str, lines: dict | None = None) -> dict[str, dict]:
    """{file name: model document} of each SA model of ``sa`` (with ``diagnosed``,
    :func:`bdft.models.mark_diagnosed`): :func:`bdft.models.model_document` at the rate of the
    condition's runs (a user error if they were logged at different rates), with ``n_runs``,
    ``diagnosed`` and, of a diagnosed condition, its ``causes``
    (:func:`bdft.diagnostics.causes`). ``lines``: condition -> its disturbance lines [rad/s]
    (the design's; the thesis' when None), where the discrete realisation must be exact."""
    from bdft import models

    documents = {}
    for row in sa.to_dict("records"):
        cond = row["condition"]
        fs = sorted(set(fits.loc[fits["condition"] == cond, "sampling_frequency"]))
        if len(fs) != 1:
            raise UserError(f"{participant} {cond}: runs logged at different rates "
                            f"{', '.join(f'{f:g}' for f in fs)} Hz (a model is realised at one "
                            f"rate)")
        spec = conditions[cond]
        doc = models.model_document("SA", participant, cond, structure, row, fs[0],
                                    spec["acceleration"], spec["input"],
                                    lines=None if lines is None else lines[cond])
        doc["n_runs"] = int(row["n_runs"])
        doc["diagnosed"] = bool(row["diagnosed"])
        doc["causes"] = causes.get((participant, cond), []) if doc["diagnosed"] else []
        documents[f"SA_{participant}_{cond}.json"] = doc
    return documents


def write_outputs(out: Path, files: dict) -> None:
    """Write ``files`` ({name: writer(path)}) into a temporary directory beside ``out``, then
    move them into ``out`` (os.replace) once all are written: on an error nothing is left
    behind (neither the files nor the directories made for them)."""
    import os
    import shutil
    import tempfile

    made = [d for d in (out, *out.parents) if not d.exists()]
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name or 'out'}.", suffix=".tmp",
                                    dir=out.parent))
    try:
        for name, write in files.items():
            write(staging / name)
        out.mkdir(exist_ok=True)
        for name in files:
            os.replace(staging / name, out / name)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        for directory in made:  # the deepest first
            try:
                directory.rmdir()
            except OSError:
                pass
        raise
    staging.rmdir()


def cmd_identify(args) -> int:
    started = time.perf_counter()
    import pandas as pd

    from bdft import diagnostics, identification, io, models, participant

    config = load_config(args.config)
    settings = identification.IdentificationSettings.from_config(config)
    structure = settings.fit.structure
    names = models.STRUCTURES[structure]
    conditions = config["conditions"]
    # the identification logs, checked as the workflow's validation checks them
    index, windows = participant.read_identification_logs(
        _participant_dir(args.raw_dir, args.participant), args.participant,
        {k: config[k] for k in ("qc", "signals", "conditions")}, settings,
        config["on_invalid_run"])
    warnings = validation_findings(index)
    runs = identification.identification_runs(index, settings.session, settings.conditions)
    if runs.empty:
        excluded = int((index["status"] != "ok").sum()) if len(index) else 0
        why = f" ({excluded} excluded by the validation)" if excluded else ""
        raise UserError(f"{args.participant} has no identification runs (non-training pursuit "
                        f"runs with motion) in {settings.session} of {args.raw_dir}{why}")
    t_fit = time.perf_counter()
    frf_table, fits = identification.identify_participant(runs, settings, windows=windows)
    # the workflow's plausibility checks and its diagnosis (rules identify_batch, build_models)
    fits = diagnostics.with_input_target_correlation(fits, windows)
    reference = pd.read_csv(REPO / "resources" / "paper" / "appendix_b_parameters.tsv", sep="\t")
    checks = participant.plausibility_checks(frf_table, fits, reference, config["diagnostics"],
                                             conditions, structure)
    flagged = diagnostics.diagnosed(checks, models.with_spec_parameters(fits, structure))
    causes = diagnostics.causes(checks)
    # failed fits (degenerate, or at a bound with a low VAF) stay out of the SA model, as in
    # the workflow's build_models, unless the config includes them
    fit_config = config.get("fit", {})
    include_failed = bool(fit_config.get("include_failed_in_averages", False))
    fits = models.classify_fits(fits, names, float(fit_config.get("low_vaf_pct", 70.0)),
                                include_failed)
    sa = models.subject_average(fits, names)
    sa, _ = models.mark_diagnosed(sa, flagged, names, exclude=False)
    warnings += fit_findings(fits, names, structure, include_failed)
    warnings += diagnostic_findings(checks)
    warnings.sort(key=lambda line: line.split(":", 1)[0])  # by run, stable

    files = {"runs.tsv": lambda path: io.write_tsv(models.with_spec_parameters(fits, structure),
                                                   path),
             "models.tsv": lambda path: io.write_tsv(models.with_spec_parameters(sa, structure),
                                                     path)}
    lines = {cond: models.disturbance_lines(settings.forcing, settings.measurement_time_s,
                                            spec["motion_axis"])
             for cond, spec in conditions.items()}
    for name, doc in sa_documents(args.participant, sa, fits, causes, conditions,
                                  structure, lines).items():
        files[name] = lambda path, doc=doc: models.write_model_document(doc, str(path))
    out = Path(args.out or f"bdft-identify-{args.participant}")
    write_outputs(out, files)
    done = time.perf_counter()
    for row in flagged.to_dict("records"):
        warnings.append(
            f"{row['participant_id']} {row['condition']}: diagnosed ({row['checks']} in "
            f"{row['n_runs_diagnosed']} of {row['n_runs']} runs): {row['likely_cause']}; "
            f"SA_{row['participant_id']}_{row['condition']}.json is written with "
            f"\"diagnosed\": true and is not fit for a canceller")
    for line in warnings:
        print(f"bdft identify: warning: {line}", file=sys.stderr)
    for row in models.with_spec_parameters(sa, structure).to_dict("records"):
        vaf = fits.loc[fits["condition"] == row["condition"], "vaf"].median()
        left_out = (f" ({row['n_runs_left_out']} failed fit(s) left out)"
                    if row["n_runs_left_out"] else "")
        state = "; DIAGNOSED, not fit for a canceller" if row["diagnosed"] else ""
        print(f"{args.participant} {row['condition']}: SA of {row['n_runs']} runs{left_out}: "
              f"G = {row['G']:.2f} mm/(m/s^2), omega = {row['omega']:.2f} rad/s, "
              f"zeta = {row['zeta']:.3f}, tau = {1000 * row['tau']:.1f} ms "
              f"(median run VAF {vaf:.1f} %){state}")
    print(f"wrote {out}/ ({len(sa)} SA models); {len(runs)} runs identified in "
          f"{done - t_fit:.2f} s, {done - started:.2f} s in all")
    return EXIT_DIAGNOSED if len(flagged) else 0


def _add_identify(subparsers) -> None:
    p = _subcommand(subparsers, "identify",
                    "identify one participant's SA models from their session-1 logs",
                    IDENTIFY_DESCRIPTION, raw_dir=COHORT_DIR_HELP, participant=True)
    p.epilog = IDENTIFY_EPILOG
    p.add_argument("--out", metavar="DIR",
                   help="output directory (default: bdft-identify-PARTICIPANT)")
    _finish(p, cmd_identify)


# --------------------------------------------------------------------------------------------
# bdft simulate


SIMULATE_DESCRIPTION = """\
Write a simulated cohort in the raw-data layout (RAW_DIR) and what the simulator knows that an
experiment would not (TRUTH_DIR: true parameters per run, the design, the seed), e.g. to plan
an experiment. The designs are those of the workflow's configs: khoshnewiszadeh2020 is the
default cohort of config.yaml (18 participants, an identification and an evaluation session),
mobertz2017 that of config/mobertz2017.yaml (16 participants, surge, sway and heave, 8 runs
per condition, one session). The options below override the design's values.

An output directory that is not empty is left alone unless --force is given.
"""

SIMULATED_TRUTH_FILES = ("run_parameters.tsv", "design.tsv", "participants.tsv",
                         "simulation.json")


def design_defaults(design: str) -> tuple[dict, dict]:
    """The ``simulate`` block and the analysis settings (signals, conditions, sessions, step)
    of the simulated cohort in the design's config (:data:`DESIGN_CONFIGS`)."""
    import yaml

    path = DESIGN_CONFIGS[design]
    with open(path) as fh:
        document = yaml.safe_load(fh)
    blocks = [c["simulate"] for c in document["cohorts"].values()
              if c.get("simulate", {}).get("design", "khoshnewiszadeh2020") == design]
    if len(blocks) != 1:
        raise ValueError(f"{path}: expected one simulated cohort of design {design}")
    config = load_config(str(path))
    analysis = {k: config[k] for k in ("signals", "conditions", "sessions", "step")}
    return copy.deepcopy(blocks[0]), analysis


def _non_empty(path: Path) -> bool:
    return path.exists() and (not path.is_dir() or any(path.iterdir()))


def _clear_simulated(raw_dir: Path, truth_dir: Path) -> None:
    """Remove what a previous ``bdft simulate`` wrote (participants.tsv, sub-* directories; the
    truth files), so that a smaller cohort does not keep the old participants. Nothing else."""
    import shutil

    for path in sorted(raw_dir.glob("sub-*")):
        if path.is_dir():
            shutil.rmtree(path)
    (raw_dir / "participants.tsv").unlink(missing_ok=True)
    for name in SIMULATED_TRUTH_FILES:
        (truth_dir / name).unlink(missing_ok=True)


def cmd_simulate(args) -> int:
    from bdft import simulate

    raw, truth = Path(args.raw_dir).resolve(), Path(args.truth_dir).resolve()
    if truth == raw or raw in truth.parents:
        raise UserError(f"TRUTH_DIR {args.truth_dir} must not be inside RAW_DIR {args.raw_dir} "
                        "(no analysis may see the truth)")
    for path in (raw, truth):
        if path.exists() and not path.is_dir():
            raise UserError(f"{path} exists and is not a directory")
    busy = [str(p) for p in (raw, truth) if _non_empty(p)]
    if busy and not args.force:
        raise UserError(f"{' and '.join(busy)} {'is' if len(busy) == 1 else 'are'} not empty; give --force to replace the "
                        "simulated cohort there")
    sim, analysis = design_defaults(args.design)
    if args.config is not None:
        config = load_config(args.config)
        analysis = {k: config[k] for k in ("signals", "conditions", "sessions", "step")}
    # the design, as the workflow's signals.forcing and signals.measurement_time_s
    signals_config = dict(analysis.get("signals") or {})
    if args.forcing is not None:
        signals_config["forcing"] = args.forcing
    if args.measurement_time_s is not None:
        signals_config["measurement_time_s"] = args.measurement_time_s
    analysis = {**analysis, "signals": signals_config}
    for key in ("seed", "n_participants", "runs_per_condition", "evaluation_session"):
        value = getattr(args, key)
        if value is not None:
            sim[key] = value
    sim["design"] = args.design
    for key, value in (("n_participants", sim.get("n_participants")),
                       ("runs_per_condition", sim.get("runs_per_condition"))):
        if value is not None and value < 1:
            raise UserError(f"--{key.replace('_', '-')} must be at least 1, not {value}")
    if busy:
        _clear_simulated(raw, truth)
    start = time.perf_counter()
    simulate.simulate_cohort(sim, raw, truth, analysis)
    n = sim.get("n_participants", 18)
    print(f"wrote {n} participants of design {args.design} (seed {sim['seed']}) to "
          f"{args.raw_dir} (truth: {args.truth_dir}) in {time.perf_counter() - start:.1f} s")
    return 0


def _add_simulate(subparsers) -> None:
    p = _subcommand(subparsers, "simulate",
                    "simulate a cohort of the thesis' experiment (raw logs + truth)",
                    SIMULATE_DESCRIPTION, raw_dir="where to write the raw logs")
    p.add_argument("truth_dir", metavar="TRUTH_DIR",
                   help="where to write the simulator's truth (not inside RAW_DIR)")
    p.add_argument("--design", default="khoshnewiszadeh2020", choices=sorted(DESIGN_CONFIGS),
                   help="experiment design (see above)")
    p.add_argument("--seed", type=int,
                   help="random seed; the same seed gives byte-identical files (default: the "
                        "design's, 2020 or 2017)")
    p.add_argument("--n-participants", type=int, metavar="N",
                   help="participants sub-01 .. sub-N (default: the design's, 18 or 16)")
    p.add_argument("--runs-per-condition", type=int, metavar="N",
                   help="measurement runs per condition and session (default: the design's, "
                        "4 or 8)")
    p.add_argument("--evaluation-session", action=argparse.BooleanOptionalAction,
                   help="whether to add the evaluation session ses-2 (default: the design's, "
                        "yes for khoshnewiszadeh2020, no for mobertz2017)")
    p.add_argument("--forcing", metavar="TSV",
                   help="the design's forcing functions (signals.forcing, "
                        "resources/design/README.md; default: the config's, else Table 1)")
    p.add_argument("--measurement-time-s", type=float, metavar="T_M",
                   help="T_m [s], the period of the forcing functions (signals."
                        "measurement_time_s; default: the config's, else 81.92)")
    p.add_argument("--force", action="store_true",
                   help="write into non-empty directories, first removing the participants.tsv, "
                        "sub-* directories and truth files of an earlier simulation")
    _finish(p, cmd_simulate, "workflow config whose signals, conditions, sessions and step "
                             "settings to use (default: the design's config)")


# --------------------------------------------------------------------------------------------
# bdft plot-run


PLOT_RUN_DESCRIPTION = """\
Draw one run: the target, touch, acceleration and contact traces with the measurement window
shaded; for a pursuit run with motion, its frequency response at the disturbance lines
(Eq. 3, error bars 1 SD) with a model fitted to this run (Eq. 4, cost of Eq. 5); and the
touch with that model's feedthrough removed (Eq. 1) with the reduction of Eq. 6.
--model uses a model document of `bdft identify` (e.g. an SA model) instead of the run's own
fit, and so also cancels step-task runs.
"""


def _run_number(value: str) -> int:
    try:
        number = int(value.removeprefix("run-"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{value!r} is not a run number such as 7") from None
    if number < 1:
        raise argparse.ArgumentTypeError(f"run numbers start at 1, not {number}")
    return number


def _read_model(path: str) -> dict:
    import json

    try:
        with open(path) as fh:
            doc = json.load(fh)
    except FileNotFoundError:
        raise UserError(f"model file {path} does not exist") from None
    except json.JSONDecodeError as exc:
        raise UserError(f"{path}: not a JSON model document ({exc.msg})") from None
    if not isinstance(doc, dict) or not {"structure", "parameters"} <= set(doc):
        raise UserError(f"{path}: not a model document (needs 'structure' and 'parameters')")
    level = doc.get("level", "")
    label = f"{level} model {doc.get('participant_id', '')} {doc.get('condition', '')}".strip()
    return {"structure": doc["structure"], "parameters": doc["parameters"], "label": label,
            "condition": doc.get("condition")}


def cmd_plot_run(args) -> int:
    from bdft import identification, io
    from bdft.figures import run_view

    config = load_config(args.config)
    settings = identification.IdentificationSettings.from_config(config)
    session = session_label(args.session)
    runs = io.list_participant_runs(_participant_dir(args.raw_dir, args.participant),
                                    args.participant)
    match = runs[(runs["session"] == session) & (runs["run"] == args.run)]
    if match.empty:
        have = runs.loc[runs["session"] == session, "run"].tolist()
        if not have:
            sessions = sorted(set(runs["session"]))
            raise UserError(f"{args.participant} has no session {session} "
                            f"(sessions: {', '.join(sessions) or 'none'})")
        raise UserError(f"{args.participant} {session} has no run {args.run} "
                        f"(runs {min(have)}-{max(have)})")
    run = {k: (None if v != v else v) for k, v in match.iloc[0].to_dict().items()}
    conditions = config["conditions"]
    if args.condition is not None:
        if args.condition not in conditions:
            raise UserError(f"--condition {args.condition} is not a configured condition "
                            f"({', '.join(conditions)})")
        condition = args.condition
    else:
        condition = io.condition_of(run["axis"], conditions)
        if condition in (None, "none"):  # no motion (or an unconfigured axis): first condition
            condition = next(iter(conditions))
    kept = {}
    checks = {"qc": config["qc"], "signals": config["signals"], "conditions": conditions}
    io.validate_run(run, checks, {}, on_valid=lambda row, table: kept.update(log=table))
    sidecar = io.read_sidecar(run["sidecar_path"])
    model = _read_model(args.model) if args.model else None
    if model is not None and model["condition"] not in (None, condition):
        raise UserError(f"the model in {args.model} is for {model['condition']}, the run is "
                        f"shown as {condition} (choose with --condition)")
    view = run_view.analyse_run(kept["log"], sidecar, run, condition, conditions[condition],
                                settings, model)
    fig = run_view.run_view_figure(view)
    out = Path(args.out or f"{args.participant}_{session}_run-{args.run:02d}.png")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    summary = [f"wrote {out}"]
    if view.vaf is not None:
        summary.append(f"VAF {view.vaf:.1f} % ({view.model_label})")
    if view.reduction_pct is not None:
        summary.append(f"Eq. 6 reduction {view.reduction_pct:.1f} %")
    if view.note:
        summary.append(view.note)
    print("; ".join(summary))
    return 0


def _add_plot_run(subparsers) -> None:
    p = _subcommand(subparsers, "plot-run", "draw one run's traces, FRF, model and cancelled input",
                    PLOT_RUN_DESCRIPTION, raw_dir=COHORT_DIR_HELP, participant=True)
    p.add_argument("session", metavar="SESSION", help="session, e.g. ses-1 (or 1)")
    p.add_argument("run", metavar="RUN", type=_run_number,
                   help="run number of the file name, e.g. 7")
    p.add_argument("--out", metavar="FILE.png",
                   help="image to write (default: PARTICIPANT_SESSION_run-RR.png)")
    p.add_argument("--condition", help="condition whose input, target and acceleration to show "
                                       "(default: the one of the run's motion axis; the first "
                                       "configured one for a run without motion)")
    p.add_argument("--model", metavar="JSON",
                   help="model document (e.g. SA_sub-01_HOR.json of bdft identify) to use "
                        "instead of a fit to this run")
    _finish(p, cmd_plot_run)


# --------------------------------------------------------------------------------------------
# bdft import, bdft validate (issue 12)


def cmd_import(args) -> int:
    """Convert a lab's export (run sheet + format file, spec section 5) into a cohort in the
    layout of spec section 2 (what rule import_participant does per participant)."""
    from bdft import labimport

    config = load_config(args.config)
    start = time.perf_counter()
    summary = labimport.import_cohort(args.sheet, args.format, args.out_dir, args.participants,
                                      config["signals"]["measurement_time_s"])
    print(f"imported {summary['participant_id'].nunique()} participants, {len(summary)} runs "
          f"into {args.out_dir} in {time.perf_counter() - start:.1f} s")
    return 0


def _add_import(subparsers) -> None:
    p = _subcommand(subparsers, "import", "convert a lab's own export into a cohort (spec section 5)",
                    cmd_import.__doc__ + "\nSee docs/import.md.")
    p.add_argument("sheet", help="run sheet (TSV, workflow/schemas/runs.schema.yaml)")
    p.add_argument("format", help="format file (YAML, workflow/schemas/format.schema.yaml)")
    p.add_argument("out_dir", help="where to write the cohort (spec section 2)")
    p.add_argument("--participants", help="participants table relative to the sheet "
                                          "(default: participants.tsv beside it)")
    _finish(p, cmd_import, "workflow config (signals.measurement_time_s; default: the thesis' "
                           "settings)")


def cmd_validate(args) -> int:
    """Judge a cohort in the layout of spec section 2 without running the workflow: every
    error and warning with its file, then a summary; exit status 1 on any error."""
    import json

    from bdft import io

    config = load_config(args.config)
    settings = {k: config[k] for k in ("qc", "signals", "conditions")}
    result = io.judge_cohort(_raw_dir(args.raw_dir), settings,
                             (config["sessions"]["identification"],))
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for issue in result["errors"]:
            print(f"ERROR {issue['file']}: {issue['problem']}")
        # the warnings by kind (how many, the worst, the limit); every one with --verbose
        if args.verbose:
            for issue in result["warnings"]:
                print(f"WARNING {issue['file']}: {issue['problem']}")
        else:
            lines = io.warning_lines(result["summary"]["warning_kinds"])
            for line in lines:
                print(f"WARNING {line}")
            if lines:
                print("  (--verbose lists every warning with its file)")
        s = result["summary"]
        print(f"{s['raw_dir']}: {s['participants']} participants, {s['runs']} runs "
              f"({s['runs_ok']} valid), {s['errors']} error(s), {s['warnings']} warning(s)")
    return 1 if result["errors"] else 0


def _add_validate(subparsers) -> None:
    p = _subcommand(subparsers, "validate",
                    "check a cohort's raw data (spec section 2) without the workflow",
                    cmd_validate.__doc__ + "\nSee docs/import.md.", raw_dir=COHORT_DIR_HELP)
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("-v", "--verbose", action="store_true",
                   help="list every warning with its file (default: a summary per kind)")
    _finish(p, cmd_validate, "workflow config (qc, signals, conditions, sessions; default: the "
                             "thesis' settings)")


# --------------------------------------------------------------------------------------------
# bdft bundle


BUNDLE_DESCRIPTION = """\
Zip a cohort's report (results/<cohort>/report: index.html, gallery.html and the figures
they link) into one file to send or archive. The folder is self-contained: the pages link
nothing outside it, which is checked first (a link that leaves the folder or a missing file
is an error, and nothing is written). The archive holds the folder as report/, its files in
sorted order with a fixed date, so the same report gives the same bytes.
"""


def cmd_bundle(args) -> int:
    import zipfile

    from bdft.report.check import outside_links

    folder = Path(args.report)
    if (folder / "report" / "index.html").is_file():
        folder = folder / "report"  # results/<cohort> given
    page = folder / "index.html"
    if not page.is_file():
        raise UserError(f"{folder} is not a report folder (no index.html; run snakemake first)")
    broken = [f"{p.name}: {ref}" for p in (page, folder / "gallery.html") if p.is_file()
              for ref in outside_links(p, folder)]
    if broken:
        raise UserError(f"{folder} is not self-contained, {len(broken)} link(s) lead outside it "
                        f"or to no file, e.g. {broken[0]}")
    out = Path(args.out or f"{folder.resolve().parent.name}_report.zip")
    files = sorted(p for p in folder.rglob("*") if p.is_file())
    tmp = out.with_name(out.name + ".part")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for f in files:
            info = zipfile.ZipInfo(f"report/{f.relative_to(folder).as_posix()}",
                                   date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, f.read_bytes())
    tmp.replace(out)
    print(f"wrote {out}: {len(files)} files of {folder} ({out.stat().st_size / 1e6:.1f} MB)")
    return 0


def _add_bundle(subparsers) -> None:
    p = _subcommand(subparsers, "bundle", "zip a cohort's report folder into one file",
                    BUNDLE_DESCRIPTION)
    p.add_argument("report", metavar="REPORT_DIR",
                   help="the report folder, e.g. results/khoshnewiszadeh2020/report (or the "
                        "cohort's results folder)")
    p.add_argument("-o", "--out", metavar="FILE.zip",
                   help="archive to write (default: <cohort>_report.zip)")
    _add_debug(p)
    p.set_defaults(func=cmd_bundle)


# --------------------------------------------------------------------------------------------
# bdft propose-forcing


PROPOSE_FORCING_DESCRIPTION = """\
Propose the experiment's forcing design (signals.forcing, resources/design/README.md) from a
cohort's logs, for a lab whose design file is lost: over the last T_m seconds of every run's
measurement window, the DFT bins whose power stands out of the noise floor (--min-snr times
the median bin) in the acceleration of the motion runs (the disturbance, as a position
amplitude [m]) and in the targets of the pursuit runs [mm], with each line's amplitude and
phase. Check the proposal (its power_share column, ignored when read) before you use it.
"""


def cmd_propose_forcing(args) -> int:
    from bdft import design

    config = load_config(args.config)
    tm = float(args.measurement_time_s or config["signals"]["measurement_time_s"])
    table = design.propose_forcing(_raw_dir(args.raw_dir), tm, args.min_snr)
    out = Path(args.out)
    if out.exists() and not args.force:
        raise UserError(f"{out} exists; give --force to replace it")
    tmp = out.with_name(f".{out.name}.tmp")
    design.write_forcing(table, tmp, f"proposed by bdft propose-forcing from {args.raw_dir}, "
                                     f"T_m = {tm:g} s")
    tmp.replace(out)
    for name, rows in table.groupby("signal", sort=False):
        print(f"{name}: {len(rows)} lines, n = {', '.join(map(str, rows['n']))} "
              f"({100 * rows['power_share'].sum():.1f} % of the power)")
    print(f"wrote {out}")
    return 0


def _add_propose_forcing(subparsers) -> None:
    p = _subcommand(subparsers, "propose-forcing",
                    "propose a forcing design TSV from a cohort's logs",
                    PROPOSE_FORCING_DESCRIPTION, raw_dir=COHORT_DIR_HELP)
    p.add_argument("-o", "--out", default="forcing.tsv", help="the forcing TSV to write")
    p.add_argument("--measurement-time-s", type=float, metavar="T_M",
                   help="the period T_m [s] (default: the config's signals.measurement_time_s)")
    p.add_argument("--min-snr", type=float, default=100.0,
                   help="a line's power over the median bin power, at least")
    p.add_argument("--force", action="store_true", help="replace an existing --out file")
    _finish(p, cmd_propose_forcing)
# bdft example-import (issue 22)


EXAMPLE_IMPORT_DESCRIPTION = """\
Write a small lab-style export to DIR, with the run sheet and the format file that import it:
a start for a lab's own import (docs/import.md section 1 walks through these files).

A simulated cohort (by default 2 participants; the identification session, one measurement
run per condition and the training runs) is written as a lab's loggers would write it: per run a MATLAB file files/<run>.mat holding the
motion computer's log as the N x 5 matrix log.motion (250 Hz: t [s], a_y and a_z [g, heave
positive down], target x and y [px]) and the touch panel's events as files/<run>_touch.csv
(60-120 Hz, pixels from the top-left corner), or with --touch-in-mat as the M x 4 matrix
log.touch in the .mat; the lab's own participants table participants.csv (ID, gender, ...);
runs.tsv (the run sheet) and format.yaml (the format file). Then:

    bdft import DIR/runs.tsv DIR/format.yaml RAW_DIR --participants participants.csv
    bdft validate RAW_DIR
"""


def cmd_example_import(args) -> int:
    from bdft import labexample

    out = Path(args.dir)
    if out.exists() and not out.is_dir():
        raise UserError(f"{out} exists and is not a directory")
    if _non_empty(out) and not args.force:
        raise UserError(f"{out} is not empty; give --force to write the example there")
    if args.n_participants < 1:
        raise UserError(f"--n-participants must be at least 1, not {args.n_participants}")
    start = time.perf_counter()
    sheet = labexample.write_example_export(
        out, load_config(args.config), seed=args.seed, n_participants=args.n_participants,
        touch="mat" if args.touch_in_mat else "csv", mat_version=args.mat_version)
    n_runs = len(sheet.read_text().splitlines()) - 1  # the header
    print(f"wrote a lab-style export of {args.n_participants} participants ({n_runs} runs) to "
          f"{out} in {time.perf_counter() - start:.1f} s: runs.tsv, format.yaml, "
          f"participants.csv, files/")
    print(f"import it with: bdft import {sheet} {out / 'format.yaml'} RAW_DIR "
          f"--participants participants.csv; then: bdft validate RAW_DIR (docs/import.md)")
    return 0


def _add_example_import(subparsers) -> None:
    p = subparsers.add_parser("example-import", help="write a small lab-style export with the "
                                                     "run sheet and format file that import it",
                              description=EXAMPLE_IMPORT_DESCRIPTION,
                              formatter_class=HelpFormatter)
    p.add_argument("dir", metavar="DIR", help="where to write the example export")
    p.add_argument("--touch-in-mat", action="store_true",
                   help="the touch events as the matrix log.touch in each run's .mat instead "
                        "of a CSV file of their own")
    p.add_argument("--mat-version", choices=("5", "7.3"), default="5",
                   help="MATLAB file version (7.3: HDF5, written with h5py)")
    p.add_argument("--seed", type=int, default=22, help="random seed of the simulated cohort")
    p.add_argument("--n-participants", type=int, default=2, metavar="N",
                   help="participants sub-01 .. sub-N")
    p.add_argument("--force", action="store_true", help="write into a non-empty DIR")
    _finish(p, cmd_example_import, "workflow config whose signals, conditions, sessions and "
                                   "step settings the simulated cohort follows (default: the "
                                   "thesis' settings)")


# --------------------------------------------------------------------------------------------
# the parser


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults shown after each option's help, except where there is none to show (options
    whose help already says what the default is, and flags)."""

    def _get_help_string(self, action):
        if action.default in (None, False, argparse.SUPPRESS) or "default:" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr (exit status 2)."""

    def error(self, message):
        self.exit(EXIT_USER_ERROR, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


COHORT_DIR_HELP = "cohort directory in the raw-data layout (docs/spec.md section 2)"


def _subcommand(subparsers, name: str, summary: str, description: str, raw_dir: str | None = None,
                participant: bool = False) -> argparse.ArgumentParser:
    """A subcommand's parser, with the positional RAW_DIR (help ``raw_dir``) and PARTICIPANT
    where given; :func:`_finish` adds the options every subcommand has."""
    p = subparsers.add_parser(name, help=summary, description=description,
                              formatter_class=HelpFormatter)
    if raw_dir is not None:
        p.add_argument("raw_dir", metavar="RAW_DIR", help=raw_dir)
    if participant:
        p.add_argument("participant", metavar="PARTICIPANT",
                       help="participant id, e.g. sub-07 (or 7)")
    return p


def _finish(p: argparse.ArgumentParser, func,
            config_help: str = "workflow config (default: the thesis' settings)") -> None:
    """--config YAML and --debug, and the function the subcommand runs."""
    p.add_argument("--config", metavar="YAML", help=config_help)
    _add_debug(p)
    p.set_defaults(func=func)


def _add_debug(parser) -> None:
    parser.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="show the full traceback of an error")


def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("bdft-repro")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="bdft", formatter_class=HelpFormatter,
        description="Biodynamic feedthrough (BDFT) tools of bdft-repro, a reproduction of\n"
                    "Khoshnewiszadeh (2020): identify a participant's models, simulate a cohort,\n"
                    "draw one run. The whole analysis is the Snakemake workflow (README.md).",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    parser.add_argument("--debug", action="store_true",
                        help="show the full traceback of an error")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                       parser_class=Parser)
    _add_identify(subparsers)
    _add_simulate(subparsers)
    _add_plot_run(subparsers)
    _add_import(subparsers)
    _add_validate(subparsers)
    _add_propose_forcing(subparsers)
    _add_example_import(subparsers)
    _add_bundle(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    # short ids (7 -> sub-07, 1 -> ses-1) are read the same way by every command
    if getattr(args, "participant", None) is not None:
        args.participant = participant_label(args.participant, getattr(args, "raw_dir", None))
    if getattr(args, "session", None) is not None:
        args.session = session_label(args.session)
    try:
        return args.func(args)
    except _user_errors() as exc:
        if args.debug:
            raise
        print(f"bdft {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USER_ERROR


if __name__ == "__main__":
    sys.exit(main())
