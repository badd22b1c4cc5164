"""Issue #13: every login, logout, token and account change is audited with its actor, and an
admin reads the trail back through ``GET /api/audit`` (filters, keyset pages, no 5xx for any
input); login sessions past their retention are pruned, a bounded batch per login.

Before: the trail had no reader, role changes and the CLI's ending of sessions did not exist,
token issue was audited by the API route only, and login sessions were never deleted.
"""

from __future__ import annotations

from datetime import datetime, timedelta, timezone

import pytest
from sqlalchemy import func
from sqlmodel import Session, select

from service import auth, login_limits
from service.audit import Action
from service.db.models import AuditEvent, LoginSession, User
from testkit.api_client import PASSWORD, Api, basic
from testkit.study_steps import csrf_of, log_in
from tests.service.conftest import Clients

NEW_PASSWORD = "a-new-long-passphrase"


def engine_of(clients: Clients):
    return clients.anonymous.app.state.engine


def events(clients: Clients, query: str = "", params: dict | None = None) -> list[dict]:
    return clients.admin.check("GET", f"/api/audit{query}", params=params)["events"]


def test_only_an_admin_reads_the_trail(clients: Clients) -> None:
    assert clients.anonymous.get("/api/audit").status_code == 401
    assert clients.anonymous.get("/api/audit?limit=0").status_code == 401  # who, before what
    clients.experimenter.check("GET", "/api/audit", 403)
    clients.analyst.check("GET", "/api/audit", 403)
    assert clients.admin.check("GET", "/api/audit") == {"events": [], "next_before_id": None}


def test_every_account_change_through_the_api_is_audited_with_its_actor(clients: Clients) -> None:
    admin, http = clients.admin, clients.anonymous
    admin.check(
        "POST", "/api/users", 201, json={"username": "bob", "password": PASSWORD, "role": "analyst"}
    )
    admin.check("POST", "/api/users/bob/password", json={"password": NEW_PASSWORD})
    admin.check("POST", "/api/users/bob/role", json={"role": "experimenter"})
    admin.check("POST", "/api/users/bob/disable")
    admin.check("POST", "/api/users/bob/enable")
    admin.check("DELETE", "/api/users/bob/sessions")
    issued = http.post("/api/auth/token", headers=basic("bob", NEW_PASSWORD), json={"name": "cli"})
    assert issued.status_code == 201
    bob = Api(http, issued.json()["token"])
    bob.check("DELETE", f"/api/auth/tokens/{issued.json()['id']}", 204)
    assert http.post("/api/auth/token", headers=basic("bob", "wrong-password")).status_code == 401

    trail = events(clients, "?entity=user")
    newest_first = [(e["action"], e["actor"]) for e in trail]
    assert newest_first == [
        (Action.LOGIN_FAILED, "anonymous"),
        (Action.TOKEN_REVOKED, "bob"),
        (Action.TOKEN_ISSUED, "bob"),
        (Action.LOGIN_OK, "bob"),
        (Action.USER_SESSIONS_ENDED, "admin"),
        (Action.USER_ENABLED, "admin"),
        (Action.USER_DISABLED, "admin"),
        (Action.USER_ROLE_CHANGED, "admin"),
        (Action.USER_PASSWORD_CHANGED, "admin"),
        (Action.USER_CREATED, "admin"),
    ]
    bob_id = trail[-1]["entity_id"]
    assert all(e["entity_id"] == bob_id and e["study_id"] is None for e in trail)
    assert trail[0]["detail"]["username"] == "bob" and trail[0]["detail"]["via"] == "api"
    assert trail[2]["detail"]["token"] == issued.json()["id"]
    assert trail[7]["detail"] == {"role": "experimenter", "was": "analyst"}
    assert trail[0]["at"].endswith("Z") and trail[0]["id"] > trail[1]["id"]


def test_role_changes_are_checked(clients: Clients) -> None:
    admin = clients.admin
    reply = admin.call("POST", "/api/users/ana/role", json={"role": "root"})
    assert reply.status_code == 422 and reply.json()["detail"][0]["loc"] == ["body", "role"]
    reply = admin.call("POST", "/api/users/admin/role", json={"role": "analyst"})
    assert reply.status_code == 422 and "own account" in reply.json()["detail"][0]["msg"]
    admin.check("POST", "/api/users/nobody/role", 404, json={"role": "analyst"})
    clients.experimenter.check("POST", "/api/users/ana/role", 403, json={"role": "admin"})
    assert admin.check("POST", "/api/users/ana/role", json={"role": "experimenter"})["role"] == (
        "experimenter"
    )
    clients.analyst.check("POST", "/api/studies", 201, json={"template": "frontal-approach"})


