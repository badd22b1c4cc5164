"""A request that cannot answer in time gets 503 at its deadline (its thread's work still ends
cleanly); the writes that follow answers (the e-stop's audit event) survive a clean shutdown and
name the study whose trial was on the robot."""

from __future__ import annotations

import logging
import threading
from pathlib import Path
from typing import Any

import anyio
import pytest
from fastapi.testclient import TestClient
from sqlmodel import Session

from service.after_answer import AfterAnswer
from service.app import create_app
from service.db.models import Trial, TrialState
from service.limits import RequestDeadline
from service.settings import Settings
from testkit.api_client import Api, create_accounts, token_of
from testkit.processes import wait_for
from testkit.study_steps import first_trial
from tests.service.estop_probes import estop_audits

SCOPE = {"type": "http", "method": "GET", "path": "/slow", "headers": []}


async def _receive() -> dict:
    return {"type": "http.request", "body": b"", "more_body": False}


def test_a_request_without_an_answer_gets_503_at_its_deadline_and_its_thread_ends() -> None:
    release = threading.Event()
    finished: list[str] = []
    sent: list[dict] = []

    async def slow_app(scope: dict, receive: Any, send: Any) -> None:
        def blocked() -> None:
            release.wait(30)
            finished.append("the thread's work")

        await anyio.to_thread.run_sync(blocked)
        await send({"type": "http.response.start", "status": 200, "headers": []})
        await send({"type": "http.response.body", "body": b"late"})

    async def main() -> None:
        got_answer = anyio.Event()

        async def send(message: dict) -> None:
            sent.append(message)
            if message["type"] == "http.response.body":
                got_answer.set()

        with anyio.fail_after(10):
            async with anyio.create_task_group() as group:
                group.start_soon(RequestDeadline(slow_app, timeout_s=0.2), SCOPE, _receive, send)
                await got_answer.wait()
                assert not finished, "the 503 came before the handler's thread ended"
                release.set()

    anyio.run(main)
    assert [m.get("status") for m in sent if m["type"] == "http.response.start"] == [503]
    assert b"request_timeout" in sent[1]["body"]
    assert (b"retry-after", b"5") in sent[0]["headers"]
    assert finished == ["the thread's work"]  # not abandoned, and its late answer dropped


def test_an_answer_that_has_started_is_not_cut_by_the_deadline() -> None:
    sent: list[dict] = []

    async def streaming_app(scope: dict, receive: Any, send: Any) -> None:
        await send({"type": "http.response.start", "status": 200, "headers": []})
        await anyio.sleep(0.3)  # a stream goes on past the deadline
        await send({"type": "http.response.body", "body": b"still here"})

    async def send(message: dict) -> None:
        sent.append(message)

    anyio.run(RequestDeadline(streaming_app, timeout_s=0.05), SCOPE, _receive, send)
    assert [m.get("status") for m in sent] == [200, None]
    assert sent[1]["body"] == b"still here"


def test_a_handler_error_passes_through_unwrapped() -> None:
    async def failing_app(scope: dict, receive: Any, send: Any) -> None:
        raise LookupError("the handler's own error")

    async def send(message: dict) -> None:
        raise AssertionError("nothing is sent")

    with pytest.raises(LookupError, match="own error"):
        anyio.run(RequestDeadline(failing_app, timeout_s=5), SCOPE, _receive, send)


def test_writes_still_under_way_are_waited_for_and_those_left_are_logged(
    caplog: pytest.LogCaptureFixture,
) -> None:
    written: list[str] = []

    async def main() -> int:
        later = AfterAnswer()
        gate = anyio.Event()

        async def write(name: str) -> None:
            await gate.wait()
            written.append(name)

        async def never() -> None:
            await anyio.sleep_forever()

        later.spawn(write("audit"), "the audit event")
        later.spawn(never(), "a write that never ends")
        assert later.pending == 2
        gate.set()  # the write can go on, but has not run yet: only the drain lets it
        return await later.drain(0.5)

    with caplog.at_level(logging.INFO, logger="service.after_answer"):
        assert anyio.run(main) == 1
    assert written == ["audit"]
    assert "shutting down before writing a write that never ends" in caplog.text


def test_an_estop_audit_pending_at_shutdown_is_written_before_the_service_stops(
    database_url: str, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """The audit waits for a database slot that a busy request holds; the service is stopped
    meanwhile. Before, the shutdown dropped the pending write: the e-stop left no trace."""
    create_accounts(database_url)
    settings = Settings(data_dir=tmp_path / "data", database_url=database_url, db_concurrency=1)
    http = TestClient(create_app(settings))
    http.__enter__()
    gate = http.app.state.db_gate
    http.portal.call(gate._slots.acquire)  # a busy request holds the only slot
    reply = http.post(
        "/api/robots/jackal1/estop",
        json={"engage": True},
        headers={"Authorization": f"Bearer {token_of('exp')}"},
    )
    assert reply.status_code == 200, reply.text
    assert http.app.state.after_answer.pending == 1
    stopping = threading.Thread(target=http.__exit__, args=(None, None, None))
    with caplog.at_level(logging.INFO, logger="service.after_answer"):
        stopping.start()
        wait_for(lambda: "that follow answers" in caplog.text, 20, "the shutdown to wait")
        http.portal.call(gate._slots.release)  # the busy request ends during the shutdown
        stopping.join(30)
    assert not stopping.is_alive()
    (event,) = estop_audits(database_url)
    assert event.actor == "exp" and event.detail["engage"] is True


def test_an_estop_names_the_study_and_trial_on_the_robot(database_url: str, tmp_path: Path) -> None:
    create_accounts(database_url)
    settings = Settings(data_dir=tmp_path / "data", database_url=database_url)
    with TestClient(create_app(settings)) as http:
        exp = Api.as_user(http, "exp")
        exp.check("POST", "/api/robots/jackal1/estop", json={"engage": True})
        _, scheduled = first_trial(exp)
        trial_id = scheduled["id"]
        engine = http.app.state.engine
        with Session(engine) as db:  # armed as a runtime would acknowledge it
            trial = db.get(Trial, trial_id)
            trial.state = TrialState.armed
            db.add(trial)
            db.commit()
        exp.check("POST", "/api/robots/jackal1/estop", json={"engage": False})
        exp.check("POST", "/api/robots/other-robot/estop", json={"engage": True})
        wait_for(lambda: len(estop_audits(database_url)) == 3, 20, "three e-stop audit events")
    before, during, elsewhere = sorted(estop_audits(database_url), key=lambda e: e.id)
    assert before.study_id is None and before.detail["trial_id"] is None
    assert during.study_id == scheduled["study_id"] and during.detail["trial_id"] == trial_id
    assert elsewhere.study_id is None and elsewhere.detail["robot_id"] == "other-robot"
