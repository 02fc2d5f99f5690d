"""The report and the figures as a reader uses them: one screen of headline, a short page with
rounded numbers and no tracker references, a folder that works copied alone, figures for print,
errors a person reads. Unit tests on small inputs, and checks of the tiny shared run's page
(tests/shared_runs.py); the browser checks are in tests/test_report.py."""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import jsonschema
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from bdft import cli, io, validation
from bdft.figures import common
from bdft.report import blocks, check, figures
from bdft.report.format import fmt_value

REPO = Path(__file__).resolve().parents[1]
SCHEMA = REPO / "workflow" / "schemas" / "config.schema.json"


# --------------------------------------------------------------------------------------------
# the page: rounding, long tables, the reader's checks


def test_numbers_written_as_text_are_rounded_and_short_texts_kept():
    assert fmt_value("96.82671203999999", "reached") == "96.83"
    assert fmt_value("2.2", "version") == "2.2"  # a version, not a long number
    table = blocks.table_block(pd.DataFrame({"reached": ["96.82671203999999", "yes"]}))
    assert [r[0]["text"] for r in table["rows"]] == ["96.83", "yes"]


def test_tables_longer_than_the_limit_are_collapsed():
    short = blocks.table_block(pd.DataFrame({"a": range(check.MAX_INLINE_ROWS)}))
    long = blocks.table_block(pd.DataFrame({"a": range(check.MAX_INLINE_ROWS + 1)}))
    assert not short["collapsed"] and long["collapsed"]
    html = str(blocks.render_block(long))
    assert html.startswith("<details") and check.max_inline_rows(html) == 0
    assert check.max_inline_rows(str(blocks.render_block(short))) == check.MAX_INLINE_ROWS


def test_page_findings_name_what_a_reader_trips_over():
    html = ("<p>band of issue 14, value 96.82671203999999, not stated as a number in the "
            "thesis</p><table><tr><th>a</th></tr>" + "<tr><td>1</td></tr>" * 31 + "</table>"
            "<details><table>" + "<tr><td>1</td></tr>" * 40 + "</table></details>")
    found = check.page_findings(html)
    assert found["tracker"] == ["issue 14"]
    assert found["long_decimals"] == ["6.82671203999999"]
    assert found["long_tables"] == [31]  # the collapsed one does not count
    assert found["wordings"] == ["not stated as a number"]
    assert not any(check.page_findings("<p>0.123456 of 30 rows, Fig. 11</p>").values())


def test_outside_links_of_a_page(tmp_path):
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "a.png").write_bytes(b"x")
    page = tmp_path / "index.html"
    page.write_text('<a href="figures/a.png">a</a><img src="data:image/png;base64,AA">'
                    '<a href="#top">t</a><img src="../x.png"><a href="figures/b.png">b</a>'
                    '<a href="https://example.org">e</a>')
    assert check.outside_links(page) == ["../x.png", "figures/b.png", "https://example.org"]


def test_a_figure_is_shown_wide_enough_for_its_smallest_text():
    # 9 px text at half the page needs text_px * 595 / width >= 9
    assert figures.display_width(1000, 16.0) == figures.HALF_WIDTH_PX
    # across the page only as wide as 9 px text needs: ceil(9 x 1650 / 14.6) + 1 = 1019 px
    assert figures.display_width(1650, 14.6) == 1019
    assert figures.display_width(2000, 9.5) == figures.FULL_WIDTH_PX  # needs 1896 px
    assert figures.display_width(400, 12.0) == 400  # never above its own width
    assert figures.display_width(1000, float("nan")) == figures.HALF_WIDTH_PX


# --------------------------------------------------------------------------------------------
# the self-check: the figure's stamps and the headline in the same words


def _summary(coverage, ci, p95=5.0):
    return pd.DataFrame([{"parameter": "omega", "unit": "%", "p95_abs_error": p95,
                          "p95_limit": 10.0, "coverage": coverage, "coverage_ci_low": ci[0],
                          "coverage_ci_high": ci[1], "coverage_low": 0.92,
                          "coverage_high": 0.97, "n_gross_in_average": 0,
                          "pass_p95": p95 <= 10, "pass_coverage": ci[1] >= 0.92 and ci[0] <= 0.97,
                          "pass_gross": True}]).assign(
        **{"pass": lambda d: d["pass_p95"] & d["pass_coverage"]})


