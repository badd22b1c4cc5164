"""Questionnaire instruments: YAML files, their pydantic validation, scoring with reverse-coding,
and the registry of shipped ones (loaded once per process).

This package imports nothing else of navstudy, so that the service, the analysis and an analyst's
laptop all score a response the same way.
"""

from questionnaires.instrument import (
    Instrument,
    InstrumentError,
    Item,
    Scale,
    ScoredItem,
    load_instrument_file,
    parse_instrument,
)
from questionnaires.registry import available_instruments, load_instrument

__all__ = [
    "Instrument",
    "InstrumentError",
    "Item",
    "Scale",
    "ScoredItem",
    "available_instruments",
    "load_instrument",
    "load_instrument_file",
    "parse_instrument",
]
