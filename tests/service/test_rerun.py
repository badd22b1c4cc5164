"""Running an aborted trial again, and naming the second participant of a two-person trial."""

from __future__ import annotations

from testkit.api_client import Api
from testkit.study_steps import create_study, enrol, one_person_trial, open_session, schedule_of
from tests.service.conftest import Clients


def enrolled(exp: Api, count: int = 2) -> tuple[dict, list[dict]]:
    """A study, ``count`` participants of it, and the first one's session open."""
    study = create_study(exp)
    people = [enrol(exp, study["id"]) for _ in range(count)]
    open_session(exp, people[0])
    return study, people


def aborted_trial(exp: Api, participant: dict) -> dict:
    trial = one_person_trial(exp, participant)
    exp.check("POST", f"/api/trials/{trial['id']}/arm")
    exp.check("POST", f"/api/trials/{trial['id']}/start")
    return exp.check("POST", f"/api/trials/{trial['id']}/abort", json={"reason": "estop"})


def test_an_aborted_trial_runs_again_next_with_its_conditions(clients: Clients) -> None:
    exp = clients.experimenter
    study, (person, _) = enrolled(exp)
    aborted = aborted_trial(exp, person)
    before = {t["id"]: t["position"] for t in schedule_of(exp, person)}
    again = exp.check("POST", f"/api/trials/{aborted['id']}/rerun", 201, json={"when": "next"})
    same = ("scenario", "approach", "planner", "repetition")
    assert {k: again[k] for k in same} == {k: aborted[k] for k in same}
    assert again["state"] == "scheduled" and again["position"] == aborted["position"] + 1
    assert again["replaces_trial_id"] == aborted["id"] and aborted["replaces_trial_id"] is None
    after = {t["id"]: t["position"] for t in schedule_of(exp, person)}
    assert sorted(after.values()) == list(range(1, len(before) + 2))
    for trial_id, position in before.items():  # later trials moved one down, earlier stayed
        assert after[trial_id] == position + (position > aborted["position"])
    listed = {t["id"]: t["state"] for t in exp.check("GET", f"/api/studies/{study['id']}/trials")}
    assert listed[aborted["id"]] == "aborted" and listed[again["id"]] == "scheduled"
    twice = exp.check("POST", f"/api/trials/{aborted['id']}/rerun", 409, json={"when": "end"})
    assert f"as trial {again['id']}" in twice["detail"]
    events = clients.admin.check("GET", "/api/audit", params={"action": "trial.rerun"})["events"]
    assert [e["detail"]["replaces"] for e in events] == [aborted["id"]]


def test_a_rerun_at_the_end_goes_after_the_last_trial(clients: Clients) -> None:
    exp = clients.experimenter
    _, (person, _) = enrolled(exp)
    aborted = aborted_trial(exp, person)
    last = max(t["position"] for t in schedule_of(exp, person))
    again = exp.check("POST", f"/api/trials/{aborted['id']}/rerun", 201, json={"when": "end"})
    assert again["position"] == last + 1


def test_only_an_aborted_trial_runs_again_and_when_is_checked(clients: Clients) -> None:
    exp = clients.experimenter
    _, (person, _) = enrolled(exp)
    scheduled = schedule_of(exp, person)[0]
    refused = exp.check("POST", f"/api/trials/{scheduled['id']}/rerun", 409, json={"when": "next"})
    assert "was not aborted" in refused["detail"]
    bad = exp.check("POST", f"/api/trials/{scheduled['id']}/rerun", 422, json={"when": "soon"})
    assert bad["detail"][0]["loc"] == ["body", "when"]
    clients.analyst.check("POST", f"/api/trials/{scheduled['id']}/rerun", 403, json={"when": "end"})
    assert len(schedule_of(exp, person)) == 12


def test_a_two_person_trial_needs_its_second_participant_every_time(clients: Clients) -> None:
    exp = clients.experimenter
    _, (person, partner) = enrolled(exp)
    pair = [t for t in schedule_of(exp, person) if t["scenario"] == "two_person"]
    missing = exp.check("POST", f"/api/trials/{pair[0]['id']}/arm", 422)
    assert missing["detail"][0]["loc"] == ["body", "partner"]
    assert "second participant" in missing["detail"][0]["msg"]
    armed = exp.check("POST", f"/api/trials/{pair[0]['id']}/arm", json={"partner": partner["code"]})
    assert armed["partner"] == partner["code"]
    exp.check("POST", f"/api/trials/{pair[0]['id']}/abort", json={"reason": "rain"})
    exp.check("POST", f"/api/trials/{pair[1]['id']}/arm", 422)  # never carried over
    assert exp.check("GET", f"/api/trials/{pair[1]['id']}")["partner"] is None
