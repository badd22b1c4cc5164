"""Issue #13: login limits, timing, the hash pool, pairing guesses, sessions, tokens, accounts.

No test sleeps to wait: lock-outs use a controllable clock, expiry moves stored times back, and
the flood test waits on the hash pool's own ``saturated`` event.
"""

from __future__ import annotations

import statistics
import threading
import time
from datetime import timedelta

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import update
from sqlmodel import Session, select

from service import auth
from service.db.models import ApiToken, AuditEvent, LoginSession
from service.login_limits import Limits
from testkit.api_client import PASSWORD, Api, basic
from testkit.study_steps import csrf_of, enrolled_with_session, log_in
from tests.service.conftest import Clients


class FakeClock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def engine_of(clients: Clients):
    return clients.anonymous.app.state.engine


def limits(clients: Clients, **kwargs: object) -> Limits:
    made = Limits(**kwargs)
    auth.use_limits(engine_of(clients), made)
    return made


def token_request(http: TestClient, username: str, password: str = PASSWORD, **body: object):
    return http.post("/api/auth/token", headers=basic(username, password), json=body or None)


def actions(clients: Clients) -> list[str]:
    with Session(engine_of(clients)) as db:
        return [event.action for event in db.exec(select(AuditEvent).order_by(AuditEvent.id))]


# --- logins --------------------------------------------------------------------------------------


def test_an_unknown_user_takes_as_long_as_a_wrong_password(clients: Clients) -> None:
    limits(clients, account_failures=1000, address_failures=1000)
    http = clients.anonymous
    unknown, wrong = [], []
    for i in range(5):
        for username, times in ((f"nobody{i}", unknown), ("exp", wrong)):
            started = time.perf_counter()
            assert token_request(http, username, "not-the-password").status_code == 401
            times.append(time.perf_counter() - started)
    ratio = statistics.median(unknown) / statistics.median(wrong)
    assert 0.5 < ratio < 2.0, (unknown, wrong)  # before: 40 ms against 253 ms (0.16)


def test_an_account_is_locked_after_repeated_failures_then_free_again(clients: Clients) -> None:
    clock = FakeClock()
    limits(clients, clock=clock)
    http = clients.anonymous
    for _ in range(5):
        assert token_request(http, "exp", "not-the-password").status_code == 401
    locked = token_request(http, "exp")  # the right password, during the lock-out
    assert locked.status_code == 429 and int(locked.headers["Retry-After"]) >= 1
    assert "try again in" in locked.json()["detail"]
    clock.now += 31
    assert token_request(http, "exp").status_code == 201
    # a success resets the account's count; other accounts were never locked
    assert token_request(http, "ana").status_code == 201
    assert actions(clients).count("login.failed") == 5
    assert "login.ok" in actions(clients)


def test_a_login_flood_waits_in_the_hash_pool_not_the_shared_pool(clients: Clients) -> None:
    made = limits(clients, account_failures=10**6, address_failures=10**6)
    http = clients.anonymous
    statuses: list[int] = []

    def bad_login(i: int) -> None:
        statuses.append(token_request(http, f"flood{i}", "not-the-password").status_code)

    threads = [threading.Thread(target=bad_login, args=(i,)) for i in range(40)]
    for thread in threads:
        thread.start()
    assert made.hashing.saturated.wait(30)
    latencies = []
    for _ in range(3):
        started = time.perf_counter()
        clients.experimenter.check("GET", "/api/me")
        latencies.append(time.perf_counter() - started)
    for thread in threads:
        thread.join(60)
    assert max(latencies) < 1.5, latencies  # before: the shared pool was full of argon2 threads
    assert set(statuses) <= {401, 429} and len(statuses) == 40
    assert 429 in statuses  # beyond the queue bound, refused at once


def test_basic_usernames_with_nul_or_a_newline_are_unknown_users(clients: Clients) -> None:
    http = clients.anonymous
    for username in ("ex\x00p", "exp\n", "\x00"):
        reply = token_request(http, username)
        assert reply.status_code == 401, (username, reply.text)


# --- pairing codes -------------------------------------------------------------------------------


def _pairing_code(exp: Api) -> tuple[str, str]:
    study = exp.check("POST", "/api/studies", 201, json={"template": "frontal-approach"})
    _, session = enrolled_with_session(exp, study["id"])
    path = f"/api/sessions/{session['id']}/pairing"
    return exp.check("POST", path, 201)["code"], path


