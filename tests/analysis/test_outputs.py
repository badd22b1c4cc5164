"""The files an analysis writes: figures that look like the paper's, report, codebook, the CLI.

One full run of the pipeline (module fixture) and one CLI subprocess carry most checks, so PNG,
SVG and PDF are rendered once for all of them.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib import image

from analysis import (
    ERROR_BARS,
    export_from_ratings,
    load,
    render_figure,
    run_analysis,
    summarize,
    synthetic_export,
)
from analysis.cli import main
from analysis.pipeline import STAGES
from analysis.plotting import per_question_figure, planner_colours, plot_input
from tests.analysis.figure_artists import artist

PLANNERS = ["multimodal", "lidar", "move_base"]
ITEMS = ["q1", "q2", "q3", "q4", "q5"]


@pytest.fixture(scope="module")
def export() -> pd.DataFrame:
    return synthetic_export(participants=8, repetitions=1)


@pytest.fixture(scope="module")
def result(export, tmp_path_factory):
    return run_analysis(export, tmp_path_factory.mktemp("out"), error_bar="ci95", progress=False)


def _out(result) -> Path:
    return result.files[0].parent


def test_every_file_is_written(result):
    names = {path.name for path in result.files}
    expected = {
        "summary.csv", "tests.csv", "reliability.csv", "models.csv", "report.md", "codebook.json",
        "dataset_description.json",
        *(f"{figure}.{fmt}" for figure in ("per_question", "composite")
          for fmt in ("png", "svg", "pdf")),
    }  # fmt: skip
    assert expected <= names
    assert "tidy.parquet" in names
    assert all(path.stat().st_size > 0 for path in result.files)
    written = pd.read_csv(_out(result) / "summary.csv")
    pd.testing.assert_frame_equal(written, result.summary, check_dtype=False)
    assert list(pd.read_csv(_out(result) / "tests.csv").columns) == list(result.tests.columns)
    models = pd.read_csv(_out(result) / "models.csv", dtype={"note": str}).fillna({"note": ""})
    pd.testing.assert_frame_equal(models, result.models, check_dtype=False)


def test_the_report_states_the_wilcoxon_variant_and_the_models(result):
    report = (_out(result) / "report.md").read_text()
    tests = report.split("## Tests (tests.csv)")[1].split("## Reliability")[0]
    assert "variant `r-default`: R's wilcox.test(paired = TRUE) default" in tests
    assert "statistic: R's V" in tests
    wilcoxon = result.tests[result.tests["test"] == "wilcoxon"]
    assert set(wilcoxon["method"]) <= {"exact", "normal-corrected"}
    assert set(wilcoxon["statistic_name"]) == {"V"}
    models = report.split("## Mixed models (models.csv)")[1]
    assert "lmer(value ~ planner * scenario + (1 | participant))" in models
    assert "reference planner multimodal and scenario one_person" in models
    assert "| composite | planner[move_base]:scenario[two_person] |" in models


def test_a_bad_wilcoxon_variant_is_refused_before_anything_is_written(export, tmp_path):
    with pytest.raises(ValueError, match="wilcoxon must be one of r-default, exact, normal"):
        run_analysis(export, tmp_path / "out", wilcoxon="asymptotic", progress=False)
    assert not (tmp_path / "out").exists()


def test_the_parquet_export_reads_back_as_the_tidy_data_with_its_types(export, result):
    stored = pd.read_parquet(_out(result) / "tidy.parquet")
    expected = load(export).frame.reset_index(drop=True)
    pd.testing.assert_frame_equal(stored, expected)
    assert list(stored.columns) == list(expected.columns)


def test_png_is_a_150_dpi_figure_in_the_planner_colours(result):
    pixels = image.imread(_out(result) / "per_question.png")
    height, width = pixels.shape[:2]
    assert (width, height) == (round((4.3 * 2 + 0.6) * 150), round(4.4 * 150))
    assert pixels[..., :3].std() > 0.1  # not blank
    rgb = (pixels[..., :3] * 255).round().astype(int).reshape(-1, 3)
    for colour in planner_colours(PLANNERS).values():
        target = np.array([int(colour[i : i + 2], 16) for i in (1, 3, 5)])
        share = (np.abs(rgb - target).sum(axis=1) <= 6).mean()
        assert share > 0.01, f"planner colour {colour} hardly appears"


def test_svg_has_a_bar_per_planner_scenario_and_item(result):
    svg = (_out(result) / "per_question.svg").read_text()
    bars = re.findall(r'id="bar-(one_person|two_person)-(\w+?)-(q\d)"', svg)
    assert len(bars) == 2 * len(PLANNERS) * len(ITEMS)
    for planner in PLANNERS:
        assert sum(1 for _, p, _ in bars if p == planner) == 2 * len(ITEMS)
    composite = (_out(result) / "composite.svg").read_text()
    assert len(re.findall(r'id="bar-[\w-]+-composite"', composite)) == 2 * len(PLANNERS)
    assert (_out(result) / "per_question.pdf").read_bytes().startswith(b"%PDF")


@pytest.mark.parametrize("error_bar", list(ERROR_BARS))
def test_figure_draws_the_chosen_error_bars_with_n_and_caption(export, error_bar):
    data = load(export)
    summary = summarize(data).set_index(["scenario", "planner", "item"])
    figure = per_question_figure(plot_input(data), error_bar=error_bar, points=True)
    axes = figure.axes
    assert [ax.get_legend().get_title().get_text() for ax in axes] == ["One person", "Two people"]
    legend = [t.get_text() for t in axes[0].get_legend().get_texts()]
    assert legend == [f"{p} (n=8)" for p in PLANNERS]
    ticks = [t.get_text() for t in axes[0].get_xticklabels()]
    assert [t.split("\n")[0] for t in ticks] == ["q1", "q2*", "q3", "q4*", "q5"]
    assert ERROR_BARS[error_bar] in " ".join(figure.get_supxlabel().split())
    spread = {"sem": "sem", "sd": "sd"}.get(error_bar)
    for ax, scenario in zip(axes, ("one_person", "two_person"), strict=True):
        assert ax.get_ylim() == (1, 5)
        for planner in PLANNERS:
            segments = artist(ax, f"interval-{planner}").get_segments()
            for item, segment in zip(ITEMS, segments, strict=True):
                row = summary.loc[(scenario, planner, item)]
                if spread:
                    expected = (row["mean"] - row[spread], row["mean"] + row[spread])
                else:
                    expected = (row[f"{error_bar}_low"], row[f"{error_bar}_high"])
                drawn = (segment[0][1], segment[1][1])
                assert drawn == pytest.approx(np.clip(expected, 1, 5))  # cut to the scale
            means = artist(ax, f"mean-{planner}").get_ydata()
            expected_means = [summary.loc[(scenario, planner, i), "mean"] for i in ITEMS]
            assert list(means) == pytest.approx(expected_means)
        dots = [c for c in ax.collections if c.__class__.__name__ == "PathCollection"]
        assert len(dots) == len(PLANNERS) * len(ITEMS)
        assert all(len(d.get_offsets()) == 8 for d in dots)


def test_render_figure_bytes_for_the_service(export):
    data = load(export)
    assert render_figure(data, fmt="png").startswith(b"\x89PNG")
    assert b"<svg" in render_figure(data, "composite", fmt="svg", error_bar="within_ci95")
    assert render_figure(summarize(data), fmt="pdf").startswith(b"%PDF")
    with pytest.raises(ValueError, match="error_bar must be one of"):
        render_figure(data, error_bar="iqr")


def test_report_holds_tables_figure_and_warnings(tmp_path):
    records = [
        {"participant": p, "scenario": s, "planner": planner,
         "coded": dict.fromkeys(ITEMS, 1 + (i + j) % 5)}
        for i, p in enumerate(("A", "B", "C"))
        for s in ("one_person", "two_person")
        for j, planner in enumerate(PLANNERS)
        if not (p == "C" and s == "two_person")
    ]  # fmt: skip
    result = run_analysis(export_from_ratings(records), tmp_path, error_bar="sem", progress=False)
    report = (tmp_path / "report.md").read_text()
    assert "![Per-question ratings, error bars ±1 SEM](per_question.png)" in report
    assert "scenario 'two_person': no data for participant(s) C" in report
    assert "| scenario   | planner    | item" in report
    assert report.count("| one_person | multimodal | ") >= len(ITEMS) + 1
    assert "kendalls_w" in report and "participant x planner" in report
    assert result.warnings and all(w in report for w in result.warnings)


def test_codebook_and_psych_ds_description(result):
    codebook = json.loads((_out(result) / "codebook.json").read_text())
    columns = {c["name"]: c for c in codebook["columns"]}
    assert list(columns) == [
        "study", "participant", "session", "trial", "scenario", "approach", "planner",
        "repetition", "instrument", "item", "raw", "reversed", "coded", "submitted_at",
    ]  # fmt: skip
    assert columns["raw"]["allowed"] == {"min": 1, "max": 5}
    assert columns["planner"]["allowed"] == PLANNERS
    assert columns["scenario"]["allowed"] == ["one_person", "two_person"]
    items = {i["id"]: i for i in codebook["instrument"]["items"]}
    assert [i for i, v in items.items() if v["reversed"]] == ["q2", "q4"]
    assert items["q4"]["text"] == {
        "en": "The robot nearly collided with me.",
        "de": "Der Roboter wäre fast mit mir zusammengestoßen.",
    }
    assert codebook["instrument"]["scale"]["min"] == 1
    description = json.loads((_out(result) / "dataset_description.json").read_text())
    assert description["@type"] == "Dataset" and description["name"]
    assert [v["name"] for v in description["variableMeasured"]] == list(columns)
    assert all(v["@type"] == "PropertyValue" for v in description["variableMeasured"])


def test_cli_end_to_end_in_a_subprocess(tmp_path, export):
    source = tmp_path / "export.csv"
    export.to_csv(source, index=False)
    out = tmp_path / "results"
    done = subprocess.run(
        [sys.executable, "-m", "analysis", str(source), "--out", str(out),
         "--error-bar", "within_ci95", "--no-points", "--wilcoxon", "normal"],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    stages = f"{len(STAGES)}/{len(STAGES)}"
    assert "analysis" in done.stderr and stages in done.stderr  # the tqdm bar of the stages
    assert "warning" not in done.stderr.lower()  # the models' fits and the tests stay quiet
    listed = [Path(line) for line in done.stdout.splitlines()]
    assert sorted(listed) == sorted(out.iterdir())  # every file written, and only those
    assert f"wrote {len(listed)} files to {out}" in done.stderr
    assert "95% within-subject CI" in (out / "report.md").read_text()
    assert "variant `normal`" in (out / "report.md").read_text()
    tests = pd.read_csv(out / "tests.csv")
    assert set(tests.loc[tests["test"] == "wilcoxon", "method"]) == {"normal"}


def test_the_navstudy_analyze_sub_command_lists_every_file_written(tmp_path, export, capsys):
    from service.cli import main as navstudy

    source = tmp_path / "export.csv"
    export.to_csv(source, index=False)
    out = tmp_path / "results"
    assert navstudy(["analyze", str(source), "--out", str(out), "--quiet"]) == 0
    listed = [Path(line) for line in capsys.readouterr().out.splitlines()]
    assert sorted(listed) == sorted(out.iterdir())
    assert {p.name for p in listed} >= {"composite.png", "tidy.parquet", "report.md"}


def test_cli_bad_input_exits_non_zero_with_one_line(tmp_path, export, capsys):
    source = tmp_path / "export.csv"
    export.drop(columns=["item"]).to_csv(source, index=False)
    assert main([str(source), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1
    assert error.startswith("navstudy analyze: error:") and "'item'" in error
    bad = export.copy()
    bad.loc[5, "raw"] = 6
    bad.to_csv(source, index=False)
    assert main([str(source), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "line 7, column 'raw'" in capsys.readouterr().err
    export.to_csv(source, index=False)
    planners = ["--planners", "multimodal,lidar", "--quiet"]
    assert main([str(source), "--out", str(tmp_path / "o"), *planners]) == 2
    assert "column 'planner': 'move_base' is not one of the planners" in capsys.readouterr().err


def test_cli_takes_an_analysts_own_instrument_file_or_a_shipped_id(tmp_path, export, capsys):
    """Ids are looked up in the registry only (the service's rule); a YAML file is the
    analyst's own, read on their command."""
    from importlib import resources

    source = tmp_path / "export.csv"
    export.to_csv(source, index=False)
    shipped = export["instrument"].iloc[0]
    draft = tmp_path / "draft.yaml"
    draft.write_text(
        (resources.files("questionnaires") / "instruments" / f"{shipped}.yaml").read_text()
    )
    for instrument in (str(draft), shipped):
        args = [str(source), "--out", str(tmp_path / "o"), "--quiet", "--instrument", instrument]
        assert main(args) == 0, capsys.readouterr().err
    missing = [str(source), "--out", str(tmp_path / "o"), "--quiet", "--instrument", "no.yaml"]
    assert main(missing) == 2
    assert "no.yaml" in capsys.readouterr().err


def test_import_analysis_stays_light():
    probe = (
        "import sys, analysis; heavy = ['matplotlib', 'fastapi', 'sqlmodel', 'torch', "
        "'service', 'policy_runtime']; print([m for m in heavy if m in sys.modules])"
    )
    done = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, timeout=60, check=True
    )
    assert done.stdout.strip() == "[]"
