"""The validated tidy export and the participant means that every analysis starts from.

Within-subject Likert data must not treat trials as independent observations, so every summary,
test and plot reads :attr:`TidyData.means` (one value per participant x scenario x planner x item,
repeated trials averaged first) instead of the raw rows. Computing it once here keeps the summary,
the tests and the figure on exactly the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import pandas as pd

from questionnaires import Instrument

COLUMNS: tuple[str, ...] = (
    "study",
    "participant",
    "session",
    "trial",
    "scenario",
    "approach",
    "planner",
    "repetition",
    "instrument",
    "item",
    "raw",
    "reversed",
    "coded",
    "submitted_at",
)

COLUMN_DESCRIPTIONS: dict[str, str] = {
    "study": "Study identifier.",
    "participant": "Pseudonymous participant code.",
    "session": "Session identifier within the study.",
    "trial": "Trial identifier; one questionnaire response per trial.",
    "scenario": "Scenario id, e.g. one_person (frontal approach) or two_person.",
    "approach": "How the participant(s) approached the robot: frontal, direct, diverge, one_side.",
    "planner": "The planner (condition) that drove the robot; hidden from participants.",
    "repetition": "Repetition number of this scenario x approach x planner for the participant.",
    "instrument": "Questionnaire instrument id.",
    "item": "Questionnaire item id.",
    "raw": "The value the participant chose on the instrument's scale.",
    "reversed": "Whether the item is negatively worded and reverse-coded.",
    "coded": "The analyzed value: raw, or min + max - raw for reversed items.",
    "submitted_at": "When the response was stored (ISO 8601, UTC).",
}

COMPOSITE = "composite"
"""The item id of the composite score: the mean of a participant's coded items in one cell."""


def score_ids(instrument: Instrument) -> list[str]:
    """The scores the analysis derives from an instrument's items, as extra item ids: each
    subscale's (its id), then the composite where the instrument defines one or has no
    subscales (the paper's five items). An instrument of separate dimensions, such as RoSAS
    (warmth, competence, discomfort), gets no composite: their mean would mean nothing."""
    subscales = [subscale.id for subscale in instrument.subscales]
    composite = instrument.composite is not None or not subscales
    return [*subscales, *([COMPOSITE] if composite else [])]


def score_items(instrument: Instrument, score: str) -> list[str]:
    """The items a score (from :func:`score_ids`) averages."""
    if score == COMPOSITE:
        return instrument.composite_items
    return list(instrument.subscale(score).items)


def score_descriptions(instrument: Instrument) -> dict[str, str]:
    """What each derived score is, for the report and the codebook."""
    return {
        score: f"mean of the coded items {', '.join(score_items(instrument, score))} of a cell"
        for score in score_ids(instrument)
    }


SCENARIO_NAMES: dict[str, str] = {"one_person": "One person", "two_person": "Two people"}
"""Display names, and the paper's panel order (one person left, two people right)."""

UNIT_KEYS = ["scenario", "planner", "item", "participant"]


def scenario_display_name(scenario: str) -> str:
    """A readable panel title; protocols may define scenario ids this table does not know."""
    return SCENARIO_NAMES.get(scenario, scenario.replace("_", " ").capitalize())


def display_order(scenarios: list[str]) -> list[str]:
    """Known scenarios in the paper's order first, then the others as they first appear."""
    known = [s for s in SCENARIO_NAMES if s in scenarios]
    return known + [s for s in scenarios if s not in SCENARIO_NAMES]


@dataclass
class TidyData:
    """A validated tidy export: one row per item response, plus what the analysis needs to know.

    ``frame`` holds the contract's columns with categorical ids; ``planners`` and ``scenarios``
    fix the order of rows, colours and panels; ``warnings`` are the data problems that did not
    stop the analysis but must reach the report, because nothing may be dropped silently.
    """

    frame: pd.DataFrame
    instrument: Instrument
    planners: tuple[str, ...]
    scenarios: tuple[str, ...]
    warnings: list[str] = field(default_factory=list)
    source: str = "data frame"

    @property
    def items(self) -> list[str]:
        """The instrument's item ids, in its order."""
        return self.instrument.item_ids

    @property
    def scores(self) -> list[str]:
        """The derived scores (:func:`score_ids`): subscales, then the composite if any."""
        return score_ids(self.instrument)

    @property
    def n_participants(self) -> int:
        return int(self.frame["participant"].nunique())

    @cached_property
    def item_means(self) -> pd.DataFrame:
        """Wide: one row per scenario x planner x participant, one column per item (NaN: none).

        Repeated trials (repetitions and, for two-person scenarios, approaches) are averaged.
        """
        return (
            self.frame.groupby(["scenario", "planner", "participant", "item"], observed=True)[
                "coded"
            ]
            .mean()
            .unstack("item")
            .reindex(columns=self.items)
        )

    @cached_property
    def means(self) -> pd.DataFrame:
        """One row per participant x scenario x planner x item (and score): ``value``.

        A score (a subscale's, or the composite) is the mean of its coded item means in a cell;
        a cell that lacks one of its items gets no score, and the loader has already put that
        in ``warnings``.
        """
        item_means = self.item_means
        scores = [
            item_means[score_items(self.instrument, score)].mean(axis=1, skipna=False).rename(score)
            for score in self.scores
        ]
        wide = pd.concat([item_means, *scores], axis=1)
        wide.columns = pd.Index(wide.columns, name="item")
        long = wide.stack(future_stack=True).rename("value").dropna().reset_index()
        long["scenario"] = pd.Categorical(long["scenario"], categories=list(self.scenarios))
        long["planner"] = pd.Categorical(long["planner"], categories=list(self.planners))
        long["item"] = pd.Categorical(long["item"], categories=[*self.items, *self.scores])
        return long.sort_values(UNIT_KEYS, ignore_index=True)[[*UNIT_KEYS, "value"]]
