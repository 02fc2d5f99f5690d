"""The `bdft identify` between-sessions command on a simulated participant."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml
from bdft import cli, simulate

REPO = Path(__file__).resolve().parents[1]
BDFT = str(Path(sys.executable).with_name("bdft"))


@pytest.fixture(scope="module")
def cohort(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli")
    config = yaml.safe_load((REPO / "config.yaml").read_text())
    simulate.simulate_cohort({"seed": 3, "n_participants": 1, "evaluation_session": False},
                             root / "raw", root / "truth", config)
    return root


def test_identify_writes_sa_models(cohort, tmp_path):
    out = tmp_path / "out"
    proc = subprocess.run([BDFT, "identify", str(cohort / "raw"), "sub-01", "--out", str(out),
                           "--config", str(REPO / "config.yaml")],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    models = pd.read_csv(out / "models.tsv", sep="\t")
    assert sorted(models["condition"]) == ["HOR", "VER"]
    runs = pd.read_csv(out / "runs.tsv", sep="\t")
    truth = pd.read_csv(cohort / "truth" / "run_parameters.tsv", sep="\t")
    ident = truth[(truth["session"] == "ses-1") & ~truth["training"].astype(bool)
                  & truth["condition"].isin(["HOR", "VER"])]
    assert sorted(zip(runs["run"], runs["condition"], strict=True)) == sorted(
        zip(ident["run"], ident["condition"], strict=True))
    for cond in ("HOR", "VER"):
        doc = json.loads((out / f"SA_sub-01_{cond}.json").read_text())
        assert doc["level"] == "SA" and doc["condition"] == cond
        assert doc["discrete"]["sampling_frequency_hz"] == 100.0
        sa = models[models["condition"] == cond].iloc[0]
        assert doc["parameters"]["G"] == pytest.approx(sa["G"])
        # the SA model is the mean of the run fits
        assert sa["G"] == pytest.approx(runs[runs["condition"] == cond]["G"].mean())
    assert "runs identified" in proc.stdout


def test_config_defaults_are_the_thesis_values():
    config = cli.load_config(None)
    assert config["model"]["structures"]["gain_msd_delay"]["upper"] == [35.0, 15.0, 2.0, 2.0]
    assert config["frf"]["remnant_bins_each_side"] == 3
    assert list(config["conditions"]) == ["HOR", "VER"]


def test_parser_has_subcommands():
    parser = cli.build_parser()
    args = parser.parse_args(["identify", "raw", "sub-01"])
    assert args.func is cli.cmd_identify and args.out is None
    with pytest.raises(SystemExit):
        parser.parse_args([])


def test_unknown_participant_is_one_line_and_exit_2(cohort, tmp_path):
    proc = subprocess.run([BDFT, "identify", str(cohort / "raw"), "sub-99", "--out",
                           str(tmp_path / "x")], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith("bdft identify: error: participant sub-99 is not in ")
    assert "(participants there: sub-01)" in proc.stderr
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("argv, message", [
    (["identify", "{tmp}/nowhere", "sub-01"], "raw data directory {tmp}/nowhere does not exist"),
    (["plot-run", "{tmp}/nowhere", "sub-01", "ses-1", "7"],
     "raw data directory {tmp}/nowhere does not exist"),
    (["identify", "{raw}", "sub-01", "--config", "{tmp}/none.yaml"],
     "config file {tmp}/none.yaml does not exist"),
    (["plot-run", "{raw}", "sub-01", "ses-3", "7"], "sub-01 has no session ses-3 (sessions: ses-1)"),
    (["plot-run", "{raw}", "sub-01", "1", "99"], "sub-01 ses-1 has no run 99 (runs 1-16)"),
    (["simulate", "{raw}", "{raw}/truth"], "must not be inside RAW_DIR"),
])
def test_user_errors_are_one_line_and_exit_2(cohort, tmp_path, capsys, argv, message):
    fill = {"tmp": str(tmp_path), "raw": str(cohort / "raw")}
    assert cli.main([a.format(**fill) for a in argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message.format(**fill) in err, err


def test_invalid_config_names_the_key(cohort, tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("frf: {remnant_bins_each_side: many}\n")
    assert cli.main(["identify", str(cohort / "raw"), "sub-01", "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    # the key, what is wrong and allowed, the file, in one line
    assert err.startswith("bdft identify: error: invalid config: frf.remnant_bins_each_side: "
                          "'many' is not of type 'integer'")
    assert f"set in {bad}" in err and err.count("\n") == 1


def test_bad_arguments_are_one_line_and_exit_2(capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main(["plot-run", "raw", "sub-01", "ses-1", "seven"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err == ("bdft plot-run: error: argument RUN: 'seven' is not a run number such as 7 "
                   "(see bdft plot-run --help)\n")
    with pytest.raises(SystemExit) as exit_:
        cli.main([])
    assert exit_.value.code == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_debug_keeps_the_traceback(tmp_path):
    with pytest.raises(cli.UserError, match="does not exist"):
        cli.main(["--debug", "identify", str(tmp_path / "nowhere"), "sub-01"])
    with pytest.raises(cli.UserError, match="does not exist"):
        cli.main(["identify", str(tmp_path / "nowhere"), "sub-01", "--debug"])


def test_a_bug_keeps_its_traceback(monkeypatch, tmp_path):
    """Only user mistakes become one line: an unexpected exception propagates."""
    def broken(args):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(cli, "cmd_identify", broken)
    with pytest.raises(ZeroDivisionError):
        cli.main(["identify", str(tmp_path), "sub-01"])


def test_version_is_the_installed_one():
    from importlib import metadata

    proc = subprocess.run([BDFT, "--version"], capture_output=True, text=True)
    assert proc.returncode == 0
    assert proc.stdout == f"bdft {metadata.version('bdft-repro')}\n"
    pyproject = (REPO / "pyproject.toml").read_text()
    assert f'version = "{metadata.version("bdft-repro")}"' in pyproject


def _subparser(name):
    parser = cli.build_parser()
    return parser._subparsers._group_actions[0].choices[name]


@pytest.mark.parametrize("command", ["identify", "simulate", "plot-run"])
def test_help_is_for_users_and_shows_defaults(command):
    sub = _subparser(command)
    text = " ".join(sub.format_help().split())  # without the line wrapping
    # no developer notes (function names, private helpers) in what a user reads
    assert "_add_" not in text and "subparsers" not in text and "cmd_" not in text
    for action in sub._actions:
        assert action.help, f"{command}: {action.option_strings or action.dest} has no help"
        if action.option_strings and action.default not in (None, False, "==SUPPRESS=="):
            assert f"(default: {action.default})" in text, action.dest
    if command == "simulate":
        assert "(default: khoshnewiszadeh2020)" in text and "--force" in text


def test_simulate_command_writes_a_cohort_that_identify_reads(tmp_path):
    """`bdft simulate` then `bdft identify`: a planner's cohort is analysable as is."""
    from bdft import cli

    raw, truth = tmp_path / "raw", tmp_path / "truth"
    assert cli.main(["simulate", str(raw), str(truth), "--n-participants", "1", "--seed", "5",
                     "--no-evaluation-session"]) == 0
    logs = sorted(raw.glob("sub-01/ses-*/beh/*_beh.tsv.gz"))
    # Session 1 of Section III.E: 8 training + 4 sway + 4 heave pursuit runs, no session 2.
    assert len(logs) == 16 and not list(raw.glob("sub-01/ses-2"))
    assert (truth / "run_parameters.tsv").exists()
    assert cli.main(["identify", str(raw), "sub-01", "--out", str(tmp_path / "m")]) == 0
    assert sorted(p.name for p in (tmp_path / "m").glob("SA_*.json")) == [
        "SA_sub-01_HOR.json", "SA_sub-01_VER.json"]


