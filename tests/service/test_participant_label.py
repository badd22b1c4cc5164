"""A participant's label (what the tablet calls them) and the tablet's wording of whose sheet it
is and which walk it rates, through the API on SQLite and PostgreSQL."""

from __future__ import annotations

import json

import pytest
from fastapi.testclient import TestClient

from testkit.api_client import Api
from testkit.study_steps import ANSWERS, CONSENT, INSTRUMENT, enrol, log_in, open_session, pair
from tests.service.conftest import Clients


def paired_session(exp: Api, http: TestClient, participant: dict) -> dict[str, str]:
    """A session for ``participant`` and the headers of a tablet paired with it."""
    session = open_session(exp, participant)
    return pair(http, exp.check("POST", f"/api/sessions/{session['id']}/pairing", 201)["code"])


def answer(http: TestClient, tablet: dict[str, str], shown: dict) -> None:
    sheet = {
        "idempotency_key": f"tab-{shown['trial_id']}-{shown['respondent']}",
        "participant": shown["respondent"],
        "instrument": INSTRUMENT,
        "answers": ANSWERS,
    }
    path = f"/api/trials/{shown['trial_id']}/responses"
    assert http.post(path, json=sheet, headers=tablet).status_code == 201


def test_withdrawing_with_deletion_deletes_the_label_too(clients: Clients) -> None:
    exp = clients.experimenter
    study = exp.check("POST", "/api/studies", 201, json={"template": "frontal-approach"})
    anna = enrol(exp, study["id"], label="Anna")
    kept = enrol(exp, study["id"], label="Ben")
    body = {"reason": "asked", "delete_data": True}
    gone = exp.check("POST", f"/api/participants/{anna['id']}/withdraw", json=body)
    assert gone["label"] is None
    assert exp.check("GET", f"/api/participants/{kept['id']}")["label"] == "Ben"
    (fact,) = clients.admin.check(
        "GET", "/api/audit", params={"action": "participant.data_deleted"}
    )["events"]
    assert fact["detail"]["label_deleted"] is True and "Anna" not in str(fact)


def test_a_label_is_stored_trimmed_and_returned(clients: Clients) -> None:
    exp = clients.experimenter
    study = exp.check("POST", "/api/studies", 201, json={"template": "frontal-approach"})
    anna = enrol(exp, study["id"], label="  Anna (blue jumper) ")
    assert anna["label"] == "Anna (blue jumper)"
    assert exp.check("GET", f"/api/participants/{anna['id']}")["label"] == "Anna (blue jumper)"
    unnamed = enrol(exp, study["id"])
    blank = enrol(exp, study["id"], label="   ")
    assert (unnamed["label"], blank["label"]) == (None, None)
    listed = exp.check("GET", f"/api/studies/{study['id']}/participants")
    assert [p["label"] for p in listed] == ["Anna (blue jumper)", None, None]
    audit = clients.admin.call("GET", "/api/audit", params={"action": "participant.enrolled"})
    assert audit.status_code == 200 and anna["code"] in audit.text
    assert "Anna" not in audit.text  # a first name stays out of the trail that is never erased


@pytest.mark.parametrize(
    ("label", "problem"),
    [
        ("Anna\x00", "control characters"),
        ("Anna\nBen", "control characters"),
        ("Person\tin blue", "control characters"),
        ("x" * 41, "at most 40"),
    ],
)
def test_a_label_with_control_characters_or_too_long_is_refused_naming_it(
    clients: Clients, label: str, problem: str
) -> None:
    exp = clients.experimenter
    study = exp.check("POST", "/api/studies", 201, json={"template": "frontal-approach"})
    path = f"/api/studies/{study['id']}/participants"
    refused = exp.check("POST", path, 422, json={**CONSENT, "label": label})
    assert refused["detail"][0]["loc"] == ["body", "label"]
    assert problem in refused["detail"][0]["msg"]
    assert exp.check("GET", f"/api/studies/{study['id']}/participants") == []


