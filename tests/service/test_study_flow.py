"""A whole small study through the HTTP API, on SQLite and PostgreSQL, checked row by row."""

from __future__ import annotations

import csv
import io

from testkit.api_client import add_members
from tests.service.conftest import Clients

PROTOCOL = {
    "slug": "flow",
    "title": "Flow test",
    "robot_id": "jackal1",
    "seed": 7,
    "goal_distance_m": 6.0,
    "instrument": "pirk2022-social-navigation",
    "planners": [
        {"name": "multimodal", "kind": "learned", "modality": "multimodal"},
        {"name": "lidar", "kind": "learned", "modality": "lidar"},
        {"name": "move_base", "kind": "external"},
    ],
    "scenarios": [
        {"name": "one_person", "approaches": ["frontal"]},
        {"name": "two_person", "approaches": ["direct"]},
    ],
}
REVERSED = {"q2", "q4"}


def answers_for(trial_id: int) -> dict[str, int]:
    """Distinct, reproducible answers per trial, covering the whole scale."""
    return {f"q{i}": (trial_id * 3 + i) % 5 + 1 for i in range(1, 6)}


def test_whole_study_export_row_by_row(clients: Clients) -> None:
    exp = clients.experimenter
    study = exp.check("POST", "/api/studies", 201, json={"protocol": PROTOCOL})
    add_members(clients.admin, study["id"], "ana")
    assert [p["code"] for p in study["planners"]] == ["A", "B", "C"]
    participants = [
        exp.check(
            "POST",
            f"/api/studies/{study['id']}/participants",
            201,
            json={"consent_given": True, "consent_form_version": "2.1"},
        )
        for _ in range(2)
    ]
    assert participants[0]["planner_order"] != participants[1]["planner_order"]
    expected_rows = []
    for participant in participants:
        session = exp.check("POST", f"/api/participants/{participant['id']}/sessions", 201)
        schedule = exp.check("GET", f"/api/participants/{participant['id']}/schedule")
        assert len(schedule) == 6
        assert [t["planner"] for t in schedule[:3]] == participant["planner_order"]
        assert [t["scenario"] for t in schedule[::3]] == participant["scenario_order"]
        other = next(p["code"] for p in participants if p["id"] != participant["id"])
        for trial in schedule:
            path = f"/api/trials/{trial['id']}"
            pair = {"partner": other} if trial["scenario"] == "two_person" else {}
            assert exp.check("POST", f"{path}/arm", json=pair)["state"] == "armed"
            assert exp.check("POST", f"{path}/start")["state"] == "running"
            done = exp.check("POST", f"{path}/complete")
            assert done["state"] == "awaiting_response"
            walkers = [participant["code"]] + ([other] if pair else [])
            for walker in walkers:  # a two-person trial has a sheet from each who walked
                answers = answers_for(trial["id"] + (walker == other))
                stored = exp.check(
                    "POST",
                    f"{path}/responses",
                    201,
                    json={
                        "idempotency_key": f"sheet-{trial['id']:04d}-{walker}",
                        "participant": walker,
                        "instrument": "pirk2022-social-navigation",
                        "answers": answers,
                    },
                )
                for item, raw in answers.items():
                    expected_rows.append(
                        {
                            "study": "flow",
                            "participant": walker,
                            "session": str(session["id"]),
                            "trial": str(trial["id"]),
                            "scenario": trial["scenario"],
                            "approach": trial["approach"],
                            "planner": trial["planner"],
                            "repetition": "1",
                            "instrument": "pirk2022-social-navigation",
                            "item": item,
                            "raw": str(raw),
                            "reversed": "true" if item in REVERSED else "false",
                            "coded": str(6 - raw if item in REVERSED else raw),
                            "submitted_at": stored["submitted_at"],
                        }
                    )
            assert exp.check("GET", path)["state"] == "responded"
    text = clients.analyst.check("GET", f"/api/studies/{study['id']}/export.csv")
    rows = list(csv.DictReader(io.StringIO(text)))
    assert list(rows[0]) == list(expected_rows[0])
    order = [(r["trial"], r["participant"], r["item"]) for r in expected_rows]
    assert sorted(rows, key=lambda r: order.index((r["trial"], r["participant"], r["item"]))) == (
        expected_rows
    )
    assert len(rows) == 2 * (3 + 3 * 2) * 5  # one-person sheets, and two per two-person trial
    audit = clients.admin.check("GET", f"/api/studies/{study['id']}/audit")
    actions = [event["action"] for event in audit]
    assert actions.count("response.recorded") == 18
    assert actions.count("participant.enrolled") == 2
    by_others = {"study.member_added": "admin", "export.csv": "ana"}
    assert all(event["actor"] == by_others.get(event["action"], "exp") for event in audit)
