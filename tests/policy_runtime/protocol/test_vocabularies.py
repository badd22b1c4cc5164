"""The control plane's vocabularies: each defined once, and the runtime's pieces built on them."""

from __future__ import annotations

from typing import get_args

import pytest

from policy_runtime import protocol as p
from policy_runtime.node.config import RuntimeConfig
from policy_runtime.node.planners.classical import DynamicWindowPlanner
from policy_runtime.node.planners.external import ExternalPlanner
from policy_runtime.node.planners.idle import IdlePlanner
from policy_runtime.node.planners.learned import LearnedPolicyPlanner
from policy_runtime.sim.scenarios import build_people, check_approach


def test_every_approach_belongs_to_exactly_one_scenario() -> None:
    assert tuple(p.SCENARIO_APPROACHES) == p.SCENARIOS
    listed = [a for approaches in p.SCENARIO_APPROACHES.values() for a in approaches]
    assert sorted(listed) == sorted(p.APPROACHES)
    assert len(set(listed)) == len(listed)
    for approach, scenario in p.APPROACH_SCENARIO.items():
        assert approach in p.SCENARIO_APPROACHES[scenario]


@pytest.mark.parametrize("approach", p.APPROACHES)
def test_the_simulator_has_every_approach_of_its_scenario(approach: p.Approach) -> None:
    scenario = p.APPROACH_SCENARIO[approach]
    assert check_approach(scenario, approach) == (scenario, approach)
    people = build_people(scenario, approach, seed=1)
    assert len(people) == (1 if scenario == "one_person" else 2)
    load = p.decode(p.ScenarioLoad(scenario=scenario, approach=approach).to_bytes(), p.ScenarioLoad)
    assert (load.scenario, load.approach) == (scenario, approach)


def test_the_simulator_refuses_an_approach_of_the_other_scenario() -> None:
    with pytest.raises(ValueError, match="approach: one_person allows only frontal"):
        check_approach("one_person", "direct")
    with pytest.raises(ValueError, match="scenario: must be one of one_person, two_person"):
        check_approach("three_person", "frontal")


def test_the_model_and_the_runtime_config_use_the_protocols_modalities() -> None:
    from policy_runtime.model import config as model_config

    assert model_config.Modality is p.Modality
    assert model_config.MODALITIES == p.MODALITIES == ("multimodal", "lidar", "rgb")
    config = RuntimeConfig()
    assert [config.modality(name) for name in p.MODALITIES] == list(p.MODALITIES)


def test_every_planner_kind_has_its_planner_class() -> None:
    classes = (LearnedPolicyPlanner, DynamicWindowPlanner, ExternalPlanner, IdlePlanner)
    assert sorted(c.kind for c in classes) == sorted(get_args(p.PlannerKind))
    defaults = {spec.kind for spec in RuntimeConfig().planners.values()}
    assert defaults == set(get_args(p.PlannerKind))


def test_every_end_reason_is_one_a_trial_ended_event_carries() -> None:
    telemetry = p.Telemetry(duration_s=1.0, path_length_m=0.0, safety_stops=0, planner="idle")
    for reason in p.TRIAL_END_REASONS:
        event = p.TrialEnded(trial_id="1", reason=reason, telemetry=telemetry, time=0.0)
        assert p.decode(event.to_bytes(), p.Event).reason == reason
