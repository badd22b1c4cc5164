"""A study's codebook: every item, subscale and scoring rule of its instruments, and which
download holds each answer.

An analyst reading ``export.csv`` or ``forms.csv`` a year later needs to know what ``q3`` asked,
on which scale, whether it was reverse-coded and how the subscales are scored; the codebook says
it from the instruments themselves (each text in every language, as
:meth:`~questionnaires.Instrument.to_dict` writes it) and the scoring rules' own words
(:data:`~questionnaires.SCORING_RULES`), so it can never disagree with how answers were coded.
"""

from __future__ import annotations

from typing import Any

from sqlmodel import Session

from questionnaires import SCORING_RULES, Instrument, Item, RatedItem, load_instrument
from service.db.models import Study
from service.db.rows import stored_id
from service.phases import PER_TRIAL, PHASES
from service.studies import planners_of
from service.study_forms import phase_instruments


def stored_in(item: Item, phase: str) -> str:
    """The download that holds an answer to ``item`` asked in ``phase``."""
    if isinstance(item, RatedItem):
        return "export.csv" if phase == PER_TRIAL else "forms.csv"
    return {"free_text": "free_text.csv", "ranking": "rankings.csv"}.get(item.kind, "forms.csv")


def _item(instrument: Instrument, item: Item, phases: list[str]) -> dict[str, Any]:
    subscale = next((s.id for s in instrument.subscales if item.id in s.items), None)
    scale = None
    if isinstance(item, RatedItem):
        rated_on = item.own_scale or instrument.scale
        scale = {"min": rated_on.min, "max": rated_on.max}
    return {
        "id": item.id,
        "kind": item.kind,
        "required": item.required,
        "reversed": item.reversed,
        "scale": scale,
        "subscale": subscale,
        "options": [option.code for option in getattr(item, "options", ())],
        "stored_in": sorted({stored_in(item, phase) for phase in phases}),
    }


def _instrument(instrument: Instrument, phases: list[str]) -> dict[str, Any]:
    composite = instrument.composite
    return {
        "id": instrument.id,
        "version": instrument.version,
        "phases": phases,
        "items": [_item(instrument, item, phases) for item in instrument.items],
        "subscales": [
            {
                "id": s.id,
                "items": list(s.items),
                "reversed_items": instrument.reversed_items(s.id),
                "scoring": s.scoring,
                "rule": SCORING_RULES[s.scoring].words,
            }
            for s in instrument.subscales
        ],
        "composite": None
        if composite is None
        else {
            "items": instrument.composite_items,
            "scoring": composite.scoring,
            "rule": SCORING_RULES[composite.scoring].words,
        },
        "definition": instrument.to_dict(),
    }


def codebook(db: Session, study: Study) -> dict[str, Any]:
    """The study's codebook (plain data; :class:`~service.api.schemas.CodebookOut`)."""
    asked: dict[str, list[str]] = {}
    for phase in PHASES:
        for instrument_id in phase_instruments(study, phase):
            asked.setdefault(instrument_id, []).append(phase)
    return {
        "study": study.slug,
        "languages": study.languages,
        "phases": {phase: phase_instruments(study, phase) for phase in PHASES},
        "conditions": [
            {"label": p.code, "planner": p.name} for p in planners_of(db, stored_id(study))
        ],
        "instruments": [
            _instrument(load_instrument(instrument_id), phases)
            for instrument_id, phases in asked.items()
        ],
    }
