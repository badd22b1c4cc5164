"""An export of several instruments (the paper's items and RoSAS after each trial): each is
analysed on its own scale in a folder of its own, exactly as if it had been exported alone,
and the top-level report lists them; a bad row in any of them stops the run before a file is
written, naming its line in the whole file."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from analysis import TidyDataError, load, load_each, run_analysis, synthetic_export
from analysis.cli import main
from tests.analysis.test_behaviour import trials_of

PAPER = "pirk2022-social-navigation"
INSTRUMENTS = [PAPER, "rosas"]
SUBSCALES = ["warmth", "competence", "discomfort"]


@pytest.fixture(scope="module")
def parts() -> dict[str, pd.DataFrame]:
    return {i: synthetic_export(participants=5, repetitions=1, instrument=i) for i in INSTRUMENTS}


@pytest.fixture
def mixed(tmp_path: Path, parts: dict[str, pd.DataFrame]) -> Path:
    path = tmp_path / "export.csv"
    pd.concat(parts.values(), ignore_index=True).to_csv(path, index=False)
    return path


def test_each_instrument_is_read_on_its_own_in_order(mixed: Path) -> None:
    each = load_each(mixed)
    assert [d.instrument.id for d in each] == INSTRUMENTS
    assert [d.scores for d in each] == [["composite"], ["warmth", "competence", "discomfort"]]
    assert set(each[1].frame["item"].cat.categories) == set(each[1].items)
    with pytest.raises(TidyDataError, match="analyze one instrument at a time"):
        load(mixed)


def test_a_bad_row_of_the_second_instrument_names_its_line_in_the_whole_file(
    tmp_path: Path, parts: dict[str, pd.DataFrame]
) -> None:
    frame = pd.concat(parts.values(), ignore_index=True)
    bad = len(parts[PAPER]) + 10
    frame.loc[bad, "raw"] = 10  # RoSAS rates 1..9
    path = tmp_path / "export.csv"
    frame.to_csv(path, index=False)
    with pytest.raises(TidyDataError) as refused:
        load_each(path)
    assert (refused.value.row, refused.value.column) == (f"line {bad + 2}", "raw")
    out = tmp_path / "results"
    assert main([str(path), "--out", str(out), "--quiet"]) == 2
    assert not out.exists()


def test_the_cli_writes_a_folder_per_instrument_as_if_each_were_alone(
    tmp_path: Path, mixed: Path, parts: dict[str, pd.DataFrame]
) -> None:
    out = tmp_path / "results"
    assert main([str(mixed), "--out", str(out), "--quiet"]) == 0
    for instrument, part in parts.items():
        alone = run_analysis(part, tmp_path / f"alone-{instrument}", progress=False)
        assert {p.name for p in alone.files} == {p.name for p in (out / instrument).iterdir()}
        for table in ("summary.csv", "tests.csv", "reliability.csv", "models.csv"):
            assert (out / instrument / table).read_text() == (
                tmp_path / f"alone-{instrument}" / table
            ).read_text()
    index = (out / "report.md").read_text()
    assert "2 instruments" in index
    for instrument in INSTRUMENTS:
        assert f"[{instrument}/report.md]({instrument}/report.md)" in index
        assert f"![per_question.png]({instrument}/per_question.png)" in index
    assert "warmth, competence, discomfort" in index


def test_one_instrument_of_several_is_analysed_alone_into_the_folder(
    tmp_path: Path, mixed: Path
) -> None:
    out = tmp_path / "results"
    assert main([str(mixed), "--out", str(out), "--quiet", "--instrument", "rosas"]) == 0
    summary = pd.read_csv(out / "summary.csv")
    assert set(summary["item"]) >= {"warmth", "competence", "discomfort", "feeling"}
    assert not (out / "rosas").exists() and not (out / PAPER).exists()


def test_the_robots_behaviour_joins_each_instruments_ratings(
    tmp_path: Path, mixed: Path, parts: dict[str, pd.DataFrame]
) -> None:
    trials = tmp_path / "trials.csv"
    trials_of(parts[PAPER]).to_csv(trials, index=False)
    out = tmp_path / "results"
    assert main([str(mixed), "--out", str(out), "--quiet", "--trials", str(trials)]) == 0
    for instrument, scores in ((PAPER, ["composite"]), ("rosas", SUBSCALES)):
        correlations = pd.read_csv(out / instrument / "behaviour_correlations.csv")
        rated = list(dict.fromkeys(correlations["rating"]))
        assert rated[-len(scores) :] == scores  # after the items; no composite across subscales
        joined = pd.read_csv(out / instrument / "behaviour.csv")
        assert set(scores) <= set(joined.columns)
        report = (out / instrument / "report.md").read_text()
        assert f"The {scores[0]} score against each measure" in report
    rosas = pd.read_csv(out / "rosas" / "behaviour.csv")
    warmth = ["feeling", "happy", "organic", "compassionate", "social", "emotional"]
    assert rosas["warmth"].to_numpy() == pytest.approx(rosas[warmth].mean(axis=1).to_numpy())