def test_browser_logins_and_logouts_are_audited(clients: Clients) -> None:
    http = clients.anonymous
    form = {"csrf_token": csrf_of(http.get("/login").text), "username": "exp", "password": "nope"}
    assert http.post("/login", data=form).status_code == 401
    csrf = log_in(http, "exp")
    http.post("/logout", data={"csrf_token": csrf}, follow_redirects=False)

    trail = events(clients, "?actor=exp")
    assert [e["action"] for e in trail] == [Action.LOGOUT, Action.SESSION_STARTED, Action.LOGIN_OK]
    assert trail[2]["detail"]["via"] == "form" and trail[0]["detail"]["session"] is not None
    failed = events(clients, "?action=login.failed")
    assert [(e["actor"], e["detail"]["username"], e["detail"]["via"]) for e in failed] == [
        ("anonymous", "exp", "form")
    ]


def test_the_failure_that_locks_an_account_says_for_how_long(clients: Clients) -> None:
    for _ in range(login_limits.ACCOUNT_FAILURES):
        clients.anonymous.post("/api/auth/token", headers=basic("exp", "wrong-password"))
    failed = events(clients, "?action=login.failed")
    locks = [e["detail"]["locked_s"] for e in reversed(failed)]
    assert locks == [0] * (login_limits.ACCOUNT_FAILURES - 1) + [login_limits.LOCK_S]


def test_filters_combine_and_an_action_ending_in_a_dot_is_a_prefix(clients: Clients) -> None:
    http = clients.anonymous
    for password in ("wrong-one", PASSWORD):
        http.post("/api/auth/token", headers=basic("ana", password))
    study = clients.experimenter.check(
        "POST", "/api/studies", 201, json={"template": "frontal-approach"}
    )

    assert {e["action"] for e in events(clients, "?action=login.")} == {"login.ok", "login.failed"}
    assert events(clients, "?action=login") == []  # no dot: exact
    assert [e["action"] for e in events(clients, "?action=login.ok&actor=ana")] == ["login.ok"]
    assert events(clients, "?action=login.ok&actor=exp") == []
    assert events(clients, "?action=user_.") == []  # '_' is no wildcard
    mine = events(clients, f"?study_id={study['id']}")
    assert mine and all(e["study_id"] == study["id"] for e in mine)
    assert "study.created" in {e["action"] for e in mine}
    assert {e["entity"] for e in events(clients, "?entity=study")} == {"study"}
    assert events(clients, f"?study_id={study['id'] + 1}") == []


def logins(clients: Clients, **params: str) -> list[dict]:
    return events(clients, params={"action": "login.ok", **params})


def test_time_windows_are_aware_and_half_open(clients: Clients) -> None:
    clients.anonymous.post("/api/auth/token", headers=basic("ana"))
    (event,) = events(clients, "?action=login.ok")
    at = datetime.fromisoformat(event["at"])
    after = (at + timedelta(microseconds=1)).isoformat()
    assert logins(clients, until=after) == [event]
    assert logins(clients, until=event["at"]) == []  # until is excluded
    assert logins(clients, since=event["at"], until=after) == [event]
    assert logins(clients, since=after) == []
    five_hours_behind = (at - timedelta(seconds=1)).astimezone(timezone(timedelta(hours=-5)))
    assert logins(clients, since=five_hours_behind.isoformat()) == [event]
    assert logins(clients, until=five_hours_behind.isoformat()) == []


def test_pages_are_newest_first_without_gaps_or_repeats(clients: Clients) -> None:
    http = clients.anonymous
    for i in range(7):  # seven accounts: one would be locked after five
        http.post("/api/auth/token", headers=basic(f"nobody{i}", "wrong-password"))
    everything = [e["id"] for e in events(clients)]
    assert everything == sorted(everything, reverse=True) and len(everything) == 7
    seen, query = [], "?limit=3"
    while True:
        page = clients.admin.check("GET", f"/api/audit{query}")
        seen += [e["id"] for e in page["events"]]
        if page["next_before_id"] is None:
            break
        query = f"?limit=3&before_id={page['next_before_id']}"
    assert seen == everything
    assert len(events(clients, "?limit=1000")) == 7