def test_simulate_refuses_a_non_empty_directory_without_force(tmp_path, capsys):
    raw, truth = tmp_path / "raw", tmp_path / "truth"
    raw.mkdir()
    (raw / "notes.txt").write_text("mine\n")
    args = ["simulate", str(raw), str(truth), "--n-participants", "2", "--seed", "5",
            "--no-evaluation-session"]
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    assert err == (f"bdft simulate: error: {raw} is not empty; give --force to replace the "
                   "simulated cohort there\n")
    assert sorted(p.name for p in raw.iterdir()) == ["notes.txt"] and not truth.exists()
    assert cli.main([*args, "--force"]) == 0
    assert sorted(p.name for p in raw.glob("sub-*")) == ["sub-01", "sub-02"]
    # --force replaces the earlier simulation (no sub-02 left from it), nothing else
    assert cli.main([*args[:3], "--n-participants", "1", "--seed", "5",
                     "--no-evaluation-session", "--force"]) == 0
    assert sorted(p.name for p in raw.glob("sub-*")) == ["sub-01"]
    assert (raw / "notes.txt").read_text() == "mine\n"
    participants = pd.read_csv(raw / "participants.tsv", sep="\t")
    assert participants["participant_id"].tolist() == ["sub-01"]
    truth_runs = pd.read_csv(truth / "run_parameters.tsv", sep="\t")
    assert set(truth_runs["participant_id"]) == {"sub-01"}


