"""Text fields refuse NUL and other control characters with a 422 naming the field and the rule.

Before the rule, NUL in a title, a consent version or a reason was a 500 on PostgreSQL (which
refuses it) and stored as sent on SQLite; an escape sequence reached the console and the CSV.
"""

from __future__ import annotations

import json

import pytest
from pydantic import BaseModel, ValidationError

from service.text_rules import LINE_RULE, TEXT_RULE, Line, Text, control_problem
from testkit.api_client import Api, basic
from tests.service.conftest import Clients

ENROL = {"consent_given": True, "consent_form_version": "1.0"}


class _Fields(BaseModel):
    line: Line = "ok"
    text: Text = "ok"


@pytest.mark.parametrize(
    "bad", ["a\x00b", "a\nb", "a\tb", "a\rb", "\x1b[2J", "a\x7fb", "a\x85b", "a\x9fb", "a\ud800b"]
)
def test_a_line_refuses_every_control_character_and_lone_surrogates(bad: str) -> None:
    with pytest.raises(ValidationError) as error:
        _Fields(line=bad)
    detail = error.value.errors()[0]
    assert detail["loc"] == ("line",) and detail["type"] == "control_character"
    assert detail["msg"].startswith(LINE_RULE)
    assert f"U+{ord(next(c for c in bad if c not in 'ab[2J')):04X}" in detail["msg"]


@pytest.mark.parametrize("bad", ["a\x00b", "\x1b[2J", "a\x08b", "a\x0bb", "a\x7fb", "a\ud800"])
def test_text_refuses_control_characters_but_tab_and_line_breaks(bad: str) -> None:
    with pytest.raises(ValidationError) as error:
        _Fields(text=bad)
    assert error.value.errors()[0]["msg"].startswith(TEXT_RULE)


def test_ordinary_text_passes_unchanged() -> None:
    prose = "Walk\ttowards the robot.\r\nThen stop — at 1 m, Zürich-style 日本 😀."
    assert _Fields(line="Frontal approach (Zürich, 日本) 😀", text=prose).text == prose
    assert control_problem("a\x00b") == f"{LINE_RULE}; found U+0000 at position 1"
    assert control_problem("a\nb", multiline=True) is None


def _refused(api: Api, path: str, body: dict, loc: list) -> str:
    detail = api.check("POST", path, 422, json=body)["detail"][0]
    assert detail["loc"] == ["body", *loc], detail
    assert "control characters" in detail["msg"]
    return detail["msg"]


def _study(exp: Api) -> dict:
    return exp.check("POST", "/api/studies", 201, json={"template": "frontal-approach"})


@pytest.mark.parametrize(
    ("field", "value", "loc"),
    [
        ("title", "Frontal\x00approach", ["title"]),
        ("title", "Frontal\napproach", ["title"]),
        ("consent_form_version", "1.0\x00", ["consent_form_version"]),
        ("instrument", "pirk2022\x00", ["instrument"]),
        ("planners", [{"name": "lidar", "kind": "learned", "modality": "lidar",
                       "checkpoint": "c\x00.pt"}], ["planners", "0", "checkpoint"]),
        ("scenarios", [{"name": "one_person", "approaches": ["frontal"],
                        "instructions": {"frontal": "Walk\x1b[2J"}}],
         ["scenarios", "0", "instructions", "frontal"]),
    ],
)  # fmt: skip
def test_protocol_strings_refuse_control_characters(
    clients: Clients, field: str, value: object, loc: list
) -> None:
    exp = clients.experimenter
    body = {"template": "frontal-approach", "overrides": {"slug": "nul-test", field: value}}
    _refused(exp, "/api/studies", body, ["protocol", *loc])
    assert exp.check("GET", "/api/studies") == []


def test_instructions_may_run_over_lines(clients: Clients) -> None:
    instructions = {"frontal": "Walk towards the robot.\r\n\tThen stop."}
    scenarios = [{"name": "one_person", "approaches": ["frontal"], "instructions": instructions}]
    body = {"template": "frontal-approach", "overrides": {"slug": "lines", "scenarios": scenarios}}
    study = clients.experimenter.check("POST", "/api/studies", 201, json=body)
    assert study["scenarios"][0]["instructions"] == instructions


