"""The synthetic study has the paper's scenarios and approaches, in the control plane's words."""

from __future__ import annotations

from analysis.synthetic import PAPER_STUDY, synthetic_export
from policy_runtime.protocol import SCENARIO_APPROACHES


def test_the_synthetic_study_uses_the_protocols_scenarios_and_approaches() -> None:
    assert PAPER_STUDY == SCENARIO_APPROACHES
    frame = synthetic_export(participants=2, repetitions=1)
    pairs = set(zip(frame["scenario"], frame["approach"], strict=True))
    assert pairs == {(s, a) for s, approaches in SCENARIO_APPROACHES.items() for a in approaches}