def test_recovery_state_words():
    passed, text = validation.recovery_state(_summary(0.95, (0.90, 0.98)))
    assert passed and text.startswith("PASS")
    passed, text = validation.recovery_state(_summary(0.995, (0.975, 0.999), p95=12.5))
    assert not passed
    assert text == ("FAIL: 1 of 1 parameters outside a threshold (ω: 95th pct |error| 12.5 % > "
                    "10 %, SE coverage 99.5 % (95 % CI 97.5-99.9) above 92-97 %)")


def test_coverage_fails_only_when_the_runs_show_it_outside_the_band():
    """A calibrated estimator (coverage 95 %) over 135 runs: its share lands beyond 97 % by
    chance; the band's check fails only when the share's binomial interval misses the band."""
    def summary(covered, n=135):
        rec = pd.DataFrame({
            "participant_id": "sub-01", "session": "ses-1", "run": range(n), "condition": "HOR",
            "in_average": True, "failed": False, "degenerate": False, "gross_failure": "",
            **{f"{p}_{k}": v for p in validation.PARAMETERS
               for k, v in (("true", 1.0), ("estimate", 1.0), ("z", 0.0),
                            ("covered", [i < covered for i in range(n)]),
                            ("covered_truth", True), ("mismatch_bias", 0.0),
                            ("relative_error_pct", 1.0), ("error", 0.001))},
            **{f"se_{p}": 0.1 for p in validation.PARAMETERS}})
        limits = dict.fromkeys(validation.PARAMETERS, 100.0)
        return validation.recovery_summary(rec, limits, limits, (0.92, 0.97))
    chance = summary(131)  # 97.0 %: interval 92.6-98.8 overlaps the band
    assert chance.loc[0, "coverage"] > 0.97 and bool(chance.loc[0, "pass_coverage"])
    low = summary(110)  # 81 %: interval entirely below 92 %
    assert not bool(low.loc[0, "pass_coverage"])


# --------------------------------------------------------------------------------------------
# figures for print


def test_save_figure_writes_every_format_alike_twice_and_its_smallest_text(tmp_path):
    digests = []
    for attempt in range(2):
        fig, ax = plt.subplots(figsize=(11, 4))
        ax.plot([1, 2], [1, 3])
        ax.set_title("t", fontsize=6)
        files = common.save_figure(fig, tmp_path / f"f{attempt}.png", dpi=100,
                                   settings={"formats": ["png", "svg", "pdf"]})
        assert [f.suffix for f in files] == [".png", ".svg", ".pdf"]
        digests.append([f.read_bytes() for f in files])
    assert digests[0] == digests[1]
    # the 6-pt title of an 11-inch figure, printed 183 mm wide, is enlarged to 7 pt
    text_px = figures.png_text_px((tmp_path / "f0.png").read_bytes())
    assert text_px * (183 / 25.4) / 11 / 100 * 72 == pytest.approx(7.0, rel=0.01)


def test_fit_print_size_leaves_a_figure_with_large_enough_text():
    fig, ax = plt.subplots(figsize=(3.5, 3))
    ax.set_title("t", fontsize=9)
    ax.tick_params(labelsize=8)
    assert common.fit_print_size(fig, "single") == 1.0
    fig2, ax2 = plt.subplots(figsize=(7, 3))
    ax2.set_title("t", fontsize=8)
    ax2.tick_params(labelsize=8)
    factor = common.fit_print_size(fig2, "single")
    # 8 pt on a 7-inch figure printed 3.5 inches wide is 4 pt: enlarged by 7 / 4
    assert factor == pytest.approx(1.75, rel=0.01) and common.print_text_pt(fig2, 89) >= 7.0
    assert ax2.title.get_fontsize() == pytest.approx(14.0, rel=0.01)  # raised to the floor
    plt.close("all")


