"""The service under load, abuse and faults (#13): a real server on loopback where it matters.

Every wait is a condition with a deadline. Before the limits, 60 concurrent authenticated
requests deadlocked the pool (5 + 10 connections) against the 40 worker threads, 45 event
streams each held a connection and a thread, a 30 MB body was read and parsed in full, 900
levels of YAML nesting were a 500, and the e-stop waited for its audit write.
"""

from __future__ import annotations

import asyncio
import json
import socket
import threading
import time
from collections.abc import Coroutine, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar
from urllib.parse import urlsplit

import httpx
import pytest
import sqlalchemy as sa
from fastapi.testclient import TestClient

from service.app import create_app
from service.db.engine import make_engine
from service.security import token_digest
from service.settings import Settings
from service.timestamps import as_utc
from testkit.api_client import create_accounts, token_of
from testkit.processes import wait_for
from tests.service.estop_probes import FakeRobot, estop_audits, write_lock_held
from tests.service.web.live import serve

STUDY = {"template": "frontal-approach"}
T = TypeVar("T")


def run_apart(coroutine: Coroutine[Any, Any, T]) -> T:
    """``asyncio.run`` in a thread of its own: the browser tests' playwright keeps an event loop
    running in the main thread for the whole session, where asyncio.run refuses to start."""
    result: list[T] = []
    failure: list[BaseException] = []

    def run() -> None:
        try:
            result.append(asyncio.run(coroutine))
        except BaseException as exc:
            failure.append(exc)

    thread = threading.Thread(target=run, name="load-test-loop")
    thread.start()
    thread.join()
    if failure:
        raise failure[0]
    return result[0]


def bearer(user: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token_of(user)}"}


@dataclass
class Live:
    url: str
    settings: Settings

    @property
    def address(self) -> tuple[str, int]:
        parts = urlsplit(self.url)
        return parts.hostname or "127.0.0.1", parts.port or 80


@contextmanager
def live_server(database_url: str, tmp_path: Path, **extra: Any) -> Iterator[Live]:
    """The service in uvicorn on loopback, with ``extra`` settings."""
    create_accounts(database_url)
    settings = Settings(data_dir=tmp_path / "data", database_url=database_url, **extra)
    with serve(settings) as url:
        yield Live(url, settings)


@pytest.fixture
def live(database_url: str, tmp_path: Path) -> Iterator[Live]:
    with live_server(database_url, tmp_path) as server:
        yield server


async def add_analyst(http: httpx.AsyncClient, study_id: int) -> None:
    """Make ``ana`` a member of the study (only members and admins see it)."""
    body = {"username": "ana"}
    added = await http.post(f"/api/studies/{study_id}/members", json=body, headers=bearer("admin"))
    assert added.status_code == 201, added.text


async def _gather(coroutines: list[Any], timeout: float) -> list[Any]:
    return await asyncio.wait_for(asyncio.gather(*coroutines), timeout)


def test_sixty_concurrent_authenticated_requests_are_all_answered(live: Live) -> None:
    async def main() -> tuple[list[int], list[int]]:
        limits = httpx.Limits(max_connections=200, max_keepalive_connections=200)
        async with httpx.AsyncClient(base_url=live.url, limits=limits, timeout=30) as http:
            created = await http.post("/api/studies", json=STUDY, headers=bearer("exp"))
            assert created.status_code == 201, created.text
            study = created.json()["id"]
            await add_analyst(http, study)
            done = asyncio.Event()
            health: list[int] = []

            async def probe() -> None:
                while not done.is_set():
                    started = time.monotonic()
                    reply = await http.get("/api/health", timeout=5)
                    assert reply.status_code == 200
                    health.append(round((time.monotonic() - started) * 1000))
                    await asyncio.sleep(0.02)

            async def one(i: int) -> int:
                path = f"/api/studies/{study}" if i % 2 else "/api/studies"
                return (await http.get(path, headers=bearer("ana" if i % 3 else "exp"))).status_code

            prober = asyncio.create_task(probe())
            try:
                codes = await _gather([one(i) for i in range(200)], timeout=60)
            finally:
                done.set()
                await prober
            return codes, health

    codes, health = run_apart(main())
    assert codes == [200] * 200
    assert health, "the health check never answered during the load"
    assert max(health) < 5000


