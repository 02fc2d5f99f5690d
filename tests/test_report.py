"""bdft.report: formatting, summaries, the rendered page; and the page in a headless browser.

The browser tests render ``index.html`` in Debian's chromium (selenium + chromedriver) and fail
on a broken image, a console error or a missing section. They skip with a visible reason when
the browser is not installed (``.ci/run`` installs it).
"""

from __future__ import annotations

import atexit
import functools
import io
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from bdft import report

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
SCREENSHOT_DIR = Path(os.environ.get("BDFT_SCREENSHOT_DIR", "results/test-screenshots"))
REQUIRED_IDS = ("scorecard", "provenance") + report.SECTION_IDS

CONFIG = {
    "cohorts": {"fake": {"simulate": {"design": "khoshnewiszadeh2020", "seed": 11,
                                      "n_participants": 3}}},
    "run_cohorts": ["fake"],
    "on_invalid_run": "exclude",
    "conditions": {"HOR": {"motion_axis": "y"}, "VER": {"motion_axis": "z"}},
    "fit": {"low_vaf_pct": 70.0, "bound_tolerance": 0.001},
    "model": {"structure": "gain_msd_delay", "structures": {"gain_msd_delay": {
        "parameters": ["G", "omega", "zeta", "tau"], "lower": [0, 0, 0, 0],
        "upper": [35, 15, 2, 2], "initial": [20, 6, 0.6, 0.1]}}},
    "stats": {"alpha": 0.05},
}


# --------------------------------------------------------------------------------------------
# Fixture tables: a fake cohort with the columns of spec section 4 and ARCHITECTURE.md
# --------------------------------------------------------------------------------------------


