"""A peer fuzzer: schemathesis turns the service's own OpenAPI document into requests.

schemathesis is an independent reference: it reads only the document (``app.openapi()``, the
one ``/openapi.json`` serves when ``NAVSTUDY_API_DOCS`` is set) and generates requests that fit
each operation's schema (positive) and that break it (negative: wrong types, missing fields,
numbers past the bounds). Every operation is called as each kind of caller (a paired tablet,
an analyst, an experimenter, an admin: those whose role may call it; an operation the document
marks anonymous, anonymously; the HTTP Basic token exchange with a throwaway account's password)
on SQLite and on PostgreSQL, after a study with participants, sessions, trials in several
states, an answer and a paired tablet is seeded, so that the path ids name real rows about half
of the time, and half of the bodies are a good body with generated fields laid over it: the
calls reach past the 404s and the first 422. Then NUL and an escape go, one at a time, into
every query parameter, string path parameter and field of a good body, because random text
seldom holds exactly those.

What must hold: no answer is a 5xx (a robot route's 503 "robot not reachable" is the one
designed server-side answer: this app runs without the robot link), no request raises in the
app, and every answer whose status the document lists has the body the document promises.

Bounded, and the same every run: ``MAX_EXAMPLES`` requests per operation, mode and caller,
Hypothesis derandomized, no example database, no shrinking (a finding is reported as found, with
the request that made it). Operations whose only effect is to lock the fuzzer's own callers out
(revoking the token it calls with) are left out; the accounts' routes get a throwaway user's name.
What it found is fixed and kept as plain tests at the end of this file.
"""

from __future__ import annotations

import json
import time
import traceback
from collections import Counter
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import quote

import hypothesis
import schemathesis
from hypothesis import HealthCheck, Phase, given
from hypothesis import strategies as st
from schemathesis import GenerationMode
from schemathesis.checks import not_a_server_error
from schemathesis.core import NOT_SET
from schemathesis.core.failures import FailureGroup
from schemathesis.specs.openapi.checks import response_schema_conformance

from testkit.api_client import Api, basic
from tests.service.conftest import Clients

MAX_EXAMPLES = 5
"""Per operation, generation mode and caller: some 1,300 requests a database, ~20 s here."""

LEFT_OUT = {("DELETE", "/api/auth/token")}
"""No input to fuzz (no parameters, no body), and it revokes the token the fuzzer calls with."""

LAST = ("/delete-data", "/withdraw", "/end", "/disable", "/role", "/password", "/sessions")
"""Paths that end or remove seeded rows run after every other operation of a caller."""

CHECKS = [not_a_server_error, response_schema_conformance]
CONTROL_VALUES = ("a\x00b", "a\x1b[2Jb")
VICTIM = "victim"
ANONYMOUS = "anonymous"
BASIC = "victim by HTTP Basic"
PASSWORD = "victim-password-42"


@dataclass
class Seeded:
    """Ids of the seeded rows, by path parameter name; a body that an operation accepts (the
    fuzzer overlays generated fields on it, so that one bad field meets otherwise good ones);
    each caller's headers."""

    path_values: dict[str, list[Any]]
    bodies: dict[tuple[str, str], dict[str, Any]]
    callers: dict[str, dict[str, str]]


@dataclass
class Finding:
    """A 5xx, an exception raised in the app, or an answer unlike the document's promise."""

    operation: str
    caller: str
    mode: str
    request: str
    problem: str


@dataclass
class Run:
    """What one fuzzing run saw: the findings, and each operation's statuses (for coverage)."""

    findings: list[Finding] = field(default_factory=list)
    statuses: Counter[tuple[str, int]] = field(default_factory=Counter)
    fuzzed: dict[str, list[str]] = field(default_factory=dict)
    """The operations fuzzed as each caller (those its role may call)."""

    @property
    def requests(self) -> int:
        return sum(self.statuses.values())

    def answered(self, low: int, high: int) -> set[str]:
        """The operations that answered with a status in ``low..high`` at least once."""
        return {label for label, status in self.statuses if low <= status <= high}


