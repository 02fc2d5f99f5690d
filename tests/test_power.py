"""bdft.power: the H2 power analysis on constructed pools with a known answer, and its rules."""

from __future__ import annotations

import tarfile

import numpy as np
import pandas as pd
import pytest
from bdft import cancel, models, power, signals, stats
from conftest import snakemake
from test_incremental import parse_dry_run

STRUCTURE = "gain_msd_delay"
OMEGA = 2 * np.pi * signals.disturbance_bins() / signals.MEASUREMENT_TIME_S


def constructed_pool(n: int, n_runs: int = 3, spread: float = 0.4, noise: float = 0.0,
                     sa_error: float = 0.0, seed: int = 0) -> power.Pool:
    """A pool whose runs are exactly H(theta_i) A (+ remnant-like noise of relative size
    ``noise``) and whose SA parameters are theta_i (times 1 + ``sa_error`` noise)."""
    rng = np.random.default_rng(seed)
    base = np.array([20.0, 8.0, 0.5, 0.09])
    theta = base * np.exp(spread * rng.standard_normal((n, 4)) * [1.0, 0.5, 0.5, 0.3])
    A = rng.standard_normal((n, n_runs, OMEGA.size)) + 1j * rng.standard_normal((n, n_runs, OMEGA.size))
    H = power.responses(STRUCTURE, theta[:, None, :], OMEGA)
    U = H * A
    U = U + noise * np.abs(U) * (rng.standard_normal(U.shape) + 1j * rng.standard_normal(U.shape))
    sa = theta * (1 + sa_error * rng.standard_normal(theta.shape))
    return power.Pool([f"sub-{i:03d}" for i in range(n)], sa, U, A, OMEGA, STRUCTURE)


# ------------------------------------------------------------------ pieces against the package


def test_responses_and_reduction_match_models_and_cancel():
    rng = np.random.default_rng(1)
    theta = np.array([[18.0, 7.0, 0.4, 0.1], [25.0, 9.0, 0.7, 0.07]])
    H = power.responses(STRUCTURE, theta, OMEGA)
    for i in range(2):
        np.testing.assert_allclose(H[i], models.frequency_response(STRUCTURE, theta[i], OMEGA))
    U = rng.standard_normal((2, 10)) + 1j * rng.standard_normal((2, 10))
    A = rng.standard_normal((2, 10)) + 1j * rng.standard_normal((2, 10))
    red = power.reduction_pct(U, A, H)
    for i in range(2):
        expected = cancel.feedthrough_variance_reduction(U[i], cancel.cancelled_spectrum(U[i], A[i], H[i]))
        assert red[i] == pytest.approx(expected, rel=1e-12)


def test_osfa_reduction_is_the_cohorts_own_osfa():
    pool = constructed_pool(8, noise=0.2, seed=2)
    members = np.array([[0, 3, 5, 7], [1, 2, 4, 6]])
    got = pool.osfa_reduction(members)
    names = list(models.STRUCTURES[STRUCTURE])
    for r, m in enumerate(members):
        sa = pd.DataFrame(pool.theta[m], columns=names).assign(
            condition="HOR", participant_id=[pool.ids[i] for i in m], n_runs=3)
        osfa = models.one_size_fits_all(sa, tuple(names)).iloc[0][names].to_numpy(float)
        H = models.frequency_response(STRUCTURE, osfa, OMEGA)
        for j, i in enumerate(m):
            per_run = [cancel.feedthrough_variance_reduction(
                pool.U[i, k], cancel.cancelled_spectrum(pool.U[i, k], pool.A[i, k], H))
                for k in range(pool.U.shape[1])]
            assert got[r, j] == pytest.approx(np.mean(per_run), rel=1e-10)


