"""The steps of a study through the JSON API, as one experimenter takes them, written once.

Each step asserts the status the API documents for it, so a test that builds on a step fails at
the step that broke, not later on a missing field.
"""

from __future__ import annotations

import re
from typing import Any

import httpx

from testkit.api_client import PASSWORD, Api

INSTRUMENT = "pirk2022-social-navigation"
"""The shipped questionnaire of the paper's study (five items, two negatively worded)."""
ANSWERS = {"q1": 4, "q2": 2, "q3": 5, "q4": 1, "q5": 3}
"""A complete, valid sheet of :data:`INSTRUMENT`."""
CONSENT = {"consent_given": True, "consent_form_version": "1.0"}
"""What enrolment asks of a participant who has signed the template's consent form."""
TEMPLATE_STUDY = {"template": "frontal-approach"}
"""A study made from the shipped frontal-approach protocol."""


def create_study(exp: Api, **fields: Any) -> dict[str, Any]:
    """A new study from the shipped protocol (or from ``fields``)."""
    result: dict[str, Any] = exp.check("POST", "/api/studies", 201, json=fields or TEMPLATE_STUDY)
    return result


def enrol(exp: Api, study_id: int, **fields: Any) -> dict[str, Any]:
    """A consenting participant of ``study_id`` (``fields`` adds e.g. a label)."""
    path = f"/api/studies/{study_id}/participants"
    result: dict[str, Any] = exp.check("POST", path, 201, json={**CONSENT, **fields})
    return result


def open_session(exp: Api, participant: dict[str, Any]) -> dict[str, Any]:
    """The participant's study session, opened."""
    path = f"/api/participants/{participant['id']}/sessions"
    result: dict[str, Any] = exp.check("POST", path, 201)
    return result


def enrolled_with_session(exp: Api, study_id: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """A new participant of ``study_id`` and their open session."""
    participant = enrol(exp, study_id)
    return participant, open_session(exp, participant)


def schedule_of(exp: Api, participant: dict[str, Any]) -> list[dict[str, Any]]:
    """The participant's trials in the order the schedule runs them."""
    result: list[dict[str, Any]] = exp.check(
        "GET", f"/api/participants/{participant['id']}/schedule"
    )
    return result


def one_person_trial(exp: Api, participant: dict[str, Any]) -> dict[str, Any]:
    """The participant's first one-person trial: it arms without a partner."""
    return next(t for t in schedule_of(exp, participant) if t["scenario"] == "one_person")


def run_trial(exp: Api, trial: dict[str, Any]) -> dict[str, Any]:
    """Arm, start and complete ``trial`` (its participant's session must be open); returns it."""
    for action in ("arm", "start", "complete"):
        exp.check("POST", f"/api/trials/{trial['id']}/{action}")
    return trial


def answer(
    exp: Api, trial: dict[str, Any], key: str, answers: dict[str, int] | None = None
) -> dict[str, Any]:
    """Store the questionnaire answers of a completed trial under the idempotency ``key``."""
    body = {"idempotency_key": key, "instrument": INSTRUMENT, "answers": answers or ANSWERS}
    result: dict[str, Any] = exp.check(
        "POST", f"/api/trials/{trial['id']}/responses", 201, json=body
    )
    return result


def first_trial(exp: Api) -> tuple[dict[str, Any], dict[str, Any]]:
    """A new study's first participant (no session yet) and their first one-person trial."""
    participant = enrol(exp, create_study(exp)["id"])
    return participant, one_person_trial(exp, participant)


def awaiting_trial(exp: Api) -> dict[str, Any]:
    """A completed trial waiting for its questionnaire."""
    participant, trial = first_trial(exp)
    open_session(exp, participant)
    return run_trial(exp, trial)


def answered(exp: Api, study_id: int, key: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """A new participant of ``study_id`` whose first trial is answered: five export rows."""
    participant, _ = enrolled_with_session(exp, study_id)
    trial = run_trial(exp, one_person_trial(exp, participant))
    answer(exp, trial, f"answered-{key}")
    return participant, trial


def answered_study(exp: Api, participants: int) -> dict[str, Any]:
    """A study whose ``participants`` each answered every one-person trial, the learned planner
    rated higher than the others (by one) so that the analysis has an effect to find."""
    study = create_study(exp)
    for index in range(participants):
        participant, _ = enrolled_with_session(exp, study["id"])
        for trial in schedule_of(exp, participant):
            if trial["scenario"] != "one_person":
                continue
            run_trial(exp, trial)
            rating = 2 + (trial["planner"] == "multimodal") + index % 2
            answers = {f"q{i}": rating for i in range(1, 6)}
            answer(exp, trial, f"sheet-{trial['id']:04d}", answers)
    return study


# --- the browser's login form, without a browser ------------------------------------------


def csrf_of(page: str) -> str:
    """The CSRF token a console page carries in its ``<meta name="csrf-token">``."""
    found = re.search(r'name="csrf-token" content="([^"]+)"', page)
    assert found, "the page carries no CSRF token"
    return found.group(1)


def log_in(http: httpx.Client, username: str) -> str:
    """Log in through the form; returns the CSRF token of the logged-in session."""
    token = csrf_of(http.get("/login").text)
    form = {"csrf_token": token, "username": username, "password": PASSWORD, "next": "/studies"}
    reply = http.post("/login", data=form, follow_redirects=False)
    assert reply.status_code == 303 and reply.headers["location"] == "/studies"
    return csrf_of(http.get("/studies").text)


def pair(http: httpx.Client, code: str) -> dict[str, str]:
    """Pair a tablet with a session's pairing code; returns the tablet's auth header."""
    reply = http.post("/api/tablet/pair", json={"code": code})
    assert reply.status_code == 200, reply.text
    return {"X-Tablet-Token": reply.json()["token"]}