def _seed(clients: Clients) -> Seeded:
    """A study as it looks mid-way: a responded, an awaiting, an aborted trial, a withdrawal,
    an open session with a paired tablet, an ended session, and a throwaway account."""
    admin, exp = clients.admin, clients.experimenter
    study = exp.check("POST", "/api/studies", 201, json={"template": "frontal-approach"})
    sid = study["id"]
    admin.check("POST", f"/api/studies/{sid}/members", 201, json={"username": "ana"})
    enrol = {"consent_given": True, "consent_form_version": "1.0"}
    people = [exp.check("POST", f"/api/studies/{sid}/participants", 201, json=enrol) for _ in "abc"]
    sessions = [exp.check("POST", f"/api/participants/{p['id']}/sessions", 201) for p in people[:2]]
    schedule = exp.check("GET", f"/api/participants/{people[0]['id']}/schedule")
    done, awaiting = [t for t in schedule if t["scenario"] == "one_person"][:2]  # arm alone
    for trial in (done, awaiting):
        for action in ("arm", "start", "complete"):
            exp.check("POST", f"/api/trials/{trial['id']}/{action}")
    answer = {
        "idempotency_key": "seeded-sheet-1",
        "instrument": study["instrument_id"],
        "answers": {"q1": 4, "q2": 2, "q3": 5, "q4": 1, "q5": 3},
    }
    exp.check("POST", f"/api/trials/{done['id']}/responses", 201, json=answer)
    later = exp.check("GET", f"/api/participants/{people[1]['id']}/schedule")
    aborted = next(t for t in later if t["scenario"] == "one_person")
    exp.check("POST", f"/api/trials/{aborted['id']}/arm")
    exp.check("POST", f"/api/trials/{aborted['id']}/abort", json={"reason": "seeded"})
    exp.check("POST", f"/api/participants/{people[2]['id']}/withdraw", json={"reason": "seeded"})
    code = exp.check("POST", f"/api/sessions/{sessions[0]['id']}/pairing", 201)["code"]
    tablet = clients.anonymous.post("/api/tablet/pair", json={"code": code}).json()["token"]
    exp.check("POST", f"/api/sessions/{sessions[1]['id']}/end")
    victim = {"username": VICTIM, "password": PASSWORD, "role": "analyst"}
    victim_id = admin.check("POST", "/api/users", 201, json=victim)["id"]
    token_reply = clients.anonymous.post(
        "/api/auth/token", headers=basic(VICTIM, PASSWORD), json={"name": "victim"}
    )
    assert token_reply.status_code == 201, token_reply.text
    return Seeded(
        path_values={
            "study_id": [sid],
            "participant_id": [p["id"] for p in people],
            "session_id": [s["id"] for s in sessions],
            "trial_id": [done["id"], awaiting["id"], aborted["id"], schedule[2]["id"]],
            "token_id": [token_reply.json()["id"]],
            "user_id": [victim_id],
            "username": [VICTIM],
            "robot_id": [study["robot_id"]],
            "name": ["summary.csv", "report.md", "per_question.png"],
        },
        bodies={
            ("POST", "/api/studies"): {
                "template": "frontal-approach",
                "overrides": {"slug": "fuzzed", "title": "Fuzzed"},
            },
            ("POST", "/api/studies/{study_id}/participants"): {**enrol, "code": "FUZZ-1"},
            ("POST", "/api/participants/{participant_id}/withdraw"): {"reason": "fuzzed"},
            ("POST", "/api/trials/{trial_id}/arm"): {"session_id": sessions[0]["id"]},
            ("POST", "/api/trials/{trial_id}/abort"): {"reason": "fuzzed"},
            ("POST", "/api/trials/{trial_id}/responses"): {
                **answer,
                "idempotency_key": "fuzzed-sheet-1",
                "participant": people[0]["code"],
            },
            ("POST", "/api/users"): {"username": "fuzzed", "password": PASSWORD, "role": "analyst"},
            ("POST", "/api/studies/{study_id}/members"): {"username": VICTIM},
            ("POST", "/api/tablet/pair"): {"code": code},
            ("POST", "/api/auth/token"): {"name": "fuzzed", "expires_in_days": 1},
            ("POST", "/api/robots/{robot_id}/estop"): {"engage": True},
        },
        callers={  # the least powerful first: an admin's calls end sessions and unpair tablets
            ANONYMOUS: {},
            BASIC: basic(VICTIM, PASSWORD),
            "tablet": {"X-Tablet-Token": tablet},
            "analyst": _bearer(clients.analyst),
            "experimenter": _bearer(exp),
            "admin": _bearer(admin),
        },
    )


def _bearer(api: Api) -> dict[str, str]:
    return {"Authorization": f"Bearer {api.token}"}


def _order(method: str, path: str) -> tuple[int, str, str]:
    """Reads first, then writes, then the operations that end or remove what was seeded."""
    if path.endswith(LAST) or method == "DELETE":
        return 2, path, method
    return (0 if method == "GET" else 1), path, method


def _send(http: Any, case: Any, headers: dict[str, str]) -> Any:
    """Send a case with the app's own test client (its lifespan is the fixture's), not
    schemathesis' transport, which would start a second lifespan of the same app; always as
    the caller (unauthenticated requests are test_auth's)."""
    kwargs = case.as_transport_kwargs(base_url="http://testserver")
    kwargs["headers"].update(headers)  # negative cases may drop it: keep them past the 401
    body: dict[str, Any] = {}
    if "json" in kwargs:
        body["content"] = json.dumps(kwargs["json"]).encode()
    elif isinstance(kwargs.get("data"), str | bytes):
        body["content"] = kwargs["data"]
    elif "data" in kwargs or "files" in kwargs:
        body = {"data": kwargs.get("data"), "files": kwargs.get("files")}
    return http.request(
        kwargs["method"],
        kwargs["url"],
        params=kwargs.get("params"),
        headers=kwargs["headers"],
        **body,
    )