def test_h2_detected_follows_the_sign_test():
    from scipy.stats import binomtest

    rng = np.random.default_rng(3)
    d = rng.normal(1.0, 2.0, size=(50, 9))
    got = power.h2_detected(d, 0.05)
    expected = [binomtest(int((x > 0).sum()), x.size, 0.5, "greater").pvalue < 0.05 for x in d]
    assert got.tolist() == expected
    # two conditions: Holm over them, as stats.h2_rows
    rows, overall = power.h2_decisions({"HOR": d, "VER": d}, 0.05)
    p = np.array([binomtest(int((x > 0).sum()), x.size, 0.5, "greater").pvalue for x in d])
    assert (rows[:, 0] == "accepted").tolist() == (2 * p < 0.05).tolist()
    assert ((overall == "accepted") == (2 * p < 0.05)).all()


def test_draw_cohorts_distinct_seeded_and_independent_of_the_grid():
    a = power.draw_cohorts(30, 8, 200, seed=5)
    assert a.shape == (200, 8)
    assert all(len(set(row)) == 8 for row in a)
    assert a.min() >= 0 and a.max() < 30
    np.testing.assert_array_equal(a, power.draw_cohorts(30, 8, 200, seed=5))
    assert not np.array_equal(a, power.draw_cohorts(30, 8, 200, seed=6))
    with pytest.raises(ValueError, match="pool of 5"):
        power.draw_cohorts(5, 6, 10, seed=1)


def test_split_runs_first_half_identifies():
    runs = pd.DataFrame({"participant_id": "sub-01", "condition": ["HOR"] * 4 + ["VER"] * 4,
                         "run": [9, 3, 5, 12, 4, 10, 6, 11]})
    ident, evaluate = power.split_runs(runs, None)
    assert sorted(ident.loc[ident["condition"] == "HOR", "run"]) == [3, 5]
    assert sorted(evaluate.loc[evaluate["condition"] == "HOR", "run"]) == [9, 12]
    assert sorted(evaluate.loc[evaluate["condition"] == "VER", "run"]) == [10, 11]
    with pytest.raises(ValueError, match="cannot be split"):
        power.split_runs(runs, 4)


# ------------------------------------------------------------------ known answers


def test_large_effect_gives_power_one_but_not_at_n4():
    # noise-free runs identified exactly: SA cancels 100 %, the OSFA of different people less,
    # so every member is better under SA. The sign test's p of n all-positive differences is
    # 2^-n, Holm over the two conditions 2 x 2^-n: 0.125 at n = 4, 0.0625 at n = 5 (never
    # below 0.05), 0.031 at n = 6.
    pool = constructed_pool(40)
    np.testing.assert_allclose(pool.sa_reduction, 100.0)
    table = power.power_table({"HOR": pool, "VER": pool}, [4, 5, 6, 12], 200, seed=1,
                              alpha=0.05)
    p = table.set_index(["condition", "n_participants"])["power"]
    assert p[("HOR", 4)] == 0.0 and p[("HOR", 5)] == 0.0
    for n in (6, 12):
        for c in ("HOR", "VER", "both", "both_none_worse"):
            assert p[(c, n)] == 1.0


def test_identical_participants_give_no_detection():
    one = constructed_pool(1, seed=4)
    pool = power.Pool([f"sub-{i}" for i in range(20)], np.repeat(one.theta, 20, axis=0),
                      np.repeat(one.U, 20, axis=0), np.repeat(one.A, 20, axis=0), OMEGA, STRUCTURE)
    table = power.power_table({"HOR": pool}, [6, 12], 50, seed=1, alpha=0.05)
    assert (table["power"] == 0).all()
    assert (table["median_difference_pp"] == 0).all()


def test_null_differences_are_detected_at_about_alpha():
    # differences with median 0: the sign test's false-positive rate is P(X >= 15 | 20, 1/2)
    # = 0.0207, the largest binomial tail at most alpha (the exact test is conservative)
    from scipy.stats import binom

    rng = np.random.default_rng(7)
    hits = power.h2_detected(rng.standard_normal((2000, 20)), 0.05)
    low, high = power.proportion_ci(int(hits.sum()), hits.size, confidence=0.999)
    assert low <= binom.sf(14, 20, 0.5) <= high and high < 0.05


