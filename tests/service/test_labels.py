"""Every word of each vocabulary a page shows has its readable label."""

from __future__ import annotations

from typing import get_args

from analysis.tidy import SCENARIO_NAMES
from policy_runtime.protocol import (
    APPROACHES,
    SCENARIOS,
    TRIAL_END_REASONS,
    Event,
    RuntimeState,
    SafetyRule,
)
from service.labels import (
    APPROACH_LABELS,
    END_REASON_LABELS,
    EVENT_LABELS,
    GERMAN_WALKS,
    RUNTIME_STATE_LABELS,
    SAFETY_RULE_LABELS,
    SCENARIO_LABELS,
    label,
    walk_phrase,
)
from service.study_protocol import DEFAULT_INSTRUCTIONS
from service.trial_end_reasons import COMPLETING, REQUESTED, EndReason
from service.web.runner import status_view


def test_every_scenario_and_approach_has_a_label_and_an_instruction() -> None:
    assert set(SCENARIO_LABELS) == set(SCENARIOS)
    assert all(SCENARIO_LABELS[s] == SCENARIO_NAMES[s] for s in SCENARIOS)
    assert set(APPROACH_LABELS) == set(APPROACHES)
    assert set(DEFAULT_INSTRUCTIONS) == set(APPROACHES)
    assert walk_phrase("two_person", "one_side") == "two people walking towards one side"
    assert set(GERMAN_WALKS) == set(APPROACHES)  # the tablet names a walk in German too
    assert walk_phrase("two_person", "one_side", "de") == "zwei Personen gehen zu einer Seite"
    assert walk_phrase("two_person", "one_side", "fr") == "two people walking towards one side"


def test_every_end_reason_has_a_label() -> None:
    reasons = get_args(EndReason)
    assert set(TRIAL_END_REASONS) <= set(reasons)
    assert set(END_REASON_LABELS) == set(reasons)
    assert COMPLETING | {REQUESTED} <= set(TRIAL_END_REASONS)
    assert REQUESTED not in COMPLETING


def test_everything_the_runtime_reports_has_a_label() -> None:
    (messages, _) = get_args(Event)  # Annotated[union of the event messages, discriminator]
    kinds = {get_args(m.model_fields["event"].annotation)[0] for m in get_args(messages)}
    assert set(EVENT_LABELS) == kinds
    assert set(RUNTIME_STATE_LABELS) == set(get_args(RuntimeState))
    assert set(SAFETY_RULE_LABELS) == set(get_args(SafetyRule))


def test_the_runner_words_a_safety_stop_by_its_rule_and_an_ending_by_its_reason() -> None:
    def last_event(event: dict[str, object]) -> object:
        snapshot = {"robot_id": "jackal1", "link": "up", "alive": True, "last_event": event}
        return status_view(snapshot, {})["event_text"]

    assert last_event({"event": "safety_stop", "rule": "obstacle"}) == (
        "Safety stop: Obstacle too close"
    )
    assert last_event({"event": "trial_ended", "reason": "goal_reached"}) == (
        "Trial ended: Reached the goal"
    )
    assert last_event({"event": "planner_switched"}) == "Planner switched"


def test_an_unknown_id_is_shown_as_it_is() -> None:
    assert label(END_REASON_LABELS, "a_newer_reason") == "a_newer_reason"
