"""Tidy exports made in code: the paper-shaped synthetic study and exports from given ratings.

No real study data ships with navstudy, yet the figure in the README and the speed benchmark need
an export with the paper's structure: a one-person frontal scenario and a two-person scenario with
three approaches, planners rated after every trial, items 2 and 4 reverse-coded. The effects follow
the paper's qualitative result (multimodal best and least variable, move_base worst, the gap wider
with two people); the numbers themselves mean nothing.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from analysis.tidy import COLUMNS
from questionnaires import Instrument, load_instrument

APPROACHES = {"one_person": ("frontal",), "two_person": ("direct", "diverge", "one_side")}
PLANNER_EFFECTS = {
    "multimodal": {"one_person": 0.9, "two_person": 0.9},
    "lidar": {"one_person": 0.7, "two_person": 0.6},
    "move_base": {"one_person": 0.1, "two_person": -0.5},
}
PLANNER_NOISE = {"multimodal": 0.55, "lidar": 0.7, "move_base": 0.95}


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
    rng = np.random.default_rng(seed)
    items = instrument.items
    cells = [
        (scenario, approach, planner, repetition)
        for scenario, approaches in APPROACHES.items()
        for approach in approaches
        for planner in planners
        for repetition in range(1, repetitions + 1)
    ]
    n_cells, n_items = len(cells), len(items)
    per_person = n_cells * n_items
    total = participants * per_person
    person = np.repeat(np.arange(participants), per_person)
    cell = np.tile(np.repeat(np.arange(n_cells), n_items), participants)
    item = np.tile(np.arange(n_items), participants * n_cells)
    scenario = np.array([c[0] for c in cells])[cell]
    planner = np.array([c[2] for c in cells])[cell]
    effect = np.array([PLANNER_EFFECTS.get(c[2], {}).get(c[0], 0.0) for c in cells])[cell]
    noise = np.array([PLANNER_NOISE.get(c[2], 0.75) for c in cells])[cell]
    offset = rng.normal(0.0, 0.45, participants)[person]
    item_shift = rng.normal(0.0, 0.25, n_items)[item]
    middle = (instrument.scale.min + instrument.scale.max) / 2
    latent = middle + effect + offset + item_shift + rng.normal(0.0, 1.0, total) * noise
    coded = np.clip(np.rint(latent), instrument.scale.min, instrument.scale.max).astype(np.int64)
    reversed_ = np.array([i.reversed for i in items])[item]
    raw = np.where(reversed_, instrument.scale.min + instrument.scale.max - coded, coded)
    trial = (person * n_cells + cell).astype(np.int64)
    codes = np.array([f"P{p + 1:0{len(str(participants))}d}" for p in range(participants)])
    start = pd.Timestamp("2026-05-04T09:00:00Z")
    stamps = (start + pd.to_timedelta(np.arange(participants * n_cells) * 90, unit="s")).strftime(
        "%Y-%m-%dT%H:%M:%SZ"
    )
    frame = pd.DataFrame(
        {
            "study": "synthetic-frontal-approach",
            "participant": codes[person],
            "session": np.char.add("S-", codes)[person],
            "trial": trial + 1,
            "scenario": scenario,
            "approach": np.array([c[1] for c in cells])[cell],
            "planner": planner,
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