def test_power_grows_with_n_for_a_moderate_effect():
    pool = constructed_pool(150, spread=0.3, noise=0.3, sa_error=0.1, seed=11)
    table = power.power_table({"HOR": pool}, [5, 8, 12, 20, 30], 300, seed=2, alpha=0.05)
    p = table[table["condition"] == "HOR"].sort_values("n_participants")["power"].to_numpy()
    # a moderate effect, not a trivial one (measured 0.16 at N = 5, 0.82 at N = 30); the sign
    # test's discreteness lets power dip a little between some N (8 -> 12: 0.31 -> 0.27)
    assert 0.05 < p[0] < 0.9 and p[-1] > 0.75, p
    assert np.all(np.diff(p) > -0.05), p
    assert (table["ci_low"] <= table["power"]).all() and (table["power"] <= table["ci_high"]).all()


def test_power_ci_resamples_the_pool():
    """With pool_resamples the CI is the spread of the power over bootstrap pools: it brackets
    the power, is seeded, and is at least as wide as the Monte-Carlo binomial CI here."""
    pool = constructed_pool(60, spread=0.3, noise=0.3, sa_error=0.1, seed=11)
    table = power.power_table({"HOR": pool}, [12], 200, seed=2, alpha=0.05, pool_resamples=30)
    row = table[table["condition"] == "HOR"].iloc[0]
    assert row["ci_low"] <= row["power"] <= row["ci_high"] and row["pool_resamples"] == 30
    assert row["ci_high"] - row["ci_low"] >= row["mc_ci_high"] - row["mc_ci_low"]
    again = power.power_table({"HOR": pool}, [12], 200, seed=2, alpha=0.05, pool_resamples=30)
    pd.testing.assert_frame_equal(table, again)


def test_combined_rows_are_bounded_by_the_conditions_and_deterministic():
    pools = {"HOR": constructed_pool(60, noise=0.3, sa_error=0.2, seed=1),
             "VER": constructed_pool(60, noise=0.5, sa_error=0.3, seed=2)}
    table = power.power_table(pools, [6, 10], 150, seed=3, alpha=0.05, design="d")
    assert list(table.columns) == power.POWER_COLUMNS
    p = table.set_index(["condition", "n_participants"])["power"]
    for n in (6, 10):
        assert p[("both", n)] <= min(p[("HOR", n)], p[("VER", n)])
        assert p[("both_none_worse", n)] <= p[("both", n)]
    again = power.power_table(pools, [10, 6], 150, seed=3, alpha=0.05, design="d")
    pd.testing.assert_frame_equal(table, again)


def test_build_pools_from_tables_keeps_participants_with_every_condition():
    pool = constructed_pool(3, n_runs=2, seed=5)
    rows, sa_rows = [], []
    for i, pid in enumerate(pool.ids):
        for c in ("HOR", "VER"):
            if pid == "sub-002" and c == "VER":
                continue  # no VER runs: dropped from both conditions
            sa_rows.append({"level": "SA", "participant_id": pid, "condition": c,
                            **dict(zip(models.STRUCTURES[STRUCTURE], pool.theta[i], strict=True))})
            for r in range(2):
                rows.append(pd.DataFrame({
                    "participant_id": pid, "session": "ses-2", "run": r + 1, "condition": c,
                    "k": np.arange(1, 11), "omega": OMEGA, "U_re": pool.U[i, r].real,
                    "U_im": pool.U[i, r].imag, "A_re": pool.A[i, r].real, "A_im": pool.A[i, r].imag}))
    pools = power.build_pools(pd.DataFrame(sa_rows), pd.concat(rows), ["HOR", "VER"], STRUCTURE)
    assert pools["HOR"].ids == pools["VER"].ids == ["sub-000", "sub-001"]
    np.testing.assert_allclose(pools["HOR"].U, pool.U[:2])
    np.testing.assert_allclose(pools["HOR"].sa_reduction, pool.sa_reduction[:2])


def test_simulator_config_of_the_pool():
    sim = power.simulator_config({"design": "mobertz2017", "seed": 3, "pool_size": 50,
                                  "evaluation": "split", "options": {"population": {"between_scale": 2}}})
    assert sim["n_participants"] == 50 and sim["evaluation_session"] is False
    assert sim["options"]["parameter_source"] == "population"
    assert "session2" not in sim["options"]  # the design's heavy tail (its override) is kept
    assert sim["options"]["population"] == {"between_scale": 2}


