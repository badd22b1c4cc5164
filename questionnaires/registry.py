"""The instruments shipped with navstudy, looked up by id and loaded once per process.

The tablet asks for its study's instrument on every poll and the service scores every response
with it, so a shipped instrument is parsed and validated once and then served from a cache: the
files are package data that do not change while the process runs, and the cached
:class:`~questionnaires.instrument.Instrument` is frozen, so no caller can alter what the next
one gets. A failing load raises and is not cached, so it is tried again next time.

A shipped instrument may have translation files beside it (``translations/<id>.<language>.yaml``,
:mod:`questionnaires.translations`): the paper's instrument stays byte for byte as published
and still reads in German.
"""

from __future__ import annotations

from functools import cache
from importlib import resources

from questionnaires.errors import InstrumentError
from questionnaires.instrument import Instrument, parse_instrument
from questionnaires.translations import with_translation
from questionnaires.yaml_files import read_yaml_file


def available_instruments() -> list[str]:
    """Ids of the instruments shipped with navstudy."""
    folder = resources.files("questionnaires") / "instruments"
    return sorted(
        p.name.removesuffix(".yaml") for p in folder.iterdir() if p.name.endswith(".yaml")
    )


@cache
def load_instrument(instrument_id: str) -> Instrument:
    """Load a shipped instrument by its id, the name of its file in ``instruments/``.

    Only ids of the registry (:func:`available_instruments`) are looked up, and an id is never
    taken as a path: a study protocol or a request names its instrument, so it must not make the
    service open a file of its choosing, nor learn from the answer whether one exists. The
    refusal is the same for every unknown id and lists the shipped ones. Only successful loads
    are cached, so the cache holds at most one entry per shipped instrument. A YAML file of
    one's own (an analyst's draft) is loaded with
    :func:`~questionnaires.instrument.load_instrument_file`.
    """
    known = available_instruments()
    if instrument_id not in known:
        raise InstrumentError(
            "instrument", f"{instrument_id!r} is not a shipped instrument (known: {known})"
        )
    package = resources.files("questionnaires")
    with resources.as_file(package / "instruments" / f"{instrument_id}.yaml") as path:
        data = read_yaml_file(path)
    for translation in sorted(
        (p for p in (package / "translations").iterdir() if p.name.startswith(f"{instrument_id}.")),
        key=lambda p: p.name,
    ):
        with resources.as_file(translation) as path:
            try:
                data = with_translation(data, read_yaml_file(path), instrument_id)
            except InstrumentError as exc:
                raise InstrumentError(f"{translation.name}: {exc.field}", exc.rule) from exc
    instrument = parse_instrument(data)
    if instrument.id != instrument_id:
        raise InstrumentError("id", f"must match its file name {instrument_id!r}")
    return instrument
