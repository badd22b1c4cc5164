"""The behaviour analysis: rm-corr against pingouin, summaries by hand, the trial export's rules.

pingouin is the reference for the repeated-measures correlation (a test dependency only); the
summaries are checked against values worked out on paper for a study small enough to do so.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pingouin as pg
import pytest
from matplotlib import image
from scipy import stats

from analysis import COMPOSITE, TidyDataError, export_from_ratings, load, synthetic_export
from analysis.behaviour import behaviour_analysis, join_ratings, ratings_per_trial
from analysis.behaviour_stats import rm_corr
from analysis.behaviour_trials import COLUMNS, METRICS, OBJECTIVE, TELEMETRY, load_trials
from analysis.cli import main
from analysis.tidy import TidyData

ITEMS = ["q1", "q2", "q3", "q4", "q5"]


def trials_of(export: pd.DataFrame, seed: int = 0) -> pd.DataFrame:
    """A trial export for every sheet of a tidy export: each trial scheduled for its respondent,
    with random measures (the simulator's and the runtime's) as the service writes them."""
    sheets = export.drop_duplicates(["trial", "participant"]).reset_index(drop=True)
    rng = np.random.default_rng(seed)
    n = len(sheets)
    trials = sheets[["study", "trial", "participant", "session", "scenario", "approach"]].copy()
    trials = trials.assign(
        role="scheduled",
        position=np.arange(n),
        planner=sheets["planner"],
        repetition=sheets["repetition"],
        replaces_trial="",
        state="responded",
        end_reason="goal_reached",
        aborted="false",
        **{m: rng.uniform(0.0, 3.0, n).round(3) for m in OBJECTIVE},
    )
    trials["collisions"] = rng.integers(0, 2, n)
    trials["safety_stops"] = rng.integers(0, 3, n)
    trials["goal_reached"] = np.where(rng.uniform(size=n) < 0.8, "true", "false")
    return trials[list(COLUMNS)].astype(str)


# --- rm-corr ------------------------------------------------------------------------------


def _repeated(seed: int) -> pd.DataFrame:
    """Unbalanced repeated measures: 3-12 people with 1-6 pairs each, offsets that make the
    between-person relation the opposite of the within one, and a few missing values."""
    rng = np.random.default_rng(seed)
    people = int(rng.integers(3, 13))
    counts = rng.integers(1, 7, people)
    subject = np.repeat(np.arange(people), counts)
    offset = rng.normal(0.0, 2.0, people)[subject]
    x = rng.normal(0.0, 1.0, len(subject)) + offset
    y = rng.uniform(-1, 1) * x + rng.normal(0.0, 1.0, len(subject)) - 2 * offset
    x[rng.uniform(size=len(x)) < 0.05] = np.nan
    return pd.DataFrame({"x": x, "y": y, "subject": [f"P{s}" for s in subject]})


@pytest.mark.filterwarnings("ignore:The inplace keyword in DataFrame.rename")  # pingouin's
@pytest.mark.parametrize("seed", range(8))
def test_rm_corr_is_pingouins(seed: int) -> None:
    frame = _repeated(seed)
    ours = rm_corr(frame["x"], frame["y"], frame["subject"])
    (reference,) = pg.rm_corr(frame, "x", "y", "subject").to_dict("records")
    assert ours.r == pytest.approx(reference["r"], rel=1e-9, abs=1e-12)
    assert ours.dof == reference["dof"]
    assert ours.p == pytest.approx(reference["pval"], rel=1e-7)
    assert [round(ours.ci95_low, 2), round(ours.ci95_high, 2)] == list(reference["CI95"])
    exact = pg.compute_esci(stat=ours.r, nx=ours.dof + 2, eftype="pearson", decimals=12)
    assert [ours.ci95_low, ours.ci95_high] == pytest.approx(list(exact), abs=1e-10)
    assert ours.n_pairs == len(frame.dropna())


def test_rm_corr_gives_bakdash_and_marusichs_example() -> None:
    """Their worked example (Bland & Altman 1995, pH and PaCO2 in 8 patients, 47 pairs):
    r_rm = -0.507, df = 38, 95% CI -0.71 to -0.23, p = 0.0008."""
    frame = pg.read_dataset("rm_corr")
    result = rm_corr(frame["pH"], frame["PacO2"], frame["Subject"])
    assert (round(result.r, 3), result.dof) == (-0.507, 38)
    assert (round(result.ci95_low, 2), round(result.ci95_high, 2)) == (-0.71, -0.23)
    assert round(result.p, 4) == 0.0008


def test_rm_corr_slope_is_the_common_within_slope() -> None:
    """y = 2 x + a participant's own offset, exactly: r_rm = 1, slope 2, whatever the offsets."""
    x = pd.Series([0.0, 1.0, 2.0, 0.0, 1.0, 3.0, 5.0, 6.0])
    subject = pd.Series(list("aaabbbcc"))
    offsets = subject.map({"a": 10.0, "b": -4.0, "c": 0.5})
    result = rm_corr(x, 2 * x + offsets, subject)
    assert (result.r, result.slope, result.dof, result.p) == (1.0, pytest.approx(2.0), 4, 0.0)


