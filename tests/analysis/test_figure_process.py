"""The figures drawn in a second process: the same files, its errors raised here, and a helper
that dies costs time, never a figure. And ``import analysis`` loads nothing heavy, which is
what lets the CLI start that process first."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import analysis
from analysis import Options, load, run_each, summarize, synthetic_export
from analysis.figure_process import FigureJob, FigureProcess
from analysis.plotting import plot_input


@pytest.fixture(scope="module")
def data():
    return load(synthetic_export(participants=6, repetitions=1))


def _job(data, out: Path, error_bar: str = "ci95") -> FigureJob:
    return FigureJob(plot_input(data, summary=summarize(data)), out, error_bar, None)


def _bytes(folder: Path, suffixes=(".png", ".pdf", ".csv", ".md", ".json")) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.suffix in suffixes}


def test_a_run_with_a_helper_writes_the_same_files_as_one_without(data, tmp_path):
    alone = run_each(data, tmp_path / "alone", Options(), progress=False)
    with FigureProcess() as helper:
        helped = run_each(data, tmp_path / "helped", Options(), progress=False, helper=helper)
        child = helper._child
    assert child is not None and child.poll() is not None  # gone once its run is over
    assert [p.name for p in helped.files] == [p.name for p in alone.files]
    # PNG and PDF carry no date and no random ids: byte for byte (SVG ids are random)
    assert _bytes(tmp_path / "helped") == _bytes(tmp_path / "alone")


def test_a_figure_that_fails_in_the_helper_raises_its_error_here(data, tmp_path):
    with FigureProcess() as helper:
        pending = helper.draw(_job(data, tmp_path, error_bar="whiskers"))
        with pytest.raises(ValueError, match="error_bar must be one of sem, ci95"):
            pending()
        # the helper survives its job's error and draws the next one
        assert {p.name for p in helper.draw(_job(data, tmp_path))()} >= {"per_question.png"}


@pytest.mark.parametrize("sent_first", [False, True], ids=["before-its-job", "while-drawing"])
def test_a_helper_that_dies_leaves_its_jobs_to_be_drawn_here(data, tmp_path, sent_first):
    with FigureProcess() as helper:
        child = helper._child
        assert child is not None
        pending = helper.draw(_job(data, tmp_path / "first")) if sent_first else None
        child.kill()
        child.wait(timeout=10)
        first = (pending or helper.draw(_job(data, tmp_path / "first")))()
        second = helper.draw(_job(data, tmp_path / "second"))()
    assert [p.name for p in first] == [p.name for p in second]
    assert all(p.stat().st_size > 0 for p in [*first, *second])


def test_the_cli_writes_the_same_files_with_one_process_or_two(tmp_path):
    source = tmp_path / "export.csv"
    synthetic_export(participants=4, repetitions=1).to_csv(source, index=False)
    for jobs in ("1", "2"):
        done = subprocess.run(
            [sys.executable, "-m", "analysis", str(source), "--out", str(tmp_path / jobs),
             "--quiet", "--jobs", jobs],
            capture_output=True, text=True, timeout=120, check=False,
        )  # fmt: skip
        assert done.returncode == 0, done.stderr
    assert _bytes(tmp_path / "2") == _bytes(tmp_path / "1")


def test_import_analysis_loads_no_pandas_scipy_or_matplotlib():
    program = (
        "import sys, analysis, analysis.cli\n"
        "print(sorted({m.split('.')[0] for m in sys.modules} & {'pandas', 'scipy', 'matplotlib', "
        "'numpy', 'pyarrow'}))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", program], capture_output=True, text=True, timeout=60, check=True
    )
    assert done.stdout.strip() == "[]"


def test_every_public_name_resolves_and_type_checkers_see_the_same_names():
    for module, names in analysis.PUBLIC.items():
        home = __import__(f"analysis.{module}", fromlist=["_"])
        for name in names:
            assert getattr(analysis, name) is getattr(home, name), name
    tree = ast.parse(Path(analysis.__file__).read_text())
    guarded = next(n for n in tree.body if isinstance(n, ast.If))
    seen = {
        node.module.removeprefix("analysis."): tuple(alias.name for alias in node.names)
        for node in guarded.body
        if isinstance(node, ast.ImportFrom) and node.module
    }
    assert seen == analysis.PUBLIC
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        _ = analysis.nothing  # type: ignore[attr-defined]
