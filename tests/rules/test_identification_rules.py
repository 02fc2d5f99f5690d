"""Rules identify_batch, analyse_participant, plot_bode, build_models, plot_identification and
recovery_check on the tiny two-participant cohort, one test per rule (tests/conftest.py's
run_rule)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import yaml
from bdft import cancel, diagnostics, fit, identification, io, models
from conftest import REPO, TINY_CONFIG
from snakemake.utils import validate

BASE = "results/tiny"
OUT = f"{BASE}/identification"
TINY = yaml.safe_load(TINY_CONFIG.read_text())
CONDITIONS = list(TINY.get("conditions") or ["HOR", "VER"])
PARTICIPANTS = ("sub-01", "sub-02")
NAMES = models.STRUCTURES[(TINY.get("model") or {}).get("structure", "gain_msd_delay")]


def read(path):
    return pd.read_csv(path, sep="\t", dtype={"participant_id": str, "session": str})


def test_identify_batch(run_rule):
    """A batch's identification (both participants of the tiny cohort, batch n0): FRF, fits
    and plausibility checks of every participant, from the identification logs alone, one
    table each for the batch."""
    batch = f"{OUT}/batches/n0"
    tables = {k: f"{batch}_{k}.tsv" for k in ("frf", "fits", "diagnostics")}
    workdir = run_rule("identify_batch", list(tables.values()))
    index = pd.concat([io.load_run_index(workdir / BASE / f"qc/participants/{p}.tsv")
                       for p in PARTICIPANTS], ignore_index=True)
    batch_frf, batch_fits = read(workdir / tables["frf"]), read(workdir / tables["fits"])
    # the participants' rows one after the other
    assert list(dict.fromkeys(batch_fits["participant_id"])) == list(PARTICIPANTS)
    frf = batch_frf[batch_frf["participant_id"] == "sub-01"]
    fits = batch_fits[batch_fits["participant_id"] == "sub-01"]
    ok = index[(index["participant_id"] == "sub-01") & (index["status"] == "ok")
               & ~index["training"].astype(bool) & (index["session"] == "ses-1")
               & (index["task"] == "pursuit") & (index["axis"] != "none")]
    assert len(fits) == len(ok) > 0
    assert set(fits["condition"]) == set(CONDITIONS)
    for column in ("U_re", "U_im", "A_re", "A_im", "H_re", "H_im", "H_sd", "remnant_var",
                   "omega", "k", "n"):
        assert column in frf
    assert (frf.groupby(["run", "condition"]).size() == 10).all()
    for column in (*NAMES, *(f"se_{n}" for n in NAMES), *(f"at_bound_{n}" for n in NAMES),
                   "cost", "vaf", "var_u", "var_u_fd", "var_e", "var_e_fd", "bdft_ratio_pct",
                   "n_starts_converged", "input_target_correlation"):
        assert column in fits
    # the FRF points are U/A of the lines written next to them
    H = (frf["U_re"] + 1j * frf["U_im"]) / (frf["A_re"] + 1j * frf["A_im"])
    np.testing.assert_allclose(H, frf["H_re"] + 1j * frf["H_im"], rtol=1e-8)
    # each fit's cost is Eq. 5 of its parameters on its FRF
    for row in fits.itertuples():
        d = frf[(frf["run"] == row.run) & (frf["condition"] == row.condition)]
        H_model = models.frequency_response("gain_msd_delay", [getattr(row, n) for n in NAMES],
                                            d["omega"].to_numpy())
        H_hat = (d["H_re"] + 1j * d["H_im"]).to_numpy()
        assert fit.relative_error_cost(H_hat, H_model) == pytest.approx(row.cost, rel=1e-8)
    assert (fits["vaf"] > 50).all() and (fits["bdft_ratio_pct"] > 0).all()

    # fitted in one batch with the other participant, each participant's rows are those of
    # its own identification (one participant at a time, reading every identification log),
    # byte for byte
    config = yaml.safe_load(TINY_CONFIG.read_text())
    validate(config, str(REPO / "workflow/schemas/config.schema.json"))  # the schema's defaults
    settings = identification.IdentificationSettings.from_config(config)
    for participant in PARTICIPANTS:
        own = index[index["participant_id"] == participant]
        runs = identification.identification_runs(own, settings.session, settings.conditions)
        runs["log_path"] = [str(workdir / p) for p in runs["log_path"]]
        frf_again, fits_again = identification.identify_participant(runs, settings)
        # the job adds each run's touch/target correlation for the plausibility checks
        fits_again = diagnostics.with_input_target_correlation(
            fits_again, identification.identification_windows(runs))
        for kind, again in (("frf", frf_again), ("fits", fits_again)):
            table = read(workdir / tables[kind])
            io.write_tsv(table[table["participant_id"] == participant], workdir / "ours.tsv")
            io.write_tsv(again, workdir / "again.tsv")
            assert (workdir / "ours.tsv").read_bytes() == (workdir / "again.tsv").read_bytes()
    checks = pd.read_csv(workdir / tables["diagnostics"], sep="\t")
    assert list(checks.columns) == list(diagnostics.DIAGNOSTIC_COLUMNS)
    log = (workdir / BASE / "logs/identify_batch/n0.log").read_text()
    assert "2 participants" in log and "one batch" in log


def test_analyse_participant(run_rule):
    """One participant's job: its run index and evaluation features (its identification is
    the batch's, its Bode plots plot_bode's)."""
    qc_dir = f"{BASE}/qc/participants"
    targets = [f"{qc_dir}/sub-01.tsv", f"{qc_dir}/sub-01_evaluation.npz"]
    workdir = run_rule("analyse_participant", targets)
    index = io.load_run_index(workdir / targets[0])
    assert set(index["session"]) == {"ses-1", "ses-2"}
    features = cancel.read_evaluation_features(workdir / targets[1])
    evaluation = index[(index["session"] == "ses-2") & ~index["training"].astype(bool)]
    for task in ("pursuit", "step"):
        motion = evaluation[(evaluation["task"] == task) & (evaluation["axis"] != "none")]
        got = [r for r in features if r["task"] == task and r["kind"] == "motion"]
        assert sorted(r["run"] for r in got) == sorted(motion["run"])
    pursuit = [r for r in features if r["task"] == "pursuit"][0]
    assert pursuit["U"].size == 8192 // 2 + 1 and pursuit["u"].size > 8192
    step = [r for r in features if r["task"] == "step" and r["kind"] == "motion"][0]
    widths = step["windows"][:, 1] - step["windows"][:, 0]
    assert np.all(widths == round(TINY.get("step", {}).get("endpoint_window_s", 1.5)
                                  * step["sampling_frequency"]))
    log = (workdir / BASE / "logs/analyse_participant/sub-01.log").read_text()
    assert "runs validated" in log


def test_plot_bode(run_rule):
    """The Bode plots of a batch, per condition, from the identification's FRF table and the
    SA models: nothing is fitted again (the job imports no solver)."""
    targets = [f"{OUT}/figures/bode/{c}/n0.png" for c in CONDITIONS]
    workdir = run_rule("plot_bode", targets)
    for target in targets:
        assert (workdir / target).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (workdir / target).stat().st_size > 20000  # two participants' panels
    log = (workdir / BASE / "logs/plot_bode/n0.log").read_text()
    assert f"Bode plots of {', '.join(PARTICIPANTS)}" in log


def test_build_models(run_rule):
    names = ("run_parameters", "models", "model_vaf", "relative_spread", "excluded_fits",
             "pp_components")
    targets = [f"{OUT}/{n}.tsv" for n in names] + [f"{OUT}/model_documents.json"]
    workdir = run_rule("build_models", targets)
    runs = read(workdir / OUT / "run_parameters.tsv")
    fits = read(workdir / OUT / "batches/n0_fits.tsv")
    assert len(runs) == len(fits)
    assert runs.columns[:9].tolist() == ["participant_id", "session", "run", "condition", "G",
                                         "omega", "zeta", "tau", "vaf"]
    table = read(workdir / OUT / "models.tsv")
    sa = table[table["level"] == "SA"]
    assert len(sa) == len(PARTICIPANTS) * len(CONDITIONS)
    for row in sa.itertuples():
        own = runs[(runs.participant_id == row.participant_id) & (runs.condition == row.condition)
                   & runs["in_average"]]
        assert row.G == pytest.approx(own["G"].mean(), rel=1e-9)
        assert row.n_runs == len(own)
    # failed fits are flagged, left out and listed with the models they would have entered
    assert {"degenerate", "failed", "failure", "in_average"} <= set(runs.columns)
    assert (runs["in_average"] | runs["failed"]).all()
    left = read(workdir / OUT / "excluded_fits.tsv")
    assert len(left) == int(runs["failed"].sum())
    for row in left.itertuples():
        assert row.sa_model == f"SA {row.participant_id} {row.condition}"
    osfa = table[table["level"] == "OSFA"].set_index("condition")
    for cond in CONDITIONS:
        assert abs(osfa.at[cond, "tau"] - sa[sa.condition == cond]["tau"].mean()) < 1e-10
        assert osfa.at[cond, "participant_id"] == "all"
    # PP (issue 15): every participant x condition; two participants < pp_min_participants,
    # so the moment estimator, and PP lies between SA and OSFA parameter by parameter
    pp = table[table["level"] == "PP"]
    assert len(pp) == len(PARTICIPANTS) * len(CONDITIONS)
    assert set(pp["pp_method"]) == {models.PP_MOMENTS}
    for row in pp.itertuples():
        s = sa[(sa.participant_id == row.participant_id) & (sa.condition == row.condition)].iloc[0]
        for p in ("G", "omega", "zeta", "tau"):
            lo, hi = sorted([getattr(s, p), osfa.at[row.condition, p]])
            assert lo - 1e-12 <= getattr(row, p) <= hi + 1e-12, (row.participant_id, p)
    components = read(workdir / OUT / "pp_components.tsv")
    assert len(components) == 4 * len(CONDITIONS)
    vaf = read(workdir / OUT / "model_vaf.tsv")
    assert set(vaf["model"]) == {"run", "SA", "OSFA", "PP", "OSFA_lopo", "PP_lopo", "SA_loro",
                                 "OSFA_loro", "PP_loro"}
    # leave one participant out (issue 25): one OSFA_lopo and PP_lopo per participant and
    # condition; with two participants a participant's OSFA_lopo is the other's SA
    lopo = table[table["level"] == "OSFA_lopo"]
    assert len(lopo) == len(PARTICIPANTS) * len(CONDITIONS)
    assert len(table[table["level"] == "PP_lopo"]) == len(PARTICIPANTS) * len(CONDITIONS)
    for row in lopo.itertuples():
        other = sa[(sa.participant_id != row.participant_id) & (sa.condition == row.condition)]
        assert row.G == pytest.approx(other["G"].mean(), rel=1e-9)
    assert len(vaf[vaf["model"].isin(["run", "SA", "OSFA", "PP"])]) == 4 * len(runs)
    # a run's own model fits its FRF best in the least-squares sense only approximately
    # (Eq. 5 is not the VAF's criterion), but it must not be far below the SA model
    piv = vaf.pivot_table(index=["participant_id", "run", "condition"], columns="model",
                          values="vaf")
    assert (piv["run"] >= piv["SA"] - 5).all()
    spread = read(workdir / OUT / "relative_spread.tsv")
    assert len(spread) == 4 * len(CONDITIONS)
    documents = json.loads((workdir / OUT / "model_documents.json").read_text())
    expected = sorted([f"{lv}_{p}_{c}" for lv in ("SA", "PP") for p in PARTICIPANTS
                       for c in CONDITIONS] + [f"OSFA_all_{c}" for c in CONDITIONS])
    assert sorted(documents) == expected
    doc = documents[f"PP_{PARTICIPANTS[0]}_{CONDITIONS[0]}"]
    assert doc["level"] == "PP" and doc["pp_method"] == models.PP_MOMENTS
    assert set(doc["standard_errors"]) == set(doc["own_runs_weight"]) == set(doc["parameters"])
    doc = documents[f"OSFA_all_{CONDITIONS[0]}"]
    assert doc["parameters"]["G"] == pytest.approx(osfa.at[CONDITIONS[0], "G"], rel=1e-9)
    assert doc["discrete"]["sampling_frequency_hz"] == 100.0
    assert doc["discrete"]["max_magnitude_error_pct"] < 0.5
    assert doc["discrete"]["max_phase_error_deg"] < 0.5


def test_plot_identification(run_rule):
    targets = [f"{OUT}/figures/fig6_bode_{c}.png" for c in CONDITIONS]
    targets += [f"{OUT}/figures/vaf.png", f"{OUT}/figures/parameters.png"]
    workdir = run_rule("plot_identification", targets)
    for target in targets:
        # a PNG with content (an empty axes frame alone compresses to a few kB)
        assert (workdir / target).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (workdir / target).stat().st_size > 10000
    log = (workdir / BASE / "logs/plot_identification/plot_identification.log").read_text()
    assert f"Fig. 6: {PARTICIPANTS[0]}, {len(CONDITIONS)} conditions" in log


def test_pseudo_truth(run_rule):
    """Both costs for every identified run; the Eq. 5 rows are the expected-cost minimiser of
    the inputs (recomputed here from the same tables), the ML rows the weighted fit of the
    registered dynamics, and the two differ."""
    from bdft import validation

    target = f"{BASE}/validation/pseudo_truth.tsv"
    workdir = run_rule("pseudo_truth", [target])
    table = read(workdir / target)
    runs = read(workdir / OUT / "run_parameters.tsv")
    assert sorted(table["cost"].unique()) == sorted(fit.COSTS)
    for cost in fit.COSTS:
        assert len(table[table["cost"] == cost]) == len(runs)
    truth = read(workdir / BASE / "truth/run_parameters.tsv")
    true_frf = read(workdir / BASE / "truth/true_frf.tsv")
    frf = read(workdir / OUT / "batches/n0_frf.tsv")
    again = validation.pseudo_true_parameters(true_frf, frf, truth, 200, 0, "eq5")
    eq5 = validation.pseudo_truth_of(table, "eq5")
    params = list(validation.PARAMETERS)
    # written with 10 significant digits
    np.testing.assert_allclose(eq5[params].to_numpy(), again[params].to_numpy(), rtol=1e-9)
    ml = validation.pseudo_truth_of(table, "ml")
    assert not np.allclose(eq5["omega"], ml["omega"], rtol=1e-6)


def test_recovery_check(run_rule):
    targets = [f"{BASE}/validation/recovery.tsv", f"{BASE}/validation/recovery_summary.tsv",
               f"{BASE}/validation/recovery.png"]
    workdir = run_rule("recovery_check", targets)
    rec = read(workdir / targets[0])
    runs = read(workdir / OUT / "run_parameters.tsv")
    assert len(rec) == len(runs)
    truth = read(workdir / BASE / "truth/run_parameters.tsv")
    one = rec.iloc[0]
    t = truth[(truth.participant_id == one.participant_id) & (truth.run == one.run)
              & (truth.condition == one.condition) & (truth.session == one.session)]
    assert one.G_true == t.iloc[0].G
    summary = read(workdir / targets[1]).set_index("parameter")
    assert summary.index.tolist() == ["G", "omega", "zeta", "tau", "all"]
    assert summary.at["tau", "unit"] == "ms"
    used = rec[rec["in_average"]]
    np.testing.assert_allclose(summary.at["G", "median_abs_error"],
                               np.median(np.abs(used["G_relative_error_pct"])))
    np.testing.assert_allclose(summary.at["G", "p95_abs_error"],
                               np.percentile(np.abs(used["G_relative_error_pct"]), 95))
    has_se = used[np.isfinite(used["se_G"])]
    np.testing.assert_allclose(summary.at["G", "coverage"],
                               np.mean(np.abs(has_se["G_z"]) <= 1.959964))
    assert summary.at["all", "n_gross_in_average"] == 0  # else the rule would have failed
    # z and coverage against the pseudo-true value, errors against the truth (docs/statistics.md)
    np.testing.assert_allclose(rec["G_z"], (rec["G_estimate"] - rec["G_pseudo_true"])
                               / rec["se_G"])
    np.testing.assert_allclose(rec["omega_mismatch_bias"],
                               rec["omega_pseudo_true"] - rec["omega_true"])
    np.testing.assert_allclose(summary.at["G", "coverage_of_truth"],
                               np.mean(np.abs(has_se["G_estimate"] - has_se["G_true"])
                                       <= 1.959964 * has_se["se_G"]))
    # the mismatch bias is a fraction of the noise: median below 1.5 SE for every parameter
    assert (summary.loc[["G", "omega", "zeta", "tau"], "median_abs_mismatch_bias_z"] < 1.5).all()
    # the estimates are noisy but unbiased in the large: within 25 % on median
    assert (summary.loc[["G", "omega", "zeta"], "median_abs_error"] < 25).all()
    # the coverage's binomial interval contains the coverage
    assert (summary.loc["G", "coverage_ci_low"] <= summary.at["G", "coverage"]
            <= summary.loc["G", "coverage_ci_high"])


@pytest.mark.parametrize("stop", [False, True])
def test_recovery_check_records_or_stops_on_gross_failures(tiny_workflow, tmp_path, stop):
    """With limits that every run exceeds (errors above 0.001 %, |z| above 1e-6), every run in
    an average is a gross failure: the check records them (pass false, the runs named in the
    log) or, with validation.stop_on_gross_failure, stops with an error naming a run."""
    import shutil

    from conftest import snakemake

    shutil.copytree(tiny_workflow / "results", tmp_path / "results")
    targets = [f"{BASE}/validation/recovery.tsv", f"{BASE}/validation/recovery_summary.tsv"]
    for target in targets:
        (tmp_path / target).unlink()
    config = yaml.safe_load(TINY_CONFIG.read_text())
    config["validation"] = {**config.get("validation", {}),
                            "gross_error": {p: 0.001 for p in ("G", "omega", "zeta", "tau")},
                            "gross_z": 1e-6, "stop_on_gross_failure": stop}
    path = tmp_path / "strict.yaml"
    path.write_text(yaml.safe_dump(config, sort_keys=False))
    proc = snakemake(tmp_path, *targets, "--allowed-rules", "recovery_check",
                     "--rerun-triggers", "mtime", configfile=path, check=not stop)
    log = (tmp_path / BASE / "logs/recovery_check/recovery_check.log").read_text()
    if stop:
        assert proc.returncode != 0
        assert "gross failure(s) entered the SA/OSFA averages" in log
        assert not (tmp_path / targets[0]).exists()  # no partial output left behind
        return
    summary = read(tmp_path / targets[1]).set_index("parameter")
    rec = read(tmp_path / targets[0])
    assert summary.at["all", "n_gross_in_average"] == int(rec["in_average"].sum()) > 0
    assert not summary.at["all", "pass"] and not summary.at["all", "pass_gross"]
    assert log.count("gross failure in an average") == int(rec["in_average"].sum())


def test_frequency_grid(run_rule):
    target = f"{OUT}/frequency_grid.tsv"
    workdir = run_rule("frequency_grid", [target])
    grid = read(workdir / target)
    assert len(grid) == 10 * len(CONDITIONS)
    hit = grid[grid["coincides"]].set_index(["axis", "n"])["products"]
    # Table 1: y targets 3, 7, 19; z targets 2, 13, 17 (issue 13's list)
    assert "19-7-7" in hit[("y", 5)] and "7+7-3" in hit[("y", 11)]
    assert "19+7-3" in hit[("y", 23)] and "13-2" in hit[("z", 11)]
    assert "17+17+17" in hit[("z", 51)]
    assert set(grid.loc[grid["coincides"], "k"]) == {1, 2, 3, 5}
    line1 = grid[(grid["axis"] == "y") & (grid["k"] == 1)].iloc[0]
    assert "6" not in line1["remnant_bins"].split() and "9" not in line1["remnant_bins"].split()
    assert set(line1["harmonic_bins_skipped"].split()) == {"6", "9"}


def test_cost_comparison(run_rule):
    target = f"{BASE}/validation/cost_comparison.tsv"
    workdir = run_rule("cost_comparison", [target])
    table = read(workdir / target)
    runs = read(workdir / OUT / "run_parameters.tsv")
    assert set(table["cost"]) == {"eq5", "ml"}
    assert table.groupby("cost").size().tolist() == [4, 4]
    assert (table["n_runs"] == len(runs)).all()
    assert table["coverage"].between(0, 1).all() and (table["median_se"] > 0).all()
    # the eq5 refit is the pipeline's own fit (same settings, same FRFs)
    rec = read(workdir / f"{BASE}/validation/recovery.tsv")
    eq5 = table[table["cost"] == "eq5"].set_index("parameter")
    np.testing.assert_allclose(eq5.at["G", "median_abs_error"],
                               np.median(np.abs(rec["G_relative_error_pct"])), rtol=1e-6)
