"""The ``bdft`` console command.

    bdft identify RAW_DIR sub-01 [--config config.yaml] [--out DIR]

identifies one participant's subject-average (SA) models from their identification-session
logs alone, between the two sessions of an experiment (the thesis needed a 30-minute break for
this): every non-training pursuit run of the identification session whose motion axis is that
of a configured condition is read, its FRF (Eq. 3) fitted with the cost of Eq. 5, and the SA
model (mean of the run parameters per condition) written as the JSON document a real-time
canceller loads (``SA_<participant>_<condition>.json``), together with ``runs.tsv`` (the run
fits) and ``models.tsv`` (the SA models). The settings are those of the workflow's config
(``--config``; default: the schema defaults, i.e. the thesis' values). Further subcommands
(``bdft simulate RAW_DIR TRUTH_DIR [--seed N] [--n-participants N] ...`` writes a simulated
cohort for planning) are added as functions ``_add_<name>(subparsers)``.
"""

from __future__ import annotations

import argparse
import copy
import sys
import time
from pathlib import Path

SCHEMA = Path(__file__).resolve().parent.parent / "schemas" / "config.schema.yaml"


def load_config(path: str | None) -> dict:
    """The workflow config from ``path`` (or empty), validated with the schema's defaults filled."""
    import jsonschema
    import yaml

    config = {}
    if path is not None:
        with open(path) as fh:
            config = yaml.safe_load(fh) or {}
    config = copy.deepcopy(config)
    config.setdefault("cohorts", {"cli": {"raw_dir": "."}})
    with open(SCHEMA) as fh:
        schema = yaml.safe_load(fh)
    base = jsonschema.Draft202012Validator
    set_defaults = _default_filling(base)
    set_defaults(schema).validate(config)
    return config


def _default_filling(validator_class):
    """A validator class that fills in ``default`` values of object properties (jsonschema FAQ)."""
    import jsonschema

    validate_properties = validator_class.VALIDATORS["properties"]

    def set_defaults(validator, properties, instance, schema):
        if isinstance(instance, dict):
            for name, sub in properties.items():
                if "default" in sub:
                    instance.setdefault(name, copy.deepcopy(sub["default"]))
        yield from validate_properties(validator, properties, instance, schema)

    return jsonschema.validators.extend(validator_class, {"properties": set_defaults})


def participant_run_index(raw_dir: str, participant: str, session: str):
    """A run index (the columns identification needs) of one participant's ``session``,
    from the file names and sidecars alone (no full validation of the logs)."""
    import pandas as pd

    from bdft import io

    runs = io.list_participant_runs(Path(raw_dir) / participant, participant)
    runs = runs[runs["session"] == session]
    rows = []
    for run in runs.to_dict("records"):
        if run["log_path"] is None or run["sidecar_path"] is None:
            raise io.RawDataError(run["log_path"] or run["sidecar_path"], "log or sidecar missing")
        sidecar = io.read_sidecar(run["sidecar_path"])
        window = sidecar["MeasurementWindow"]
        rows.append({**run, "training": bool(sidecar.get("Training", False)),
                     "sampling_frequency": float(sidecar["SamplingFrequency"]),
                     "window_start": float(window[0]), "window_end": float(window[1]),
                     "status": "ok", "reason": ""})
    return pd.DataFrame(rows, columns=[*runs.columns, "training", "sampling_frequency",
                                       "window_start", "window_end", "status", "reason"])


