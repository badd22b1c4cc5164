"""A participant through every phase on the tablet's JSON API: pre-study forms before trial 1,
every per-trial instrument after each trial, post-study forms after the last, in the language
they enrolled in; each submission stored once however often it is replayed, bad answers refused
naming the item, and the exports holding exactly what was answered (withdrawn participants left
out as in ``export.csv``). On SQLite and PostgreSQL (the ``clients`` fixture)."""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from typing import Any

import pytest

from testkit.api_client import Api
from testkit.study_steps import (
    CONSENT,
    enrol,
    log_in,
    open_session,
    pair,
    run_trial,
    schedule_of,
)
from tests.service.conftest import Clients

PHASED: dict[str, Any] = {
    "slug": "phased",
    "title": "A study with forms before, during and after",
    "robot_id": "jackal1",
    "seed": 7,
    "goal_distance_m": 8.0,
    "languages": ["en", "de"],
    "pre_study": ["navstudy-demographics"],
    "per_trial": ["rosas", "godspeed"],
    "post_study": ["navstudy-post-study"],
    "planners": [
        {"name": "multimodal", "kind": "learned", "modality": "multimodal"},
        {"name": "move_base", "kind": "external"},
    ],
    "scenarios": [{"name": "one_person", "approaches": ["frontal"]}],
}
NEXT = "/api/tablet/forms/next"
FORMS = "/api/tablet/forms"
DEMOGRAPHICS = {
    "age": "25-34",
    "gender": "self-described",
    "gender-self-description": "  in meinen eigenen Worten  ",
    "handedness": "left",
    "robot-experience": "rarely",
}
POST_STUDY_COMMENT = "Der Roboter war höflich."


@dataclass
class Sitting:
    """An enrolled participant with an open session and its paired tablet."""

    participant: dict[str, Any]
    tablet: dict[str, str]


def _sitting(clients: Clients, study_id: int, **enrolment: Any) -> Sitting:
    exp = clients.experimenter
    participant = enrol(exp, study_id, **enrolment)
    session = open_session(exp, participant)
    code = exp.check("POST", f"/api/sessions/{session['id']}/pairing", 201)["code"]
    return Sitting(participant, pair(clients.anonymous, code))


def _study(exp: Api) -> dict[str, Any]:
    result: dict[str, Any] = exp.check("POST", "/api/studies", 201, json={"protocol": PHASED})
    return result


def _next(clients: Clients, sitting: Sitting) -> dict[str, Any]:
    reply = clients.anonymous.get(NEXT, headers=sitting.tablet)
    assert reply.status_code == 200, reply.text
    body: dict[str, Any] = reply.json()
    return body


def _answers_for(form: dict[str, Any]) -> dict[str, Any]:
    """A valid answer to every item of the form as the tablet receives it."""
    instrument = form["instrument"]
    answers: dict[str, Any] = {}
    for index, item in enumerate(instrument["items"]):
        kind = item["kind"]
        if kind in ("likert", "semantic_differential"):
            low, high = instrument["scale"]["min"], instrument["scale"]["max"]
            answers[item["id"]] = low + index % (high - low + 1)
        elif kind == "visual_analogue":
            answers[item["id"]] = 50
        elif kind == "ranking":
            answers[item["id"]] = list(reversed(form["conditions"]))
        elif kind == "free_text":
            answers[item["id"]] = POST_STUDY_COMMENT
        elif kind == "multiple_choice":
            answers[item["id"]] = [option["code"] for option in item["options"][1::2]]
        else:
            raise AssertionError(f"no answer written for {kind}")
    return answers


def _submit(
    clients: Clients, sitting: Sitting, form: dict[str, Any], key: str, answers: dict[str, Any]
) -> dict[str, Any]:
    """Submit ``form`` where the tablet is told to, then replay it twice (a flaky network):
    stored once, the replays answered 200 with the stored response."""
    body: dict[str, Any] = {
        "idempotency_key": key,
        "instrument": form["instrument"]["id"],
        "answers": answers,
    }
    if form["phase"] != "per_trial":
        body["phase"] = form["phase"]
    stored = clients.anonymous.post(form["submit_path"], json=body, headers=sitting.tablet)
    assert stored.status_code == 201, stored.text
    for _replay in range(2):
        again = clients.anonymous.post(form["submit_path"], json=body, headers=sitting.tablet)
        assert again.status_code == 200, again.text
        assert again.json() == {**stored.json(), "created": False}
    result: dict[str, Any] = stored.json()
    return result