def test_guessing_pairing_codes_is_refused_after_the_bound(clients: Clients) -> None:
    clock = FakeClock()
    limits(clients, clock=clock)
    code, _ = _pairing_code(clients.experimenter)
    http = clients.anonymous
    for _ in range(10):
        assert http.post("/api/tablet/pair", json={"code": "ZZZZZZ"}).status_code == 401
    refused = http.post("/api/tablet/pair", json={"code": code})  # even the right one, for now
    assert refused.status_code == 429 and "Retry-After" in refused.headers
    clock.now += 31
    assert http.post("/api/tablet/pair", json={"code": code}).status_code == 200


def test_too_many_wrong_codes_from_anywhere_burn_every_outstanding_code(clients: Clients) -> None:
    limits(clients, pairing_global_failures=5, pairing_address_failures=1000)
    code, path = _pairing_code(clients.experimenter)
    http = clients.anonymous
    replies = [http.post("/api/tablet/pair", json={"code": "ZZZZZZ"}) for _ in range(5)]
    assert [r.status_code for r in replies] == [401, 401, 401, 401, 429]
    assert http.post("/api/tablet/pair", json={"code": code}).status_code == 401
    assert clients.experimenter.check("GET", path)["code"] is None
    assert "tablet.codes_burned" in actions(clients)


# --- browser sessions ----------------------------------------------------------------------------


def test_logout_ends_the_session_on_the_server(clients: Clients) -> None:
    http = clients.anonymous
    csrf = log_in(http, "exp")
    cookie = http.cookies["navstudy_session"]
    old = {"Cookie": f"navstudy_session={cookie}"}
    assert http.get("/api/me", headers=old).status_code == 200
    assert (
        http.post("/logout", data={"csrf_token": csrf}, follow_redirects=False).status_code == 303
    )
    assert http.get("/api/me", headers=old).status_code == 401  # a copy of the cookie is refused
    assert {"session.started", "logout"} <= set(actions(clients))


@pytest.mark.parametrize(("column", "limit"), [("last_seen_at", "idle"), ("created_at", "max")])
def test_sessions_end_when_idle_or_too_old(clients: Clients, column: str, limit: str) -> None:
    http = clients.anonymous
    log_in(http, "exp")
    assert http.get("/api/me").status_code == 200
    back = auth.SESSION_IDLE if limit == "idle" else auth.SESSION_MAX
    with Session(engine_of(clients)) as db:
        db.execute(
            update(LoginSession).values({column: auth.utcnow() - back - timedelta(seconds=1)})
        )
        db.commit()
    assert http.get("/api/me").status_code == 401
    assert http.get("/studies", follow_redirects=False).status_code == 303


def test_an_admin_ends_all_sessions_of_a_user(clients: Clients) -> None:
    http = clients.anonymous
    log_in(http, "exp")
    ended = clients.admin.check("DELETE", "/api/users/exp/sessions")
    assert ended == {"username": "exp", "sessions_ended": 1}
    assert http.get("/api/me").status_code == 401
    clients.experimenter.check("DELETE", "/api/users/ana/sessions", 403)


def test_the_login_form_locks_out_too(clients: Clients) -> None:
    limits(clients, account_failures=2)
    http = clients.anonymous
    csrf = csrf_of(http.get("/login").text)
    form = {"csrf_token": csrf, "username": "exp", "password": "not-the-password"}
    assert http.post("/login", data=form).status_code == 401
    assert http.post("/login", data=form).status_code == 401
    assert http.post("/login", data={**form, "password": PASSWORD}).status_code == 429


# --- API tokens ----------------------------------------------------------------------------------