def test_participant_fields_refuse_control_characters(clients: Clients) -> None:
    exp = clients.experimenter
    study = _study(exp)
    enrol_path = f"/api/studies/{study['id']}/participants"
    _refused(exp, enrol_path, {**ENROL, "consent_form_version": "1\x00"}, ["consent_form_version"])
    assert exp.check("GET", enrol_path) == []
    participant = exp.check("POST", enrol_path, 201, json=ENROL)
    withdraw = f"/api/participants/{participant['id']}/withdraw"
    _refused(exp, withdraw, {"reason": "felt\x00unwell"}, ["reason"])
    assert exp.check("GET", f"/api/participants/{participant['id']}")["withdrawn_at"] is None
    withdrawn = exp.check("POST", withdraw, json={"reason": "felt unwell,\nleft early"})
    assert withdrawn["withdrawn_at"] is not None


def test_trial_and_response_fields_refuse_control_characters(clients: Clients) -> None:
    exp = clients.experimenter
    study = _study(exp)
    participant = exp.check("POST", f"/api/studies/{study['id']}/participants", 201, json=ENROL)
    exp.check("POST", f"/api/participants/{participant['id']}/sessions", 201)
    schedule = exp.check("GET", f"/api/participants/{participant['id']}/schedule")
    trial = next(t for t in schedule if t["scenario"] == "one_person")  # arms alone
    path = f"/api/trials/{trial['id']}"
    exp.check("POST", f"{path}/arm")
    _refused(exp, f"{path}/abort", {"reason": "tripped\x00"}, ["reason"])
    assert exp.check("GET", path)["state"] == "armed"
    sheet = {"idempotency_key": "sheet-0001", "instrument": "pirk\x00", "answers": {}}
    _refused(exp, f"{path}/responses", sheet, ["instrument"])


@pytest.mark.parametrize(
    ("path", "body", "loc"),
    [
        ("/api/trials/1/arm", {"partner": "P-ABCDE\n"}, ["partner"]),
        ("/api/trials/1/arm", {"partner": "P-\x00"}, ["partner"]),
        ("/api/trials/1/arm", {"session_id": 2**31}, ["session_id"]),
        ("/api/studies/1/participants", {**ENROL, "code": "P-1\n"}, ["code"]),
        ("/api/studies", {"template": "frontal-approach\x00"}, ["template"]),
        (
            "/api/studies",
            {"template": "frontal-approach", "overrides": {"slug": "ok\n"}},
            ["protocol", "slug"],
        ),
        (
            "/api/trials/1/responses",
            {"idempotency_key": "sheet-0001\n", "instrument": "x", "answers": {}},
            ["idempotency_key"],
        ),
    ],
)
def test_whole_match_fields_refuse_a_trailing_newline(
    clients: Clients, path: str, body: dict, loc: list
) -> None:
    """pydantic's ``pattern`` is a Rust regex, whose ``$`` is the end of the text: unlike
    ``re.match`` with ``$``, it does not let a trailing newline through."""
    exp = clients.experimenter
    _study(exp)
    detail = exp.check("POST", path, 422, json=body)["detail"][0]
    assert detail["loc"] == ["body", *loc]


def test_a_username_with_control_characters_is_refused(clients: Clients) -> None:
    body = {"username": "new\x00user", "password": "a-long-password-1", "role": "analyst"}
    _refused(clients.admin, "/api/users", body, ["username"])
    body = {**body, "username": "newuser", "role": "superuser"}
    detail = clients.admin.check("POST", "/api/users", 422, json=body)["detail"][0]
    assert detail["loc"] == ["body", "role"] and "'analyst'" in detail["msg"]


def test_basic_auth_and_token_names_with_nul_are_refused_not_500(clients: Clients) -> None:
    """The token route's own checks (service.users): the username is matched whole before any
    query, the token name is refused naming ``name``."""
    http = clients.anonymous
    anonymous = http.post("/api/auth/token", headers=basic("ad\x00min"), json={"name": "x"})
    assert anonymous.status_code == 401
    named = http.post("/api/auth/token", headers=basic("admin"), json={"name": "lap\x00top"})
    assert named.status_code == 422 and named.json()["detail"][0]["loc"] == ["body", "name"]


@pytest.mark.parametrize("text", ["slug: a\x00b\n", "slug: \x1b[2J\n", "title: \ud800\n"])
def test_protocol_yaml_with_control_characters_is_refused(clients: Clients, text: str) -> None:
    """The YAML parser refuses what YAML cannot hold; a lone surrogate used to fail in the
    size check before the parser saw it (a 500)."""
    body = json.dumps({"protocol_yaml": text}).encode()  # ASCII-escaped, as a client sends it
    reply = clients.experimenter.call(
        "POST", "/api/studies", content=body, headers={"Content-Type": "application/json"}
    )
    assert reply.status_code == 422, reply.text
    detail = reply.json()["detail"][0]
    assert detail["loc"] == ["body", "protocol_yaml"] and "not valid YAML" in detail["msg"]
