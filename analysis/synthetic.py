"""Tidy exports made in code: the paper-shaped synthetic study and exports from given ratings.

No real study data ships with navstudy, yet the figure in the README and the speed benchmark need
an export with the paper's structure: a one-person frontal scenario and a two-person scenario with
three approaches, planners rated after every trial, items 2 and 4 reverse-coded. The effects follow
the paper's qualitative result (multimodal best and least variable, move_base worst, the gap wider
with two people); the numbers themselves mean nothing.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from analysis.tidy import COLUMNS
from questionnaires import Instrument, load_instrument

PAPER_STUDY: dict[str, tuple[str, ...]] = {
    "one_person": ("frontal",),
    "two_person": ("direct", "diverge", "one_side"),
}
"""The scenarios of the paper's study and their approaches, which the synthetic study reproduces.

The analysis imports nothing of the runtime (its data are plain text), so the ids are written
here; a test checks them against the control plane's vocabulary
(``policy_runtime.protocol.SCENARIO_APPROACHES``)."""
PLANNER_EFFECTS = {
    "multimodal": {"one_person": 0.9, "two_person": 0.9},
    "lidar": {"one_person": 0.7, "two_person": 0.6},
    "move_base": {"one_person": 0.1, "two_person": -0.5},
}
PLANNER_NOISE = {"multimodal": 0.55, "lidar": 0.7, "move_base": 0.95}

Cell = tuple[str, str, str, int]
"""One condition a participant rates: scenario, approach, planner, repetition."""


@dataclass(frozen=True)
class _Layout:
    """Which participant, cell and item each row of the export is (row-major in that order)."""

    person: np.ndarray
    cell: np.ndarray
    item: np.ndarray

    @classmethod
    def of(cls, participants: int, cells: int, items: int) -> _Layout:
        return cls(
            person=np.repeat(np.arange(participants), cells * items),
            cell=np.tile(np.repeat(np.arange(cells), items), participants),
            item=np.tile(np.arange(items), participants * cells),
        )


def synthetic_export(
    participants: int = 8,
    repetitions: int = 2,
    planners: Sequence[str] = ("multimodal", "lidar", "move_base"),
    instrument: Instrument | str = "pirk2022-social-navigation",
    seed: int = 7,
) -> pd.DataFrame:
    """A tidy export data frame: every participant x scenario x approach x planner x repetition.

    Planners not in the built-in effect table get no effect and medium noise.
    """
    if isinstance(instrument, str):
        instrument = load_instrument(instrument)
    cells = [
        (scenario, approach, planner, repetition)
        for scenario, approaches in PAPER_STUDY.items()
        for approach in approaches
        for planner in planners
        for repetition in range(1, repetitions + 1)
    ]
    layout = _Layout.of(participants, len(cells), len(instrument.items))
    coded = _coded_ratings(np.random.default_rng(seed), instrument, cells, layout, participants)
    return _export_frame(instrument, cells, layout, coded, participants)


def _coded_ratings(
    rng: np.random.Generator,
    instrument: Instrument,
    cells: Sequence[Cell],
    layout: _Layout,
    participants: int,
) -> np.ndarray:
    """Each row's coded rating: the scale's middle plus the planner's effect in the scenario, a
    participant offset, an item shift and the planner's noise, rounded onto the scale."""
    effect = np.array([PLANNER_EFFECTS.get(c[2], {}).get(c[0], 0.0) for c in cells])[layout.cell]
    noise = np.array([PLANNER_NOISE.get(c[2], 0.75) for c in cells])[layout.cell]
    offset = rng.normal(0.0, 0.45, participants)[layout.person]
    item_shift = rng.normal(0.0, 0.25, len(instrument.items))[layout.item]
    middle = (instrument.scale.min + instrument.scale.max) / 2
    total = len(layout.item)
    latent = middle + effect + offset + item_shift + rng.normal(0.0, 1.0, total) * noise
    return np.clip(np.rint(latent), instrument.scale.min, instrument.scale.max).astype(np.int64)


def _export_frame(
    instrument: Instrument,
    cells: Sequence[Cell],
    layout: _Layout,
    coded: np.ndarray,
    participants: int,
) -> pd.DataFrame:
    """The tidy rows of the coded ratings: raw values reverse-coded back, one trial per cell."""
    items = instrument.items
    cell, item = layout.cell, layout.item
    reversed_ = np.array([i.reversed for i in items])[item]
    raw = np.where(reversed_, instrument.scale.min + instrument.scale.max - coded, coded)
    trial = (layout.person * len(cells) + cell).astype(np.int64)
    codes = np.array([f"P{p + 1:0{len(str(participants))}d}" for p in range(participants)])
    start = pd.Timestamp("2026-05-04T09:00:00Z")
    stamps = (
        start + pd.to_timedelta(np.arange(participants * len(cells)) * 90, unit="s")
    ).strftime("%Y-%m-%dT%H:%M:%SZ")
    frame = pd.DataFrame(
        {
            "study": "synthetic-frontal-approach",
            "participant": codes[layout.person],
            "session": np.char.add("S-", codes)[layout.person],
            "trial": trial + 1,
            "scenario": np.array([c[0] for c in cells])[cell],
            "approach": np.array([c[1] for c in cells])[cell],
            "planner": np.array([c[2] for c in cells])[cell],
            "repetition": np.array([c[3] for c in cells])[cell],
            "instrument": instrument.id,
            "item": np.array([i.id for i in items])[item],
            "raw": raw,
            "reversed": np.where(reversed_, "true", "false"),
            "coded": coded,
            "submitted_at": np.asarray(stamps)[trial],
        }
    )
    return frame[list(COLUMNS)]


def export_from_ratings(
    ratings: Iterable[Mapping[str, Any]],
    instrument: Instrument | str = "pirk2022-social-navigation",
    study: str = "hand-built",
) -> pd.DataFrame:
    """A tidy export from trial records, for tests and examples that need exact values.

    Each record has ``participant``, ``scenario``, ``planner``, ``coded`` (item id -> coded value;
    raw is derived with the instrument's reverse-coding) and optionally ``repetition`` (default
    1), ``approach`` (default ``frontal``) and ``trial`` (default: the record's position).
    """
    if isinstance(instrument, str):
        instrument = load_instrument(instrument)
    flags = {item.id: item.reversed for item in instrument.items}
    low, high = instrument.scale.min, instrument.scale.max
    rows = []
    for position, record in enumerate(ratings):
        participant = str(record["participant"])
        for item, coded in record["coded"].items():
            reversed_ = flags.get(item, False)
            rows.append(
                {
                    "study": study,
                    "participant": participant,
                    "session": f"S-{participant}",
                    "trial": str(record.get("trial", position + 1)),
                    "scenario": record["scenario"],
                    "approach": record.get("approach", "frontal"),
                    "planner": record["planner"],
                    "repetition": record.get("repetition", 1),
                    "instrument": instrument.id,
                    "item": item,
                    "raw": low + high - coded if reversed_ else coded,
                    "reversed": reversed_,
                    "coded": coded,
                    "submitted_at": "2026-05-04T09:00:00Z",
                }
            )
    return pd.DataFrame(rows, columns=list(COLUMNS))
