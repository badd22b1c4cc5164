"""An instrument in English and German with one of every item kind, two subscales on different
scales, and one reversed item per rated kind: what the file-rule and response tests change."""

from __future__ import annotations

import copy
from typing import Any


def both(english: str) -> dict[str, str]:
    return {"en": english, "de": f"{english} (de)"}


def _anchors() -> dict[str, Any]:
    return {"low": both("low"), "high": both("high")}


def _options(*codes: str) -> list[dict[str, Any]]:
    return [{"code": code, "label": both(code.upper())} for code in codes]


EVERY_KIND: dict[str, Any] = {
    "id": "every-kind",
    "version": "1",
    "languages": ["en", "de"],
    "title": {"en": "Every kind", "de": "Jede Art"},
    "scale": {"min": 1, "max": 5, "labels": {1: both("no"), 5: both("yes")}},
    "items": [
        {"id": "lik", "text": both("Likert")},  # 0, no kind: a Likert item
        {"id": "lik-r", "text": both("Likert reversed"), "reversed": True},  # 1
        {"id": "sd", "kind": "semantic_differential", "anchors": _anchors()},  # 2
        {"id": "sd-r", "kind": "semantic_differential", "anchors": _anchors(), "reversed": True},
        {"id": "vas", "kind": "visual_analogue", "text": both("VAS"), "anchors": _anchors()},  # 4
        {
            "id": "vas-r",
            "kind": "visual_analogue",
            "text": both("VAS reversed"),
            "anchors": _anchors(),
            "reversed": True,
        },
        {"id": "one", "kind": "single_choice", "text": both("One"), "options": _options("x", "y")},
        {
            "id": "many",
            "kind": "multiple_choice",
            "text": both("Many"),
            "options": _options("x", "y", "z"),
        },  # 7
        {
            "id": "words",
            "kind": "free_text",
            "text": both("Words"),
            "max_length": 10,
            "required": False,
        },  # 8
        {"id": "order", "kind": "ranking", "text": both("Order"), "rank": "conditions"},  # 9
    ],
    "subscales": [
        {"id": "ratings", "title": both("Ratings"), "scoring": "mean", "items": ["lik", "lik-r"]},
        {"id": "pairs", "title": both("Pairs"), "scoring": "mean", "items": ["sd", "sd-r"]},
        {"id": "analogue", "title": both("Analogue"), "scoring": "mean", "items": ["vas", "vas-r"]},
    ],
}
CONDITIONS = ("A", "B", "C")
ANSWERS: dict[str, Any] = {
    "lik": 4,
    "lik-r": 2,
    "sd": 1,
    "sd-r": 5,
    "vas": 30,
    "vas-r": 80,
    "one": "y",
    "many": ["z", "x"],
    "words": "  fine  ",
    "order": ["B", "C", "A"],
}


def every_kind() -> dict[str, Any]:
    """A fresh copy to change."""
    return copy.deepcopy(EVERY_KIND)
