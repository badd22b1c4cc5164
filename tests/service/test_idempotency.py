"""A reused idempotency key: a replay returns the original answer, any other reuse is a 409 that
names the rule and nothing of the session that holds the key.

Keys are unique across the database, so the key one tablet chose can be sent by another; before,
the 409 carried the other session's response id.
"""

from __future__ import annotations

from dataclasses import dataclass

from testkit.api_client import Api
from testkit.study_steps import ANSWERS, INSTRUMENT
from tests.service.conftest import Clients

ENROL = {"consent_given": True, "consent_form_version": "1.0"}


@dataclass
class Sitting:
    """A participant's open session, its first trial awaiting an answer, and its paired tablet."""

    code: str
    trial_id: int
    tablet: dict[str, str]

    @property
    def responses(self) -> str:
        return f"/api/trials/{self.trial_id}/responses"


def _sitting(clients: Clients, exp: Api, study_id: int) -> Sitting:
    participant = exp.check("POST", f"/api/studies/{study_id}/participants", 201, json=ENROL)
    session = exp.check("POST", f"/api/participants/{participant['id']}/sessions", 201)
    schedule = exp.check("GET", f"/api/participants/{participant['id']}/schedule")
    trial = next(t for t in schedule if t["scenario"] == "one_person")  # arms alone
    for action in ("arm", "start", "complete"):
        exp.check("POST", f"/api/trials/{trial['id']}/{action}")
    code = exp.check("POST", f"/api/sessions/{session['id']}/pairing", 201)["code"]
    paired = clients.anonymous.post("/api/tablet/pair", json={"code": code})
    assert paired.status_code == 200, paired.text
    return Sitting(participant["code"], trial["id"], {"X-Tablet-Token": paired.json()["token"]})


def _two_sittings(clients: Clients) -> tuple[Sitting, Sitting]:
    exp = clients.experimenter
    study = exp.check("POST", "/api/studies", 201, json={"template": "frontal-approach"})
    return _sitting(clients, exp, study["id"]), _sitting(clients, exp, study["id"])


def _sheet(key: str, answers: dict[str, int] = ANSWERS) -> dict:
    return {"idempotency_key": key, "instrument": INSTRUMENT, "answers": answers}


def test_a_retry_by_the_same_respondent_returns_the_original_answer(clients: Clients) -> None:
    first, _ = _two_sittings(clients)
    http = clients.anonymous
    stored = http.post(first.responses, json=_sheet("tablet-key-0001"), headers=first.tablet)
    assert stored.status_code == 201, stored.text
    for _attempt in range(2):
        again = http.post(first.responses, json=_sheet("tablet-key-0001"), headers=first.tablet)
        assert again.status_code == 200
        assert again.json() == {**stored.json(), "created": False}
    by_experimenter = clients.experimenter.check(
        "POST", first.responses, 200, json={**_sheet("tablet-key-0001"), "participant": first.code}
    )
    assert by_experimenter["id"] == stored.json()["id"]


def test_another_sessions_key_gets_409_without_its_ids(clients: Clients) -> None:
    first, second = _two_sittings(clients)
    http = clients.anonymous
    stored = http.post(first.responses, json=_sheet("shared-key-0001"), headers=first.tablet)
    assert stored.status_code == 201
    for sheet in (_sheet("shared-key-0001"), _sheet("shared-key-0001", {**ANSWERS, "q1": 1})):
        reused = http.post(second.responses, json=sheet, headers=second.tablet)
        assert reused.status_code == 409
        body = reused.json()
        assert list(body) == ["detail"], body
        assert "idempotency_key is already used by another answer sheet" in body["detail"]
        assert not any(ch.isdigit() for ch in body["detail"]), body["detail"]
        assert first.code not in reused.text and str(first.trial_id) not in reused.text
    assert clients.experimenter.check("GET", second.responses) == []
    fresh = http.post(second.responses, json=_sheet("second-key-0001"), headers=second.tablet)
    assert fresh.status_code == 201 and fresh.json()["id"] != stored.json()["id"]


def test_a_changed_sheet_under_its_own_key_names_only_its_own_response(clients: Clients) -> None:
    first, _ = _two_sittings(clients)
    http = clients.anonymous
    stored = http.post(first.responses, json=_sheet("own-key-00001"), headers=first.tablet)
    changed = _sheet("own-key-00001", {**ANSWERS, "q1": 1})
    conflict = http.post(first.responses, json=changed, headers=first.tablet)
    assert conflict.status_code == 409
    assert conflict.json()["response_id"] == stored.json()["id"]  # the tablet's "already stored"
    assert "a retry must repeat the stored answers" in conflict.json()["detail"]
    items = clients.experimenter.check("GET", first.responses)[0]["items"]
    assert items[0]["raw"] == ANSWERS["q1"]
