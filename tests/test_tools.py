"""The programs of tools/ that no rule runs: each one's --help, and a run on a tiny input where
that is cheap (tools/bench.py is never run for real here)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

REPO = Path(__file__).resolve().parents[1]
TOOLS = REPO / "tools"
NAMES = ("bench", "calibrate_simulator", "coverage_over_seeds", "noise_free_vaf", "pin_conda_env")


def load(name: str):
    """tools/<name>.py as a module (tools/ is no package)."""
    spec = importlib.util.spec_from_file_location(f"tools_{name}", TOOLS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run_tool(name: str, *args: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(TOOLS / f"{name}.py"), *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_the_tools_are_these():
    assert sorted(p.stem for p in TOOLS.glob("*.py")) == sorted(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_help_works(name):
    result = run_tool(name, "--help")
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage: ")
    # the description: the module docstring's first line
    first_words = " ".join(load(name).__doc__.splitlines()[0].split()[:3])
    assert first_words in " ".join(result.stdout.split())


def test_pin_conda_env_pins_the_runtime_dependencies(tmp_path):
    pin = load("pin_conda_env")
    deps = pin.runtime_dependencies(REPO / "pyproject.toml")
    lock = tmp_path / "requirements.lock"
    lock.write_text("".join(f"{name.replace('-', '_').upper()}==1.{i}.0 \\\n"
                            f"    --hash=sha256:{'0' * 64}\n"
                            for i, name in enumerate(deps)) + "unrelated==9.9\n")
    env = tmp_path / "bdft.yaml"
    result = run_tool("pin_conda_env", str(lock), str(env))
    assert result.returncode == 0, result.stderr
    text = env.read_text()
    assert text.startswith(pin.HEADER)
    for i, name in enumerate(deps):
        line = f"      - snakemake==1.{i}.0" if name == "snakemake" else f"  - {name}==1.{i}.0"
        assert line in text.splitlines()
    assert "unrelated" not in text and "      - -e ../.." in text


def test_pin_conda_env_refuses_a_lock_without_a_pin(tmp_path):
    lock = tmp_path / "requirements.lock"
    lock.write_text("numpy==2.0.0\n")
    result = run_tool("pin_conda_env", str(lock), str(tmp_path / "env.yaml"))
    assert result.returncode != 0 and "no pin for" in result.stderr
    assert not (tmp_path / "env.yaml").exists()


def test_noise_free_vaf_of_appendix_b():
    result = run_tool("noise_free_vaf")
    assert result.returncode == 0, result.stderr
    rows = [line.split() for line in result.stdout.splitlines()[1:]]
    # one row per condition and model, 72 session-1 runs each; the SA model of a participant
    # explains its own noise-free runs better than the one-size-fits-all model
    assert sorted((r[2], r[3]) for r in rows) == [("HOR", "OSFA"), ("HOR", "SA"),
                                                   ("VER", "OSFA"), ("VER", "SA")]
    median = {(r[2], r[3]): float(r[5]) for r in rows}
    assert all(r[0] == "appendix_b" and r[4] == "72" for r in rows)
    for condition in ("HOR", "VER"):
        assert 90 < median[(condition, "OSFA")] < median[(condition, "SA")] <= 100


def test_coverage_over_seeds_pools_a_recovery_table():
    tool = load("coverage_over_seeds")
    params = ("G", "omega", "zeta", "tau")
    n = 4
    recovery = pd.DataFrame({"in_average": [True] * n, "gross_failure": [""] * n,
                             "failed": [False] * n, "degenerate": [False] * n})
    for p in params:
        recovery[f"se_{p}"] = 0.1
        recovery[f"{p}_covered"] = [True, True, True, p != "G"]
        recovery[f"{p}_z"] = [0.5, -0.5, 1.0, -1.0]
        recovery[f"{p}_relative_error_pct"] = 1.0
    recovery["tau_error"] = 0.001
    rows = tool.coverage_rows("2020", recovery, tool.validation_settings())
    table = pd.DataFrame(rows).set_index("parameter")
    assert list(table.columns) == ["cohort", *tool.COLUMNS[1:]]
    assert set(table["cohort"]) == {"2020"} and sorted(table.index) == sorted(params)
    assert table.loc["G", "coverage"] == 0.75 and table.loc["tau", "coverage"] == 1.0
    assert (table["n_with_se"] == n).all() and (table["mean_z"] == 0).all()


def test_calibrate_simulator_recovers_noise_free_runs():
    tool = load("calibrate_simulator")
    from bdft import models, signals

    w = signals.disturbance_table()["omega"].to_numpy()
    A = np.exp(1j * np.linspace(0, 3, w.size))
    truth = {("sub-01", "HOR"): (12, 6, 0.5, 0.12), ("sub-01", "VER"): (8, 7, 0.4, 0.1),
             ("sub-02", "HOR"): (16, 5, 0.6, 0.15), ("sub-02", "VER"): (10, 6, 0.5, 0.11),
             ("sub-03", "HOR"): (14, 6.5, 0.55, 0.13), ("sub-03", "VER"): (9, 5.5, 0.45, 0.09)}
    rows = []
    for (pid, cond), params in truth.items():
        U = models.gain_msd_delay_response(w, *params) * A
        for ses, run in (("ses-1", 1), ("ses-1", 2), ("ses-2", 1)):
            rows.append({"participant_id": pid, "session": ses, "run": run, "condition": cond,
                         "U": U, "A": A, "bdft_ratio_pct": 50.0 + params[0]})
    tables = tool.analyse(pd.DataFrame(rows))
    fitted = tables["run_parameters"].set_index(["participant_id", "condition"])
    for key, params in truth.items():
        assert np.allclose(fitted.loc[[key], ["G", "omega", "zeta", "tau"]], params, rtol=1e-4)
    assert (tables["model_vaf"].query("model == 'SA'")["vaf"] > 99.99).all()
    assert len(tables["pursuit"]) == 2 * len(truth)
    assert set(tables["correlations"]["condition"]) == {"HOR", "VER"}
