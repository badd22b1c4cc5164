"""The shipped instruments are read once per process: the tablet's poll and every scored
response get the same frozen object, and a failing load is not remembered."""

from __future__ import annotations

import copy
import pickle
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from pydantic import ValidationError

import questionnaires
from questionnaires import InstrumentError, load_instrument

PIRK = "pirk2022-social-navigation"
_opened: list[str] | None = None


def _record_opens(event: str, args: tuple[object, ...]) -> None:
    if event == "open" and _opened is not None and isinstance(args[0], str | Path):
        _opened.append(str(args[0]))


sys.addaudithook(_record_opens)  # audit hooks stay for the process; it records only in opened()


@contextmanager
def opened() -> Iterator[list[str]]:
    """The paths of the files opened inside the block (Python's ``open`` audit event)."""
    global _opened
    _opened = []
    try:
        yield _opened
    finally:
        _opened = None


def test_a_second_load_is_the_same_object_and_reads_no_file() -> None:
    load_instrument.cache_clear()
    shipped = str(Path(questionnaires.__file__).parent / "instruments" / f"{PIRK}.yaml")
    with opened() as first_reads:
        first = load_instrument(PIRK)
    assert shipped in first_reads  # the hook does see the file being read
    with opened() as second_reads:
        second = load_instrument(PIRK)
    assert second is first
    assert second_reads == []


def test_the_cached_instrument_cannot_be_changed_by_a_caller() -> None:
    instrument = load_instrument(PIRK)
    with pytest.raises(ValidationError, match="frozen"):
        instrument.title = "changed"  # type: ignore[misc]  # the point: frozen models refuse it
    with pytest.raises(TypeError):
        instrument.scale.labels[1] = "changed"  # type: ignore[index]  # a read-only mapping
    with pytest.raises(AttributeError):
        instrument.items.append(instrument.items[0])  # type: ignore[attr-defined]  # a tuple
    assert load_instrument(PIRK).scale.labels[1] == "Strongly disagree"


def test_the_frozen_instrument_is_still_a_plain_value() -> None:
    """Pickled (another process) and deep-copied (a caller's copy), it stays equal."""
    instrument = load_instrument(PIRK)
    assert pickle.loads(pickle.dumps(instrument)) == instrument
    copied = copy.deepcopy(instrument)
    assert copied == instrument and copied is not instrument
    assert dict(copied.scale.labels) == dict(instrument.scale.labels)


def test_a_failing_load_is_not_cached() -> None:
    load_instrument.cache_clear()
    for _ in range(2):
        with pytest.raises(InstrumentError, match="not a shipped instrument"):
            load_instrument("no-such-instrument")
    assert load_instrument.cache_info().currsize == 0
    assert load_instrument(PIRK).id == PIRK
    assert load_instrument.cache_info().currsize == 1