def _with_seeded_values(
    case: Any, seeded: Seeded, pick: dict[str, int | None], overlay: bool
) -> None:
    """Seeded ids for the path parameters ``pick`` names (the others stay generated), and with
    ``overlay`` the operation's good body with the generated body's fields laid over it."""
    for name, index in pick.items():
        values = seeded.path_values.get(name)
        if index is not None and values:
            case.path_parameters[name] = values[index % len(values)]
    good = seeded.bodies.get((case.method.upper(), case.operation.path))
    if overlay and good is not None:
        generated = case.body if isinstance(case.body, dict) else {}
        case.body = {**good, **{k: v for k, v in generated.items() if k in good}}


def _robot_unreachable(response: Any, path: str) -> bool:
    return (
        response.status_code == 503
        and path.startswith("/api/robots/")
        and "robot_id" in response.json()
    )


@dataclass
class Fuzzer:
    """Sends cases as one caller and records every status and every finding."""

    http: Any
    seeded: Seeded
    run: Run

    def check(self, case: Any, caller: str, mode: str) -> int:
        """Send ``case`` as ``caller``; the status (500 where the app raised)."""
        label = f"{case.method.upper()} {case.operation.path}"
        request = f"{case.method} {case.formatted_path} query={case.query} body={case.body!r}"
        try:
            response = _send(self.http, case, self.seeded.callers[caller])
        except Exception:  # the app raised: what the test client hands back for a 500
            self.run.statuses[label, 500] += 1
            problem = traceback.format_exc(limit=-8)
            self.run.findings.append(Finding(label, caller, mode, request, problem))
            return 500
        self.run.statuses[label, response.status_code] += 1
        if _robot_unreachable(response, case.operation.path):
            return response.status_code
        try:
            case.validate_response(response, checks=CHECKS)
        except FailureGroup as group:
            problems = "\n".join(f"{f.title}: {f.message}" for f in group.exceptions)
            problem = f"{response.status_code}: {problems}"
            self.run.findings.append(Finding(label, caller, mode, request, problem))
        return response.status_code

    def seeded_case(self, operation: Any, **changes: Any) -> Any:
        """A case of seeded ids and the good body, with ``changes`` (path, query, body)."""
        path = {
            p.name: self.seeded.path_values.get(p.name, [1])[0] for p in operation.path_parameters
        }
        good = self.seeded.bodies.get((operation.method.upper(), operation.path))
        return operation.Case(
            path_parameters={**path, **changes.get("path", {})},
            query=changes.get("query"),
            body={**good, **changes.get("body", {})} if good is not None else NOT_SET,
        )

    def permitted(self, operation: Any, caller: str) -> bool:
        """Whether ``caller``'s role may call the operation at all: a seeded request that gets
        401 or 403 says no, and every other input would get the same answer before any
        parsing, so the operation is not fuzzed as this caller. Anonymous and Basic calls are
        always fuzzed (their 401 is about the input: a pairing code, a password)."""
        status = self.check(self.seeded_case(operation), caller, "seeded")
        return caller in (ANONYMOUS, BASIC) or status not in {401, 403}

    def generated(self, operation: Any, mode: GenerationMode, caller: str) -> None:
        """``MAX_EXAMPLES`` cases that schemathesis generates, ids seeded about half the time."""
        names = [p.name for p in operation.path_parameters]
        picks = st.fixed_dictionaries({n: st.one_of(st.none(), st.integers(0, 7)) for n in names})

        @hypothesis.settings(
            max_examples=MAX_EXAMPLES,
            derandomize=True,
            database=None,
            deadline=None,
            phases=[Phase.explicit, Phase.generate],
            suppress_health_check=list(HealthCheck),
        )
        @given(case=operation.as_strategy(generation_mode=mode), pick=picks, overlay=st.booleans())
        def fuzz(case: Any, pick: dict[str, int | None], overlay: bool) -> None:
            _with_seeded_values(case, self.seeded, pick, overlay)
            self.check(case, caller, mode.value)

        try:
            fuzz()
        except hypothesis.errors.Unsatisfiable:
            assert mode is GenerationMode.NEGATIVE  # no input that could break the schema

    def control_characters(self, operation: Any, caller: str) -> None:
        """Each query parameter, string path parameter and field of the good body (a field of
        a nested object too: the protocol's overrides) in turn carries NUL and an escape, the
        rest seeded: random text seldom holds exactly these."""
        seeded = self.seeded_case(operation)
        slots = [("query", p.name) for p in operation.query]
        slots += [("path", n) for n, v in seeded.path_parameters.items() if isinstance(v, str)]
        body = seeded.body if isinstance(seeded.body, dict) else {}
        for where, name in slots:
            for bad in CONTROL_VALUES:
                value = quote(bad, safe="") if where == "path" else bad
                case = self.seeded_case(operation, **{where: {name: value}})
                self.check(case, caller, f"{where} {name}={bad!r}")
        for name, inner in _fields(body):
            for bad in CONTROL_VALUES:
                changed = {name: {**body[name], inner: bad} if inner else bad}
                case = self.seeded_case(operation, body=changed)
                self.check(case, caller, f"body {name}{f'.{inner}' if inner else ''}={bad!r}")