def test_tokens_expire_and_are_listed_and_revoked_by_owner_or_admin(clients: Clients) -> None:
    http = clients.anonymous
    issued = token_request(http, "exp", name="laptop", expires_in_days=7).json()
    assert issued["name"] == "laptop" and issued["expires_at"].endswith("Z")
    mine = Api(http, issued["token"])
    listed = mine.check("GET", "/api/auth/tokens")
    assert {t["name"] for t in listed} == {"tests", "laptop"}
    assert all("token" not in t and t["username"] == "exp" for t in listed)
    clients.analyst.check("GET", "/api/auth/tokens?username=exp", 403)
    assert len(clients.admin.check("GET", "/api/auth/tokens?username=exp")) == 2
    clients.analyst.check("DELETE", f"/api/auth/tokens/{issued['id']}", 404)

    with Session(engine_of(clients)) as db:
        db.execute(
            update(ApiToken)
            .where(ApiToken.id == issued["id"])
            .values(expires_at=auth.utcnow() - timedelta(seconds=1))
        )
        db.commit()
    assert mine.call("GET", "/api/me").status_code == 401  # expired

    second = Api(http, token_request(http, "exp", name="script").json()["token"])
    second_id = [t for t in second.check("GET", "/api/auth/tokens") if t["name"] == "script"]
    second.check("DELETE", f"/api/auth/tokens/{second_id[0]['id']}", 204)
    assert second.call("GET", "/api/me").status_code == 401
    third = token_request(http, "exp", name="third").json()
    clients.admin.check("DELETE", f"/api/auth/tokens/{third['id']}", 204)
    assert Api(http, third["token"]).call("GET", "/api/me").status_code == 401
    assert actions(clients).count("token.revoked") == 2
    too_long = token_request(http, "exp", expires_in_days=10_000)
    assert too_long.status_code == 422


@pytest.mark.parametrize("name", ["lap\x00top", "laptop\n", "\tx", ""])
def test_token_names_with_control_characters_are_refused(clients: Clients, name: str) -> None:
    reply = token_request(clients.anonymous, "exp", name=name)
    assert reply.status_code == 422, reply.text
    assert reply.json()["detail"][0]["loc"] == ["body", "name"]


# --- accounts ------------------------------------------------------------------------------------


def test_disabling_a_user_ends_sessions_and_tokens_and_enabling_lets_them_log_in(
    clients: Clients,
) -> None:
    http = clients.anonymous
    log_in(http, "exp")
    admin = clients.admin
    assert admin.check("POST", "/api/users/exp/disable")["disabled"] is True
    assert http.get("/api/me").status_code == 401
    assert clients.experimenter.call("GET", "/api/me").status_code == 401
    assert token_request(http, "exp").status_code == 401
    admin.check("POST", "/api/users/admin/disable", 422)  # not oneself
    clients.experimenter.check("POST", "/api/users/ana/disable", 401)
    clients.analyst.check("POST", "/api/users/exp/enable", 403)
    assert admin.check("POST", "/api/users/exp/enable")["disabled"] is False
    assert clients.experimenter.call("GET", "/api/me").status_code == 401  # revoked for good
    assert token_request(http, "exp").status_code == 201
    admin.check("POST", "/api/users/nobody/disable", 404)
    assert {"user.disabled", "user.enabled"} <= set(actions(clients))


def test_an_admin_sets_a_password_and_the_policy_holds(clients: Clients) -> None:
    http = clients.anonymous
    admin = clients.admin
    log_in(http, "exp")
    for weak, rule in (
        ("12345678", "at least 10 characters"),
        ("password1234", "most common"),
        ("exp-exp-exp", None),
    ):
        reply = admin.check(
            "POST", "/api/users/exp/password", 422 if rule else 200, json={"password": weak}
        )
        if rule:
            assert reply["detail"][0]["loc"] == ["body", "password"]
            assert rule in reply["detail"][0]["msg"]
    assert http.get("/api/me").status_code == 401  # the password change ended the session
    assert token_request(http, "exp").status_code == 401
    assert token_request(http, "exp", "exp-exp-exp").status_code == 201
    assert "user.password_changed" in actions(clients)


@pytest.mark.parametrize("username", ["exp1\n", "exp\x00", "Bad", "a", "ok\tname"])
def test_usernames_are_matched_whole(clients: Clients, username: str) -> None:
    body = {"username": username, "password": "long-enough-1", "role": "analyst"}
    reply = clients.admin.check("POST", "/api/users", 422, json=body)
    assert reply["detail"][0]["loc"] == ["body", "username"]


def test_a_password_may_not_be_the_username(clients: Clients) -> None:
    body = {"username": "longusername", "password": "LongUsername", "role": "analyst"}
    reply = clients.admin.check("POST", "/api/users", 422, json=body)
    assert "username" in reply["detail"][0]["msg"]