def test_schema_formats_always_include_the_png():
    schema = json.loads(SCHEMA.read_text())["properties"]["figures"]
    validator = jsonschema.Draft202012Validator(schema)
    assert validator.is_valid({"formats": ["png", "svg", "pdf"]})
    assert not validator.is_valid({"formats": ["svg"]})
    assert not validator.is_valid({"formats": ["png", "eps"]})
    assert schema["properties"]["formats"]["default"] == ["png"]


# --------------------------------------------------------------------------------------------
# errors a person reads


def test_a_wrong_config_key_names_the_key_what_is_allowed_and_the_file(tmp_path):
    bad = tmp_path / "mine.yaml"
    bad.write_text("fit:\n  n_startz: 5\n")
    with pytest.raises(io.ConfigError) as err:
        cli.load_config(str(bad))
    text = str(err.value)
    assert len(text.splitlines()) <= 5
    assert "fit.n_startz" in text and "n_starts" in text and str(bad) in text
    wrong_type = tmp_path / "type.yaml"
    wrong_type.write_text("fit:\n  n_starts: many\n")
    with pytest.raises(io.ConfigError, match=r"fit.n_starts: 'many' is not of type 'integer'"):
        cli.load_config(str(wrong_type))


def error_lines(proc) -> list[str]:
    """What a dry run printed, without Snakemake's profile line and bdft's cohort line."""
    return [line for line in (proc.stdout + proc.stderr).splitlines()
            if line.strip() and not line.startswith(("Using workflow specific profile",
                                                     "bdft: cohorts"))]


def test_a_wrong_config_key_in_the_workflow_is_three_lines(tmp_path):
    from shared_runs import snakemake

    bad = tmp_path / "bad.yaml"
    bad.write_text("cohorts:\n  x:\n    raw_dir: .\nfit:\n  n_startz: 5\n")
    proc = snakemake(tmp_path, "--dry-run", configfile=bad, check=False)
    assert proc.returncode != 0
    lines = error_lines(proc)
    assert len(lines) <= 5, lines
    assert any("fit.n_startz" in line and "n_starts" in line for line in lines)
    assert any(str(bad) in line for line in lines)


def test_a_missing_raw_dir_is_one_line(tmp_path):
    from shared_runs import snakemake

    config = tmp_path / "missing.yaml"
    config.write_text("cohorts:\n  x:\n    raw_dir: /no/such/raw\nrun_cohorts: [x]\n")
    proc = snakemake(tmp_path, "--dry-run", configfile=config, check=False)
    assert proc.returncode != 0
    lines = error_lines(proc)
    assert len(lines) == 1 and "/no/such/raw" in lines[0], lines


def test_short_ids_are_read_alike_by_every_command(tmp_path, capsys):
    (tmp_path / "sub-07").mkdir()
    (tmp_path / "sub-3").mkdir()
    assert cli.participant_label("7", str(tmp_path)) == "sub-07"
    assert cli.participant_label("07", str(tmp_path)) == "sub-07"
    assert cli.participant_label("3", str(tmp_path)) == "sub-3"
    assert cli.participant_label("12") == "sub-12" and cli.participant_label("sub-x") == "sub-x"
    assert cli.session_label("1") == "ses-1" and cli.session_label("ses-2") == "ses-2"
    parser = cli.build_parser()
    for argv in (["identify", str(tmp_path), "7"], ["plot-run", str(tmp_path), "7", "1", "2"]):
        args = parser.parse_args(argv)
        assert args.participant == "7"  # resolved in main, for every command alike
    # both commands look for the same participant
    assert cli.main(["identify", str(tmp_path), "9"]) == cli.EXIT_USER_ERROR
    assert "participant sub-09 is not in" in capsys.readouterr().err
    assert cli.main(["plot-run", str(tmp_path), "9", "1", "2"]) == cli.EXIT_USER_ERROR
    assert "participant sub-09 is not in" in capsys.readouterr().err