# ------------------------------------------------------------------ the rules on a tiny pool


@pytest.mark.parametrize("evaluation", ["session", "split"])
def test_power_rules_on_a_tiny_pool(tmp_path, evaluation):
    config = tmp_path / "power.yaml"
    config.write_text(
        "cohorts: {tiny: {simulate: {design: khoshnewiszadeh2020, seed: 7, n_participants: 2}}}\n"
        "run_cohorts: [tiny]\n"
        f"power: {{name: tinypool, evaluation: {evaluation}, pool_size: 4, n_cohorts: 15, "
        "n_participants: [3, 4], seed: 3}\n"
    )
    snakemake(tmp_path, "results/planning/tinypool/power.tsv", configfile=config)
    out = tmp_path / "results/planning/tinypool"
    # every file of the planning stage is a declared output: the pool's logs are one archive
    # (planning.smk: declared one by one they would slow every command), and no folder of
    # them is left beside it
    listed = snakemake(tmp_path, "results/planning/tinypool/power.tsv", "--list-untracked",
                       configfile=config).stdout.split()
    untracked = [f for f in listed if f.startswith("results/planning/tinypool/")
                 and not f.startswith(("results/planning/tinypool/logs/",
                                       "results/planning/tinypool/benchmarks/"))]
    assert not untracked, untracked[:10]
    assert sorted(p.name for p in (out / "pool").iterdir()) == [
        "fits.tsv", "lines.tsv", "raw.tar", "sa.tsv", "truth"]
    with tarfile.open(out / "pool/raw.tar") as tar:
        members = tar.getnames()
    assert members == sorted(members) and "participants.tsv" in members
    assert sum(m.endswith("_beh.tsv.gz") for m in members) == 4 * (
        42 if evaluation == "session" else 16)
    # a deleted archive is a missing output: asked for (an intermediate: the tables made from
    # it stay valid), the pool is simulated again. A file deleted inside a directory output
    # would have been asked for in vain.
    (out / "pool/raw.tar").unlink()
    again = parse_dry_run(snakemake(tmp_path, "results/planning/tinypool/pool/raw.tar",
                                    "--dry-run", configfile=config).stdout)
    assert any(j["rule"] == "simulate_power_pool" and "Missing output files" in j["reason"]
               for j in again), again
    table = pd.read_csv(out / "power.tsv", sep="\t")
    assert set(table["condition"]) == {"HOR", "VER", "both", "both_none_worse"}
    assert set(table["n_participants"]) == {3, 4}
    assert (table["n_cohorts"] == 15).all() and (table["alpha"] == 0.05).all()
    assert (table["evaluation"] == evaluation).all()
    # a one-sided sign test of 3 participants has p >= 1/8, of 4 p >= 1/16: never below 0.05
    assert table["power"].eq(0).all()
    assert (out / "power.png").stat().st_size > 10_000
    lines = pd.read_csv(out / "pool/lines.tsv", sep="\t")
    sessions = set(lines["session"])
    assert sessions == ({"ses-2"} if evaluation == "session" else {"ses-1"})
    sa = pd.read_csv(out / "pool/sa.tsv", sep="\t")
    assert sa["participant_id"].nunique() == 4
    assert set(sa["n_runs"]) == ({4} if evaluation == "session" else {2})
    summary = pd.read_csv(out / "pool_summary.tsv", sep="\t")
    assert list(summary["condition"]) == ["HOR", "VER"]
    # a cohort of the whole pool: its median difference is the summary's
    whole = table[(table["n_participants"] == 4) & table["condition"].isin(["HOR", "VER"])]
    np.testing.assert_allclose(whole["median_difference_pp"].to_numpy(),
                               summary["median_difference_pp"].to_numpy())
    # PP and the identification runs as design variables: every run count up to the pool's
    fits = pd.read_csv(out / "pool/fits.tsv", sep="\t")
    assert len(fits) == sa["n_runs"].sum()
    runs = pd.read_csv(out / "power_runs.tsv", sep="\t")
    assert set(runs["model"]) == {"SA", "PP"}
    assert set(runs["n_runs"]) == set(range(1, int(sa["n_runs"].min()) + 1))
    assert set(runs["condition"]) == {"HOR", "VER", "both"}
    one = runs[runs["n_runs"] == 1].pivot_table(index=["condition", "n_participants"],
                                                columns="model", values="median_difference_pp")
    # one run: PP pools with the cohort's within variance from all runs, so it is not SA
    assert (one["SA"] != one["PP"]).all()
    assert (out / "power_runs.png").stat().st_size > 10_000