@pytest.mark.parametrize(
    ("query", "field"),
    [
        ("?since=2026-12-15T08:00:00", "since"),  # no time zone
        ("?until=yesterday", "until"),
        ("?since=9999-12-31T23:59:59-14:00", "since"),  # beyond year 9999 in UTC
        ("?until=0001-01-01T00:00:00%2B14:00", "until"),
        ("?limit=0", "limit"),
        ("?limit=1001", "limit"),
        ("?limit=ten", "limit"),
        ("?study_id=2147483648", "study_id"),
        ("?before_id=-1", "before_id"),
        ("?action=login%00", "action"),
        ("?action=" + "a" * 65, "action"),
        ("?actor=ad%00min", "actor"),
        ("?actor=" + "a" * 65, "actor"),
        ("?entity=User%20Table", "entity"),
        ("?page=2", "page"),  # no such filter
    ],
)
def test_bad_filters_are_refused_naming_the_field(clients: Clients, query: str, field: str) -> None:
    reply = clients.admin.call("GET", f"/api/audit{query}")
    assert reply.status_code == 422, reply.text
    assert reply.json()["detail"][0]["loc"] == ["query", field]


def test_blank_filters_mean_any(clients: Clients) -> None:
    clients.anonymous.post("/api/auth/token", headers=basic("ana"))
    assert len(events(clients, "?action=&actor=&since=&study_id=")) == 2  # login, token


def test_odd_but_valid_text_is_looked_up_not_failed(clients: Clients) -> None:
    for actor in ("tablet:session-3", "名前", "a%25b", "'; drop table audit_event; --"):
        assert events(clients, f"?actor={actor}") == []


# --- retention of login sessions -----------------------------------------------------------------


def _count(clients: Clients) -> int:
    with Session(engine_of(clients)) as db:
        return db.exec(select(func.count()).select_from(LoginSession)).one()


def test_old_login_sessions_are_pruned_a_bounded_batch_per_login(clients: Clients) -> None:
    now = auth.utcnow()
    gone = now - auth.SESSION_MAX - auth.SESSION_RETENTION - timedelta(minutes=1)
    kept = now - auth.SESSION_MAX - auth.SESSION_RETENTION + timedelta(hours=1)
    with Session(engine_of(clients)) as db:
        user_id = db.exec(select(User.id).where(User.username == "exp")).one()
        for i in range(auth.PRUNE_BATCH + 20):
            db.add(
                LoginSession(
                    user_id=user_id,
                    token_hash=f"old{i}",
                    created_at=gone,
                    last_seen_at=gone,
                    ended_at=gone,
                    end_reason="logout",
                )
            )
        db.add(LoginSession(user_id=user_id, token_hash="kept", created_at=kept, last_seen_at=kept))
        db.commit()
    assert _count(clients) == auth.PRUNE_BATCH + 21

    log_in(clients.anonymous, "exp")
    assert _count(clients) == 21 + 1  # 100 pruned; the new session added
    log_in(clients.anonymous, "ana")  # replaces nothing of exp's; prunes the last 20
    assert _count(clients) == 1 + 2
    with Session(engine_of(clients)) as db:
        left = set(db.exec(select(LoginSession.token_hash)))
    assert "kept" in left and not any(h.startswith("old") for h in left)
    pruned = events(clients, f"?action={Action.SESSIONS_PRUNED}")
    assert [(e["actor"], e["detail"]["sessions"]) for e in pruned] == [
        ("system", 20),
        ("system", auth.PRUNE_BATCH),
    ]
    assert clients.anonymous.get("/api/me").status_code == 200  # the live session still works


def test_the_trail_is_bounded_in_the_database_not_in_memory(clients: Clients) -> None:
    with Session(engine_of(clients)) as db:
        for i in range(1500):
            db.add(AuditEvent(actor="bulk", action="bulk.event", entity="user", entity_id=i))
        db.commit()
    page = clients.admin.check("GET", "/api/audit?limit=1000&actor=bulk")
    assert len(page["events"]) == 1000 and page["next_before_id"] is not None
    rest = clients.admin.check(
        "GET", f"/api/audit?actor=bulk&before_id={page['next_before_id']}&limit=1000"
    )
    assert len(rest["events"]) == 500 and rest["next_before_id"] is None