def _csv(exp: Api, study_id: int, name: str, **params: Any) -> list[dict[str, str]]:
    reply = exp.call("GET", f"/api/studies/{study_id}/{name}", params=params)
    assert reply.status_code == 200, reply.text
    assert reply.headers["content-type"].startswith("text/csv")
    return list(csv.DictReader(io.StringIO(reply.text)))


def _walk_everything(clients: Clients, study: dict[str, Any], sitting: Sitting) -> None:
    """The sitting's participant through pre-study, every trial and post-study."""
    exp = clients.experimenter
    form = _next(clients, sitting)
    assert (form["phase"], form["instrument"]["id"]) == ("pre_study", "navstudy-demographics")
    assert form["submit_path"] == FORMS
    _submit(clients, sitting, form, f"pre-{sitting.participant['code']}", DEMOGRAPHICS)
    assert _next(clients, sitting)["state"] == "waiting"
    trials = schedule_of(exp, sitting.participant)
    for trial in trials:
        run_trial(exp, trial)
        for instrument in PHASED["per_trial"]:
            form = _next(clients, sitting)
            assert (form["phase"], form["trial_id"]) == ("per_trial", trial["id"])
            assert form["instrument"]["id"] == instrument
            assert form["submit_path"] == f"/api/trials/{trial['id']}/responses"
            key = f"trial-{trial['id']}-{instrument}"
            _submit(clients, sitting, form, key, _answers_for(form))
        assert exp.check("GET", f"/api/trials/{trial['id']}")["state"] == "responded"
        if trial is not trials[-1]:
            assert _next(clients, sitting)["state"] == "waiting"
    form = _next(clients, sitting)
    assert (form["phase"], form["instrument"]["id"]) == ("post_study", "navstudy-post-study")
    assert form["conditions"] == ["A", "B"]
    _submit(clients, sitting, form, f"post-{sitting.participant['code']}", _answers_for(form))
    assert _next(clients, sitting) == {
        "state": "done",
        "session_id": form["session_id"],
        "language": sitting.participant["language"],
    }


def test_a_protocol_names_each_phase_and_its_languages(clients: Clients) -> None:
    study = _study(clients.experimenter)
    assert study["phases"] == {
        "pre_study": ["navstudy-demographics"],
        "per_trial": ["rosas", "godspeed"],
        "post_study": ["navstudy-post-study"],
    }
    assert study["languages"] == ["en", "de"]
    assert study["instrument_id"] == "rosas"  # the analysed sheet: the first per-trial one
    legacy = clients.experimenter.check(
        "POST", "/api/studies", 201, json={"template": "frontal-approach"}
    )
    assert legacy["phases"] == {
        "pre_study": [],
        "per_trial": ["pirk2022-social-navigation"],
        "post_study": [],
    }
    assert legacy["languages"] == ["en"]


def test_a_protocol_refusal_names_the_phase_field(clients: Clients) -> None:
    body = {"protocol": {**PHASED, "languages": ["en", "fr"]}}
    error = clients.experimenter.check("POST", "/api/studies", 422, json=body)["detail"][0]
    assert error["loc"] == ["body", "protocol", "pre_study", "0"]
    assert "has no texts in ['fr']" in error["msg"]


def test_enrolment_records_a_language_of_the_study(clients: Clients) -> None:
    exp = clients.experimenter
    study = _study(exp)
    assert enrol(exp, study["id"])["language"] == "en"  # the study's first
    assert enrol(exp, study["id"], language="de")["language"] == "de"
    path = f"/api/studies/{study['id']}/participants"
    error = exp.check("POST", path, 422, json={**CONSENT, "language": "fr"})["detail"][0]
    assert error["loc"] == ["body", "language"]
    assert "must be one of the study's languages ['en', 'de']" in error["msg"]
    assert len(exp.check("GET", path)) == 2


