"""Reading and validating the tidy export, from a CSV file or a data frame.

An export that silently lost or mangled rows would bias every number downstream, so anything that
contradicts the contract or the instrument is refused with the line (CSV) or row (data frame) and
the column at fault, and gaps that the analysis can live with (a participant without data for a
scenario or a planner, an incomplete response) become warnings that the report prints.

The CSV path is the fast one: pyarrow's multi-threaded reader with explicit types (dictionaries of
text for ids, int64 for values). Only when that parse fails does a second, slower read of every
column as text (pandas) find the cell to blame. Both readers keep each id's exact text ("007" is not
"7") and take only an empty cell as blank.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.csv as pa_csv

from analysis.tidy import COLUMNS, TidyData, display_order
from questionnaires import Instrument, InstrumentError, load_instrument

ID_COLUMNS = (
    "study",
    "participant",
    "session",
    "trial",
    "scenario",
    "approach",
    "planner",
    "instrument",
    "item",
    "submitted_at",
)
INTEGER_COLUMNS = ("repetition", "raw", "coded")
BLANK = ""
"""The one text that reads as a missing value: "NA" or "None" may be someone's id, and a value
column that holds them is refused with the text, not as empty."""
_TRUE = frozenset({"true", "t", "1", "yes"})
_FALSE = frozenset({"false", "f", "0", "no"})
_MAX_EXAMPLES = 8

RowName = Callable[[int], str]


class TidyDataError(ValueError):
    """The export breaks the contract; ``row`` and ``column`` say where (either may be None).

    ``source`` names the file at fault where an analysis reads more than one (the trial export
    beside the tidy one); None means the tidy export.
    """

    def __init__(self, message: str, *, row: str | None = None, column: str | None = None) -> None:
        where = ", ".join(part for part in (row, f"column {column!r}" if column else None) if part)
        super().__init__(f"{where}: {message}" if where else message)
        self.row = row
        self.column = column
        self.source: str | None = None


def load(
    source: str | Path | pd.DataFrame | TidyData,
    instrument: str | Instrument | None = None,
    planners: Sequence[str] | None = None,
) -> TidyData:
    """Read and validate a tidy export of one instrument (a CSV path or a data frame with the
    contract's columns); an export that mixes instruments is refused naming the first row of
    another (:func:`load_each` reads each of them).

    ``instrument`` (an id, a YAML path or an :class:`Instrument`) defaults to the one the export
    names; ``planners`` both restricts the allowed planners and fixes their order, which otherwise
    follows their first appearance in the data.
    """
    if isinstance(source, TidyData):
        return source
    frame, row_name, what = _read(source)
    return _validate(frame, row_name, what, instrument, planners)


def load_each(
    source: str | Path | pd.DataFrame | TidyData,
    instrument: str | Instrument | None = None,
    planners: Sequence[str] | None = None,
) -> list[TidyData]:
    """Each instrument of an export on its own, in the order they first appear: a study may ask
    several after each trial (the paper's items and RoSAS), and each has its own items and
    scale. The file is read once; an error names the line or row of the whole export.

    With ``instrument``, the rows of that instrument only, where the export names others too;
    an export of one instrument is checked against it as by :func:`load`.
    """
    if isinstance(source, TidyData):
        return [source]
    return _each(*_read(source), instrument, planners)


def read_export(source: str | Path | pd.DataFrame) -> pd.DataFrame:
    """The whole export with the analysis dtypes, in its own row order, once every instrument
    of it is checked as :func:`load_each` checks it: what a typed copy (Parquet) holds."""
    frame, row_name, what = _read(source)
    _each(frame, row_name, what, None, None)
    return frame


def _each(
    frame: pd.DataFrame,
    row_name: RowName,
    what: str,
    instrument: str | Instrument | None,
    planners: Sequence[str] | None,
) -> list[TidyData]:
    ids = [str(i) for i in pd.unique(frame["instrument"])]
    wanted = instrument if isinstance(instrument, str | None) else instrument.id
    if len(ids) <= 1 or (wanted is not None and wanted not in ids):
        return [_validate(frame, row_name, what, instrument, planners)]
    chosen: list[str | Instrument] = list(ids) if instrument is None else [instrument]
    return [_one_instrument(frame, row_name, what, one, planners) for one in chosen]


def _one_instrument(
    frame: pd.DataFrame,
    row_name: RowName,
    what: str,
    instrument: str | Instrument,
    planners: Sequence[str] | None,
) -> TidyData:
    """The rows of ``instrument`` validated alone, each still named by its place in ``frame``."""
    wanted = instrument if isinstance(instrument, str) else instrument.id
    mask = (frame["instrument"] == wanted).to_numpy()
    positions = np.flatnonzero(mask)
    part = frame.loc[mask].reset_index(drop=True)
    for column in ID_COLUMNS:
        part[column] = part[column].cat.remove_unused_categories()
    return _validate(part, lambda p: row_name(int(positions[p])), what, instrument, planners)


def _read(source: str | Path | pd.DataFrame) -> tuple[pd.DataFrame, RowName, str]:
    """The export with the analysis dtypes, how its rows are named, and what it is."""
    if isinstance(source, pd.DataFrame):
        _require_columns(list(source.columns), "the data frame")
        row_name = frame_rows(source)
        frame = source.loc[:, list(COLUMNS)].reset_index(drop=True)
        for column in frame.columns:
            if isinstance(frame[column].dtype, pd.CategoricalDtype):
                frame[column] = frame[column].cat.remove_unused_categories()
        return _coerce(frame, row_name), row_name, "data frame"
    return _read_csv(Path(source)), csv_lines, str(source)


def csv_lines(position: int) -> str:
    return f"line {position + 2}"


def frame_rows(frame: pd.DataFrame) -> RowName:
    index = frame.index
    return lambda position: f"row {index[position]!r}"


def _require_columns(present: list[str], what: str) -> None:
    missing = [c for c in COLUMNS if c not in present]
    if missing:
        raise TidyDataError(
            f"is missing from {what} (a tidy export has the columns {', '.join(COLUMNS)})",
            column=missing[0],
        )


def _read_csv(path: Path) -> pd.DataFrame:
    if not path.is_file():
        raise TidyDataError(f"no such file: {path}")
    try:
        header = pd.read_csv(path, nrows=0)
    except pd.errors.EmptyDataError as exc:
        raise TidyDataError(f"{path} is empty: expected a header line") from exc
    _require_columns(list(header.columns), str(path))
    try:
        frame = _read_typed(path)
    except pa.ArrowException:
        # A blank or non-integer value, a short line, bad UTF-8: read every column as text so that
        # _coerce (or pandas' parser) can say where.
        frame = pd.read_csv(
            path, usecols=list(COLUMNS), dtype=str, keep_default_na=False, na_values=[BLANK]
        )
    return _coerce(frame, csv_lines)


def _read_typed(path: Path) -> pd.DataFrame:
    """The export with its analysis types straight from pyarrow's reader; raises on the first
    value that does not fit them. Categories are sorted, as the text path's are, so that every
    table downstream comes out in the same order whichever reader ran."""
    text = pa.dictionary(pa.int32(), pa.string())
    types = dict.fromkeys((*ID_COLUMNS, "reversed"), text) | dict.fromkeys(
        INTEGER_COLUMNS, pa.int64()
    )
    table = pa_csv.read_csv(
        path,
        parse_options=pa_csv.ParseOptions(newlines_in_values=True),
        convert_options=pa_csv.ConvertOptions(
            column_types=types,
            include_columns=list(COLUMNS),
            null_values=[BLANK],
            strings_can_be_null=True,
        ),
    )
    if any(table.column(c).null_count for c in INTEGER_COLUMNS):
        raise pa.ArrowInvalid("a blank integer")
    frame = table.to_pandas(split_blocks=True)
    for column in (*ID_COLUMNS, "reversed"):
        frame[column] = _sorted_categories(frame[column])
    return frame


def _sorted_categories(values: pd.Series) -> pd.Series:
    """``values`` with its categories in sorted order: a permutation of the codes (one numpy
    take), where reorder_categories would look every category up again."""
    categories = values.cat.categories
    order = categories.argsort()
    rank = np.empty(len(order), dtype=np.int32)
    rank[order] = np.arange(len(order), dtype=np.int32)
    codes = values.cat.codes.to_numpy()
    recoded = np.where(codes < 0, codes, rank[codes])
    return pd.Series(pd.Categorical.from_codes(recoded, categories[order]), name=values.name)


def _text_categories(values: pd.Series) -> bool:
    return pd.api.types.is_string_dtype(values.cat.categories)


def first_position(mask: np.ndarray | pd.Series) -> int:
    return int(np.flatnonzero(np.asarray(mask))[0])


def _coerce(frame: pd.DataFrame, row_name: RowName) -> pd.DataFrame:
    """Give every column its analysis dtype, refusing blanks and values of the wrong kind.

    Columns are replaced in place on a shallow copy: building a new frame would stack the integer
    columns into a fresh block, a copy of every value that the checks do not need.
    """
    out = frame.loc[:, list(COLUMNS)].copy(deep=False)
    for column in ID_COLUMNS:
        values = out[column]
        if not isinstance(values.dtype, pd.CategoricalDtype):
            values = values.astype("category")
        if not _text_categories(values):
            values = values.cat.rename_categories(values.cat.categories.astype(str))
        blank = values.isna()
        if column != "submitted_at" and blank.any():
            raise TidyDataError("is empty", row=row_name(first_position(blank)), column=column)
        if values is not out[column]:
            out[column] = values
    for column in INTEGER_COLUMNS:
        if out[column].dtype != np.int64:
            out[column] = _integers(out[column], column, row_name)
    out["reversed"] = _booleans(out["reversed"], row_name)
    return out


def _integers(values: pd.Series, column: str, row_name: RowName) -> pd.Series:
    if values.dtype == np.int64:
        return values
    if values.dtype == bool:
        raise TidyDataError("must hold integers, not true/false", row=row_name(0), column=column)
    numbers = pd.to_numeric(values, errors="coerce")
    bad = numbers.isna().to_numpy()
    if bad.any():
        position = first_position(bad)
        shown = values.iloc[position]
        rule = "is empty" if pd.isna(shown) else f"must be an integer, got {shown!r}"
        raise TidyDataError(rule, row=row_name(position), column=column)
    fractional = (numbers != np.round(numbers)).to_numpy()
    if fractional.any():
        position = first_position(fractional)
        raise TidyDataError(
            f"must be an integer, got {values.iloc[position]!r}",
            row=row_name(position),
            column=column,
        )
    return numbers.astype(np.int64)


def _booleans(values: pd.Series, row_name: RowName) -> pd.Series:
    if values.dtype == bool:
        return values
    if values.isna().any():
        raise TidyDataError(
            "is empty", row=row_name(first_position(values.isna())), column="reversed"
        )
    categories = values.astype("category")
    mapping = {}
    for category in categories.cat.categories:
        text = str(category).strip().lower()
        if text not in _TRUE | _FALSE:
            position = first_position(categories == category)
            raise TidyDataError(
                f"must be true or false, got {category!r}",
                row=row_name(position),
                column="reversed",
            )
        mapping[category] = text in _TRUE
    return categories.map(mapping).astype(bool)


def _single_value(frame: pd.DataFrame, column: str, row_name: RowName) -> str:
    """The one value ``column`` holds in every row; an export mixes no studies or instruments."""
    values = frame[column]
    first = str(values.iloc[0]) if len(values) else ""
    other = (values != first).to_numpy()
    if other.any():
        position = first_position(other)
        raise TidyDataError(
            f"names {column} {values.iloc[position]!r} but earlier rows name {first!r}: "
            f"analyze one {column} at a time",
            row=row_name(position),
            column=column,
        )
    return first


def _resolve_instrument(
    frame: pd.DataFrame, instrument: str | Instrument | None, row_name: RowName
) -> Instrument:
    ids = frame["instrument"]
    if instrument is None:
        instrument = _single_value(frame, "instrument", row_name)
    if isinstance(instrument, str):
        try:
            instrument = load_instrument(instrument)
        except InstrumentError as exc:
            raise TidyDataError(str(exc), column="instrument") from exc
    wrong = (ids != instrument.id).to_numpy()
    if wrong.any():
        position = first_position(wrong)
        raise TidyDataError(
            f"names instrument {ids.iloc[position]!r}, not {instrument.id!r}",
            row=row_name(position),
            column="instrument",
        )
    return instrument


def _check_items(frame: pd.DataFrame, instrument: Instrument, row_name: RowName) -> None:
    """Unknown items, values off the scale, and a reversed/coded pair that disagrees."""
    items = frame["item"]
    known = set(instrument.item_ids)
    unknown = [c for c in items.cat.categories if c not in known]
    if unknown:
        position = first_position(items.isin(unknown))
        raise TidyDataError(
            f"{items.iloc[position]!r} is not an item of instrument {instrument.id!r} "
            f"(items: {', '.join(instrument.item_ids)})",
            row=row_name(position),
            column="item",
        )
    low, high = instrument.scale.min, instrument.scale.max
    for column in ("raw", "coded"):
        values = frame[column].to_numpy()
        off = (values < low) | (values > high)
        if off.any():
            position = first_position(off)
            raise TidyDataError(
                f"{values[position]} is outside the scale {low}..{high} of {instrument.id!r}",
                row=row_name(position),
                column=column,
            )
    flags = {item.id: item.reversed for item in instrument.items}
    expected_reversed = items.map(flags).astype(bool).to_numpy()
    reversed_ = frame["reversed"].to_numpy()
    disagree = expected_reversed != reversed_
    if disagree.any():
        position = first_position(disagree)
        raise TidyDataError(
            f"says reversed={bool(reversed_[position])} but item {items.iloc[position]!r} of "
            f"{instrument.id!r} has reversed={bool(expected_reversed[position])}",
            row=row_name(position),
            column="reversed",
        )
    raw = frame["raw"].to_numpy()
    expected = np.where(expected_reversed, instrument.scale.reverse(raw), raw)
    miscoded = expected != frame["coded"].to_numpy()
    if miscoded.any():
        position = first_position(miscoded)
        raise TidyDataError(
            f"is {frame['coded'].iloc[position]} but raw {raw[position]} of item "
            f"{items.iloc[position]!r} codes to {expected[position]}",
            row=row_name(position),
            column="coded",
        )


def _check_duplicates(frame: pd.DataFrame, row_name: RowName) -> None:
    """A participant answering an item of a trial twice (the study is known to be one).

    A two-person trial legitimately holds two answer sheets, one per participant, so the key is
    trial x participant x item; it is built from the category codes to stay a fast int64 hash.
    """
    key = np.zeros(len(frame), dtype=np.int64)
    for column in ("trial", "participant", "item"):
        codes = frame[column].cat.codes.to_numpy(np.int64)
        key = key * (len(frame[column].cat.categories) + 1) + codes
    duplicated = pd.Index(key).duplicated()
    if duplicated.any():
        position = first_position(duplicated)
        raise TidyDataError(
            f"participant {frame['participant'].iloc[position]!r} answers item "
            f"{frame['item'].iloc[position]!r} of trial {frame['trial'].iloc[position]!r} "
            "a second time",
            row=row_name(position),
            column="item",
        )


def _planner_order(
    frame: pd.DataFrame, planners: Sequence[str] | None, row_name: RowName
) -> tuple[list[str], list[str]]:
    seen = [str(p) for p in frame["planner"].unique()]
    if planners is None:
        return seen, []
    allowed = [str(p) for p in planners]
    unknown = ~frame["planner"].isin(allowed).to_numpy()
    if unknown.any():
        position = first_position(unknown)
        raise TidyDataError(
            f"{frame['planner'].iloc[position]!r} is not one of the planners {', '.join(allowed)}",
            row=row_name(position),
            column="planner",
        )
    unused = [p for p in allowed if p not in seen]
    warnings = [f"planner {p!r} is listed but has no responses." for p in unused]
    return [p for p in allowed if p in seen], warnings


def _examples(labels: list[str]) -> str:
    shown = ", ".join(labels[:_MAX_EXAMPLES])
    more = len(labels) - _MAX_EXAMPLES
    return f"{shown} and {more} more" if more > 0 else shown


def _coverage_warnings(data: TidyData) -> list[str]:
    """Gaps that shrink n somewhere: they are allowed, but the report must say so."""
    warnings: list[str] = []
    cells = data.item_means
    participants = [str(p) for p in data.frame["participant"].unique()]
    index = cells.index.to_frame(index=False).astype(str)
    for scenario in data.scenarios:
        here = index[index["scenario"] == scenario]
        have = set(here["participant"])
        absent = [p for p in participants if p not in have]
        if absent:
            warnings.append(
                f"scenario {scenario!r}: no data for participant(s) {_examples(absent)}; "
                "they are not counted in that scenario's n."
            )
        for planner in data.planners:
            with_planner = set(here.loc[here["planner"] == planner, "participant"])
            lacking = [p for p in participants if p in have and p not in with_planner]
            if lacking:
                warnings.append(
                    f"scenario {scenario!r}: participant(s) {_examples(lacking)} have no trials "
                    f"with planner {planner!r}; they are left out of the within-subject "
                    "intervals and the paired tests that need that planner."
                )
    short = cells.isna().any(axis=1).to_numpy()
    if short.any():
        labels = [f"{p} ({s}, {pl})" for s, pl, p in cells.index[short]]
        warnings.append(
            f"{int(short.sum())} participant x scenario x planner cell(s) lack some of the "
            f"{len(data.items)} items ({_examples(labels)}); they have no composite score."
        )
    unanswered = [item for item in data.items if cells[item].isna().all()]
    if unanswered:
        warnings.append(f"item(s) {', '.join(unanswered)} have no responses at all.")
    return warnings


def _validate(
    frame: pd.DataFrame,
    row_name: RowName,
    source: str,
    instrument: str | Instrument | None,
    planners: Sequence[str] | None,
) -> TidyData:
    if frame.empty:
        raise TidyDataError(f"{source} holds no responses")
    _single_value(frame, "study", row_name)
    resolved = _resolve_instrument(frame, instrument, row_name)
    _check_items(frame, resolved, row_name)
    _check_duplicates(frame, row_name)
    planner_order, warnings = _planner_order(frame, planners, row_name)
    scenarios = display_order([str(s) for s in frame["scenario"].unique()])
    data = TidyData(
        frame=frame,
        instrument=resolved,
        planners=tuple(planner_order),
        scenarios=tuple(scenarios),
        warnings=warnings,
        source=source,
    )
    data.warnings += _coverage_warnings(data)
    return data
