"""Readable words for the ids a study uses: scenarios, approaches, the reasons a trial ended, and
what the robot's runtime reports (its state, its events, the safety rule that stopped it).

One vocabulary for every screen (console, runner, analyst page, tablet), so that a participant,
an experimenter and an analyst read the same words for the same thing and no page shows a raw id
such as ``one_side`` or ``goal_reached``. An id missing here (a newer runtime's end reason) is
shown as it is by :func:`label`, never as an error. Each table is keyed by its vocabulary's
``Literal`` (:mod:`policy_runtime.protocol`, :mod:`service.trial_end_reasons`), and a test checks
that every word of each has a label.

The approach labels are phrases that read on their own ("Walking towards one side") and after a
scenario ("two people walking towards one side"), which is how the tablet names a walk that is
rated later (:func:`walk_phrase`). The tablet speaks its respondent's language, so a walk has
its words in German too (:data:`GERMAN_WALKS`, whole phrases: German nouns keep their capitals
and the verb agrees with the number of people, so the English way of joining two labels would
not read); a language without a table is worded in English.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from analysis.tidy import SCENARIO_NAMES
from policy_runtime.protocol import SCENARIOS, Approach, RuntimeState, SafetyRule, Scenario
from service.trial_end_reasons import EndReason

SCENARIO_LABELS: dict[Scenario, str] = {
    scenario: SCENARIO_NAMES[scenario] for scenario in SCENARIOS
}
"""The analysis' names (its figures' panel titles), so that a page and a figure say the same."""

APPROACH_LABELS: dict[Approach, str] = {
    "frontal": "Walking straight towards the robot",
    "direct": "Walking straight at the robot together",
    "diverge": "Walking forward, then apart",
    "one_side": "Walking towards one side",
}

END_REASON_LABELS: dict[EndReason, str] = {
    "goal_reached": "Reached the goal",
    "completed_by_experimenter": "Completed by the experimenter",
    "stopped": "Stopped by the experimenter",
    "timeout": "Ran out of time",
    "estop": "Emergency stop",
    "fault": "Robot fault",
    "runtime_lost": "Lost contact with the robot",
    "service_lost": "The robot lost contact with the study service",
    "planner_mismatch": "Driven by another planner or checkpoint than the one armed",
}

RUNTIME_STATE_LABELS: dict[RuntimeState, str] = {
    "idle": "Idle",
    "driving": "Moving",
    "estopped": "E-stop latched",
    "faulted": "Fault",
}

SAFETY_RULE_LABELS: dict[SafetyRule, str] = {
    "obstacle": "Obstacle too close",
    "watchdog": "Sensor data stopped",
    "estop": "Emergency stop",
    "fault": "Robot fault",
}

EVENT_LABELS: dict[str, str] = {
    "trial_started": "Trial started",
    "trial_ended": "Trial ended",
    "safety_stop": "Safety stop",
    "planner_switched": "Planner switched",
}
"""Keyed by the ``event`` field of :data:`policy_runtime.protocol.Event`'s messages."""


LANGUAGE_LABELS: dict[str, str] = {"en": "English", "de": "German"}
"""The console's names of the languages a study may offer its participants (an instrument's
language codes; one missing here is shown as its code)."""


def label(vocabulary: Mapping[Any, str], value: str) -> str:
    """The readable label of ``value``, or ``value`` itself when the vocabulary lacks it (the
    values come from the database and the runtime as plain text)."""
    return vocabulary.get(value, value)


GERMAN_WALKS: dict[Approach, str] = {
    "frontal": "eine Person geht direkt auf den Roboter zu",
    "direct": "zwei Personen gehen gemeinsam direkt auf den Roboter zu",
    "diverge": "zwei Personen gehen vorwärts und dann auseinander",
    "one_side": "zwei Personen gehen zu einer Seite",
}
"""A walk in German by its approach (each approach belongs to one scenario), for the middle of
a sentence."""


def walk_phrase(scenario: str, approach: str, language: str = "en") -> str:
    """A walk in words for the middle of a sentence in ``language``: "two people walking
    towards one side", "zwei Personen gehen zu einer Seite"."""
    if language == "de" and approach in GERMAN_WALKS:
        return label(GERMAN_WALKS, approach)
    return f"{label(SCENARIO_LABELS, scenario)} {label(APPROACH_LABELS, approach)}".lower()