def test_the_enrol_form_offers_the_study_s_languages_and_refuses_another(
    clients: Clients,
) -> None:
    exp, http = clients.experimenter, clients.anonymous
    study = _study(exp)
    csrf = log_in(http, "exp")
    page = http.get(f"/studies/{study['id']}").text
    assert (
        'before trial 1: <span class="mono">navstudy-demographics</span>; after each trial: '
        '<span class="mono">rosas, godspeed</span>; after the last trial: '
        '<span class="mono">navstudy-post-study</span>'
    ) in page
    assert '<dd id="tablet-mode">English, German · whole forms</dd>' in page
    assert '<option value="en" selected>English (en)</option>' in page
    assert '<option value="de">German (de)</option>' in page
    path = f"/studies/{study['id']}/participants"
    form = {"csrf_token": csrf, **CONSENT, "consent_given": "true", "language": "de"}
    assert http.post(path, data=form, follow_redirects=False).status_code == 303
    refused = http.post(path, data={**form, "language": "fr"})
    assert refused.status_code == 422
    assert "language: must be one of the study&#39;s languages" in refused.text
    (enrolled,) = exp.check("GET", f"/api/studies/{study['id']}/participants")
    assert enrolled["language"] == "de"
    assert '<td class="language">German</td>' in http.get(f"/studies/{study['id']}").text


def test_an_enrolment_in_german_gets_german_forms(clients: Clients) -> None:
    study = _study(clients.experimenter)
    german = _next(clients, _sitting(clients, study["id"], language="de"))
    english = _next(clients, _sitting(clients, study["id"]))
    assert german["language"] == "de" and english["language"] == "en"
    assert german["instrument"]["title"] == "Angaben zu Ihrer Person"
    assert english["instrument"]["title"] == "About you"
    assert german["instrument"]["items"][0]["text"] == "Wie alt sind Sie?"
    assert german["instrument"]["items"][0]["options"][-1]["label"] == "Keine Angabe"


def test_a_participant_answers_every_phase_once_and_the_exports_hold_it(clients: Clients) -> None:
    exp = clients.experimenter
    study = _study(exp)
    sitting = _sitting(clients, study["id"], language="de", label="Anna")
    _walk_everything(clients, study, sitting)
    code, trials = sitting.participant["code"], schedule_of(exp, sitting.participant)

    forms = exp.check("GET", f"/api/participants/{sitting.participant['id']}/forms")
    assert [(f["phase"], f["instrument"], f["language"]) for f in forms] == [
        ("pre_study", "navstudy-demographics", "de"),
        ("post_study", "navstudy-post-study", "de"),
    ]
    for trial in trials:
        sheets = exp.check("GET", f"/api/trials/{trial['id']}/responses")
        assert [s["instrument"] for s in sheets] == PHASED["per_trial"]

    tidy = _csv(exp, study["id"], "export.csv")
    assert {row["instrument"] for row in tidy} == {"rosas", "godspeed"}
    rosas = [row for row in tidy if row["instrument"] == "rosas"]
    assert len(rosas) == 18 * len(trials)  # every per-trial rating once, and nothing else
    assert {row["participant"] for row in tidy} == {code}

    assert _csv(exp, study["id"], "forms.csv") == [
        {
            "study": "phased",
            "participant": code,
            "phase": "pre_study",
            "trial": "",
            "instrument": "navstudy-demographics",
            "language": "de",
            "item": item,
            "kind": "single_choice",
            "raw": "",
            "reversed": "",
            "coded": "",
            "choice": DEMOGRAPHICS[item],
            "submitted_at": forms[0]["submitted_at"],
        }
        for item in ("age", "gender", "handedness", "robot-experience")
    ] + [
        {
            "study": "phased",
            "participant": code,
            "phase": "post_study",
            "trial": "",
            "instrument": "navstudy-post-study",
            "language": "de",
            "item": item,
            "kind": kind,
            "raw": raw,
            "reversed": reversed_,
            "coded": raw,
            "choice": choice,
            "submitted_at": forms[1]["submitted_at"],
        }
        for item, kind, raw, reversed_, choice in (
            ("ranking-reasons", "multiple_choice", "", "", "speed"),
            ("ranking-reasons", "multiple_choice", "", "", "giving-way"),
            ("overall-comfort", "rating", "50", "false", ""),
        )
    ]
    texts = _csv(exp, study["id"], "free_text.csv")
    assert [(r["phase"], r["item"], r["text"], r["language"]) for r in texts] == [
        ("pre_study", "gender-self-description", "in meinen eigenen Worten", "de"),
        ("post_study", "comment", POST_STUDY_COMMENT, "de"),
    ]
    ranks = _csv(exp, study["id"], "rankings.csv")
    assert [(r["item"], r["rank"], r["label"], r["planner"]) for r in ranks] == [
        ("condition-ranking", "1", "B", "move_base"),
        ("condition-ranking", "2", "A", "multimodal"),
    ]
    audited = {e["action"] for e in clients.admin.check("GET", f"/api/studies/{study['id']}/audit")}
    assert {"forms.csv", "free_text.csv", "rankings.csv"} <= audited


