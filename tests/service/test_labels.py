"""Every word of each vocabulary a page shows has its readable label."""

from __future__ import annotations

from typing import get_args

from analysis.tidy import SCENARIO_NAMES
from policy_runtime.protocol import APPROACHES, SCENARIOS, TRIAL_END_REASONS
from service.labels import (
    APPROACH_LABELS,
    END_REASON_LABELS,
    SCENARIO_LABELS,
    label,
    walk_phrase,
)
from service.study_protocol import DEFAULT_INSTRUCTIONS
from service.trial_end_reasons import COMPLETING, REQUESTED, EndReason


def test_every_scenario_and_approach_has_a_label_and_an_instruction() -> None:
    assert set(SCENARIO_LABELS) == set(SCENARIOS)
    assert all(SCENARIO_LABELS[s] == SCENARIO_NAMES[s] for s in SCENARIOS)
    assert set(APPROACH_LABELS) == set(APPROACHES)
    assert set(DEFAULT_INSTRUCTIONS) == set(APPROACHES)
    assert walk_phrase("two_person", "one_side") == "two people walking towards one side"


def test_every_end_reason_has_a_label() -> None:
    reasons = get_args(EndReason)
    assert set(TRIAL_END_REASONS) <= set(reasons)
    assert set(END_REASON_LABELS) == set(reasons)
    assert COMPLETING | {REQUESTED} <= set(TRIAL_END_REASONS)
    assert REQUESTED not in COMPLETING


def test_an_unknown_id_is_shown_as_it_is() -> None:
    assert label(END_REASON_LABELS, "a_newer_reason") == "a_newer_reason"
