"""Reading the tidy export: the refusals name the line or row and the column; gaps become warnings.

Every refusal is exercised on a CSV file (the analyst's laptop path, with line numbers as an
editor shows them) and the data-frame path is checked to agree with it.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from analysis import COLUMNS, TidyDataError, export_from_ratings, load, summarize

ITEMS = ["q1", "q2", "q3", "q4", "q5"]


def _export(planners=("multimodal", "lidar"), scenarios=("one_person", "two_person")):
    records = [
        {
            "participant": participant,
            "scenario": scenario,
            "planner": planner,
            "coded": {item: 1 + (i + j + k) % 5 for k, item in enumerate(ITEMS)},
        }
        for i, participant in enumerate(("P1", "P2", "P3"))
        for scenario in scenarios
        for j, planner in enumerate(planners)
    ]
    return export_from_ratings(records)


def _csv(tmp_path: Path, frame: pd.DataFrame) -> Path:
    path = tmp_path / "export.csv"
    frame.to_csv(path, index=False)
    return path


def _refused(tmp_path: Path, frame: pd.DataFrame, **kwargs) -> TidyDataError:
    with pytest.raises(TidyDataError) as caught:
        load(_csv(tmp_path, frame), **kwargs)
    return caught.value


def test_csv_and_data_frame_load_to_the_same_means(tmp_path):
    frame = _export()
    from_csv, from_frame = load(_csv(tmp_path, frame)), load(frame)
    pd.testing.assert_frame_equal(from_csv.means, from_frame.means)
    assert from_csv.planners == ("multimodal", "lidar")
    assert from_csv.scenarios == ("one_person", "two_person")
    assert from_csv.warnings == []
    assert from_csv.instrument.id == "pirk2022-social-navigation"


def test_missing_column_is_named(tmp_path):
    error = _refused(tmp_path, _export().drop(columns=["coded"]))
    assert error.column == "coded"
    assert "coded" in str(error) and "missing" in str(error)
    with pytest.raises(TidyDataError, match="'planner'"):
        load(_export().drop(columns=["planner"]))


@pytest.mark.parametrize(
    ("column", "value", "message"),
    [
        ("item", "q9", "is not an item of instrument"),
        ("raw", 7, "outside the scale 1..5"),
        ("coded", 0, "outside the scale 1..5"),
        ("raw", "abc", "must be an integer, got 'abc'"),
        ("raw", 3.5, "must be an integer, got '3.5'"),
        ("raw", None, "is empty"),
        ("raw", "NA", "must be an integer, got 'NA'"),
        ("participant", None, "is empty"),
        ("reversed", "NA", "must be true or false, got 'NA'"),
        ("reversed", "maybe", "must be true or false"),
    ],
)
def test_bad_value_names_line_and_column(tmp_path, column, value, message):
    frame = _export().astype({column: object})
    frame.loc[4, column] = value
    error = _refused(tmp_path, frame)
    assert error.row == "line 6"  # header is line 1, data row 4 is line 6
    assert error.column == column
    assert message in str(error)


def test_reversed_flag_and_coding_must_agree_with_the_instrument(tmp_path):
    frame = _export()
    q2 = frame.index[frame["item"] == "q2"][0]
    frame.loc[q2, "reversed"] = False
    error = _refused(tmp_path, frame)
    assert (error.row, error.column) == (f"line {q2 + 2}", "reversed")
    frame = _export()
    frame.loc[q2, ["raw", "coded"]] = 2  # q2 is reversed: raw 2 codes to 4
    error = _refused(tmp_path, frame)
    assert (error.row, error.column) == (f"line {q2 + 2}", "coded")
    assert "codes to" in str(error)


def test_data_frame_errors_name_the_index_label():
    frame = _export()
    frame.index = frame.index + 100
    frame.loc[103, "raw"] = 9
    with pytest.raises(TidyDataError) as caught:
        load(frame)
    assert caught.value.row == "row 103"


def test_planner_list_refuses_unknown_planners_and_fixes_the_order(tmp_path):
    path = _csv(tmp_path, _export())
    with pytest.raises(TidyDataError) as caught:
        load(path, planners=["multimodal"])
    assert caught.value.column == "planner" and "'lidar'" in str(caught.value)
    data = load(path, planners=["lidar", "multimodal", "move_base"])
    assert data.planners == ("lidar", "multimodal")
    assert any("'move_base' is listed but has no responses" in w for w in data.warnings)
    assert list(summarize(data)["planner"][:2]) == ["lidar", "multimodal"]


def test_duplicate_response_and_mixed_studies_or_instruments_are_refused(tmp_path):
    frame = _export()
    error = _refused(tmp_path, pd.concat([frame, frame.iloc[[3]]], ignore_index=True))
    assert error.row == f"line {len(frame) + 2}" and "a second time" in str(error)
    mixed = frame.copy()
    mixed.loc[7, "study"] = "other"
    assert _refused(tmp_path, mixed).column == "study"
    mixed = frame.copy()
    mixed.loc[7, "instrument"] = "godspeed"
    error = _refused(tmp_path, mixed)
    assert (error.row, error.column) == ("line 9", "instrument")
    assert _refused(tmp_path, frame, instrument="no-such-instrument").column == "instrument"


def test_empty_file_and_missing_file_are_refused(tmp_path):
    (tmp_path / "empty.csv").write_text("")
    with pytest.raises(TidyDataError, match="empty"):
        load(tmp_path / "empty.csv")
    (tmp_path / "header.csv").write_text(",".join(COLUMNS) + "\n")
    with pytest.raises(TidyDataError, match="holds no responses"):
        load(tmp_path / "header.csv")
    with pytest.raises(TidyDataError, match="no such file"):
        load(tmp_path / "absent.csv")


def test_gaps_become_warnings_and_shrink_n_visibly(tmp_path):
    frame = _export(planners=("multimodal", "lidar", "move_base"))
    no_scenario = (frame["participant"] == "P3") & (frame["scenario"] == "two_person")
    no_planner = (
        (frame["participant"] == "P2")
        & (frame["scenario"] == "one_person")
        & (frame["planner"] == "lidar")
    )
    incomplete = (
        (frame["participant"] == "P1")
        & (frame["scenario"] == "one_person")
        & (frame["planner"] == "move_base")
        & (frame["item"] == "q5")
    )
    data = load(_csv(tmp_path, frame[~(no_scenario | no_planner | incomplete)]))
    text = "\n".join(data.warnings)
    assert "scenario 'two_person': no data for participant(s) P3" in text
    assert "participant(s) P2 have no trials with planner 'lidar'" in text
    assert "P1 (one_person, move_base)" in text and "no composite score" in text
    summary = summarize(data).set_index(["scenario", "planner", "item"])
    assert summary.loc[("two_person", "lidar", "q1"), "n"] == 2
    assert summary.loc[("one_person", "move_base", "q1"), "n"] == 3
    assert summary.loc[("one_person", "move_base", "composite"), "n"] == 2
    assert summary.loc[("one_person", "multimodal", "q1"), "within_n"] == 2


def test_paper_panel_order_regardless_of_file_order(tmp_path):
    frame = _export(scenarios=("two_person", "one_person"))
    assert load(_csv(tmp_path, frame)).scenarios == ("one_person", "two_person")
    other = _export(scenarios=("corridor", "two_person"))
    assert load(other).scenarios == ("two_person", "corridor")


def test_two_participants_may_answer_the_same_two_person_trial():
    records = [
        {"participant": p, "scenario": "two_person", "planner": planner, "trial": f"T-{planner}",
         "approach": "diverge", "coded": dict.fromkeys(ITEMS, 3)}
        for p in ("P1", "P2")
        for planner in ("multimodal", "lidar")
    ]  # fmt: skip
    data = load(export_from_ratings(records))
    assert data.n_participants == 2 and data.warnings == []
    assert (summarize(data)["n"] == 2).all()


def test_numeric_looking_participant_codes_keep_their_text(tmp_path):
    frame = _export()
    frame["participant"] = frame["participant"].map({"P1": "007", "P2": "7", "P3": "07"})
    data = load(_csv(tmp_path, frame))
    assert sorted(data.frame["participant"].unique()) == ["007", "07", "7"]
    assert (summarize(data)["n"] == 3).all()


def test_ids_keep_their_exact_text_and_only_an_empty_cell_is_blank(tmp_path):
    frame = _export()
    frame["participant"] = frame["participant"].map({"P1": "NA", "P2": "None", "P3": "null"})
    frame["trial"] = frame["trial"].astype(str).str.zfill(3)
    frame.loc[frame["scenario"] == "two_person", "scenario"] = 'two\nperson, "quoted"'
    data = load(_csv(tmp_path, frame))
    assert sorted(data.frame["participant"].unique()) == ["NA", "None", "null"]
    assert set(data.frame["trial"]) == set(frame["trial"])
    assert data.scenarios == ("one_person", 'two\nperson, "quoted"')
    assert (summarize(data)["n"] == 3).all()


def test_the_typed_and_the_text_reader_give_the_same_frame(tmp_path):
    """A value pyarrow's typed reader refuses (an integer in spaces) sends the file through the
    text reader, which pandas accepts: both must hand the analysis the same frame."""
    frame = _export()
    typed = load(_csv(tmp_path, frame)).frame
    spaced = frame.astype({"raw": object})
    spaced.loc[4, "raw"] = f" {frame.loc[4, 'raw']} "
    text = load(_csv(tmp_path, spaced)).frame
    pd.testing.assert_frame_equal(text, typed)
    for column in ("participant", "trial", "item", "submitted_at"):
        assert list(typed[column].cat.categories) == sorted(typed[column].cat.categories)