def test_the_tablet_s_words_come_in_the_respondent_s_language_without_scoring(
    clients: Clients,
) -> None:
    """What the service words for the tablet (whose sheet, which walk) is German for a German
    participant, waiting says which language the tablet speaks, and no form carries its
    scoring (subscales, reversed items) or the planner."""
    exp = clients.experimenter
    study = _study(exp)
    assert study["phases"]["per_trial"] == ["rosas", "godspeed"]
    sitting = _sitting(clients, study["id"], language="de")
    form = _next(clients, sitting)
    assert form["respondent_label"] == "Person 1"  # no label: their place, in German
    assert form["one_item_at_a_time"] is False
    _submit(clients, sitting, form, "pre-words", DEMOGRAPHICS)
    assert _next(clients, sitting) == {
        "state": "waiting",
        "session_id": form["session_id"],
        "language": "de",
    }
    trial = run_trial(exp, schedule_of(exp, sitting.participant)[0])
    sheet = _next(clients, sitting)
    assert sheet["prompt"] == (
        "Bitte bewerten Sie jede Aussage über den Durchgang, den Sie gerade gelaufen sind."
    )
    assert "subscales" not in sheet["instrument"]
    assert all("reversed" not in item for item in sheet["instrument"]["items"])
    for planner in study["planners"]:
        assert planner["name"] not in str(sheet)
    for instrument in PHASED["per_trial"]:
        sheet = _next(clients, sitting)
        assert sheet["instrument"]["id"] == instrument
        _submit(clients, sitting, sheet, f"words-{instrument}", _answers_for(sheet))
    aborted = schedule_of(exp, sitting.participant)[1]
    exp.check("POST", f"/api/trials/{aborted['id']}/arm")
    exp.check("POST", f"/api/trials/{aborted['id']}/abort", json={"reason": "e-stop"})
    exp.check("POST", f"/api/trials/{aborted['id']}/request-response")
    late = _next(clients, sitting)  # rated after an abort: the sheet names its walk
    assert late["trial_id"] == aborted["id"] != trial["id"]
    assert late["prompt"] == (
        "Bitte bewerten Sie jede Aussage über den Durchgang mit Bedingung "
        f"{aborted['planner_code']} (eine Person geht direkt auf den Roboter zu)."
    )