def test_rm_corr_without_within_variation_has_no_value() -> None:
    x = pd.Series([1.0, 1.0, 2.0, 2.0, 3.0, 3.0])
    result = rm_corr(x, pd.Series([1.0, 2.0, 3.0, 1.0, 2.0, 3.0]), pd.Series(list("aabbcc")))
    assert math.isnan(result.r) and math.isnan(result.p) and math.isnan(result.ci95_low)


# --- summaries by hand --------------------------------------------------------------------

DURATIONS = {  # participant -> planner -> the durations of their two repetitions
    "P1": {"A": (1.0, 3.0), "B": (4.0, 4.0)},
    "P2": {"A": (2.0, 2.0), "B": (5.0, 5.0)},
    "P3": {"A": (3.0, 3.0), "B": (3.0, 3.0)},
}


def _hand_built() -> tuple[TidyData, pd.DataFrame]:
    """Three people, two planners, two repetitions; one partner row and one aborted trial with
    absurd durations that the summary must leave out."""
    records = [
        {"participant": p, "scenario": "one_person", "planner": planner, "repetition": rep,
         "trial": f"{p}-{planner}-{rep}", "coded": dict.fromkeys(ITEMS, 2 + rep)}
        for p, planners in DURATIONS.items() for planner in planners for rep in (1, 2)
    ]  # fmt: skip
    export = export_from_ratings(records)
    trials = trials_of(export).set_index(["trial", "participant"])
    for p, planners in DURATIONS.items():
        for planner, values in planners.items():
            for rep, value in enumerate(values, start=1):
                trials.loc[(f"{p}-{planner}-{rep}", p), "duration_s"] = str(value)
    trials = trials.reset_index()[list(COLUMNS)]
    partner = trials.iloc[[0]].assign(participant="P2", role="partner", duration_s="99")
    aborted = trials.iloc[[0]].assign(trial="P1-A-9", aborted="true", duration_s="99")
    return load(export), pd.concat([trials, partner, aborted], ignore_index=True)  # 14 rows