def _fields(body: dict[str, Any]) -> list[tuple[str, str | None]]:
    """The body's fields, and the fields of the objects in it, as (field, inner field)."""
    fields: list[tuple[str, str | None]] = []
    for name, value in body.items():
        fields.append((name, None))
        fields += [(name, inner) for inner in value] if isinstance(value, dict) else []
    return fields


def _operations(clients: Clients) -> list[Any]:
    schema = schemathesis.openapi.from_dict(clients.anonymous.app.openapi())
    operations = [result.ok() for result in schema.get_all_operations()]
    operations = [op for op in operations if (op.method.upper(), op.path) not in LEFT_OUT]
    return sorted(operations, key=lambda op: _order(op.method.upper(), op.path))


def _callers_for(operation: Any, seeded: Seeded) -> list[str]:
    """Who calls the operation, from its security requirement in the document: none, the
    anonymous caller; HTTP Basic, the throwaway account's password; else every role."""
    schemes = operation.schema.raw_schema["components"]["securitySchemes"]
    required = [name for need in operation.definition.raw.get("security", []) for name in need]
    if not required:
        return [ANONYMOUS]
    if any(schemes[name].get("scheme") == "basic" for name in required):
        return [BASIC]
    return [caller for caller in seeded.callers if caller not in (ANONYMOUS, BASIC)]


def _fuzz_all(clients: Clients, seeded: Seeded) -> Run:
    fuzzer = Fuzzer(clients.anonymous, seeded, Run())
    operations = _operations(clients)
    for caller in seeded.callers:
        for operation in operations:
            if caller not in _callers_for(operation, seeded):
                continue
            if not fuzzer.permitted(operation, caller):
                continue
            fuzzer.run.fuzzed.setdefault(caller, []).append(f"{operation.method} {operation.path}")
            fuzzer.control_characters(operation, caller)
            for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):
                fuzzer.generated(operation, mode, caller)
    return fuzzer.run


def _report(findings: list[Finding]) -> str:
    return "\n\n".join(
        f"{f.operation} as {f.caller} ({f.mode}): {f.request}\n{f.problem}" for f in findings
    )


def test_no_generated_request_gets_a_server_error(clients: Clients) -> None:
    seeded = _seed(clients)
    started = time.monotonic()
    run = _fuzz_all(clients, seeded)
    elapsed = time.monotonic() - started
    answered = len(run.answered(200, 299))
    print(f"{run.requests} requests in {elapsed:.1f} s, {answered} operations answered 2xx")
    for caller, labels in run.fuzzed.items():
        print(f"as {caller}: {len(labels)} operations ({', '.join(labels)})")
    assert answered >= 30, "the seeded ids no longer reach past the 404s"
    assert not run.findings, _report(run.findings)


def test_a_trial_state_filter_with_nul_is_refused(clients: Clients) -> None:
    """Found by the fuzzer: a free-text state reached PostgreSQL, which refuses NUL (500)."""
    exp = clients.experimenter
    study = exp.check("POST", "/api/studies", 201, json={"template": "frontal-approach"})
    reply = exp.call("GET", f"/api/studies/{study['id']}/trials", params={"state": "a\x00"})
    assert reply.status_code == 422 and reply.json()["detail"][0]["loc"] == ["query", "state"]
    running = exp.call("GET", f"/api/studies/{study['id']}/trials", params={"state": "running"})
    assert running.status_code == 200 and running.json() == []


def test_a_lone_surrogate_in_json_is_refused(clients: Clients) -> None:
    """Found by the fuzzer: JSON may carry "\\ud800"; FastAPI's own 422 echoes the input, which
    has no UTF-8 form, so its answer failed with a 500 (now written as ASCII-escaped JSON)."""
    reply = clients.experimenter.call(
        "POST",
        "/api/studies",
        content=b'{"template": "\\ud800"}',
        headers={"Content-Type": "application/json"},
    )
    assert reply.status_code == 422, reply.text
    assert reply.json()["detail"][0]["loc"] == ["body", "template"]