def test_each_two_person_sheet_names_its_respondent_by_label_or_place_never_by_code(
    clients: Clients,
) -> None:
    exp, http = clients.experimenter, clients.anonymous
    study = exp.check("POST", "/api/studies", 201, json={"template": "frontal-approach"})
    anna = enrol(exp, study["id"], label="Anna")
    ben = enrol(exp, study["id"])  # no label: "Participant 2", their place in the trial
    tablet = paired_session(exp, http, anna)
    schedule = exp.check("GET", f"/api/participants/{anna['id']}/schedule")
    trial = next(t for t in schedule if t["scenario"] == "two_person")
    exp.check("POST", f"/api/trials/{trial['id']}/arm", json={"partner": ben["code"]})
    for action in ("start", "complete"):
        exp.check("POST", f"/api/trials/{trial['id']}/{action}")

    seen = []
    for _ in range(2):
        shown = http.get("/api/tablet/forms/next", headers=tablet).json()
        seen.append((shown["respondent"], shown["respondent_label"]))
        assert shown["prompt"] == "Please rate each statement about the walk you just did."
        answer(http, tablet, shown)
    assert seen == [(anna["code"], "Anna"), (ben["code"], "Participant 2")]


def test_a_sheet_for_an_earlier_or_aborted_walk_names_that_walk(clients: Clients) -> None:
    exp, http = clients.experimenter, clients.anonymous
    study = exp.check("POST", "/api/studies", 201, json={"template": "frontal-approach"})
    codes = {p["name"]: p["code"] for p in study["planners"]}
    owner, partner = enrol(exp, study["id"]), enrol(exp, study["id"])
    tablet = paired_session(exp, http, owner)
    schedule = exp.check("GET", f"/api/participants/{owner['id']}/schedule")
    one_side = next(t for t in schedule if t["approach"] == "one_side")
    frontal = next(t for t in schedule if t["approach"] == "frontal")

    exp.check("POST", f"/api/trials/{one_side['id']}/arm", json={"partner": partner["code"]})
    exp.check("POST", f"/api/trials/{one_side['id']}/start")
    exp.check("POST", f"/api/trials/{one_side['id']}/abort", json={"reason": "e-stop"})
    exp.check("POST", f"/api/trials/{one_side['id']}/request-response")
    shown = http.get("/api/tablet/forms/next", headers=tablet).json()
    late = (
        f"Please rate each statement about the walk with condition "
        f"{codes[one_side['planner']]}, two people walking towards one side."
    )
    assert (shown["trial_id"], shown["prompt"]) == (one_side["id"], late)
    assert one_side["planner"] not in json.dumps(shown)  # the blinded code, never the name
    answer(http, tablet, shown)
    answer(http, tablet, http.get("/api/tablet/forms/next", headers=tablet).json())

    for action in ("arm", "start", "complete"):
        exp.check("POST", f"/api/trials/{frontal['id']}/{action}")
    shown = http.get("/api/tablet/forms/next", headers=tablet).json()
    assert shown["prompt"] == "Please rate each statement about the walk you just did."
    assert shown["respondent_label"] == "Participant 1"
    later = next(t for t in schedule if t["approach"] == "diverge")  # another walk ends first
    exp.check("POST", f"/api/trials/{later['id']}/arm", json={"partner": partner["code"]})
    exp.check("POST", f"/api/trials/{later['id']}/abort", json={"reason": "partner left"})
    shown = http.get("/api/tablet/forms/next", headers=tablet).json()
    assert shown["trial_id"] == frontal["id"]
    assert shown["prompt"] == (
        f"Please rate each statement about the walk with condition "
        f"{codes[frontal['planner']]}, one person walking straight towards the robot."
    )


def test_the_favicon_is_an_image(clients: Clients) -> None:
    reply = clients.anonymous.get("/favicon.ico")
    assert reply.status_code == 200
    assert reply.headers["content-type"].startswith("image/svg+xml")
    assert reply.text.lstrip().startswith("<svg")


def test_the_enrol_form_takes_a_label_and_the_study_page_shows_it(clients: Clients) -> None:
    exp, http = clients.experimenter, clients.anonymous
    study = exp.check("POST", "/api/studies", 201, json={"template": "frontal-approach"})
    csrf = log_in(http, "exp")
    form = {"csrf_token": csrf, **CONSENT, "consent_given": "true", "label": " Person in blue "}
    reply = http.post(f"/studies/{study['id']}/participants", data=form, follow_redirects=False)
    assert reply.status_code == 303, reply.text
    (enrolled,) = exp.check("GET", f"/api/studies/{study['id']}/participants")
    assert enrolled["label"] == "Person in blue"
    assert "(Person in blue)" in http.get(f"/studies/{study['id']}").text
    bad = {**form, "label": "Anna\x00"}
    refused = http.post(f"/studies/{study['id']}/participants", data=bad)
    assert refused.status_code == 422 and "label" in refused.text