@functools.cache  # the same bytes every time: drawn once per process, not per fake cohort
def _png(title: str, seed: int, big: bool = False) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rng = np.random.default_rng(seed)
    # big: like the App. C grids (wider than their place on the page)
    fig, ax = plt.subplots(figsize=(11, 10.5) if big else (6, 3.5), dpi=100 if big else 80)
    ax.plot(np.cumsum(rng.normal(size=100)))
    ax.set_title(title)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def _write(df: pd.DataFrame, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(path, sep="\t", index=False, float_format="%.10g")


def write_fake_cohort(root: Path, cohort: str = "fake", evaluation: bool = True) -> Path:
    """Write fake stage tables and figures under ``root/results/<cohort>``; return that dir."""
    rng = np.random.default_rng(3)
    base = root / "results" / cohort
    subs = ["sub-01", "sub-02", "sub-03"]
    conds = ["HOR", "VER"]
    idx = []
    for s in subs:
        for ses, n in (("ses-1", 4), ("ses-2", 4 if evaluation else 0)):
            for c, axis in (("HOR", "y"), ("VER", "z")):
                for r in range(1, n + 1):
                    idx.append(dict(participant_id=s, session=ses, task="pursuit", axis=axis,
                                    run=r, condition=c, training=r == 1, status="ok", reason=""))
    idx[5]["status"], idx[5]["reason"] = "excluded", "time column not uniform"
    _write(pd.DataFrame(idx), base / "qc/run_index.tsv")
    _write(pd.DataFrame([dict(participant_id="sub-01", session="ses-1", run=6,
                              file="sub-01_ses-1_task-pursuit_acq-y_run-06_beh.tsv.gz",
                              reason="time column not uniform")]), base / "qc/excluded_runs.tsv")
    runs = []
    for s in subs:
        for c in conds:
            for r in range(2, 5):
                runs.append(dict(participant_id=s, session="ses-1", run=r, condition=c,
                                 G=rng.uniform(15, 35), omega=rng.uniform(5, 8),
                                 zeta=rng.uniform(0.5, 1.0), tau=rng.uniform(0.05, 0.1),
                                 vaf=rng.uniform(60, 97)))
    rp = pd.DataFrame(runs)
    _write(rp, base / "identification/run_parameters.tsv")
    for s in subs:
        f = rp[rp.participant_id == s].copy()
        for p in ("G", "omega", "zeta", "tau"):
            f[f"se_{p}"] = 0.1
            f[f"at_bound_{p}"] = False
        f.loc[f.index[0], "G"] = 35.0
        f.loc[f.index[0], "at_bound_G"] = True
        _write(f, base / f"identification/participants/{s}_fits.tsv")
    mv = []
    for row in runs:
        for m, d in (("run", 0), ("SA", -2), ("OSFA", -6)):
            mv.append(dict(participant_id=row["participant_id"], session="ses-1", run=row["run"],
                           condition=row["condition"], model=m, vaf=row["vaf"] + d))
    _write(pd.DataFrame(mv), base / "identification/model_vaf.tsv")
    models = rp.groupby(["participant_id", "condition"])[["G", "omega", "zeta", "tau"]].mean()
    models = models.reset_index().assign(level="SA")
    osfa = models.groupby("condition")[["G", "omega", "zeta", "tau"]].mean().reset_index()
    osfa = osfa.assign(level="OSFA", participant_id="all")
    _write(pd.concat([models, osfa]), base / "identification/models.tsv")
    _write(pd.DataFrame([dict(condition=c, parameter=p, relative_spread_pct=rng.uniform(10, 25))
                         for c in conds for p in ("G", "omega", "zeta", "tau")]),
           base / "identification/relative_spread.tsv")
    figs = {"identification": ["vaf_by_model", "parameters",
                               *[f"bode/{c}/{s}" for c in conds for s in subs]],
            "stats": [f"{n}_{c}" for n in ("bdft_identification", "bdft_evaluation",
                                           "parameters", "session_change") for c in conds]}
    if evaluation:
        figs["cancellation"] = [f"{c}/{n}" for c in conds for n in (
            "psd", "reduction", "bdft_sessions", "delay", "cross_run", "step_trace",
            "endpoint_sd", "gain_sweep")]
        _write(pd.DataFrame([dict(condition=c, G_opt=g, sd_opt_mm=3.08, sd_off_mm=3.5,
                                  change_vs_off_pct=-12.0)
                             for c, g in (("HOR", 5.5), ("VER", 3.0))]),
               base / "cancellation/gain_optimum.tsv")
        _write(pd.DataFrame([dict(condition=c, model=m, reduction_pct=80.0)
                             for c in conds for m in ("SA", "OSFA")]),
               base / "cancellation/cross_run_mean.tsv")
        pu = []
        for s in subs:
            for c in conds:
                for r in range(2, 5):
                    for m, mu in (("SA", 90), ("OSFA", 86)):
                        pu.append(dict(participant_id=s, session="ses-2", run=r, condition=c,
                                       model=m, reduction_pct=mu + rng.normal(0, 3),
                                       bdft_ratio_pct=rng.uniform(2, 10)))
        _write(pd.DataFrame(pu), base / "cancellation/pursuit.tsv")
        st = []
        for s in subs:
            for c in conds:
                for e in range(1, 5):
                    for k, mu in (("nomotion", 1.5), ("off", 3.5), ("SA", 7), ("OSFA", 7.2)):
                        st.append(dict(participant_id=s, run=2, condition=c, endpoint=e,
                                       cancellation=k, sd_mm=mu + rng.normal(0, 0.3)))
        _write(pd.DataFrame(st), base / "cancellation/step_endpoints.tsv")
        gs = [dict(condition=c, G=g, sd_mm=3.5 - 0.4 * np.sin(np.pi * g / 20) + g * 0.05)
              for c in conds for g in np.linspace(0, 30, 11)]
        _write(pd.DataFrame(gs), base / "cancellation/gain_sweep.tsv")
        _write(pd.DataFrame([dict(condition="HOR", model="SA", delay_ms=d, reduction_pct=90 - abs(d) / 2)
                             for d in (-20, 0, 20)]), base / "cancellation/delay_sensitivity.tsv")
        hyp = [dict(hypothesis=h, condition=c, model="SA", estimand="median", estimate=e,
                    ci_low=e - 2, ci_high=e + 2, p_value=p, verdict=v, test="wilcoxon",
                    alternative="greater", statistic=12.0, n=3, shapiro_p=0.5,
                    assumptions="symmetric differences", detail="")
               for h, e, p, v in (("H1", 90.1, 0.2, "accepted"), ("H2", 3.5, 0.0004, "accepted"),
                                  ("H3", 2.1, 0.01, "accepted"))
               for c in [*conds, "both"]]
        _write(pd.DataFrame(hyp), base / "stats/hypotheses.tsv")
        _write(pd.DataFrame([dict(term="model[T.SA]", estimate=3.4, se=0.8, p_value=1e-5)]),
               base / "stats/mixed_model.tsv")
        _write(pd.DataFrame([dict(participant_id=s, condition=c, days=7, change_pct=1.0)
                             for s in subs for c in conds]), base / "stats/session_change.tsv")
    _write(pd.DataFrame([dict(analysis="table4", session="ses-1", condition=c,
                              x="bdft_identification_pct", y=y, n=3, r=0.7, p_value=0.03,
                              ci_low=0.1, ci_high=0.9, p_holm=0.2, significant_holm=False,
                              reason="")
                         for c in conds for y in ("G", "tau")]), base / "stats/correlations.tsv")
    _write(pd.DataFrame([dict(condition=c, parameter=p, bias_pct=0.5, rmse_rel_pct=4.0)
                         for c in conds for p in ("G", "tau")]),
           base / "validation/recovery_summary.tsv")
    for stage, names in figs.items():
        for i, n in enumerate(names):
            f = base / stage / "figures" / f"{n}.png"
            f.parent.mkdir(parents=True, exist_ok=True)
            f.write_bytes(_png(n, i, big=n.startswith("parameters_")))
    return base


def write_fake_paper(directory: Path) -> Path:
    """A few thesis tables in the schema of resources/paper/README.md."""
    directory.mkdir(parents=True, exist_ok=True)
    _write(pd.DataFrame([dict(condition=c, parameter=p, relative_spread_pct=v, source="Table 3")
                         for c, vals in (("HOR", (19.27, 13.08, 18.19, 11.71)),
                                         ("VER", (25.42, 22.18, 16.63, 15.25)))
                         for p, v in zip(("G", "omega", "zeta", "tau"), vals, strict=True)]),
           directory / "table3_relative_spread.tsv")
    na = float("nan")
    _write(pd.DataFrame([
        dict(quantity="pursuit_reduction_median_pct", condition="HOR", model="SA", value=90.0,
             value_low=na, value_high=na, unit="%", relation="=", source="IV.B", quote="q"),
        dict(quantity="pursuit_reduction_median_pct", condition="VER", model="OSFA", value=85.0,
             value_low=na, value_high=na, unit="%", relation="=", source="IV.B", quote="q"),
        dict(quantity="vaf_median_pct", condition="both", model="SA", value=90.0,
             value_low=na, value_high=na, unit="%", relation=">", source="IV.A.1", quote="q"),
        dict(quantity="vaf_median_pct", condition="both", model="OSFA", value=na,
             value_low=85, value_high=90, unit="%", relation="range", source="IV.A.1", quote="q"),
    ]), directory / "reported_values.tsv")
    _write(pd.DataFrame([dict(row_variable="fd_variance_share", column_variable="G",
                              condition=c, r=r, source="Table 4")
                         for c, r in (("HOR", 0.77), ("VER", 0.67))]),
           directory / "table4_correlations.tsv")
    _write(pd.DataFrame([dict(hypothesis=h, condition="both", verdict=v, source="V")
                         for h, v in (("H1", "accepted"), ("H2", "partially accepted"),
                                      ("H3", "accepted"))]),
           directory / "hypotheses_verdicts.tsv")
    return directory


def fake_context(tmp_path: Path, evaluation: bool = True, paper: bool = True,
                 page_dir: Path | None = None) -> report.ReportContext:
    base = write_fake_cohort(tmp_path, evaluation=evaluation)
    paths = {str(p.relative_to(base).with_suffix("")): p for p in base.rglob("*.tsv")}
    paths.pop("identification/participants/sub-01_fits", None)
    paths = {k: v for k, v in paths.items() if "/participants/" not in k}
    paths["identification/fits"] = sorted(base.glob("identification/participants/*_fits.tsv"))
    config = dict(CONFIG)
    return report.ReportContext(
        cohort="fake", config=config, tables=report.load_tables(paths),
        figures=report.load_figures([base / s / "figures" for s in
                                     ("identification", "cancellation", "stats")],
                                    page_dir=page_dir),
        paper=report.load_paper(write_fake_paper(tmp_path / "paper")) if paper else {},
        has_evaluation=evaluation, versions=report.software_versions(),
        generated=report.report_date(environ={"SOURCE_DATE_EPOCH": "1700000000"}),
        config_digest=report.config_digest(config),
    )


# --------------------------------------------------------------------------------------------
# Unit tests
# --------------------------------------------------------------------------------------------


def test_fmt_value_decimals_and_specials():
    assert report.fmt_value(float("nan")) == "–"
    assert report.fmt_value(0.00001, "p_value") == "< 0.001"
    assert report.fmt_value(0.04321, "p_value") == "0.043"
    assert report.fmt_value(19.2678, "G") == "19.27"
    assert report.fmt_value(0.07777, "tau") == "0.078"
    assert report.fmt_value(91.234, "vaf") == "91.2"
    assert report.fmt_value(4.0, "run") == "4"
    assert report.fmt_value(True) == "yes"
    assert report.fmt_value(np.int64(3)) == "3"


def test_table_html_escapes_and_marks_numbers():
    df = pd.DataFrame({"participant_id": ["<sub-01>&"], "G": [1.23456]})
    out = report.table_html(df, paper_columns=["G"])
    assert "&lt;sub-01&gt;&amp;" in out and "<sub-01>" not in out
    assert 'class="num paper"' in out and "1.23" in out
    assert "G [mm/(m/s²)]" in out


def test_table_html_truncates_with_note():
    out = report.table_html(pd.DataFrame({"x": range(10)}), max_rows=3)
    assert out.count("<tr>") == 4 and "7 more rows" in out


def test_config_digest_is_canonical():
    a = {"b": 1, "a": {"y": [1, 2], "x": "s"}}
    b = {"a": {"x": "s", "y": [1, 2]}, "b": 1}
    assert report.config_digest(a) == report.config_digest(b)
    assert report.config_digest(a) != report.config_digest({**a, "b": 2})
    assert re.fullmatch(r"[0-9a-f]{64}", report.config_digest(a))


def test_report_date_prefers_source_date_epoch():
    assert report.report_date(environ={"SOURCE_DATE_EPOCH": "0"}) == "1970-01-01 00:00 UTC"
    assert report.report_date(environ={"SOURCE_DATE_EPOCH": "86400"}) == "1970-01-02 00:00 UTC"
    now = report.report_date(environ={})
    assert now.endswith(" UTC") and now[:2] == "20"


def test_software_versions_lists_every_declared_dependency():
    from importlib import metadata

    v = report.software_versions()
    assert {"python", "bdft", "numpy", "scipy", "pandas", "statsmodels", "matplotlib",
            "seaborn", "jinja2", "snakemake", "jsonschema", "pyyaml"} <= set(v)
    assert v["bdft"] == metadata.version("bdft-repro")  # the version of pyproject.toml
    assert v["matplotlib"] == metadata.version("matplotlib")
    assert "not installed" not in v.values()


def test_fits_at_bound_and_low_vaf():
    fits = pd.DataFrame({"participant_id": ["sub-01", "sub-02"], "session": ["ses-1"] * 2,
                         "run": [1, 2], "condition": ["HOR", "VER"], "G": [35.0, 20.0],
                         "tau": [0.1, 0.0], "vaf": [80.0, 50.0],
                         "at_bound_G": [True, False], "at_bound_tau": ["False", "True"]})
    b = report.fits_at_bound(fits)
    assert list(b["at bound"]) == ["G", "tau"] and "G = 35.00" in b["values"].iloc[0]
    low = report.low_vaf_runs(fits, 70.0)
    assert list(low["participant_id"]) == ["sub-02"]
    assert report.fits_at_bound(fits.drop(columns=["at_bound_G", "at_bound_tau"])).empty


def test_design_table_counts():
    idx = pd.DataFrame({"participant_id": ["sub-01"] * 3, "session": ["ses-1"] * 3,
                        "task": ["pursuit"] * 3, "condition": ["HOR"] * 3,
                        "training": [True, False, False], "status": ["ok", "ok", "excluded"]})
    d = report.design_table(idx).iloc[0]
    assert (d["analysed runs"], d["training runs"], d["excluded runs"]) == (1, 1, 1)


def test_gain_sweep_optimum():
    sweep = pd.DataFrame({"condition": ["HOR"] * 4, "G": [0.0, 5.0, 10.0, 20.0],
                          "sd_mm": [4.0, 3.5, 3.8, 6.0]})
    o = report.gain_sweep_optimum(sweep).iloc[0]
    assert o["G"] == 5.0 and o["decrease_pct"] == pytest.approx(12.5)


def test_compare_wide_paper_table_and_missing():
    cohort = pd.DataFrame({"condition": ["HOR", "VER"], "parameter": ["G", "G"],
                           "relative_spread_pct": [20.0, 30.0]})
    paper = pd.DataFrame({"condition": ["HOR"], "G": [19.27], "source": ["Table 3"]})
    out = report.compare(cohort, paper, ["condition", "parameter"], "relative_spread_pct", "t")
    assert list(out["t"]) == ["19.27", report.NOT_STATED]  # the table has no VER row
    none = report.compare(cohort, None, ["condition"], "x", "t")
    assert set(none["t"]) == {report.NOT_TRANSCRIBED}


def test_paper_value_lookup():
    na = float("nan")
    df = pd.DataFrame({"quantity": ["vaf_median_pct", "vaf_median_pct", "x_pct", "x_pct"],
                       "condition": ["both", "both", "both", "VER"],
                       "model": ["SA", "OSFA", "-", "-"], "value": [90.0, na, 7.0, 8.0],
                       "value_low": [na, 85, na, na], "value_high": [na, 90, na, na],
                       "relation": [">", "range", "≈", "="], "source": ["a"] * 4})
    assert report.paper_value(df, "vaf_median_pct", "HOR", "SA") == "> 90"
    assert report.paper_value(df, "vaf_median_pct", "VER", "OSFA") == "85–90"
    assert report.paper_value(df, "x_pct", "HOR") == "≈ 7"
    assert report.paper_value(df, "x_pct", "VER") == "8"  # the condition's own row wins
    assert report.paper_value(df, "vaf_median_pct", "HOR", "run") == report.EXTENSION
    assert report.paper_value(df, "vaf_median_pct", "HOR", "adaptive") == report.EXTENSION
    assert report.paper_value(df, "zeta_median", "HOR", "SA") == report.NOT_STATED
    assert report.paper_value(None, "x") == report.NOT_TRANSCRIBED


def test_appendix_b_summary_wide():
    df = pd.DataFrame({"subject": [1, 1], "run": [1, 2], "G_HOR": [20.0, 30.0],
                       "w_VER": [5.0, np.nan]})
    s = report.appendix_b_summary(df).set_index(["condition", "parameter"])
    assert s.loc[("HOR", "G"), "median"] == 25.0 and s.loc[("VER", "omega"), "n"] == 1


def test_figure_section_assignment():
    assert report.figure_section("identification", "gain.png") == "identification"
    assert report.figure_section("cancellation", "gain_sweep_HOR.png") == "gain-sweep"
    assert report.figure_section("cancellation", "step_trace.png") == "step"
    assert report.figure_section("cancellation", "psd.png") == "pursuit"
    assert report.figure_section("stats", "h2_mixed.png") == "hypotheses"
    assert report.figure_section("stats", "scatter_C1.png") == "between-subject"
    assert report.figure_section("cancellation", "HOR/endpoint_sd.png") == "step"


def test_figure_names_and_captions(tmp_path):
    for rel in ("cancellation/figures/VER/psd.png", "cancellation/figures/HOR/psd.png",
                "stats/figures/session_change_HOR.png", "identification/figures/vaf.png"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_bytes(b"png")
    figs = report.load_figures([tmp_path / s / "figures" for s in
                                ("cancellation", "stats", "identification")])
    assert [f.name for f in figs["pursuit"]] == ["HOR/psd.png", "VER/psd.png"]
    assert [f.name for f in figs["between-subject"]] == ["session_change_HOR.png"]
    assert figs["pursuit"][0].read() == b"png" and figs["pursuit"][0].href == ""
    assert report.figure_caption("HOR/psd.png").startswith("Fig. 13")
    assert report.figure_caption("HOR/psd.png").endswith("(HOR)")
    assert report.figure_caption("session_change_VER.png").endswith("(VER)")
    assert report.figure_caption("my_plot.png") == "my plot"
    assert report.figure_caption("bode/VER/sub-02.png").endswith("sub-02 (VER)")


def test_per_participant_figures_go_to_the_gallery(tmp_path):
    for rel in ("identification/figures/vaf.png", "identification/figures/bode/HOR/sub-01.png",
                "identification/figures/bode/VER/sub-01.png",
                "identification/figures/bode/HOR/sub-01.svg"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_bytes(b"png")
    page = tmp_path / "report"
    figs = report.load_figures([tmp_path / "identification" / "figures"], page_dir=page)
    by_name = {f.name: f for f in figs["identification"]}
    # per-participant figures are not inlined, only linked; no file is read while loading
    assert not by_name["bode/HOR/sub-01.png"].inline and by_name["vaf.png"].inline
    assert by_name["vaf.png"].png is None and by_name["vaf.png"].read() == b"png"
    assert by_name["bode/HOR/sub-01.png"].href == "../identification/figures/bode/HOR/sub-01.png"
    assert by_name["bode/HOR/sub-01.png"].svg == "../identification/figures/bode/HOR/sub-01.svg"
    assert by_name["bode/VER/sub-01.png"].svg == ""
    out = report.figures_html(figs["identification"], "identification")
    assert out.count("<figure") == 1 and "sub-01" not in out
    assert 'href="gallery.html#identification-bode"' in out and "(2)" in out
    ctx = report.ReportContext(cohort="c", config={}, figures=figs)
    gallery = report.render_gallery(ctx)
    assert 'id="identification-bode"' in gallery and gallery.count("<figure") == 2
    assert 'src="../identification/figures/bode/HOR/sub-01.png"' in gallery
    assert 'loading="lazy"' in gallery and 'href="index.html"' in gallery
    assert 'href="../identification/figures/bode/HOR/sub-01.svg"' in gallery


def test_render_report_sections_images_and_determinism(tmp_path):
    ctx = fake_context(tmp_path)
    html_text = report.render_report(ctx)
    for sid in REQUIRED_IDS:
        assert f'<section id="{sid}">' in html_text
    assert html_text.count("data:image/png;base64,") == 26  # the 6 Bode plots are not inlined
    assert "bode/HOR/sub-01" not in html_text and "gallery.html#identification-bode" in html_text
    assert not re.search(r'<img[^>]+src="(?!data:)', html_text)
    assert "<script" not in html_text and "http://" not in html_text
    assert "https://" not in html_text
    assert report.PAPER_LABEL in html_text and "19.27" in html_text  # Table 3, as printed
    assert "&gt; 90" in html_text and "85–90" in html_text  # thesis VAF with its relation
    assert "0.77" in html_text  # Table 4 r
    assert "partially accepted" in html_text  # thesis verdict of H2
    assert "time column not uniform" in html_text  # excluded run listed
    assert "Fits at a bound" in html_text and "G = 35.00" in html_text
    assert "Simulator check" in html_text
    assert "1 run(s) have a parameter at a bound" not in html_text  # three fits at the bound
    assert "3 run(s) have a parameter at a bound" in html_text
    assert report.render_report(fake_context(tmp_path / "again")) == html_text
    # the scorecard is the first section, the navigation follows the page order
    ids = re.findall(r'<section id="([^"]+)"', html_text)
    assert ids[0] == "scorecard"
    nav = re.findall(r'<nav>(.*?)</nav>', html_text, re.S)[0]
    order = re.findall(r'href="#([^"]+)"', nav)
    page_order = re.findall(r'<(?:section|div class="validation") id="([^"]+)"', html_text)
    assert order == page_order


def test_render_without_evaluation_or_paper(tmp_path):
    ctx = fake_context(tmp_path, evaluation=False, paper=False)
    html_text = report.render_report(ctx)
    assert html_text.count(report.SKIPPED_NO_EVALUATION) >= 4
    assert report.NOT_TRANSCRIBED in html_text
    for sid in REQUIRED_IDS:
        assert f'id="{sid}"' in html_text


def test_render_with_the_repository_paper_tables(tmp_path):
    paper_dir = Path(__file__).resolve().parents[1] / "resources" / "paper"
    if not (paper_dir / "reported_values.tsv").exists():
        pytest.skip("resources/paper/reported_values.tsv not in this checkout")
    ctx = fake_context(tmp_path)
    ctx.paper = report.load_paper(paper_dir)
    html_text = report.render_report(ctx)
    assert "19.27" in html_text and "&gt; 90" in html_text and "0.77" in html_text
    assert "partially accepted" in html_text
    assert "Appendix B" in html_text


def test_write_report_streams_the_same_page(tmp_path):
    ctx = fake_context(tmp_path)
    out = tmp_path / "index.html"
    size = report.write_report(ctx, out)
    text = out.read_text(encoding="utf-8")
    assert text == report.render_report(ctx) and size == len(text.encode("utf-8"))
    assert text.count("data:image/png;base64,") == 26


def test_render_with_no_tables_at_all():
    ctx = report.ReportContext(cohort="empty", config={"cohorts": {"empty": {"raw_dir": "/x"}}})
    html_text = report.render_report(ctx)
    assert "raw logs in /x" in html_text and "not available" in html_text


# --------------------------------------------------------------------------------------------
# Headless browser
# --------------------------------------------------------------------------------------------


_BROWSER = []


def _browser():
    """This process's headless chromium, started at the first page and shared by the later
    ones (a start costs about a CPU-second); it quits when the process ends."""
    if not _BROWSER:
        webdriver = pytest.importorskip("selenium.webdriver")
        from selenium.webdriver.chrome.service import Service

        opts = webdriver.ChromeOptions()
        for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--disable-dev-shm-usage", "--window-size=1280,1000",
                  "--hide-scrollbars"):
            opts.add_argument(a)
        opts.binary_location = str(CHROMIUM)
        opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
        _BROWSER.append(webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=opts))
        atexit.register(_BROWSER[0].quit)
    return _BROWSER[0]


def _wait_for_images(driver, timeout_s: float = 10.0) -> None:
    """Load every image now (lazy thumbnails included) and wait until each has loaded or failed:
    a lazily loaded image not yet fetched is not broken, only late."""
    import time

    driver.execute_script("document.querySelectorAll('img').forEach(i => i.loading = 'eager')")
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not driver.execute_script(
            "return [...document.images].every(i => i.complete)"):
        time.sleep(0.05)


def browser_check(page: Path, screenshot: Path, width: int = 1280) -> dict:
    """Open ``page`` in headless chromium (a window ``width`` px wide); return broken images,
    console errors, section ids, the page's height, its first visible text, the rows of the
    tables in view (not in a closed ``<details>``) and, per image in view, its smallest text
    on screen [px] (the PNG's smallest text scaled to the size shown).

    Saves a full-page screenshot to ``screenshot``. Skips when chromium is not installed.
    """
    missing = [str(p) for p in (CHROMIUM, CHROMEDRIVER) if not p.exists()]
    if missing:
        pytest.skip(f"chromium not installed: {', '.join(missing)} missing "
                    "(apt-get install chromium chromium-driver)")
    driver = _browser()
    driver.set_window_size(width, 1000)
    try:
        driver.get(page.resolve().as_uri())
        _wait_for_images(driver)
        result = {
            "broken": driver.execute_script(
                "return [...document.images].filter(i => !(i.complete && i.naturalWidth > 0))"
                ".map(i => i.src.slice(0, 60))"),
            "n_images": driver.execute_script("return document.images.length"),
            "ids": driver.execute_script(
                "return [...document.querySelectorAll('section[id]')].map(s => s.id)"),
            "external": driver.execute_script(
                "return performance.getEntriesByType('resource').map(e => e.name)"
                ".filter(n => !n.startsWith('data:'))"),
            "console": [e for e in driver.get_log("browser") if e.get("level") == "SEVERE"],
            "overflow": driver.execute_script(
                "return document.documentElement.scrollWidth > window.innerWidth + 1"),
            "text": driver.execute_script("return document.body.innerText"),
            "table_rows": driver.execute_script(
                "return [...document.querySelectorAll('table')]"
                ".filter(t => !t.closest('details:not([open])'))"
                ".map(t => t.tBodies.length ? t.tBodies[0].rows.length : t.rows.length)"),
            "image_text_px": driver.execute_script(
                "return [...document.images].filter(i => !i.closest('details:not([open])')"
                " && i.dataset.minTextPx).map(i => [i.alt, parseFloat(i.dataset.minTextPx)"
                " * i.clientWidth / i.naturalWidth])"),
        }
        height = driver.execute_script("return document.documentElement.scrollHeight")
        result["height"] = int(height)
        driver.set_window_size(width, min(int(height) + 50, 30000))
        screenshot.parent.mkdir(parents=True, exist_ok=True)
        driver.save_screenshot(str(screenshot))
        return result
    finally:
        driver.get("about:blank")
        driver.get_log("browser")  # this page's messages stay with it


def assert_reads_well(result: dict, expect_images: int | None = None) -> None:
    assert not result["broken"], f"broken images: {result['broken']}"
    assert not result["console"], f"console errors: {result['console']}"
    assert not result["external"], f"external requests: {result['external']}"
    missing = [s for s in REQUIRED_IDS if s not in result["ids"]]
    assert not missing, f"missing sections: {missing}"
    assert not result["overflow"], "page wider than the window (horizontal scrolling)"
    if expect_images is not None:
        assert result["n_images"] == expect_images


@pytest.mark.browser
def test_fixture_report_in_browser(tmp_path):
    page = tmp_path / "index.html"
    page.write_text(report.render_report(fake_context(tmp_path)), encoding="utf-8")
    shot = tmp_path / "fixture_report.png"
    result = browser_check(page, shot)
    assert_reads_well(result, expect_images=26)
    assert shot.stat().st_size > 10_000
    SCREENSHOT_DIR.mkdir(parents=True, exist_ok=True)
    shutil.copy(shot, SCREENSHOT_DIR / "fixture_report.png")


@pytest.mark.slow
@pytest.mark.browser
def test_tiny_workflow_report_in_browser(tiny_workflow, tmp_path):
    """The checks of a reader, at 1400 px, on the report folder copied alone: the cohort
    said to be simulated on the first screen, at most 15,000 px, no table in view over 30
    rows, every figure's smallest text at least 9 px on screen, and every image of the page
    and of the gallery there."""
    folder = tiny_workflow / "results" / "tiny" / "report"
    assert (folder / "index.html").exists(), "the tiny workflow wrote no report/index.html"
    alone = tmp_path / "elsewhere" / "report"
    shutil.copytree(folder, alone)
    shot = tmp_path / "tiny_report.png"
    result = browser_check(alone / "index.html", shot, width=1400)
    assert_reads_well(result)
    assert result["n_images"] > 0, "the tiny workflow's report has no figures"
    assert "Simulated cohort" in result["text"][:3000]
    assert result["height"] <= 15_000, result["height"]
    assert max(result["table_rows"]) <= report.MAX_INLINE_ROWS, result["table_rows"]
    small = [(alt, round(px, 1)) for alt, px in result["image_text_px"] if px < 9.0]
    assert result["image_text_px"] and not small, small
    gallery = browser_check(alone / "gallery.html", tmp_path / "gallery.png", width=1400)
    assert gallery["n_images"] > 0 and not gallery["broken"], gallery["broken"]
    SCREENSHOT_DIR.mkdir(parents=True, exist_ok=True)
    shutil.copy(shot, SCREENSHOT_DIR / "tiny_report.png")


def test_recovery_flag_names_failures():
    rec = pd.DataFrame({"parameter": ["G", "tau"], "pass": [True, False]})
    text = report.recovery_flag(rec)["text"]
    assert "1 of 2" in text and "τ" in text and "G:" not in text
    assert report.recovery_flag(rec)["kind"] == "flag"
    ok = report.recovery_flag(rec.assign(**{"pass": True}))
    assert ok["kind"] == "p" and "PASS: all 2 parameters within their thresholds" in ok["text"]
    assert report.recovery_flag(rec.drop(columns="pass")) is None
    full = pd.DataFrame({"parameter": ["G", "omega", "all"], "unit": ["%", "%", ""],
                         "p95_abs_error": [12.4, 12.3, None], "p95_limit": [20.0, 10.0, None],
                         "coverage": [131 / 135, 0.95, None], "n_with_se": [135, 140, None],
                         "coverage_low": [0.92, 0.92, None], "coverage_high": [0.97, 0.97, None],
                         "n_gross_in_average": [0, 0, 0],
                         "pass_p95": [True, False, False], "pass_coverage": [False, True, False],
                         "pass_gross": [True, True, True], "pass": [False, False, False]})
    # the words of validation/recovery.png (bdft.validation.recovery_state)
    text = report.recovery_flag(full)["text"]
    assert text.startswith("FAIL: 2 of 2 parameters outside a threshold")
    assert "G: SE coverage 97.0 % above 92-97 %" in text
    assert "ω: 95th pct |error| 12.3 % > 10 %" in text
    with_ci = full.assign(coverage_ci_low=[0.926, 0.9, None], coverage_ci_high=[0.988, 0.97, None])
    assert ("G: SE coverage 97.0 % (95 % CI 92.6-98.8) above 92-97 %"
            in report.recovery_flag(with_ci)["text"])


def test_gross_failure_rows_list_the_failed_parameters_in_an_average():
    """One row per failed parameter of a run that entered an average; runs outside the
    averages and runs without a failure are not listed."""
    keys = {"participant_id": ["sub-01", "sub-02", "sub-03"], "session": ["ses-1"] * 3,
            "run": [13, 9, 10], "condition": ["VER", "HOR", "HOR"]}
    runs = pd.DataFrame({**keys, "gross_failure": ["omega, tau", "omega", ""],
                         "in_average": ["True", "False", "True"],
                         "omega_estimate": [15.0, 14.0, 7.0], "omega_true": [8.0, 7.0, 7.1],
                         "se_omega": [np.nan, np.nan, 0.2], "omega_z": [np.nan, np.nan, -0.5],
                         "tau_estimate": [0.12, 0.1, 0.1], "tau_true": [0.07, 0.1, 0.1],
                         "se_tau": [0.008, 0.01, 0.01], "tau_z": [4.8, 0.0, 0.0]})
    rows = report.gross_failure_rows(runs)
    assert rows[["participant_id", "parameter"]].values.tolist() == [["sub-01", "omega"],
                                                                     ["sub-01", "tau"]]
    assert rows["estimate"].tolist() == [15.0, 0.12] and rows["z"].iloc[1] == 4.8
    assert report.gross_failure_rows(runs.drop(columns="gross_failure")) is None


# --------------------------------------------------------------------------------------------
# Scorecard, verdicts, date
# --------------------------------------------------------------------------------------------


def _row(value=None, relation="=", lo=None, hi=None) -> pd.Series:
    na = float("nan")
    return pd.Series({"value": na if value is None else value, "relation": relation,
                      "value_low": na if lo is None else lo, "value_high": na if hi is None else hi})


def test_judge_rules():
    # "≈"/"=": yes within 10 %, partly within 25 %, else no
    assert report.judge(7.6, _row(7.0, "≈")) == "yes"
    assert report.judge(8.5, _row(7.0, "≈")) == "partly"
    assert report.judge(9.0, _row(7.0, "≈")) == "no"
    # ">": beyond the bound yes; within 10 % below it partly
    assert report.judge(90.1, _row(90.0, ">")) == "yes"
    assert report.judge(85.0, _row(90.0, ">")) == "partly"
    assert report.judge(80.0, _row(90.0, ">")) == "no"
    # range: inside yes; within 10 % of the nearer end partly
    assert report.judge(87.0, _row(None, "range", 85, 90)) == "yes"
    assert report.judge(92.8, _row(None, "range", 85, 90)) == "partly"
    assert report.judge(70.0, _row(None, "range", 85, 90)) == "no"
    assert report.judge(float("nan"), _row(7.0)) == "n/a" and report.judge(1.0, None) == "n/a"
    assert report.judge_r(0.70, 0.77) == "yes" and report.judge_r(0.50, 0.77) == "partly"
    assert report.judge_r(-0.05, 0.05) == "yes"  # |Δr| = 0.10: the sign of a weak r may flip
    assert report.judge_r(-0.2, 0.05) == "no"  # |Δr| = 0.25 and the other sign
    assert report.judge_verdict("accepted", "accepted") == "yes"
    assert report.judge_verdict("accepted", "partially accepted") == "partly"
    assert report.judge_verdict("rejected", "accepted") == "no"
    assert report.worst(["yes", "n/a", "partly"]) == "partly"
    assert report.worst(["n/a"]) == "n/a" and report.worst(["yes", "no"]) == "no"


def repository_paper() -> dict:
    paper_dir = Path(__file__).resolve().parents[1] / "resources" / "paper"
    if not (paper_dir / "reported_values.tsv").exists():
        pytest.skip("resources/paper/reported_values.tsv not in this checkout")
    return report.load_paper(paper_dir)


def test_scorecard_rows_against_the_repository_thesis_values(tmp_path):
    ctx = fake_context(tmp_path)
    ctx.paper = repository_paper()
    rows = {r["claim"].split(":")[0] + ":" + r["claim"].split(":")[1][:20]: r
            for r in report.scorecard_rows(ctx)}
    claims = [r["claim"] for r in report.scorecard_rows(ctx)]
    assert len(claims) == 14
    for prefix in ("H1", "H2", "H3", "Fig. 11", "Fig. 14", "Fig. 17", "Fig. 18", "Table 3",
                   "Table 4"):
        assert any(c.startswith(prefix) for c in claims), prefix
    by = {r["claim"]: r for r in report.scorecard_rows(ctx)}
    h2 = next(r for c, r in by.items() if c.startswith("H2"))
    assert (h2["thesis"], h2["cohort"], h2["outcome"]) == ("partially accepted", "accepted",
                                                           "partly")
    # fixture: gain optimum HOR 5.5 (thesis 5: +10 % -> yes), VER 3.0 (thesis 3: yes)
    g = next(r for c, r in by.items() if c.startswith("Fig. 18: optimal"))
    assert g["cohort"] == "HOR 5.5, VER 3.0 mm/(m/s²)" and g["outcome"] == "yes"
    # the decrease is 12 % in both conditions of the fixture, as in the thesis
    d = next(r for c, r in by.items() if c.startswith("Fig. 18: decrease"))
    assert d["outcome"] == "yes" and "HOR 12.0 %" in d["cohort"]
    # Table 4: fixture r = 0.7 for share ~ G in both conditions vs 0.77 / 0.67
    t4 = next(r for c, r in by.items() if c.startswith("Table 4"))
    assert t4["cohort"] == "HOR r = 0.70, VER r = 0.70" and t4["outcome"] == "yes"
    # the HOR ratio: the Discussion says 5, Fig. 17's text 7 / 3.5 = 2: noted
    ratio = next(r for c, r in by.items() if c.startswith("Fig. 17 / Discussion"))
    assert "contradicts itself" in ratio["note"] and "(ratio 2.0)" in ratio["note"]
    assert rows  # keys built


def test_scorecard_without_evaluation(tmp_path):
    ctx = fake_context(tmp_path, evaluation=False)
    rows = report.scorecard_rows(ctx)
    skipped = [r for r in rows if r["cohort"] == report.SKIPPED_NO_EVALUATION]
    assert len(skipped) == 3 and {r["outcome"] for r in skipped} == {"n/a"}
    assert next(r for r in rows if r["claim"].startswith("H1"))["outcome"] == "not tested"


def test_verdicts_name_their_statistic_and_match_the_table(tmp_path):
    ctx = fake_context(tmp_path)
    ctx.paper = repository_paper()
    html_text = report.render_report(ctx)
    verdicts = re.findall(r'<p class="verdict[^"]*">Verdict: (.*?)</p>', html_text, re.S)
    for v in verdicts:
        for m in re.finditer(r"median", v):
            tail = v[m.start():m.start() + 60]
            assert re.match(r"median (VAF over runs|of participant means|of participant × "
                            r"endpoint means)", tail), f"median without its unit: {tail!r}"
    # the pursuit verdict's numbers are the medians of the participant means in the table
    pursuit = ctx.table("cancellation/pursuit")
    med = report.pursuit_medians(pursuit)
    pv = next(v for v in verdicts if v.startswith("median of participant means"))
    for (c, m), value in med.items():
        if m in ("SA", "OSFA"):
            assert f"{c} {m} {value:.1f} %" in pv
    # outcome styles are used: the fixture's VAF is above the thesis' OSFA range (partly)
    assert 'class="verdict partly"' in html_text or 'class="verdict bad"' in html_text
    assert 'class="verdict ok"' in html_text
    assert "not in the thesis (extension)" in html_text  # the run model's VAF
    assert "The thesis applied no multiple-comparison correction" in html_text
    assert "contradicts itself" in html_text
    # gain_optimum.tsv is shown once, with readable headers, not as a raw second table
    assert "cancellation/gain_optimum.tsv</h3>" not in html_text
    assert "optimal G [mm/(m/s²)]" in html_text and "G_opt" not in html_text


def test_bad_outcome_is_styled_bad(tmp_path):
    ctx = fake_context(tmp_path)
    ctx.paper = repository_paper()
    step = ctx.tables["cancellation/step_endpoints"].copy()
    # cancellation now lowers the endpoint SD: the opposite of the thesis
    step.loc[step["cancellation"].isin(["SA", "OSFA"]), "sd_mm"] = 1.0
    ctx.tables["cancellation/step_endpoints"] = step
    section = report.section_step(ctx)
    verdict = section.blocks[0]
    assert verdict["outcome"] == "bad" and "unlike the thesis" in verdict["text"]


def test_long_tables_are_collapsed():
    short = report.long_table("t", pd.DataFrame({"x": range(3)}))
    long = report.long_table("t", pd.DataFrame({"x": range(report.LONG_TABLE_ROWS + 1)}))
    assert short["kind"] == "group" and long["kind"] == "details"
    assert long["summary"] == f"t ({report.LONG_TABLE_ROWS + 1} rows)"


def test_report_date_falls_back_to_the_newest_input(tmp_path):
    a, b = tmp_path / "a.tsv", tmp_path / "d" / "b.tsv"
    b.parent.mkdir()
    a.write_text("x")
    b.write_text("y")
    os.utime(a, (86400, 86400))
    os.utime(b, (2 * 86400 + 3600, 2 * 86400 + 3600))
    assert report.report_date(environ={}, inputs=[a, b.parent]) == "1970-01-03 01:00 UTC"
    assert report.report_date(environ={}, inputs=[a]) == "1970-01-02 00:00 UTC"
    # SOURCE_DATE_EPOCH wins over the inputs
    assert report.report_date(environ={"SOURCE_DATE_EPOCH": "0"}, inputs=[a]) == \
        "1970-01-01 00:00 UTC"


def test_custom_section_template_hook(tmp_path):
    """A section with its own template: a builder returns a Section naming it."""
    env = report.environment()
    assert env.autoescape is True or callable(env.autoescape)
    section = report.Section("x", "<b>title</b>", blocks=[report.para("a < b")])
    out = report.render_section(section)
    assert "&lt;b&gt;title&lt;/b&gt;" in out and "a &lt; b" in out


# --------------------------------------------------------------------------------------------
# Browser: scorecard, sticky navigation, click-to-enlarge, gallery
# --------------------------------------------------------------------------------------------


def _driver():
    """The shared headless chromium (:func:`_browser`) in a window of 1280 x 900 px."""
    missing = [str(p) for p in (CHROMIUM, CHROMEDRIVER) if not p.exists()]
    if missing:
        pytest.skip(f"chromium not installed: {', '.join(missing)} missing")
    driver = _browser()
    driver.set_window_size(1280, 900)
    return driver


def _write_pages(tmp_path: Path) -> Path:
    base = tmp_path / "results" / "fake"
    page_dir = base / "report"
    ctx = fake_context(tmp_path, page_dir=page_dir)
    page_dir.mkdir(parents=True, exist_ok=True)
    (page_dir / "index.html").write_text(report.render_report(ctx), encoding="utf-8")
    (page_dir / "gallery.html").write_text(report.render_gallery(ctx), encoding="utf-8")
    return page_dir


@pytest.mark.browser
def test_scorecard_navigation_and_click_to_enlarge_in_browser(tmp_path):
    page_dir = _write_pages(tmp_path)
    driver = _driver()
    try:
        driver.get((page_dir / "index.html").as_uri())
        first = driver.execute_script("return document.querySelector('main section').id")
        assert first == "scorecard"
        rows = driver.execute_script(
            "return [...document.querySelectorAll('#scorecard table.scorecard:not(.verdicts) "
            "tbody tr')].map(r => [r.cells[0].innerText, r.cells[3].innerText])")
        assert len(rows) == 11 and all(o in ("yes", "partly", "no", "n/a") for _, o in rows)
        verdicts = driver.execute_script(
            "return [...document.querySelectorAll('#scorecard table.verdicts tbody tr')]"
            ".map(r => r.cells[0].innerText.slice(0, 3))")
        assert [v.rstrip(":") for v in verdicts] == ["H1", "H2", "H3"]
        # sticky navigation: still at the top after scrolling down
        driver.execute_script("window.scrollTo(0, document.body.scrollHeight / 2)")
        top = driver.execute_script("return document.querySelector('nav').getBoundingClientRect().top")
        assert top == 0
        # click-to-enlarge: the widest inlined figure opens at its natural size, click closes
        label = driver.execute_script(
            "return [...document.querySelectorAll('figure label')]"
            ".filter(l => !l.closest('details:not([open])')).sort((a, b) => "
            "b.querySelector('img').naturalWidth - a.querySelector('img').naturalWidth)[0]")
        img = label.find_element("css selector", "img")
        natural = driver.execute_script("return arguments[0].naturalWidth", img)
        shown = driver.execute_script("return arguments[0].getBoundingClientRect().width", img)
        assert shown <= natural
        driver.execute_script("arguments[0].scrollIntoView()", label)
        label.click()
        state = driver.execute_script(
            "const l = arguments[0], i = l.querySelector('img'); return [getComputedStyle(l)"
            ".position, i.getBoundingClientRect().width, i.naturalWidth]", label)
        assert state[0] == "fixed" and state[1] == pytest.approx(state[2], abs=1)
        label.click()
        assert driver.execute_script("return getComputedStyle(arguments[0]).position",
                                     label) != "fixed"
        # the gallery link leads to the gallery page
        link = driver.execute_script("return document.querySelector('p.gallery-link a').href")
        assert link.endswith("gallery.html#identification-bode")
    finally:
        driver.get("about:blank")


@pytest.mark.browser
def test_gallery_page_in_browser(tmp_path):
    page_dir = _write_pages(tmp_path)
    driver = _driver()
    try:
        driver.get((page_dir / "gallery.html").as_uri() + "#identification-bode")
        _wait_for_images(driver)
        result = driver.execute_script(
            "return [document.images.length, [...document.images].filter(i => !(i.complete && "
            "i.naturalWidth > 0)).length, document.querySelectorAll('section h3').length]")
        assert result == [6, 0, 2]  # 3 participants x 2 conditions, all loaded
        label = driver.find_element("css selector", "figure label")
        label.click()
        assert driver.execute_script("return getComputedStyle(arguments[0]).position",
                                     label) == "fixed"
        back = driver.execute_script("return document.querySelector('nav a').href")
        assert back.endswith("/report/index.html")
    finally:
        driver.get("about:blank")


def test_every_prose_text_the_sections_use_is_in_a_template():
    """The prose lives in templates/sections/<name>.txt.j2 (one macro per text): every
    ``prose(name, key)`` of the package names a macro there, and a text is one line of plain
    text (the page escapes it once)."""
    package = Path(report.__file__).parent
    calls = set()
    for path in package.rglob("*.py"):
        calls |= set(re.findall(r'prose\(\s*"([a-z_]+)",\s*"([a-z_0-9]+)"', path.read_text()))
    assert {c[0] for c in calls} >= {"checks", "identification", "cancellation", "provenance",
                                     "pooling", "stats", "scorecard"}
    env = report.prose_environment()
    for name, key in sorted(calls):
        module = env.get_template(f"sections/{name}.txt.j2").module
        assert callable(getattr(module, key, None)), f"no macro {key} in sections/{name}.txt.j2"
    assert report.prose("identification", "diagnosed", n=2, exclude=False) == (
        "2 participant-condition(s) diagnosed (half or more of their runs): averaged into the "
        "OSFA as they are (config models.osfa_exclude_diagnosed).")
    assert "≤ 0.15" in report.scorecard_rule() and "within 25 %" in report.scorecard_rule()