def cmd_identify(args) -> int:
    started = time.perf_counter()
    from bdft import fit, io, models

    config = load_config(args.config)
    settings = fit.IdentificationSettings.from_config(config)
    structure = settings.fit.structure
    index = participant_run_index(args.raw_dir, args.participant, settings.session)
    runs = fit.identification_runs(index, settings.session, settings.conditions)
    if runs.empty:
        print(f"{args.participant}: no identification runs in {settings.session} of "
              f"{args.raw_dir}", file=sys.stderr)
        return 1
    t_fit = time.perf_counter()
    _, fits = fit.identify_participant(runs, settings)
    sa = models.subject_average(fits, models.STRUCTURES[structure])
    out = Path(args.out or f"bdft-identify-{args.participant}")
    out.mkdir(parents=True, exist_ok=True)
    io.write_tsv(models.with_spec_parameters(fits, structure), out / "runs.tsv")
    io.write_tsv(models.with_spec_parameters(sa, structure), out / "models.tsv")
    for row in sa.to_dict("records"):
        cond = row["condition"]
        fs = sorted(set(fits.loc[fits["condition"] == cond, "sampling_frequency"]))
        if len(fs) != 1:
            raise ValueError(f"{cond}: runs logged at different rates {fs}")
        spec = settings.conditions[cond]
        doc = models.model_document("SA", args.participant, cond, structure, row, fs[0],
                                    spec["acceleration"], spec["input"])
        doc["n_runs"] = int(row["n_runs"])
        models.write_model_document(doc, str(out / f"SA_{args.participant}_{cond}.json"))
    done = time.perf_counter()
    for row in models.with_spec_parameters(sa, structure).to_dict("records"):
        vaf = fits.loc[fits["condition"] == row["condition"], "vaf"].median()
        print(f"{args.participant} {row['condition']}: SA of {row['n_runs']} runs: "
              f"G = {row['G']:.2f} mm/(m/s^2), omega = {row['omega']:.2f} rad/s, "
              f"zeta = {row['zeta']:.3f}, tau = {1000 * row['tau']:.1f} ms "
              f"(median run VAF {vaf:.1f} %)")
    print(f"wrote {out}/ ({len(sa)} SA models); {len(runs)} runs identified in "
          f"{done - t_fit:.2f} s, {done - started:.2f} s in all")
    return 0


def _add_identify(subparsers) -> None:
    p = subparsers.add_parser(
        "identify", help="identify one participant's SA models from their session-1 logs",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("raw_dir", help="cohort directory in the layout of spec section 2")
    p.add_argument("participant", help="participant id, e.g. sub-01")
    p.add_argument("--config", help="workflow config YAML (default: the thesis' settings)")
    p.add_argument("--out", help="output directory (default: bdft-identify-<participant>)")
    p.set_defaults(func=cmd_identify)


def cmd_simulate(args) -> int:
    """Write a simulated cohort (spec section 2) and its truth, e.g. to plan an experiment."""
    from bdft import simulate

    config = load_config(args.config)
    sim = {"design": args.design, "seed": args.seed, "n_participants": args.n_participants,
           "evaluation_session": not args.no_evaluation_session}
    if args.runs_per_condition is not None:
        sim["runs_per_condition"] = args.runs_per_condition
    analysis = {k: config[k] for k in ("signals", "conditions", "sessions", "step")}
    start = time.perf_counter()
    simulate.simulate_cohort(sim, args.raw_dir, args.truth_dir, analysis)
    print(f"wrote {args.n_participants} participants to {args.raw_dir} "
          f"(truth: {args.truth_dir}) in {time.perf_counter() - start:.1f} s")
    return 0


def _add_simulate(subparsers) -> None:
    p = subparsers.add_parser(
        "simulate", help="simulate a cohort of the thesis' experiment (raw logs + truth)",
        description=cmd_simulate.__doc__,
    )
    p.add_argument("raw_dir", help="where to write the raw logs (spec section 2)")
    p.add_argument("truth_dir", help="where to write the simulator's truth (not inside raw_dir)")
    p.add_argument("--design", default="khoshnewiszadeh2020",
                   choices=["khoshnewiszadeh2020", "mobertz2017"])
    p.add_argument("--seed", type=int, default=2020)
    p.add_argument("--n-participants", type=int, default=18)
    p.add_argument("--runs-per-condition", type=int, default=None)
    p.add_argument("--no-evaluation-session", action="store_true")
    p.add_argument("--config", help="workflow config YAML for signals/conditions/sessions/step")
    p.set_defaults(func=cmd_simulate)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bdft", description="biodynamic feedthrough tools")
    subparsers = parser.add_subparsers(dest="command", required=True)
    _add_identify(subparsers)
    _add_simulate(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
