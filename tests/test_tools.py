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
NAMES = ("bench", "calibrate_simulator", "coverage_over_seeds", "noise_free_vaf", "pin_conda_env",
         "pp_next_session")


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


BENCHMARK_HEADER = "s\th:m:s\tmax_rss\tmax_vms\tmax_uss\tmax_pss\tio_in\tio_out\tmean_load\tcpu_time\n"


def write_benchmark(path: Path, *rows: tuple[float, float, float]) -> None:
    """A Snakemake benchmark file with rows of (wall s, max_rss MB, cpu_time s)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(BENCHMARK_HEADER + "".join(
        f"{s}\t0:00:0{int(s)}\t{rss}\t900.0\t100.0\t110.0\t0.00\t0.10\t50.0\t{cpu}\n"
        for s, rss, cpu in rows))


@pytest.fixture()
def results(tmp_path):
    """A hand-made results directory: two cohorts' benchmark files."""
    root = tmp_path / "results"
    bench = root / "study" / "benchmarks"
    write_benchmark(bench / "simulate_cohort.tsv", (9.5, 250.0, 12.25))
    for i, cpu in enumerate((2.0, 3.0, 7.5), start=1):
        write_benchmark(bench / "analyse_participant" / f"sub-0{i}.tsv", (cpu + 1, 200.0, cpu))
    write_benchmark(bench / "plot_stats" / "HOR.tsv", (2.0, 300.0, 1.5), (2.5, 310.0, 1.75))
    write_benchmark(root / "other" / "benchmarks" / "simulate_cohort.tsv", (1.0, 100.0, 99.0))
    (root / "study" / "qc").mkdir()
    (root / "study" / "qc" / "run_index.tsv").write_text("not\ta benchmark\n")
    return root


def test_bench_reads_the_benchmark_files_of_a_results_dir(results):
    bench = load("bench")
    table = bench.benchmark_table(results)
    assert len(table) == 6
    study = table[table["cohort"] == "study"].set_index("job")
    assert sorted(study["rule"]) == ["analyse_participant"] * 3 + ["plot_stats", "simulate_cohort"]
    assert study.loc["analyse_participant/sub-03", "cpu_s"] == 7.5
    # a repeated benchmark: its rows summed (CPU and wall), the largest memory
    assert study.loc["plot_stats/HOR", ["cpu_s", "wall_s", "max_rss_mb"]].tolist() == [
        3.25, 4.5, 310.0]
    summary = bench.speed_summary(results, "study")
    assert summary == {"jobs": 5, "cpu_s": 12.25 + 2.0 + 3.0 + 7.5 + 3.25,
                       "simulate_cohort_cpu_s": 12.25, "analyse_participant_jobs": 3,
                       "analyse_participant_median_cpu_s": 3.0}
    with pytest.raises(ValueError, match="no benchmark files"):
        bench.speed_summary(results, "nobody")


def test_bench_writes_one_table_into_the_readme(results, tmp_path):
    bench = load("bench")
    host = {"cores": 2, "cpu": "Some CPU @ 2.0GHz", "python": "3.11.7"}
    table = bench.speed_table(bench.speed_summary(results, "study"), 61.23, "study", 3,
                              "abc1234", host, cores=2, date="2026-12-19")
    assert table.startswith(bench.BENCH_START + "\n") and table.endswith(bench.BENCH_END + "\n")
    assert "2026-12-19 at commit abc1234" in table and "2 cores (Some CPU @ 2.0GHz)" in table
    assert "Python 3.11.7" in table
    for cell in ("| 61.2 s |", "| 28.0 CPU-s |", "| 12.2 CPU-s |", "| 3.00 CPU-s |",
                 "median of 3 jobs", "| not measured |", "of its 5 jobs"):
        assert cell in table, cell
    timed = bench.speed_table(bench.speed_summary(results, "study"), 61.23, "study", 3,
                              "abc1234", host, cores=2, make_test_s=287.4)
    assert "| `make test`, wall time | 287 s |" in timed

    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n\n## Speed\n\nTwo sentences.\n\n{bench.BENCH_START}\nold table\n"
                      f"{bench.BENCH_END}\n\n## Next\n")
    bench.write_readme_table(readme, table)
    bench.write_readme_table(readme, timed)  # again: one table, the newest
    text = readme.read_text()
    assert text.count(bench.BENCH_START) == 1 and "old table" not in text
    assert "287 s" in text and text.endswith(f"{bench.BENCH_END}\n\n## Next\n")
    assert text.startswith("# x\n\n## Speed\n\nTwo sentences.\n\n")
    readme.write_text("# no markers\n")
    with pytest.raises(SystemExit, match="bench:start"):
        bench.write_readme_table(readme, table)


