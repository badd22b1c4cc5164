"""The Williams design's defining properties, and reproducible schedules."""

from __future__ import annotations

from collections import Counter

import pytest

from service.counterbalance import seeded_order, williams_rows
from service.schedule import assign, build_schedule


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6])
def test_williams_design_is_balanced(n: int) -> None:
    rows = williams_rows(n)
    assert len(rows) == (2 * n if n % 2 else n)
    for row in rows:
        assert sorted(row) == list(range(n))
    for position in range(n):
        counts = Counter(row[position] for row in rows)
        assert set(counts.values()) == {len(rows) // n}, f"position {position} unbalanced"
    neighbours = Counter((row[i], row[i + 1]) for row in rows for i in range(n - 1))
    assert len(neighbours) == n * (n - 1), "some ordered pair is never adjacent"
    assert len(set(neighbours.values())) == 1, f"pairs unequally often adjacent: {neighbours}"


def test_participants_take_rows_in_enrolment_order() -> None:
    planners = ["multimodal", "lidar", "move_base"]
    rows = williams_rows(3)
    orders = [assign(i, planners, ["one_person"], 1, "williams") for i in range(7)]
    assert [a.order_row for a in orders] == [0, 1, 2, 3, 4, 5, 0]
    assert orders[1].planner_order == [planners[i] for i in rows[1]]
    plain = assign(4, planners, ["one_person"], 1, "none")
    assert plain.planner_order == planners


def test_schedule_is_reproducible_from_the_seed() -> None:
    planners = ["a", "b", "c", "d"]
    scenarios = {"one_person": ["frontal"], "two_person": ["direct", "diverge", "one_side"]}

    def schedule(seed: int, index: int) -> list:
        assignment = assign(index, planners, list(scenarios), seed, "williams")
        return build_schedule(assignment, scenarios, 2, seed, index)

    first = schedule(11, 3)
    assert first == schedule(11, 3)
    assert len(first) == (1 + 3) * 2 * 4
    assert {t.position for t in first} == set(range(1, len(first) + 1))
    seeds = {tuple((t.scenario, t.approach) for t in schedule(seed, 3)) for seed in range(20)}
    assert len(seeds) > 1, "the seed never changes the scenario/approach order"
    assert seeded_order(["x", "y", "z"], 5, "s") == seeded_order(["x", "y", "z"], 5, "s")