def test_warnings_are_summarised_by_kind():
    warnings = [{"file": f"r{i}", "problem": "edge", "kind": "touch at the screen edge",
                 "value": v, "limit": 2.0, "unit": "%"} for i, v in enumerate((0.1, 0.635))]
    summary = io.warning_summary(warnings)
    assert summary == [{"kind": "touch at the screen edge", "n": 2, "worst": 0.635,
                        "limit": 2.0, "unit": "%"}]
    assert io.warning_lines(summary) == [
        "2 run(s) with touch at the screen edge: worst 0.635 % (limit 2 %)"]


# --------------------------------------------------------------------------------------------
# the tiny shared run's page


@pytest.fixture(scope="module")
def tiny_report(tiny_workflow) -> Path:
    return tiny_workflow / "results" / "tiny" / "report"


@pytest.mark.slow
def test_tiny_report_reads_well_without_a_browser(tiny_report):
    html = (tiny_report / "index.html").read_text(encoding="utf-8")
    found = check.page_findings(html)
    assert not any(found.values()), found
    text = check.visible_text(html)
    head = text[:3000]
    assert "Simulated cohort of 2 participants" in head
    assert "Self-check against the simulator's truth" in head
    summary = pd.read_csv(tiny_report.parent / "validation" / "recovery_summary.tsv", sep="\t")
    assert validation.recovery_state(summary)[1] in text  # the words of recovery.png
    assert "95 % interval" in head and "[" in head  # the verdicts with their intervals


@pytest.mark.slow
def test_tiny_report_folder_works_alone_and_bundles(tiny_report, tmp_path):
    alone = tmp_path / "copy" / "report"
    shutil.copytree(tiny_report, alone)
    for page in ("index.html", "gallery.html"):
        assert check.outside_links(alone / page) == [], page
    gallery = (alone / "gallery.html").read_text(encoding="utf-8")
    images = [ref for ref in check.parse_page(gallery).refs if ref.endswith(".png")]
    assert images and all((alone / ref).is_file() for ref in images)
    out = tmp_path / "bundle.zip"
    assert cli.main(["bundle", str(alone), "-o", str(out)]) == 0
    names = zipfile.ZipFile(out).namelist()
    assert "report/index.html" in names and "report/gallery.html" in names
    assert all(f"report/{ref}" in names for ref in images)
    # a page that links outside its folder is refused, and nothing is written
    (alone / "gallery.html").write_text('<img src="../../elsewhere.png">', encoding="utf-8")
    assert cli.main(["bundle", str(alone), "-o", str(tmp_path / "no.zip")]) == 2
    assert not (tmp_path / "no.zip").exists()


@pytest.mark.slow
def test_tiny_figures_hold_their_smallest_text(tiny_workflow):
    pngs = sorted((tiny_workflow / "results" / "tiny").glob("*/figures/**/*.png"))
    assert pngs
    for png in pngs:
        text = figures.png_text_px(png.read_bytes()[:65536])
        assert np.isfinite(text), png


def test_the_report_folder_holds_the_files_its_pages_link(tmp_path):
    """load_figures with the report's folder: the gallery's PNGs and every figure's SVG and PDF
    are put there and linked relative to the page; the inlined figures are not copied."""
    stage = tmp_path / "results" / "c" / "identification" / "figures"
    (stage / "bode" / "HOR").mkdir(parents=True)
    for name in ("vaf.png", "vaf.svg", "vaf.pdf", "bode/HOR/n0.png", "bode/HOR/n0.svg"):
        (stage / name).write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 16)
    page_dir = tmp_path / "results" / "c" / "report"
    page_dir.mkdir()
    loaded = figures.load_figures([stage], page_dir, page_dir / "figures")
    by_name = {f.name: f for fs in loaded.values() for f in fs}
    assert by_name["vaf.png"].formats == (("SVG", "figures/identification/vaf.svg"),
                                          ("PDF", "figures/identification/vaf.pdf"))
    assert by_name["bode/HOR/n0.png"].href == "figures/identification/bode/HOR/n0.png"
    for rel in ("identification/vaf.svg", "identification/vaf.pdf",
                "identification/bode/HOR/n0.png", "identification/bode/HOR/n0.svg"):
        assert (page_dir / "figures" / rel).is_file(), rel
    assert not (page_dir / "figures" / "identification" / "vaf.png").exists()
