"""Study membership (#13): a non-member reaches no study, by any route, API or page (404 as for
a study that does not exist); admins see every study and manage its members. On SQLite and
PostgreSQL."""

from __future__ import annotations

import re
from dataclasses import dataclass

import pytest
import sqlalchemy as sa
from fastapi.routing import iter_route_contexts
from fastapi.testclient import TestClient

from service.db.engine import make_engine, upgrade
from testkit.api_client import Api, add_members, create_accounts
from testkit.study_steps import log_in
from tests.service.conftest import Clients

PARAMS = ("study_id", "participant_id", "session_id", "trial_id")
BODIES = {
    "/api/studies/{study_id}/participants": {"consent_given": True, "consent_form_version": "1"},
    "/api/trials/{trial_id}/abort": {"reason": "a test"},
    "/api/trials/{trial_id}/rerun": {"when": "next"},
    "/api/trials/{trial_id}/responses": {
        "idempotency_key": "membership-1",
        "instrument": "pirk2022-social-navigation",
        "answers": {"q1": 1, "q2": 1, "q3": 1, "q4": 1, "q5": 1},
    },
    "/api/studies/{study_id}/members": {"username": "ana"},
}
FORMS = {
    "/studies/{study_id}/participants": {"consent_given": "true", "consent_form_version": "1"},
    "/studies/{study_id}/members": {"username": "ana"},
}


@dataclass
class Study:
    """One study of ``exp`` with a participant, an open session and a trial."""

    ids: dict[str, int]
    exp_user_id: int


@pytest.fixture
def study(clients: Clients) -> Study:
    exp = clients.experimenter
    study = exp.check("POST", "/api/studies", 201, json={"template": "frontal-approach"})
    participant = exp.check(
        "POST",
        f"/api/studies/{study['id']}/participants",
        201,
        json={"consent_given": True, "consent_form_version": "1.0"},
    )
    session = exp.check("POST", f"/api/participants/{participant['id']}/sessions", 201)
    schedule = exp.check("GET", f"/api/participants/{participant['id']}/schedule")
    trial = next(t for t in schedule if t["scenario"] == "one_person")  # arms alone
    members = clients.admin.check("GET", f"/api/studies/{study['id']}/members")
    return Study(
        ids={
            "study_id": study["id"],
            "participant_id": participant["id"],
            "session_id": session["id"],
            "trial_id": trial["id"],
        },
        exp_user_id=members[0]["user_id"],
    )


def study_routes(http: TestClient) -> list[tuple[str, str]]:
    """Every (method, path) of the app that names a study, participant, session or trial."""
    found = []
    for route in iter_route_contexts(http.app.routes):
        path = getattr(route, "path", "")
        if any(f"{{{p}}}" in path for p in PARAMS):
            found.extend((method, path) for method in sorted(route.methods or ()))
    return found


def fill(path: str, ids: dict[str, int], user_id: int) -> str:
    values = {**ids, "user_id": user_id, "name": "summary.csv"}
    return re.sub(r"\{(\w+)\}", lambda m: str(values[m.group(1)]), path)


def refused_as_unknown(reply: object, path: str) -> bool:
    """404 naming the row as if it did not exist, or a refusal for the role (403) that comes
    before any row is read."""
    status, text = reply.status_code, reply.text
    if status == 404:
        return re.search(r"(study|participant|session|trial) \d+ does not exist", text) is not None
    return status == 403 and ("role" in text or "may not open this page" in text)


def walk(
    clients: Clients, study: Study, username: str, http: TestClient, csrf: str
) -> tuple[list[str], int]:
    """Call every study route as ``username`` (token for the API, cookie for pages); the routes
    that answered otherwise than :func:`refused_as_unknown`, and how many answered 404."""
    api = Api.as_user(http, username)
    leaks, not_found = [], 0
    for method, template in study_routes(http):
        path = fill(template, study.ids, study.exp_user_id)
        if template.startswith(("/api/", "/web/")):
            reply = api.call(method, path, json=BODIES.get(template, {}))
        else:
            form = {"csrf_token": csrf, **FORMS.get(template, {})}
            reply = http.request(method, path, data=form if method == "POST" else None)
        if not refused_as_unknown(reply, path):
            leaks.append(f"{method} {path}: {reply.status_code} {reply.text[:120]}")
        not_found += reply.status_code == 404
    return leaks, not_found


def test_a_non_member_reaches_no_study_by_any_route(
    clients: Clients, study: Study, database_url: str
) -> None:
    create_accounts(database_url, (("exp2", "experimenter"),))
    http = clients.anonymous
    for username, at_least in (("exp2", 30), ("ana", 12)):
        http.cookies.clear()
        csrf = log_in(http, username)
        leaks, not_found = walk(clients, study, username, http, csrf)
        assert leaks == []
        assert not_found >= at_least, (username, not_found)
    unknown = Api.as_user(http, "exp2").check("GET", "/api/studies/999", 404)
    hidden = Api.as_user(http, "exp2").check("GET", f"/api/studies/{study.ids['study_id']}", 404)
    assert hidden["detail"] == unknown["detail"].replace("999", str(study.ids["study_id"]))


