"""Per-participant trial schedules, reproducible from the study's seed.

Participants take rows of the counterbalancing design in enrolment order; the order of scenarios
(and of approaches within a scenario) is shuffled per participant from the study seed, and the
orders are stored on the participant, so the schedule can be re-derived and audited later.
Within each scenario and approach, every repetition runs all planners in the participant's order.
"""

from __future__ import annotations

from dataclasses import dataclass

from service.counterbalance import seeded_order, williams_rows
from service.db.models import PlannerCondition, Scenario


@dataclass(frozen=True)
class Assignment:
    order_row: int
    planner_order: list[str]
    scenario_order: list[str]


@dataclass(frozen=True)
class ScheduledTrial:
    position: int
    scenario: str
    approach: str
    planner: str
    repetition: int


def assign(
    enrolment_index: int, planners: list[str], scenarios: list[str], seed: int, scheme: str
) -> Assignment:
    """The orders for the participant enrolled ``enrolment_index``-th (0-based)."""
    if scheme == "williams":
        rows = williams_rows(len(planners))
        row = enrolment_index % len(rows)
        planner_order = [planners[i] for i in rows[row]]
    else:
        row, planner_order = 0, list(planners)
    return Assignment(
        order_row=row,
        planner_order=planner_order,
        scenario_order=seeded_order(scenarios, seed, "scenarios", enrolment_index),
    )


def build_schedule(
    assignment: Assignment,
    scenarios: dict[str, list[str]],
    repetitions: int,
    seed: int,
    enrolment_index: int,
) -> list[ScheduledTrial]:
    """Expand an assignment into trials: scenario -> approach -> repetition -> planner."""
    trials: list[ScheduledTrial] = []
    for scenario in assignment.scenario_order:
        approaches = seeded_order(
            scenarios[scenario], seed, "approaches", scenario, enrolment_index
        )
        for approach in approaches:
            for repetition in range(1, repetitions + 1):
                for planner in assignment.planner_order:
                    trials.append(
                        ScheduledTrial(len(trials) + 1, scenario, approach, planner, repetition)
                    )
    return trials


def schedule_for(
    enrolment_index: int,
    planners: list[PlannerCondition],
    scenarios: list[Scenario],
    *,
    seed: int,
    scheme: str,
    repetitions: int,
) -> tuple[Assignment, list[ScheduledTrial]]:
    """Assignment and schedule of one participant from the study's stored conditions."""
    planner_names = [p.name for p in sorted(planners, key=lambda p: p.position)]
    ordered = sorted(scenarios, key=lambda s: s.position)
    assignment = assign(enrolment_index, planner_names, [s.name for s in ordered], seed, scheme)
    approaches = {s.name: list(s.approaches) for s in ordered}
    return assignment, build_schedule(assignment, approaches, repetitions, seed, enrolment_index)