def test_measure_summaries_are_the_hand_computed_ones(tmp_path: Path) -> None:
    data, trials = _hand_built()
    result = behaviour_analysis(data, trials, tmp_path, formats=("png",))
    row = result.summary.set_index(["metric", "planner"]).loc[("duration_s", "A")]
    # participant means 2, 2, 3: mean 7/3, sd sqrt(1/3), t interval with 2 df
    t = stats.t.ppf(0.975, 2)
    assert (row["n"], row["mean"], row["sd"]) == (3, pytest.approx(7 / 3), pytest.approx(3**-0.5))
    assert row["sem"] == pytest.approx(3**-0.5 / 3**0.5)
    assert row["ci95_high"] - row["mean"] == pytest.approx(t * 3**-0.5 / 3**0.5)
    # Cousineau-Morey: normalized 13/6, 10/6, 19/6, sd sqrt(21)/6, times sqrt(2 / 1)
    half = t * (21**0.5 / 6) * 2**0.5 / 3**0.5
    assert (row["within_ci95_low"], row["within_ci95_high"]) == (
        pytest.approx(7 / 3 - half),
        pytest.approx(7 / 3 + half),
    )
    assert row["within_n"] == 3
    b = result.summary.set_index(["metric", "planner"]).loc[("duration_s", "B")]
    assert (b["mean"], b["sd"]) == (pytest.approx(4.0), pytest.approx(1.0))
    assert any("1 aborted trial(s)" in w for w in result.warnings)


def test_ratings_sit_beside_their_trial() -> None:
    data, trials = _hand_built()
    joined, warnings = join_ratings(data, load_trials(trials))
    assert warnings == []
    rated = joined.dropna(subset=[COMPOSITE])
    assert len(rated) == 12
    assert (rated["q1"] == rated["repetition"] + 2).all()
    assert (rated[COMPOSITE] == rated[ITEMS].mean(axis=1)).all()
    unrated = joined[joined[COMPOSITE].isna()]
    assert sorted(unrated["role"]) == ["partner", "scheduled"]  # P2 walked along; the abort
    assert len(ratings_per_trial(data)) == 12


def test_a_rating_without_its_trial_row_is_a_warning() -> None:
    data, trials = _hand_built()
    _, warnings = join_ratings(data, load_trials(trials.iloc[1:]))
    assert len(warnings) == 1
    assert warnings[0].startswith("1 rated trial x participant pair(s) have no row")


def test_files_of_two_studies_or_databases_are_refused() -> None:
    data, trials = _hand_built()
    with pytest.raises(TidyDataError, match="column 'study'"):
        join_ratings(data, load_trials(trials.assign(study="another")))
    with pytest.raises(TidyDataError, match=r"column 'planner'.*trial P1-A-1 is planner 'B'"):
        join_ratings(data, load_trials(trials.assign(planner=trials["planner"].str.translate(
            str.maketrans("AB", "BA")))))  # fmt: skip


# --- the trial export's rules -------------------------------------------------------------


def _with(trials: pd.DataFrame, row: int, column: str, value: Any) -> pd.DataFrame:
    changed = trials.astype({column: object})
    changed.loc[row, column] = value
    return changed


@pytest.mark.parametrize(
    ("column", "value", "rule"),
    [
        ("min_person_distance_m", "-0.5", "must not be negative"),
        ("path_length_m", "far", "must be a number"),
        ("time_personal_s", "inf", "must be finite"),
        ("collisions", "1.5", "must be an integer"),
        ("goal_reached", "maybe", "must be true or false"),
        ("aborted", "", "must be true or false"),
        ("role", "driver", "must be one of scheduled, partner"),
        ("participant", " ", "is empty"),
        ("position", "", "is empty"),
        ("study", "another", "names another study"),
    ],
)
def test_a_malformed_trial_export_is_refused_naming_line_and_column(
    tmp_path: Path, column: str, value: str, rule: str
) -> None:
    _, trials = _hand_built()
    path = tmp_path / "trials.csv"
    _with(trials, 3, column, value).to_csv(path, index=False)
    with pytest.raises(TidyDataError, match=f"^line 5, column '{column}': {rule}"):
        load_trials(path)