def test_lists_show_only_the_studies_of_a_member(clients: Clients, study: Study) -> None:
    admin, exp, ana = clients.admin, clients.experimenter, clients.analyst
    other = admin.check(
        "POST",
        "/api/studies",
        201,
        json={"template": "frontal-approach", "overrides": {"slug": "other"}},
    )
    assert [s["id"] for s in admin.check("GET", "/api/studies")] == [
        study.ids["study_id"],
        other["id"],
    ]
    assert [s["id"] for s in exp.check("GET", "/api/studies")] == [study.ids["study_id"]]
    assert ana.check("GET", "/api/studies") == []
    add_members(admin, other["id"], "ana")
    assert [s["id"] for s in ana.check("GET", "/api/studies")] == [other["id"]]
    ana.check("GET", f"/api/studies/{other['id']}/export.csv")
    ana.check("GET", f"/api/studies/{study.ids['study_id']}/export.csv", 404)


def test_admins_manage_members(clients: Clients, study: Study) -> None:
    admin, exp, ana = clients.admin, clients.experimenter, clients.analyst
    path = f"/api/studies/{study.ids['study_id']}/members"
    members = admin.check("GET", path)
    assert [(m["username"], m["role"], m["added_by"]) for m in members] == [
        ("exp", "experimenter", "exp")
    ]
    added = admin.check("POST", path, 201, json={"username": "ana"})
    assert added["username"] == "ana" and added["added_by"] == "admin"
    assert added["added_at"].endswith("Z")  # UTC, on SQLite as on PostgreSQL
    assert admin.check("POST", path, 201, json={"username": "ana"})["user_id"] == added["user_id"]
    assert [m["username"] for m in admin.check("GET", path)] == ["ana", "exp"]
    ana.check("GET", f"/api/participants/{study.ids['participant_id']}")

    for username in ("nobody", "tablet:session-1", "ADMIN\n"):
        refused = admin.check("POST", path, 422, json={"username": username})
        assert refused["detail"][0]["loc"] == ["body", "username"], username
    exp.check("POST", path, 403, json={"username": "ana"})
    exp.check("GET", path, 403)
    exp.check("DELETE", f"{path}/{added['user_id']}", 403)

    admin.check("DELETE", f"{path}/{added['user_id']}", 204)
    admin.check("DELETE", f"{path}/{added['user_id']}", 404)
    ana.check("GET", f"/api/participants/{study.ids['participant_id']}", 404)
    admin.check("GET", "/api/studies/999/members", 404)
    actions = [
        e["action"] for e in admin.check("GET", f"/api/studies/{study.ids['study_id']}/audit")
    ]
    assert actions.count("study.member_added") == 1
    assert actions.count("study.member_removed") == 1


def test_the_pairing_link_keeps_its_code_out_of_the_request(clients: Clients, study: Study) -> None:
    """A browser never sends a URL's fragment: the code cannot land in the access log."""
    pairing = clients.experimenter.check(
        "POST", f"/api/sessions/{study.ids['session_id']}/pairing", 201
    )
    assert pairing["url"].endswith(f"/tablet#code={pairing['code']}")
    assert "?" not in pairing["url"]


def test_migration_makes_each_creator_a_member(database_url: str) -> None:
    """Studies made before revision 0004 stay visible to the user who created them."""
    engine = make_engine(database_url)
    upgrade(engine, "0003")
    with engine.begin() as db:
        db.execute(
            sa.text(
                'INSERT INTO "user" (username, password_hash, role, disabled, created_at) '
                "VALUES ('olde', 'x', 'experimenter', false, CURRENT_TIMESTAMP)"
            )
        )
        for slug, creator in (("kept", "olde"), ("by-cli", "cli")):
            db.execute(
                sa.text(
                    "INSERT INTO study (slug, title, robot_id, seed, goal_distance_m, "
                    "trial_timeout_s, repetitions, counterbalancing, blinded, instrument_id, "
                    "instrument_version, protocol_yaml, created_at, created_by) VALUES "
                    "(:slug, 't', 'jackal1', 1, 6.0, 60.0, 1, 'latin', true, 'i', '1', '', "
                    "CURRENT_TIMESTAMP, :creator)"
                ),
                {"slug": slug, "creator": creator},
            )
    upgrade(engine)
    with engine.connect() as db:
        rows = db.execute(
            sa.text(
                "SELECT s.slug, u.username, m.added_by FROM study_member m "
                'JOIN study s ON s.id = m.study_id JOIN "user" u ON u.id = m.user_id'
            )
        ).all()
    engine.dispose()
    assert [tuple(r) for r in rows] == [("kept", "olde", "migration 0004")]