# ------------------------------------------------------------------ PP and runs (issue 15)


def constructed_run_pool(n: int, runs: int = 6, eval_runs: int = 3, spread: float = 0.3,
                         within: float = 0.25, seed: int = 0) -> power.RunPool:
    """A pool whose run fits scatter log-normally (``within``) about each participant's
    truth, participants log-normally (``spread``) about the population, and whose evaluation
    runs are exactly H(truth_i) A."""
    rng = np.random.default_rng(seed)
    base = np.array([20.0, 8.0, 0.5, 0.09])
    truth = base * np.exp(spread * rng.standard_normal((n, 4)) * [1.0, 0.5, 0.5, 0.3])
    theta = truth[:, None, :] * np.exp(within * rng.standard_normal((n, runs, 4))
                                       * [1.0, 0.5, 0.5, 0.1])
    A = rng.standard_normal((n, eval_runs, OMEGA.size)) * (1 + 0j)
    U = power.responses(STRUCTURE, truth[:, None, :], OMEGA) * A
    return power.RunPool([f"sub-{i:03d}" for i in range(n)], theta, np.ones((n, runs), bool),
                         U, A, OMEGA, STRUCTURE)


def test_signed_rank_detected_follows_signed_rank():
    rng = np.random.default_rng(4)
    d = rng.normal(0.8, 2.0, size=(60, 10))
    got = power.signed_rank_detected(d, 0.05)
    expected = [stats.signed_rank(x, "greater")["p_value"] < 0.05 for x in d]
    assert got.tolist() == expected


def test_runs_power_rises_with_runs_and_pp_pools_at_one_run():
    pools = {"HOR": constructed_run_pool(60, seed=1), "VER": constructed_run_pool(60, seed=2)}
    table = power.runs_power_table(pools, [8, 14], [1, 3, 6], 120, seed=3, alpha=0.05)
    assert set(table["model"]) == {"SA", "PP"} and set(table["condition"]) == {"HOR", "VER", "both"}
    both = table[table["condition"] == "both"].set_index(["model", "n_runs", "n_participants"])
    # one run: PP shrinks the noisy SA(1) with the cohort's variance components from all runs
    # (power.cohort_components, as the run budget), and beats OSFA far more often than SA(1)
    # does (HOR 0.43 vs 0.07 at N = 14; 120 cohorts: Monte-Carlo SE <= 0.046)
    for c in ("HOR", "VER", "both"):
        one = table[(table.condition == c) & (table.n_runs == 1)].set_index(
            ["model", "n_participants"])["power"]
        assert one[("PP", 14)] > one[("SA", 14)] + 0.2, c
    between, within, change = power.cohort_components(pools["HOR"], np.array([[0, 1, 2, 3]]))
    assert between.shape == within.shape == (1, 4) and (within > 0).all()
    assert (change == 0).all()
    # within 25 % of the spread: SA(1) is a noisy estimate, SA(6) a good one; power rises with
    # n by far more than the Monte-Carlo error (120 cohorts: SE <= 0.046)
    for m in ("SA", "PP"):
        for n in (8, 14):
            assert both.loc[(m, 6, n), "power"] > both.loc[(m, 1, n), "power"] + 0.15, (m, n)
        assert both.loc[(m, 6, 14), "power"] > 0.9
    # deterministic
    again = power.runs_power_table(pools, [14, 8], [6, 1, 3], 120, seed=3, alpha=0.05)
    pd.testing.assert_frame_equal(table, again)