def test_forty_five_event_streams_hold_nothing_and_are_capped(
    database_url: str, tmp_path: Path
) -> None:
    async def main(live: Live) -> None:
        limits = httpx.Limits(max_connections=100, max_keepalive_connections=100)
        async with httpx.AsyncClient(base_url=live.url, limits=limits, timeout=30) as http:
            created = await http.post("/api/studies", json=STUDY, headers=bearer("exp"))
            study = created.json()["id"]
            await add_analyst(http, study)
            path = f"/web/studies/{study}/robot-events"
            streams, readers = [], []
            try:
                for _ in range(45):
                    context = http.stream("GET", path, headers=bearer("ana"))
                    reply = await context.__aenter__()
                    streams.append(context)
                    assert reply.status_code == 200
                    lines = reply.aiter_lines()
                    readers.append(lines)  # a reader dropped would close its stream
                    assert await asyncio.wait_for(lines.__anext__(), 10) == "retry: 2000"
                # 45 streams open: the API still answers, database work included
                answers = await _gather(
                    [http.get(f"/api/studies/{study}", headers=bearer("exp")) for _ in range(30)],
                    timeout=20,
                )
                assert [a.status_code for a in answers] == [200] * 30
                assert (await http.get("/api/health", timeout=5)).status_code == 200
                # ... and the caps: the 46th of one user is 429, past the total is 503
                over = await http.get(path, headers=bearer("ana"))
                assert over.status_code == 429, over.text
                async with http.stream("GET", path, headers=bearer("exp")) as last:
                    assert last.status_code == 200
                    full = await http.get(path, headers=bearer("admin"))
                    assert full.status_code == 503, full.text
                    assert full.headers["retry-after"]
            finally:
                for context in streams:
                    await context.__aexit__(None, None, None)

    caps = {"event_streams_per_user": 45, "event_streams_total": 46}
    with live_server(database_url, tmp_path, **caps) as live:
        run_apart(main(live))


def _raw_request(address: tuple[str, int], head: bytes, body: bytes = b"") -> tuple[bytes, float]:
    """Send ``head`` (and ``body``) and read the answer; returns it and how long it took."""
    started = time.monotonic()
    with socket.create_connection(address, timeout=10) as conn:
        conn.sendall(head + body)
        answer = b""
        while chunk := conn.recv(65536):
            answer += chunk
    return answer, time.monotonic() - started


def test_a_thirty_megabyte_body_is_refused_at_once_without_being_read(live: Live) -> None:
    head = (
        b"POST /api/tablet/pair HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
        b"Content-Length: 31457280\r\n\r\n"
    )
    answer, took = _raw_request(live.address, head, b'{"code": "' + b"1" * 1000)
    assert answer.startswith(b"HTTP/1.1 413"), answer[:200]
    assert b'"limit_bytes": 65536' in answer and len(answer) < 1000
    assert took < 2


def test_a_streamed_body_is_counted_and_refused_past_the_limit(live: Live) -> None:
    head = (
        b"POST /api/tablet/pair HTTP/1.1\r\nHost: x\r\nContent-Type: text/plain\r\n"
        b"Transfer-Encoding: chunked\r\n\r\n"
    )
    chunk = b"a" * 16384
    body = (b"%x\r\n" % len(chunk) + chunk + b"\r\n") * 6  # 96 KiB, no end: the server stops
    answer, took = _raw_request(live.address, head, body)
    assert answer.startswith(b"HTTP/1.1 413"), answer[:200]
    assert took < 5


@pytest.fixture
def client(database_url: str, tmp_path: Path) -> Iterator[TestClient]:
    create_accounts(database_url)
    settings = Settings(data_dir=tmp_path / "data", database_url=database_url)
    with TestClient(create_app(settings)) as http:
        yield http


