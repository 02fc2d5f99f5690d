"""Checks of the thesis tables transcribed into ``resources/paper/`` (comparison only).

The tables are never used by the pipeline as results; these tests make sure they parse, carry
the expected columns, units and NA cells, and that they agree with each other (Table 3 is
re-derived from the Appendix B per-run parameters).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "resources" / "paper"
SEED = REPO.parent / "shared" / "seed" / "khoshnewiszadeh2020-thesis.txt"

PARAMS = ["G", "omega", "zeta", "tau"]
CONDITIONS = ["HOR", "VER"]
APPENDIX_B_PARAMS = [f"{p}_{c}" for p in PARAMS for c in CONDITIONS]
T_M = 81.92


def read(name: str) -> pd.DataFrame:
    return pd.read_csv(PAPER / name, sep="\t", keep_default_na=False, na_values=["NA"])


def assert_columns(df: pd.DataFrame, columns: list[str]) -> None:
    assert list(df.columns) == columns
    assert df["source"].str.len().gt(0).all(), "every row names its source"


# --------------------------------------------------------------------------- Table 1


def test_table1_multisines():
    df = read("table1_multisines.tsv")
    assert_columns(df, ["signal", "k", "n", "omega_rad_s", "amplitude", "unit", "phase_rad",
                        "source", "note"])
    assert df.groupby("signal").size().to_dict() == {"disturbance": 10, "target_y": 3,
                                                     "target_z": 3}
    assert set(df.loc[df.signal == "disturbance", "unit"]) == {"m"}
    assert set(df.loc[df.signal != "disturbance", "unit"]) == {"mm"}
    for col in ["k", "n"]:
        assert pd.api.types.is_integer_dtype(df[col])
    for col in ["omega_rad_s", "amplitude", "phase_rad"]:
        assert pd.api.types.is_float_dtype(df[col])
    # every printed frequency is n * 2 pi / T_m rounded to three decimals
    omega_m = 2 * math.pi / T_M
    assert np.allclose(df["omega_rad_s"], df["n"] * omega_m, atol=5.1e-4)
    # excited bins of disturbance and targets never coincide
    assert len(set(df["n"])) == len(df)
    dist = df[df.signal == "disturbance"].set_index("k")
    assert dist.loc[6, "amplitude"] == pytest.approx(7.568e-2), "k = 6 is kept as printed"
    assert "7.568e-3" in dist.loc[6, "note"]
    corrected = dist["amplitude"].copy()
    corrected[6] = 7.568e-3
    assert corrected.is_monotonic_decreasing, "the corrected amplitudes follow the low-pass shape"
    assert not dist["amplitude"].is_monotonic_decreasing, "the printed k = 6 breaks it"


# --------------------------------------------------------------------------- Tables 2, 5-3


def test_table2_fit_limits():
    df = read("table2_fit_limits.tsv").set_index("parameter")
    assert list(df.columns) == ["unit", "lower", "upper", "initial", "source"]
    assert list(df.index) == PARAMS
    assert df.loc["G", "unit"] == "mm/(m/s^2)"
    assert df.loc["omega", "unit"] == "rad/s"
    assert df.loc["tau", "unit"] == "s"
    assert ((df.lower <= df.initial) & (df.initial <= df.upper)).all()
    assert df.loc["G", "upper"] == 35.0 and df.loc["omega", "upper"] == 15.0


def test_table5_3_fit_limits():
    df = read("table5_3_fit_limits.tsv").set_index("parameter")
    assert list(df.columns) == ["unit", "lower", "upper", "initial", "source"]
    assert list(df.index) == ["G", "m", "b", "k", "tau"]
    assert ((df.lower <= df.initial) & (df.initial <= df.upper)).all()
    assert df.source.str.contains("Table 5-3").all()


def test_table5_2_feedthrough_share():
    df = read("table5_2_feedthrough_share.tsv")
    assert_columns(df, ["screen", "input_direction", "disturbance", "share_pct", "condition",
                        "source", "note"])
    assert len(df) == 6
    assert pd.api.types.is_float_dtype(df.share_pct)
    labelled = df.dropna(subset=["condition"]).set_index("condition")
    assert sorted(labelled.index) == ["C1", "C2", "C3", "C4"]
    assert labelled.loc["C1", "share_pct"] == 1.8 and labelled.loc["C1", "disturbance"] == "sway"
    assert df.condition.isna().sum() == 2


# --------------------------------------------------------------------------- Tables 3, 4


def test_table3_relative_spread():
    df = read("table3_relative_spread.tsv")
    assert_columns(df, ["condition", "parameter", "relative_spread_pct", "source"])
    assert len(df) == 8
    assert set(df.condition) == set(CONDITIONS) and set(df.parameter) == set(PARAMS)
    assert df.relative_spread_pct.between(0, 100).all()


def test_table4_correlations():
    df = read("table4_correlations.tsv")
    assert_columns(df, ["row_variable", "column_variable", "condition", "r", "source"])
    assert len(df) == 4 * 5 * 2
    assert not df.duplicated(["row_variable", "column_variable", "condition"]).any()
    assert df.r.between(-1, 1).all()
    idx = df.set_index(["row_variable", "column_variable", "condition"]).r
    assert idx["fd_variance_share", "fd_variance_share", "HOR"] == 1.0
    assert idx["fd_variance_share", "G", "HOR"] == 0.77
    assert idx["fd_variance_share", "tau", "HOR"] == 0.62
    assert idx["weight", "tau", "VER"] == 0.44
    assert idx["bmi", "omega", "VER"] == -0.24


# --------------------------------------------------------------------------- Appendix B


@pytest.fixture(scope="module")
def appendix_b() -> pd.DataFrame:
    return read("appendix_b_parameters.tsv")


def test_appendix_b_shape_and_types(appendix_b):
    df = appendix_b
    assert_columns(df, ["participant_id", "run", *APPENDIX_B_PARAMS, "source", "note"])
    assert sorted(df.participant_id.unique()) == [f"sub-{i:02d}" for i in range(1, 19)]
    assert (df.groupby("participant_id").run.apply(sorted).apply(lambda r: r == [1, 2, 3, 4])).all()
    assert not df.duplicated(["participant_id", "run"]).any()
    for col in APPENDIX_B_PARAMS:
        assert pd.api.types.is_float_dtype(df[col]), col
    assert df.source.str.fullmatch(r"Appendix B, Table B-\d+").all()
    num = df.participant_id.str[4:].astype(int)
    assert (df.source.str.extract(r"B-(\d+)")[0].astype(int) == num).all()


def test_appendix_b_values_within_fit_limits(appendix_b):
    limits = read("table2_fit_limits.tsv").set_index("parameter")
    for par in PARAMS:
        for cond in CONDITIONS:
            values = appendix_b[f"{par}_{cond}"].dropna()
            assert values.between(limits.loc[par, "lower"], limits.loc[par, "upper"]).all()


def test_appendix_b_na_where_expected(appendix_b):
    df = appendix_b.set_index(["participant_id", "run"])
    # Subject 8 has no Run 1
    assert df.loc[("sub-08", 1), APPENDIX_B_PARAMS].isna().all()
    assert "no Run 1" in df.loc[("sub-08", 1), "note"]
    # Subject 5: two complete rows, two further runs with only the HOR gain
    s5 = df.loc["sub-05"]
    assert s5.loc[[1, 3], APPENDIX_B_PARAMS].notna().all().all()
    assert s5.loc[2, "G_HOR"] == 24.18 and s5.loc[4, "G_HOR"] == 20.81
    rest = [c for c in APPENDIX_B_PARAMS if c != "G_HOR"]
    assert s5.loc[[2, 4], rest].isna().all().all()
    assert s5.note.str.contains("damaged").all()
    # nothing else is missing, and every NA is explained
    missing = df[APPENDIX_B_PARAMS].isna().any(axis=1)
    assert set(missing[missing].index) == {("sub-08", 1), ("sub-05", 2), ("sub-05", 4)}
    assert df.loc[missing, "note"].str.len().gt(0).all()


def test_appendix_b_spot_values(appendix_b):
    df = appendix_b.set_index(["participant_id", "run"])
    assert df.loc[("sub-01", 1), APPENDIX_B_PARAMS].tolist() == [
        28.97, 25.62, 5.08, 4.88, 0.67, 0.77, 0.10, 0.06]
    assert df.loc[("sub-05", 3), "omega_HOR"] == 10.52
    assert df.loc[("sub-18", 4), "G_VER"] == 20.58


@pytest.mark.skipif(not SEED.exists(), reason="thesis text not present next to the repository")
def test_appendix_b_matches_seed_rows(appendix_b):
    """Every complete 'Run N' line of Appendix B in the seed, cleaned of OCR junk, is a row here."""
    lines = SEED.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.strip() == "Appendix B")
    end = next(i for i, line in enumerate(lines) if line.strip() == "Appendix C")
    df = appendix_b.set_index(["participant_id", "run"])
    subject, checked = None, 0
    for line in lines[start:end]:
        m = re.match(r"Table B-(\d+)", line)
        if m:
            subject = int(m.group(1))
            continue
        m = re.match(r"Run (\d)\s+(.*)", line)
        if not m or subject == 5:
            continue
        rest = re.sub(r"(\d+\.\d)\s+\d(\d)\b", r"\g<1>\2", m.group(2))  # Subject 12 '7.1 14'
        numbers = [float(x) for x in re.findall(r"\d+\.\d{2}", rest)]
        if not numbers:
            continue
        assert df.loc[(f"sub-{subject:02d}", int(m.group(1))), APPENDIX_B_PARAMS].tolist() == (
            numbers), line
        checked += 1
    assert checked == 18 * 4 - 4 - 1  # all but Subject 5 and Subject 8 Run 1


# --------------------------------------------------------------------------- Table 3 from Appendix B


def test_table3_rederived_from_appendix_b(appendix_b):
    """Re-derive Table 3 (relative spread of the SA parameters) from Appendix B.

    SA parameters are the mean of each participant's runs per condition (NA ignored); the
    relative spread is SD / mean across the 18 participants, in %, with ddof = 1.

    Observed (re-derived vs Table 3, percentage points):
        HOR: G 19.31 vs 19.27 (+0.04), omega 14.66 vs 13.08 (+1.58),
             zeta 17.84 vs 18.19 (-0.35), tau 11.46 vs 11.71 (-0.25)
        VER: G 26.32 vs 25.42 (+0.90), omega 24.16 vs 22.18 (+1.98),
             zeta 16.33 vs 16.63 (-0.30), tau 16.32 vs 15.25 (+1.07)
    (ddof = 0 gives 18.77, 14.24, 17.34, 11.14 / 25.58, 23.48, 15.87, 15.86: not closer overall.)

    Likely reasons: Appendix B prints every estimate rounded to two decimals, which for tau
    (0.04-0.13 s) is a 4-12 % rounding of each value; Subject 5's table is damaged, so its SA
    values rest on two complete runs (and four HOR gains) instead of four runs - Subject 5 is
    also the outlier in omega (HOR 9.8, VER 12.4 rad/s, the VER run 1 estimate at the 15 rad/s
    bound), which is where the largest differences are; Subject 8 has three runs only.
    """
    df = appendix_b.copy()
    sa = df.groupby("participant_id")[APPENDIX_B_PARAMS].mean()  # NaN skipped
    assert len(sa) == 18 and sa.notna().all().all()
    spread = sa.std(ddof=1) / sa.mean() * 100
    table3 = read("table3_relative_spread.tsv")
    for row in table3.itertuples():
        derived = spread[f"{row.parameter}_{row.condition}"]
        assert derived == pytest.approx(row.relative_spread_pct, abs=3.0), (
            row.condition, row.parameter, derived, row.relative_spread_pct)


def test_fig12_medians_consistent_with_appendix_b(appendix_b):
    """The medians quoted for Fig. 12 agree with the SA parameters of Appendix B."""
    sa = appendix_b.groupby("participant_id")[APPENDIX_B_PARAMS].mean()
    med = sa.median()
    assert med["omega_HOR"] == pytest.approx(7, abs=0.5)
    assert med["omega_VER"] == pytest.approx(7, abs=0.5)
    assert med["zeta_HOR"] == pytest.approx(0.7, abs=0.05)
    assert med["zeta_VER"] == pytest.approx(0.9, abs=0.05)
    assert med["tau_HOR"] - med["tau_VER"] == pytest.approx(0.03, abs=0.005)


# --------------------------------------------------------------------------- reported values


RELATIONS = {"=", "≈", ">", "≥", "range"}


def test_reported_values():
    df = read("reported_values.tsv")
    assert_columns(df, ["quantity", "condition", "model", "value", "value_low", "value_high",
                        "unit", "relation", "source", "quote"])
    assert df.quantity.str.fullmatch(r"[a-z0-9_]+").all()
    assert set(df.condition) <= {"HOR", "VER", "both", "-", "C1", "C2", "C3", "C4"}
    assert set(df.model) <= {"SA", "OSFA", "off", "run", "-"}
    assert set(df.relation) <= RELATIONS
    assert not df.duplicated(["quantity", "condition", "model", "source"]).any()
    ranges = df.relation == "range"
    assert df.loc[ranges, "value"].isna().all()
    assert (df.loc[ranges, "value_low"] < df.loc[ranges, "value_high"]).all()
    assert df.loc[~ranges, "value"].notna().all()
    assert df.loc[~ranges, ["value_low", "value_high"]].isna().all().all()
    assert df.quote.str.len().gt(0).all()
    idx = df.set_index(["quantity", "condition", "model", "source"]).value
    f14 = "Part I, Section IV.B (Fig. 14)"
    assert idx["pursuit_reduction_median_pct", "HOR", "SA", f14] == 90
    assert idx["pursuit_reduction_median_pct", "VER", "OSFA", f14] == 85
    assert idx["gain_sweep_optimal_gain", "HOR", "OSFA", "Part I, Section IV.C.2 (Fig. 18)"] == 5


def test_hypotheses_verdicts():
    df = read("hypotheses_verdicts.tsv")
    assert_columns(df, ["hypothesis", "condition", "verdict", "statement", "source", "quote"])
    assert dict(zip(df.hypothesis, df.verdict, strict=True)) == {
        "H1": "accepted", "H2": "partially accepted", "H3": "accepted"}
    for row in df.itertuples():
        assert row.verdict in row.quote


@pytest.mark.skipif(not SEED.exists(), reason="thesis text not present next to the repository")
@pytest.mark.parametrize("name", ["reported_values.tsv", "hypotheses_verdicts.tsv"])
def test_quotes_are_verbatim(name):
    text = re.sub(r"\s+", " ", SEED.read_text())
    for quote in read(name).quote:
        assert re.sub(r"\s+", " ", quote) in text, quote
