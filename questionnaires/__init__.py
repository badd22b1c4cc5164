"""Questionnaire instruments: YAML files, their pydantic validation, the answers each item kind
accepts, coding with reverse-coding, subscale scores, and the registry of shipped ones (loaded
once per process).

This package imports nothing else of navstudy, so that the service, the analysis and an analyst's
laptop all validate and score a response the same way.
"""

from questionnaires.answers import Answer
from questionnaires.errors import InstrumentError
from questionnaires.instrument import Instrument, ScoredItem, load_instrument_file, parse_instrument
from questionnaires.items import ITEM_KINDS, Item, Option, RatedItem
from questionnaires.registry import available_instruments, load_instrument
from questionnaires.scales import Scale
from questionnaires.subscales import SCORING_RULES, Response, Subscale
from questionnaires.texts import Text

__all__ = [
    "ITEM_KINDS",
    "SCORING_RULES",
    "Answer",
    "Instrument",
    "InstrumentError",
    "Item",
    "Option",
    "RatedItem",
    "Response",
    "Scale",
    "ScoredItem",
    "Subscale",
    "Text",
    "available_instruments",
    "load_instrument",
    "load_instrument_file",
    "parse_instrument",
]