def test_the_readme_has_the_bench_markers_once():
    bench = load("bench")
    text = (REPO / "README.md").read_text()
    speed = text[text.index("## Speed\n"):]
    speed = speed[:speed.index("\n## ", 1)]
    assert speed.count(bench.BENCH_START) == 1 and speed.count(bench.BENCH_END) == 1


def test_bench_draws_the_scaling_figure_with_the_current_rules(tmp_path):
    bench = load("bench")
    timed = {n: (bench.Timed(1.5 * n, 300.0, ""), None) for n in (18, 36)}
    rules = pd.DataFrame({"participants": [18, 18, 36, 36],
                          "rule": ["identify_batch", "build_models"] * 2,
                          "max_rss_mb": [200.0, 250.0, 210.0, 260.0]})
    path = tmp_path / "docs" / "bench_scaling.png"
    bench.plot_scaling(timed, rules, path, cores=2)
    assert path.read_bytes().startswith(b"\x89PNG")


def _day2_cohort(day2_at_centre: bool):
    """6 participants, 4 runs each, exact FRF lines on day 2: at the participant's own SA, or
    (``day2_at_centre``) at the mean of the others' SA (a full regression to the mean)."""
    from bdft import models

    omega = np.linspace(2.0, 20.0, 10)
    centre = np.array([20.0, 6.0, 0.6, 0.1])
    sa = np.stack([centre * np.array([1 + 0.15 * (i - 2.5), 1 + 0.05 * (i - 2.5), 1.0, 1.0])
                   for i in range(6)])
    truth = models.leave_one_out_mean(sa) if day2_at_centre else sa
    A = np.exp(1j * np.linspace(0, 2, omega.size))[None, None, :] * np.ones((6, 2, 1))
    U = models.batch_response("gain_msd_delay", truth, omega, jac=False)[0][:, None, :] * A
    return {"ids": [f"sub-{i}" for i in range(6)], "sa": sa, "counts": np.full(6, 4.0),
            "between": np.array([0.02, 0.002, 0.001, 0.001]), "within": np.full(4, 0.001),
            "change": np.zeros(4), "U": U, "A": A, "omega": omega,
            "structure": "gain_msd_delay"}


def test_pp_next_session_chooses_from_the_other_participants_day_2():
    """Day 2 at the own SA: SA reduces everything (100 %) and every shrinkage loses, so the
    choice over the other participants' day 2 is the least shrinkage (f = 0, lambda = 1).
    Day 2 at the others' centre: the most shrinkage wins (f = 3, lambda = the grid's least)."""
    tool = load("pp_next_session")
    own = tool.variants(_day2_cohort(False))
    assert own["SA_rebuilt"][0] == pytest.approx(np.full(6, 100.0))
    assert own["pp_f_other_sessions"][2] == "f 0-0"
    assert own["common_lambda_log"][2] == "lambda 1-1"
    assert (own["PP_rebuilt"][0] < 100.0).all()  # PP at f = 0 still shrinks a little
    centre = tool.variants(_day2_cohort(True))
    assert centre["pp_f_other_sessions"][2] == "f 3-3"
    assert centre["common_lambda_log"][2] == f"lambda {tool.LAMBDAS[0]:g}-{tool.LAMBDAS[0]:g}"
    assert centre["pp_f_other_sessions"][0].mean() > centre["SA_rebuilt"][0].mean()
    # the choice for participant i ignores i's own score
    scores = np.array([[10.0, 0.0, 0.0], [0.0, 5.0, 5.0]])
    assert list(tool.others_choice(scores)) == [1, 0, 0]
