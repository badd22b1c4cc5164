"""Trial states, response validation, idempotency and all-or-nothing writes."""

from __future__ import annotations

import threading

import pytest

from testkit.study_steps import ANSWERS, INSTRUMENT, awaiting_trial, first_trial
from tests.service.conftest import Clients


def test_illegal_moves_answer_409_with_current_state(clients: Clients) -> None:
    exp = clients.experimenter
    participant, trial = first_trial(exp)
    path = f"/api/trials/{trial['id']}"
    conflict = exp.check("POST", f"{path}/start", 409)
    assert conflict["state"] == "scheduled" and "cannot start" in conflict["detail"]
    no_session = exp.check("POST", f"{path}/arm", 409)
    assert "open a session" in no_session["detail"]
    exp.check("POST", f"/api/participants/{participant['id']}/sessions", 201)
    exp.check("POST", f"{path}/arm")
    assert exp.check("POST", f"{path}/complete", 409)["state"] == "armed"
    assert exp.check("POST", f"{path}/abort", 422, json={})["detail"][0]["loc"] == [
        "body",
        "reason",
    ]
    aborted = exp.check("POST", f"{path}/abort", json={"reason": "participant tripped"})
    assert aborted["state"] == "aborted" and aborted["abort_reason"] == "participant tripped"
    assert exp.check("POST", f"{path}/arm", 409)["state"] == "aborted"
    assert exp.check("POST", f"{path}/request-response")["state"] == "awaiting_response"


def test_only_one_trial_of_a_study_is_armed_at_a_time(clients: Clients) -> None:
    exp = clients.experimenter
    participant, trial = first_trial(exp)
    exp.check("POST", f"/api/participants/{participant['id']}/sessions", 201)
    exp.check("POST", f"/api/trials/{trial['id']}/arm")
    second = exp.check("GET", f"/api/participants/{participant['id']}/schedule")[1]
    busy = exp.check("POST", f"/api/trials/{second['id']}/arm", 409)
    assert busy["active_trial"] == trial["id"]


@pytest.mark.parametrize(
    ("answers", "instrument", "loc", "rule"),
    [
        ({**ANSWERS, "q3": 6}, INSTRUMENT, "q3", "must lie on the scale 1..5, got 6"),
        ({**ANSWERS, "q1": 0}, INSTRUMENT, "q1", "must lie on the scale 1..5, got 0"),
        ({k: v for k, v in ANSWERS.items() if k != "q4"}, INSTRUMENT, "q4", "is required"),
        ({**ANSWERS, "q9": 3}, INSTRUMENT, "q9", "is not an item"),
        ({**ANSWERS, "q2": 2.5}, INSTRUMENT, "q2", "must be an integer"),
        ({**ANSWERS, "q2": "3"}, INSTRUMENT, "q2", "must be an integer"),
        (ANSWERS, "godspeed", None, "must be this study's instrument"),
    ],
)
def test_bad_responses_name_the_item_and_store_nothing(
    clients: Clients, answers: dict, instrument: str, loc: str | None, rule: str
) -> None:
    exp = clients.experimenter
    trial = awaiting_trial(exp)
    body = {"idempotency_key": "sheet-bad-0001", "instrument": instrument, "answers": answers}
    error = exp.check("POST", f"/api/trials/{trial['id']}/responses", 422, json=body)["detail"][0]
    expected_loc = ["body", "answers", loc] if loc else ["body", "instrument"]
    assert error["loc"] == expected_loc
    assert rule in error["msg"]
    assert exp.check("GET", f"/api/trials/{trial['id']}/responses") == []
    assert exp.check("GET", f"/api/trials/{trial['id']}")["state"] == "awaiting_response"
    ok = {**body, "instrument": INSTRUMENT, "answers": ANSWERS}
    exp.check("POST", f"/api/trials/{trial['id']}/responses", 201, json=ok)


def test_retries_return_the_stored_response_never_a_second(clients: Clients) -> None:
    exp = clients.experimenter
    trial = awaiting_trial(exp)
    path = f"/api/trials/{trial['id']}/responses"
    body = {"idempotency_key": "tablet-abc-123", "instrument": INSTRUMENT, "answers": ANSWERS}
    first = exp.check("POST", path, 201, json=body)
    assert first["created"] is True
    assert [(i["item"], i["raw"], i["coded"]) for i in first["items"]] == [
        ("q1", 4, 4),
        ("q2", 2, 4),
        ("q3", 5, 5),
        ("q4", 1, 5),
        ("q5", 3, 3),
    ]
    again = exp.check("POST", path, 200, json=body)
    assert again["id"] == first["id"] and again["created"] is False
    changed = {**body, "answers": {**ANSWERS, "q1": 1}}
    assert "different response" in exp.check("POST", path, 409, json=changed)["detail"]
    other_key = {**body, "idempotency_key": "tablet-abc-999"}
    assert exp.check("POST", path, 409, json=other_key)["state"] == "responded"
    assert len(exp.check("GET", path)) == 1


def test_concurrent_double_tap_stores_one_response(clients: Clients) -> None:
    exp = clients.experimenter
    trial = awaiting_trial(exp)
    path = f"/api/trials/{trial['id']}/responses"
    body = {"idempotency_key": "double-tap-0001", "instrument": INSTRUMENT, "answers": ANSWERS}
    barrier = threading.Barrier(4)
    statuses: list[int] = []

    def tap() -> None:
        barrier.wait()
        statuses.append(exp.call("POST", path, json=body).status_code)

    threads = [threading.Thread(target=tap) for _ in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=30)
    assert sorted(statuses) == [200, 200, 200, 201]
    assert len(exp.check("GET", path)) == 1


def test_withdrawn_participants_trials_cannot_run(clients: Clients) -> None:
    exp = clients.experimenter
    participant, trial = first_trial(exp)
    exp.check("POST", f"/api/participants/{participant['id']}/sessions", 201)
    withdrawn = exp.check(
        "POST", f"/api/participants/{participant['id']}/withdraw", json={"reason": "asked to stop"}
    )
    assert withdrawn["withdrawn_at"] is not None
    assert "withdrawn" in exp.check("POST", f"/api/trials/{trial['id']}/arm", 409)["detail"]
    exp.check("POST", f"/api/participants/{participant['id']}/withdraw", 409, json={})


def test_broken_protocols_are_refused_with_the_field(clients: Clients) -> None:
    exp = clients.experimenter
    yaml_text = "slug: ok\ntitle: t\nrobot_id: r\nseed: 1\ngoal_distance_m: -2\n"
    error = exp.check("POST", "/api/studies", 422, json={"protocol_yaml": yaml_text})
    assert error["detail"][0]["loc"] == ["body", "protocol", "goal_distance_m"]
    bad_kind = exp.check(
        "POST",
        "/api/studies",
        422,
        json={"template": "frontal-approach", "overrides": {"planners": [{"name": "x"}]}},
    )
    assert bad_kind["detail"][0]["loc"][:4] == ["body", "protocol", "planners", "0"]
    assert exp.check("GET", "/api/studies") == []
    exp.check("POST", "/api/studies", 201, json={"template": "frontal-approach"})
    duplicate = exp.check("POST", "/api/studies", 422, json={"template": "frontal-approach"})
    assert duplicate["detail"][0]["loc"] == ["body", "slug"]