def test_a_trial_export_lacking_a_column_or_repeating_a_row_is_refused(tmp_path: Path) -> None:
    _, trials = _hand_built()
    path = tmp_path / "trials.csv"
    trials.drop(columns="safety_stops").to_csv(path, index=False)
    with pytest.raises(TidyDataError, match=r"^column 'safety_stops': is missing from"):
        load_trials(path)
    pd.concat([trials, trials.iloc[[2]]]).to_csv(path, index=False)
    with pytest.raises(TidyDataError, match="line 16, column 'participant': appears a second"):
        load_trials(path)
    with pytest.raises(TidyDataError, match="row 2, column 'collisions'"):
        load_trials(_with(trials, 2, "collisions", -1))


def test_blank_measures_are_not_measured(tmp_path: Path) -> None:
    """A real robot has no simulator: the metrics are blank, the runtime's telemetry is not."""
    export = synthetic_export(participants=4, repetitions=1)
    trials = trials_of(export).assign(**dict.fromkeys(METRICS, ""))
    result = behaviour_analysis(load(export), trials, tmp_path, formats=("png",))
    assert result.measures == list(TELEMETRY)
    assert set(result.summary["metric"]) == set(TELEMETRY)
    assert set(result.correlations["metric"]) == set(TELEMETRY)
    assert any("no completed trial has min_person_distance_m" in w for w in result.warnings)


# --- files --------------------------------------------------------------------------------


def test_every_table_and_figure_is_written(tmp_path: Path) -> None:
    export = synthetic_export(participants=5, repetitions=1)
    result = behaviour_analysis(load(export), trials_of(export), tmp_path, error_bar="within_ci95")
    names = [path.name for path in result.files]
    assert names == [
        "behaviour.csv",
        "behaviour_summary.csv",
        "behaviour_correlations.csv",
        *(f"behaviour_{f}.{x}" for f in ("metrics", "scatter") for x in ("png", "svg", "pdf")),
    ]
    assert all(path.stat().st_size > 0 for path in result.files)
    for figure in ("metrics", "scatter"):
        height, width, _ = image.imread(tmp_path / f"behaviour_{figure}.png").shape
        assert height > 300 and width > 300
    joined = pd.read_csv(tmp_path / "behaviour.csv")
    assert list(joined.columns) == [*COLUMNS, *ITEMS, COMPOSITE]
    correlations = pd.read_csv(tmp_path / "behaviour_correlations.csv")
    assert len(correlations) == 3 * len(OBJECTIVE) * (len(ITEMS) + 1)  # all + two scenarios
    assert "![Objective measures, error bars 95% within-subject CI" in "\n".join(
        result.report_lines
    )
    with pytest.raises(ValueError, match="error_bar must be one of"):
        behaviour_analysis(load(export), trials_of(export), tmp_path, error_bar="se")


def test_analyze_with_the_trial_export_writes_and_reports_the_behaviour(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    export = synthetic_export(participants=5, repetitions=1)
    export.to_csv(tmp_path / "export.csv", index=False)
    trials_of(export).to_csv(tmp_path / "trials.csv", index=False)
    argv = [str(tmp_path / "export.csv"), "--out", str(tmp_path / "out"), "--quiet"]
    assert main([*argv, "--trials", str(tmp_path / "trials.csv")]) == 0
    written = capsys.readouterr().out.split()
    assert str(tmp_path / "out" / "behaviour_correlations.csv") in written
    report = (tmp_path / "out" / "report.md").read_text(encoding="utf-8")
    assert "behaviour_metrics.png" in report and "## Summary (summary.csv)" in report
    # Without --trials there is no behaviour; a broken trial export is named, nothing written.
    assert main([*argv[:2], str(tmp_path / "plain"), "--quiet"]) == 0
    assert not list((tmp_path / "plain").glob("behaviour*"))
    _with(trials_of(export), 0, "collisions", "1.5").to_csv(tmp_path / "bad.csv", index=False)
    assert main([*argv[:2], str(tmp_path / "bad"), "--trials", str(tmp_path / "bad.csv")]) == 2
    error = capsys.readouterr().err
    assert f"{tmp_path / 'bad.csv'}: line 2, column 'collisions'" in error
    assert not (tmp_path / "bad").exists()