def test_a_protocol_may_have_the_tablet_show_one_item_at_a_time(clients: Clients) -> None:
    exp = clients.experimenter
    protocol = {**PHASED, "slug": "one-by-one", "tablet": {"one_item_at_a_time": True}}
    study = exp.check("POST", "/api/studies", 201, json={"protocol": protocol})
    assert _next(clients, _sitting(clients, study["id"]))["one_item_at_a_time"] is True
    wrong = {**protocol, "slug": "wrong", "tablet": {"one_item_at_a_time": "sometimes"}}
    error = exp.check("POST", "/api/studies", 422, json={"protocol": wrong})["detail"][0]
    assert error["loc"] == ["body", "protocol", "tablet", "one_item_at_a_time"]
    unknown = {**protocol, "slug": "unknown", "tablet": {"one_page": True}}
    error = exp.check("POST", "/api/studies", 422, json={"protocol": unknown})["detail"][0]
    assert error["loc"] == ["body", "protocol", "tablet", "one_page"]


@pytest.mark.parametrize(
    ("answers", "loc", "rule"),
    [
        ({**DEMOGRAPHICS, "age": "17"}, "age", "must be one of"),
        ({k: v for k, v in DEMOGRAPHICS.items() if k != "handedness"}, "handedness", "required"),
        ({**DEMOGRAPHICS, "shoe-size": "44"}, "shoe-size", "is not an item"),
        ({**DEMOGRAPHICS, "gender-self-description": "x" * 101}, "gender-self-description", "100"),
    ],
)
def test_a_bad_form_is_refused_naming_the_item_and_nothing_is_stored(
    clients: Clients, answers: dict[str, Any], loc: str, rule: str
) -> None:
    study = _study(clients.experimenter)
    sitting = _sitting(clients, study["id"])
    body = {
        "phase": "pre_study",
        "instrument": "navstudy-demographics",
        "idempotency_key": "bad-form-0001",
        "answers": answers,
    }
    reply = clients.anonymous.post(FORMS, json=body, headers=sitting.tablet)
    assert reply.status_code == 422, reply.text
    error = reply.json()["detail"][0]
    assert error["loc"] == ["body", "answers", loc]
    assert rule in error["msg"]
    forms = f"/api/participants/{sitting.participant['id']}/forms"
    assert clients.experimenter.check("GET", forms) == []
    assert _next(clients, sitting)["phase"] == "pre_study"  # still owed


def test_forms_out_of_place_are_refused(clients: Clients) -> None:
    exp = clients.experimenter
    study = _study(exp)
    sitting = _sitting(clients, study["id"])
    http = clients.anonymous
    wrong = {
        "phase": "pre_study",
        "instrument": "navstudy-post-study",
        "idempotency_key": "wrong-form-01",
        "answers": {},
    }
    reply = http.post(FORMS, json=wrong, headers=sitting.tablet)
    assert reply.status_code == 422
    assert reply.json()["detail"][0]["loc"] == ["body", "instrument"]
    early = {
        **wrong,
        "phase": "post_study",
        "answers": {"condition-ranking": ["A", "B"], "overall-comfort": 70},
    }
    reply = http.post(FORMS, json=early, headers=sitting.tablet)
    assert reply.status_code == 409, reply.text
    assert "after the last trial" in reply.json()["detail"]
    ranking = {**early, "answers": {"condition-ranking": ["A", "A"], "overall-comfort": 70}}
    reply = http.post(FORMS, json=ranking, headers=sitting.tablet)
    assert reply.status_code == 422
    assert reply.json()["detail"][0]["loc"] == ["body", "answers", "condition-ranking"]
    assert exp.check("GET", f"/api/participants/{sitting.participant['id']}/forms") == []


def test_a_second_form_or_a_reused_key_is_refused(clients: Clients) -> None:
    study = _study(clients.experimenter)
    sitting, other = _sitting(clients, study["id"]), _sitting(clients, study["id"])
    http = clients.anonymous
    body = {
        "phase": "pre_study",
        "instrument": "navstudy-demographics",
        "idempotency_key": "form-key-0001",
        "answers": DEMOGRAPHICS,
    }
    stored = http.post(FORMS, json=body, headers=sitting.tablet)
    assert stored.status_code == 201
    changed = {**body, "answers": {**DEMOGRAPHICS, "age": "18-24"}}
    reply = http.post(FORMS, json=changed, headers=sitting.tablet)
    assert reply.status_code == 409 and reply.json()["response_id"] == stored.json()["id"]
    second = {**changed, "idempotency_key": "form-key-0002"}
    reply = http.post(FORMS, json=second, headers=sitting.tablet)
    assert reply.status_code == 409 and "has already answered" in reply.json()["detail"]
    reply = http.post(FORMS, json=body, headers=other.tablet)  # another participant, same key
    assert reply.status_code == 409 and list(reply.json()) == ["detail"]
    forms = clients.experimenter.check(
        "GET", f"/api/participants/{sitting.participant['id']}/forms"
    )
    assert len(forms) == 1 and forms[0]["other_answers"][0] == {
        "item": "age",
        "kind": "single_choice",
        "value": "25-34",
    }