def test_simulate_mobertz_design_is_that_of_its_config(tmp_path):
    """`--design mobertz2017` writes the design of config/mobertz2017.yaml: one session, surge,
    sway and heave, 8 runs per condition, population parameters."""
    sim, analysis = cli.design_defaults("mobertz2017")
    config = yaml.safe_load((REPO / "config" / "mobertz2017.yaml").read_text())
    assert sim == config["cohorts"]["mobertz2017"]["simulate"]
    assert set(analysis["conditions"]) == {"HOR", "VER", "SURGE_VER", "SURGE_HOR"}
    raw, truth = tmp_path / "raw", tmp_path / "truth"
    assert cli.main(["simulate", str(raw), str(truth), "--design", "mobertz2017",
                     "--n-participants", "1"]) == 0
    assert not list(raw.glob("sub-01/ses-2"))
    logs = sorted(raw.glob("sub-01/ses-1/beh/*_beh.tsv.gz"))
    axes = pd.Series([p.name.split("_acq-")[1].split("_")[0] for p in logs]).value_counts()
    assert axes.to_dict() == {"x": 8, "y": 8, "z": 8, "none": 2}
    doc = json.loads((truth / "simulation.json").read_text())
    assert doc["seed"] == 2017 and doc["runs_per_condition"] == 8
    assert doc["evaluation_session"] is False
    assert doc["options"]["parameter_source"] == "population"


def test_simulate_default_design_is_the_default_cohort():
    sim, _ = cli.design_defaults("khoshnewiszadeh2020")
    config = yaml.safe_load((REPO / "config.yaml").read_text())
    assert sim == config["cohorts"]["khoshnewiszadeh2020"]["simulate"]
    assert sim["seed"] == 2020 and sim["n_participants"] == 18


def test_plot_run_writes_the_figure(cohort, tmp_path, capsys):
    out = tmp_path / "fig" / "run.png"
    truth = pd.read_csv(cohort / "truth" / "run_parameters.tsv", sep="\t")
    run = truth[(truth["session"] == "ses-1") & ~truth["training"].astype(bool)
                & (truth["condition"] == "HOR")]["run"].iloc[0]
    assert cli.main(["plot-run", str(cohort / "raw"), "sub-01", "1", str(run),
                     "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    said = capsys.readouterr().out
    assert said.startswith(f"wrote {out}; VAF ") and "Eq. 6 reduction" in said


def test_plot_run_refuses_a_model_of_another_condition(cohort, tmp_path, capsys):
    models_dir = tmp_path / "m"
    assert cli.main(["identify", str(cohort / "raw"), "sub-01", "--out", str(models_dir)]) == 0
    truth = pd.read_csv(cohort / "truth" / "run_parameters.tsv", sep="\t")
    run = truth[(truth["session"] == "ses-1") & (truth["condition"] == "VER")]["run"].iloc[-1]
    capsys.readouterr()
    assert cli.main(["plot-run", str(cohort / "raw"), "sub-01", "ses-1", str(run), "--model",
                     str(models_dir / "SA_sub-01_HOR.json"), "--out",
                     str(tmp_path / "x.png")]) == 2
    assert "is for HOR, the run is shown as VER" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()