def test_protocol_uploads_are_bounded(client: TestClient) -> None:
    text = "title: x\n" + "# padding\n" * (2 * 1024 * 1024 // 10)
    reply = client.post("/api/studies", json={"protocol_yaml": text}, headers=bearer("exp"))
    assert reply.status_code == 413
    assert reply.json()["limit_bytes"] == 1024 * 1024
    # under the route's limit, over the protocol's own: 422 naming the rule
    text = "title: x\n" + "# padding\n" * (300 * 1024 // 10)
    reply = client.post("/api/studies", json={"protocol_yaml": text}, headers=bearer("exp"))
    assert reply.status_code == 422
    assert "larger than 256 KiB" in reply.text
    # every other route: 64 KiB
    reply = client.post("/api/tablet/pair", json={"code": "1" * 70000})
    assert reply.status_code == 413 and reply.json()["limit_bytes"] == 65536


def test_deeply_nested_yaml_is_refused_naming_the_rule(client: TestClient) -> None:
    text = "title: " + "[" * 900 + "]" * 900
    reply = client.post("/api/studies", json={"protocol_yaml": text}, headers=bearer("exp"))
    assert reply.status_code == 422, reply.text
    assert reply.json()["detail"][0]["loc"] == ["body", "protocol_yaml"]
    assert "nests deeper than 16 levels" in reply.json()["detail"][0]["msg"]
    aliases = "a: &a [1]\nb: [" + ", ".join(["*a"] * 100) + "]\n"
    reply = client.post("/api/studies", json={"protocol_yaml": aliases}, headers=bearer("exp"))
    assert reply.status_code == 422 and "aliases" in reply.text


def test_the_estop_answers_while_the_database_is_locked(database_url: str, tmp_path: Path) -> None:
    create_accounts(database_url)
    settings = Settings(data_dir=tmp_path / "data", database_url=database_url)
    robot = FakeRobot()
    with TestClient(create_app(settings)) as http:
        http.app.state.robot = robot
        with write_lock_held(database_url):
            started = time.monotonic()
            reply = http.post(
                "/api/robots/jackal1/estop", json={"engage": True}, headers=bearer("exp")
            )
            took = time.monotonic() - started
            assert reply.status_code == 200, reply.text
            assert reply.json()["confirmed"] is True
            assert took < 2, f"the e-stop took {took:.2f} s behind the lock"
            assert len(robot.asked) == 1
            if database_url.startswith("sqlite"):  # readable beside the write lock
                assert estop_audits(database_url) == []
        wait_for(lambda: estop_audits(database_url), 20, "the e-stop's audit event")
        (event,) = estop_audits(database_url)
        assert event.actor == "exp" and event.detail["confirmed"] is True
        assert as_utc(event.at) >= robot.asked[0]  # the runtime was asked first


def test_sqlite_syncs_every_commit_and_keeps_its_files_private(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'data' / 'navstudy.db'}"
    create_accounts(url)
    (tmp_path / "data" / "stray.txt").write_text("left by an older version")
    settings = Settings(data_dir=tmp_path / "data", database_url=url)
    with TestClient(create_app(settings)) as http:
        engine = http.app.state.engine
        with engine.connect() as connection:
            assert connection.exec_driver_sql("PRAGMA synchronous").scalar() == 2  # FULL
            assert connection.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert settings.signing_key
    for name in ("navstudy.db", "secret.key", "stray.txt"):
        mode = (tmp_path / "data" / name).stat().st_mode & 0o777
        assert mode == 0o600, f"{name}: {oct(mode)}"


def test_a_new_database_file_is_created_owner_only(tmp_path: Path) -> None:
    engine = make_engine(f"sqlite:///{tmp_path / 'new' / 'navstudy.db'}")
    try:
        with engine.connect() as connection:
            connection.exec_driver_sql("CREATE TABLE t (x)")
            connection.commit()
    finally:
        engine.dispose()
    for path in (tmp_path / "new").iterdir():
        assert path.stat().st_mode & 0o077 == 0, f"{path.name}: {oct(path.stat().st_mode)}"


def test_two_hundred_refused_tablet_requests_do_not_freeze_the_service(live: Live) -> None:
    """A paired tablet asking 200 times at once for what it may not see: 200 answers of 403."""
    token = "nst_tablet-of-the-load-test"

    async def main() -> list[int]:
        limits = httpx.Limits(max_connections=250, max_keepalive_connections=250)
        async with httpx.AsyncClient(base_url=live.url, limits=limits, timeout=30) as http:
            study = (await http.post("/api/studies", json=STUDY, headers=bearer("exp"))).json()
            participant = (
                await http.post(
                    f"/api/studies/{study['id']}/participants",
                    json={"consent_given": True, "consent_form_version": "1.0"},
                    headers=bearer("exp"),
                )
            ).json()
            session = (
                await http.post(
                    f"/api/participants/{participant['id']}/sessions", headers=bearer("exp")
                )
            ).json()
            engine = make_engine(live.settings.resolved_database_url)
            try:
                with engine.begin() as connection:
                    connection.execute(
                        sa.text("UPDATE study_session SET tablet_token_hash = :h WHERE id = :i"),
                        {"h": token_digest(token), "i": session["id"]},
                    )
            finally:
                engine.dispose()
            tablet = {"X-Tablet-Token": token}
            replies = await _gather(
                [http.get("/api/studies", headers=tablet) for _ in range(200)], timeout=60
            )
            assert (await http.get("/api/health", timeout=5)).status_code == 200
            return [r.status_code for r in replies]

    assert run_apart(main()) == [403] * 200


def test_an_event_stream_hears_a_trial_change_from_memory(live: Live) -> None:
    """The runner's stream tells of a changed trial (its in-memory version) without polling."""

    async def main() -> None:
        async with httpx.AsyncClient(base_url=live.url, timeout=30) as http:
            exp = bearer("exp")
            study = (await http.post("/api/studies", json=STUDY, headers=exp)).json()
            participant = (
                await http.post(
                    f"/api/studies/{study['id']}/participants",
                    json={"consent_given": True, "consent_form_version": "1.0"},
                    headers=exp,
                )
            ).json()
            await http.post(f"/api/participants/{participant['id']}/sessions", headers=exp)
            path = f"/api/participants/{participant['id']}/schedule"
            schedule = (await http.get(path, headers=exp)).json()
            trial = next(t["id"] for t in schedule if t["scenario"] == "one_person")
            events = f"/web/studies/{study['id']}/robot-events"
            async with http.stream("GET", events, headers=exp) as stream:
                lines = stream.aiter_lines()

                async def next_version() -> str:
                    while True:
                        line = await lines.__anext__()
                        if line.startswith("data: "):
                            return json.loads(line.removeprefix("data: "))["trials_version"]

                first = await asyncio.wait_for(next_version(), 10)
                armed = await http.post(f"/api/trials/{trial}/arm", headers=exp)
                assert armed.status_code == 200, armed.text
                second = await asyncio.wait_for(next_version(), 5)
                assert second != first

    run_apart(main())


def test_the_upload_form_is_bounded_too(client: TestClient) -> None:
    from testkit.study_steps import log_in

    csrf = log_in(client, "exp")
    form = {"csrf_token": csrf, "source": "file"}
    nested = "title: " + "[" * 900 + "]" * 900
    files = {"protocol_file": ("deep.yaml", nested.encode(), "application/yaml")}
    reply = client.post("/studies", data=form, files=files, follow_redirects=False)
    assert reply.status_code == 422
    assert "nests deeper than 16 levels" in reply.text
    huge = {"protocol_file": ("huge.yaml", b"#" * (2 * 1024 * 1024), "application/yaml")}
    reply = client.post("/studies", data=form, files=huge, follow_redirects=False)
    assert reply.status_code == 413 and reply.json()["limit_bytes"] == 1024 * 1024