def test_withdrawn_participants_are_left_out_of_the_answer_exports(clients: Clients) -> None:
    exp = clients.experimenter
    study = _study(exp)
    staying, leaving = _sitting(clients, study["id"]), _sitting(clients, study["id"])
    for sitting in (staying, leaving):
        body = {
            "phase": "pre_study",
            "instrument": "navstudy-demographics",
            "idempotency_key": f"withdraw-{sitting.participant['code']}",
            "answers": DEMOGRAPHICS,
        }
        assert clients.anonymous.post(FORMS, json=body, headers=sitting.tablet).status_code == 201
    exp.check("POST", f"/api/participants/{leaving.participant['id']}/withdraw", json={})
    for name in ("forms.csv", "free_text.csv"):
        reply = exp.call("GET", f"/api/studies/{study['id']}/{name}")
        assert reply.headers["X-Withdrawn-Left-Out"] == "1"
        rows = _csv(exp, study["id"], name)
        assert {r["participant"] for r in rows} == {staying.participant["code"]}
        every = _csv(exp, study["id"], name, include_withdrawn="true")
        assert {r["participant"] for r in every} == {
            staying.participant["code"],
            leaving.participant["code"],
        }
    deleted = exp.check("POST", f"/api/participants/{leaving.participant['id']}/delete-data")
    assert deleted == {"responses": 1, "item_responses": 0, "item_answers": 5, "audit_events": 1}
    every = _csv(exp, study["id"], "forms.csv", include_withdrawn="true")
    assert {r["participant"] for r in every} == {staying.participant["code"]}


def test_the_codebook_describes_every_item_subscale_and_rule(clients: Clients) -> None:
    study = _study(clients.experimenter)
    book = clients.experimenter.check("GET", f"/api/studies/{study['id']}/codebook")
    assert book["languages"] == ["en", "de"]
    assert book["conditions"] == [
        {"label": "A", "planner": "multimodal"},
        {"label": "B", "planner": "move_base"},
    ]
    instruments = {i["id"]: i for i in book["instruments"]}
    assert list(instruments) == [
        "navstudy-demographics",
        "rosas",
        "godspeed",
        "navstudy-post-study",
    ]
    rosas = instruments["rosas"]
    assert rosas["phases"] == ["per_trial"]
    assert {s["scoring"] for s in rosas["subscales"]} == {"mean"}
    assert all(s["rule"].startswith("the mean") for s in rosas["subscales"])
    assert {item["subscale"] for item in rosas["items"]} == {s["id"] for s in rosas["subscales"]}
    assert all(item["stored_in"] == ["export.csv"] for item in rosas["items"])
    post = {i["id"]: i for i in instruments["navstudy-post-study"]["items"]}
    assert post["condition-ranking"]["stored_in"] == ["rankings.csv"]
    assert post["comment"]["stored_in"] == ["free_text.csv"]
    assert post["overall-comfort"]["stored_in"] == ["forms.csv"]
    assert post["overall-comfort"]["scale"] == {"min": 0, "max": 100}
    assert post["ranking-reasons"]["options"][0] == "distance"
    age = instruments["navstudy-demographics"]["items"][0]
    assert age["stored_in"] == ["forms.csv"] and "not-said" in age["options"]
    assert instruments["rosas"]["definition"]["title"]["de"]  # every language's texts
