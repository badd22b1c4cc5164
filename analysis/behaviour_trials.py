"""The trial export (``trials.csv``): what each trial did, read and validated for the analysis.

The tidy export says what people answered; this one says what the robot did in the same trials:
one row per trial and participant, with the simulator's ground-truth metrics and the runtime's
telemetry. Its columns are a contract that the analysis defines here (as :data:`COLUMNS` of the
tidy export) and the service writes exactly, so that the two files join on ``trial`` and
``participant``.

Behaviour the file gets wrong would be correlated with ratings as if it were true, so a value
that breaks the contract is refused with the line and column at fault, as the tidy loader does;
an empty metric is allowed and means "not measured" (a real robot has no simulator).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from analysis.loading import RowName, TidyDataError, csv_lines, first_position, frame_rows

METRICS: dict[str, str] = {
    "min_person_distance_m": "Minimum distance to a person (m)",
    "time_intimate_s": "Time in the intimate zone (s)",
    "time_personal_s": "Time in the personal zone (s)",
    "collisions": "Collisions",
    "time_to_goal_s": "Time to goal (s)",
    "path_length_m": "Path length (m)",
    "path_irregularity_rad": "Path irregularity (rad)",
    "mean_abs_jerk": "Mean absolute jerk",
    "goal_reached": "Goal reached (share of trials)",
}
"""The simulator's metrics of a trial (``TrialMetrics`` of the runtime's protocol), with the
axis label each gets; a service test checks the names against the protocol's fields."""
TELEMETRY: dict[str, str] = {
    "safety_stops": "Safety stops",
    "duration_s": "Trial duration (s)",
}
"""What the runtime itself reports at a trial's end (``Telemetry``) that describes behaviour."""
OBJECTIVE: dict[str, str] = {**METRICS, **TELEMETRY}
"""Every objective measure the behaviour analysis summarizes and correlates, in display order."""
ROLES = ("scheduled", "partner")
"""A row's participant: the one whose schedule holds the trial, or the second person who walked."""

COLUMNS: tuple[str, ...] = (
    "study",
    "trial",
    "participant",
    "role",
    "session",
    "position",
    "scenario",
    "approach",
    "planner",
    "repetition",
    "replaces_trial",
    "state",
    "end_reason",
    "aborted",
    *OBJECTIVE,
)
INTEGER_MEASURES = frozenset({"collisions", "safety_stops"})
BOOLEAN_MEASURES = frozenset({"goal_reached"})
REQUIRED_TEXT = ("study", "trial", "participant", "scenario", "approach", "planner", "state")
MAX_ROWS = 200_000
"""A bound on the file: far above any study (a hundred people x a hundred trials x two), low
enough that a wrong file is refused before it is read whole."""
_TRUE, _FALSE = "true", "false"


def load_trials(source: str | Path | pd.DataFrame) -> pd.DataFrame:
    """The validated trial export: ids as text, ``position`` and ``repetition`` as integers,
    ``aborted`` as bool and every objective measure as float (NaN: not measured; goal_reached
    as 0/1), one row per trial x participant."""
    if isinstance(source, pd.DataFrame):
        missing = [c for c in COLUMNS if c not in source.columns]
        _refuse_missing(missing, "the data frame")
        text = source.loc[:, list(COLUMNS)]
        text = text.astype(object).where(text.notna(), "").astype(str)
        row_name = frame_rows(source)
        return _checked(text, row_name)
    try:
        return _checked(_read_text(Path(source)), csv_lines)
    except TidyDataError as exc:
        exc.source = str(source)  # so that a caller reading two files names this one
        raise


def _checked(text: pd.DataFrame, row_name: RowName) -> pd.DataFrame:
    if len(text) > MAX_ROWS:
        raise TidyDataError(f"holds more than {MAX_ROWS} trial rows; is it a trial export?")
    return _validate(text.reset_index(drop=True), row_name)


def _refuse_missing(missing: list[str], what: str) -> None:
    if missing:
        raise TidyDataError(
            f"is missing from {what} (a trial export has the columns {', '.join(COLUMNS)})",
            column=missing[0],
        )


def _read_text(path: Path) -> pd.DataFrame:
    """Every cell as text (blank as ""): each rule below then names the line it fails on."""
    if not path.is_file():
        raise TidyDataError(f"no such file: {path}")
    try:
        frame = pd.read_csv(path, dtype=str, keep_default_na=False, nrows=MAX_ROWS + 1)
    except pd.errors.EmptyDataError as exc:
        raise TidyDataError(f"{path} is empty: expected a header line") from exc
    _refuse_missing([c for c in COLUMNS if c not in frame.columns], str(path))
    return frame.loc[:, list(COLUMNS)]


def _validate(text: pd.DataFrame, row_name: RowName) -> pd.DataFrame:
    if text.empty:
        raise TidyDataError("the trial export holds no trials")
    out = text.copy()
    for column in REQUIRED_TEXT:
        _refuse(text[column].str.strip() == "", "is empty", column, text, row_name)
    _refuse(text["study"] != text["study"].iloc[0], "names another study", "study", text, row_name)
    _refuse(~text["role"].isin(ROLES), f"must be one of {', '.join(ROLES)}", "role", text, row_name)
    for column in ("position", "repetition"):
        out[column] = _numbers(text, column, row_name, integer=True, blank=False).astype(np.int64)
    out["aborted"] = _booleans(text, "aborted", row_name, blank=False) == 1.0
    for column in OBJECTIVE:
        if column in BOOLEAN_MEASURES:
            out[column] = _booleans(text, column, row_name, blank=True)
        else:
            integer = column in INTEGER_MEASURES
            out[column] = _numbers(text, column, row_name, integer=integer, blank=True)
    twice = out.duplicated(["trial", "participant"]).to_numpy()
    _refuse(twice, "appears a second time for this trial", "participant", text, row_name)
    return out


def _refuse(
    bad: pd.Series | np.ndarray, rule: str, column: str, text: pd.DataFrame, row_name: RowName
) -> None:
    """Raise for the first row where ``bad`` holds, quoting its value."""
    if np.asarray(bad).any():
        position = first_position(bad)
        value = text[column].iloc[position]
        raise TidyDataError(f"{rule}, got {value!r}", row=row_name(position), column=column)


def _numbers(
    text: pd.DataFrame, column: str, row_name: RowName, *, integer: bool, blank: bool
) -> pd.Series:
    """A column of finite, non-negative numbers (every measure and count here is one)."""
    values = text[column].str.strip()
    empty = values == ""
    if not blank:
        _refuse(empty, "is empty", column, text, row_name)
    numbers = pd.to_numeric(values.where(~empty), errors="coerce")
    kind = "an integer" if integer else "a number"
    _refuse(numbers.isna() & ~empty, f"must be {kind}", column, text, row_name)
    _refuse(~np.isfinite(numbers) & ~empty, "must be finite", column, text, row_name)
    _refuse(numbers < 0, "must not be negative", column, text, row_name)
    if integer:
        fractional = numbers.notna() & (numbers != np.round(numbers))
        _refuse(fractional, f"must be {kind}", column, text, row_name)
    return numbers.astype(float)


def _booleans(text: pd.DataFrame, column: str, row_name: RowName, *, blank: bool) -> pd.Series:
    """``true``/``false`` as 1.0/0.0 (NaN where blank is allowed and given)."""
    values = text[column].str.strip().str.lower()
    allowed = {_TRUE, _FALSE} | ({""} if blank else set())
    _refuse(~values.isin(allowed), "must be true or false", column, text, row_name)
    return values.map({_TRUE: 1.0, _FALSE: 0.0, "": np.nan}).astype(float)
