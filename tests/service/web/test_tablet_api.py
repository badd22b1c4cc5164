"""Tablet pairing and the next-form endpoint, without a browser (SQLite and PostgreSQL)."""

from __future__ import annotations

import json
from datetime import UTC, datetime, timedelta

from sqlmodel import update

from service.db.engine import make_engine
from service.db.models import StudySession
from testkit.study_steps import (
    ANSWERS,
    INSTRUMENT,
    enrolled_with_session,
    one_person_trial,
    pair,
    run_trial,
)
from tests.service.conftest import Clients

NEXT = "/api/tablet/forms/next"


def test_a_pairing_code_is_spent_once_and_scopes_the_tablet_to_its_session(
    clients: Clients,
) -> None:
    exp, http = clients.experimenter, clients.anonymous
    study = exp.check("POST", "/api/studies", 201, json={"template": "frontal-approach"})
    first, first_session = enrolled_with_session(exp, study["id"])
    second, _ = enrolled_with_session(exp, study["id"])
    pairing = exp.check("POST", f"/api/sessions/{first_session['id']}/pairing", 201)
    assert len(pairing["code"]) == 6 and pairing["qr_svg"].startswith("<svg")
    assert pairing["url"].endswith(f"/tablet#code={pairing['code']}")
    clients.analyst.check("POST", f"/api/sessions/{first_session['id']}/pairing", 403)

    typed = f"{pairing['code'][:3].lower()}-{pairing['code'][3:].lower()}"
    tablet = pair(http, typed)  # typed in lower case with a dash: still the code
    assert http.post("/api/tablet/pair", json={"code": pairing["code"]}).status_code == 401
    assert http.post("/api/tablet/pair", json={"code": "ZZZZZZ"}).status_code == 401
    assert exp.check("GET", f"/api/sessions/{first_session['id']}/pairing")["paired"] is True
    assert http.get(NEXT, headers=tablet).json()["state"] == "waiting"
    assert http.get("/api/studies", headers=tablet).status_code == 403

    trial = run_trial(exp, one_person_trial(exp, first))
    shown = http.get(NEXT, headers=tablet).json()
    assert shown["state"] == "form" and shown["trial_id"] == trial["id"]
    assert shown["submit_path"] == f"/api/trials/{trial['id']}/responses"
    assert [i["id"] for i in shown["instrument"]["items"]] == list(ANSWERS)
    assert shown["instrument"]["scale"]["labels"]["1"] == "Strongly disagree"
    text = json.dumps(shown)
    for planner in study["planners"]:  # blind: neither the name nor the code
        assert planner["name"] not in text
    assert "planner" not in text and "reversed" not in text

    sheet = {"idempotency_key": "tab-sheet-0001", "instrument": INSTRUMENT, "answers": ANSWERS}
    path = f"/api/trials/{trial['id']}/responses"
    stored = http.post(path, json=sheet, headers=tablet)
    again = http.post(path, json=sheet, headers=tablet)  # the retry after a lost reply
    assert (stored.status_code, again.status_code) == (201, 200)
    assert stored.json()["id"] == again.json()["id"]
    assert http.get(NEXT, headers=tablet).json()["state"] == "waiting"

    other = run_trial(exp, one_person_trial(exp, second))  # another participant's session
    foreign = http.post(
        f"/api/trials/{other['id']}/responses",
        json={**sheet, "idempotency_key": "tab-sheet-0002"},
        headers=tablet,
    )
    assert foreign.status_code == 403
    assert http.get(NEXT, headers=tablet).json()["state"] == "waiting"

    exp.check("POST", f"/api/sessions/{first_session['id']}/end")
    assert http.get(NEXT, headers=tablet).status_code == 401


def test_a_new_code_unpairs_the_previous_tablet(clients: Clients) -> None:
    exp, http = clients.experimenter, clients.anonymous
    study = exp.check("POST", "/api/studies", 201, json={"template": "frontal-approach"})
    _, session = enrolled_with_session(exp, study["id"])
    path = f"/api/sessions/{session['id']}/pairing"
    old = pair(http, exp.check("POST", path, 201)["code"])
    new = pair(http, exp.check("POST", path, 201)["code"])
    assert http.get(NEXT, headers=old).status_code == 401
    assert http.get(NEXT, headers=new).status_code == 200
    exp.check("POST", f"/api/sessions/{session['id']}/end")
    assert exp.check("POST", path, 409)["detail"].startswith(f"session {session['id']} has ended")


def test_a_two_person_trial_asks_each_respondent_in_turn(clients: Clients) -> None:
    exp, http = clients.experimenter, clients.anonymous
    study = exp.check("POST", "/api/studies", 201, json={"template": "frontal-approach"})
    owner, session = enrolled_with_session(exp, study["id"])
    partner, _ = enrolled_with_session(exp, study["id"])
    tablet = pair(http, exp.check("POST", f"/api/sessions/{session['id']}/pairing", 201)["code"])
    schedule = exp.check("GET", f"/api/participants/{owner['id']}/schedule")
    trial = next(t for t in schedule if t["scenario"] == "two_person")
    exp.check("POST", f"/api/trials/{trial['id']}/arm", json={"partner": partner["code"]})
    for action in ("start", "complete"):
        exp.check("POST", f"/api/trials/{trial['id']}/{action}")
    path = f"/api/trials/{trial['id']}/responses"
    for respondent in (owner["code"], partner["code"]):
        shown = http.get(NEXT, headers=tablet).json()
        assert (shown["respondent"], shown["two_person"]) == (respondent, True)
        sheet = {
            "idempotency_key": f"tab-{respondent}",
            "participant": respondent,
            "instrument": INSTRUMENT,
            "answers": ANSWERS,
        }
        assert http.post(path, json=sheet, headers=tablet).status_code == 201
    assert http.get(NEXT, headers=tablet).json()["state"] == "waiting"
    assert exp.check("GET", f"/api/trials/{trial['id']}")["state"] == "responded"


def test_a_pairing_code_expires_and_a_new_one_pairs(clients: Clients) -> None:
    exp, http = clients.experimenter, clients.anonymous
    study = exp.check("POST", "/api/studies", 201, json={"template": "frontal-approach"})
    _, session = enrolled_with_session(exp, study["id"])
    path = f"/api/sessions/{session['id']}/pairing"
    pairing = exp.check("POST", path, 201)
    expires = datetime.fromisoformat(pairing["code_expires_at"].replace("Z", "+00:00"))
    assert timedelta(minutes=9) < expires - datetime.now(UTC) <= timedelta(minutes=10)

    engine = make_engine(clients.settings.resolved_database_url)
    with engine.begin() as connection:  # ten minutes later, as far as the service can tell
        connection.execute(
            update(StudySession)
            .where(StudySession.id == session["id"])
            .values(pairing_expires_at=datetime.now(UTC) - timedelta(seconds=1))
        )
    engine.dispose()
    reply = http.post("/api/tablet/pair", json={"code": pairing["code"]})
    assert reply.status_code == 401
    assert "code: this pairing code has expired (codes last 10 minutes)" in reply.json()["detail"]
    assert exp.check("GET", path)["paired"] is False

    fresh = exp.check("POST", path, 201)
    assert fresh["code"] != pairing["code"]
    tablet = pair(http, fresh["code"])
    assert http.get(NEXT, headers=tablet).status_code == 200
    state = exp.check("GET", path)
    assert state["paired"] is True and state["code_expires_at"] is None  # spent: nothing to expire
