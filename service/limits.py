"""What one client, or a busy lab, can take from the service, bounded by construction.

- **The database** is used by at most ``db_concurrency`` requests at once. A request waits for
  its slot on the event loop (an async semaphore), before it takes a worker thread, so the
  requests that hold connections always find a thread, and the threads never all wait for a
  connection: the pool holds a connection for every slot (``Settings.pool_size``) and there are
  more worker threads than slots (``Settings.thread_count``). A request that waits longer than
  ``db_wait_s`` is answered 503 with ``Retry-After``. The e-stop has a lane of its own
  (:data:`service.settings.PRIORITY_SLOTS` slots, its own threads), so no queue delays it.
- **Time**: a request whose answer has not started within ``request_timeout_s`` is cancelled
  and answered 503 (:class:`RequestDeadline`).
- **Bodies** are refused with 413 before anything parses them (:class:`BodyLimit`, pure ASGI):
  at once by ``Content-Length``, by counting the chunks otherwise; a body that stalls is 408.
- **Server-sent event streams** are counted per user and in all (:class:`StreamSlots`) and wait
  on :class:`Notifier`, fed from any thread by ``loop.call_soon_threadsafe``: a stream holds no
  database connection and no thread.
- **Trials' version** (what tells the runner to refresh its schedule) is an in-memory counter per
  study, bumped after every commit that changed a trial (:class:`TrialVersions`).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import re
import threading
import uuid
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

import anyio
from fastapi import HTTPException, status
from sqlalchemy import Engine, event
from sqlmodel import Session
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.db.after_commit import CommitChannel
from service.settings import PRIORITY_SLOTS, Settings

log = logging.getLogger(__name__)

# --- the database ------------------------------------------------------------------------------


class Lease:
    """A held database slot and the session using it; :meth:`close` gives both back early."""

    def __init__(
        self, semaphore: anyio.Semaphore, threads: anyio.CapacityLimiter | None = None
    ) -> None:
        self._semaphore = semaphore
        self._threads = threads
        self.held = True
        self.db: Session | None = None

    def release(self) -> None:
        if self.held:
            self.held = False
            self._semaphore.release()

    async def close(self) -> None:
        """Close the session in a worker thread (a rollback is a round trip), then release."""
        db, self.db = self.db, None
        if db is not None:
            with anyio.CancelScope(shield=True):
                await anyio.to_thread.run_sync(db.close, limiter=self._threads)
        self.release()


class DatabaseGate:
    """Slots for database work; acquired on the event loop, never in a worker thread."""

    def __init__(self, settings: Settings) -> None:
        self.wait_s = settings.db_wait_s
        self._slots = anyio.Semaphore(settings.db_concurrency)
        self._priority = anyio.Semaphore(PRIORITY_SLOTS)
        # the e-stop lane's worker threads: its work never waits for the shared pool's
        self.priority_threads = anyio.CapacityLimiter(PRIORITY_SLOTS + 2)

    @asynccontextmanager
    async def slot(self, priority: bool = False) -> AsyncIterator[Lease]:
        """Wait (on the loop, ``db_wait_s`` at most, else 503) for a slot; released on exit
        or earlier by :meth:`Lease.release`."""
        semaphore = self._priority if priority else self._slots
        with anyio.move_on_after(self.wait_s) as scope:
            await semaphore.acquire()
        if scope.cancelled_caught:
            raise HTTPException(
                status.HTTP_503_SERVICE_UNAVAILABLE,
                f"the service is busy: no database slot within {self.wait_s:g} s; try again",
                headers={"Retry-After": "1"},
            )
        lease = Lease(semaphore, self.priority_threads if priority else None)
        try:
            yield lease
        finally:
            lease.release()

    @asynccontextmanager
    async def session(
        self, engine: Engine, priority: bool = False
    ) -> AsyncIterator[tuple[Session, Lease]]:
        """A session used from worker threads; closed (its connection returned) in a thread."""
        async with self.slot(priority) as lease:
            db = Session(engine, expire_on_commit=False)
            lease.db = db
            try:
                yield db, lease
            finally:
                await lease.close()


# --- bodies -------------------------------------------------------------------------------------


async def refuse(
    send: Send, code: int, body: dict[str, Any], headers: tuple[tuple[bytes, bytes], ...] = ()
) -> None:
    """Answer a request from ASGI middleware with small JSON, and close the connection (what
    the client may still send is never read)."""
    payload = json.dumps(body).encode()
    all_headers = [
        (b"content-type", b"application/json"),
        (b"content-length", str(len(payload)).encode()),
        (b"connection", b"close"),
        *headers,
    ]
    await send({"type": "http.response.start", "status": code, "headers": all_headers})
    await send({"type": "http.response.body", "body": payload})


class _BodyTooLarge(Exception):
    pass


class BodyLimit:
    """Pure ASGI middleware: 413 for a body over its route's limit, whatever its content type.

    ``large_routes`` are ``(method, path regex)`` pairs that get ``large`` bytes (the protocol
    uploads); every other request gets ``default``. A body with a ``Content-Length`` over the
    limit is refused before a byte of it is read; a streamed body is counted chunk by chunk and
    refused as soon as it passes the limit. The answer is small JSON naming the limit, and the
    connection is closed (the rest of the body is never read).
    """

    def __init__(
        self,
        app: ASGIApp,
        default: int,
        large: int,
        large_routes: tuple[tuple[str, str], ...],
        timeout_s: float,
    ) -> None:
        self.app = app
        self.default = default
        self.large = large
        self.large_routes = [(m, re.compile(p)) for m, p in large_routes]
        self.timeout_s = timeout_s

    def limit_for(self, method: str, path: str) -> int:
        for route_method, pattern in self.large_routes:
            if method == route_method and pattern.fullmatch(path):
                return self.large
        return self.default

    def _too_large(self, limit: int) -> dict[str, Any]:
        return {
            "error": "body_too_large",
            "detail": f"the request body is larger than this route's limit of {limit} bytes",
            "limit_bytes": limit,
        }

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = self.limit_for(scope["method"], scope["path"])
        refusal = self._refuse_by_header(scope, limit)
        if refusal is not None:
            await refuse(send, *refusal)
            return
        body = _CountedBody(receive, send, limit, self.timeout_s)
        try:
            await self.app(scope, body.receive, body.send)
        except _BodyTooLarge:
            pass
        except Exception:
            if not body.refused:
                raise
        if body.started:
            return
        if body.exceeded:
            await refuse(send, 413, self._too_large(limit))
        elif body.timed_out:
            await refuse(
                send,
                408,
                {
                    "error": "body_timeout",
                    "detail": f"no part of the body came for {self.timeout_s:g} s",
                },
            )

    def _refuse_by_header(self, scope: Scope, limit: int) -> tuple[int, dict[str, Any]] | None:
        """The status and body that refuse the request by its ``Content-Length`` alone (not a
        number, or over ``limit``), before a byte of the body is read; None to read on."""
        length = None
        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                length = value
        if length is None:
            return None
        if not length.isdigit():
            return 400, {"error": "bad_content_length"}
        if int(length) > limit:
            return 413, self._too_large(limit)
        return None


class _CountedBody:
    """One request's body as :class:`BodyLimit` passes it on: counted chunk by chunk, each chunk
    awaited ``timeout_s`` at most; past the limit or the time, the app's ``receive`` raises
    :class:`_BodyTooLarge` and whatever the app still sends is dropped (the refusal answers)."""

    def __init__(self, receive: Receive, send: Send, limit: int, timeout_s: float) -> None:
        self._receive = receive
        self._send = send
        self.limit = limit
        self.timeout_s = timeout_s
        self.received = 0
        self.exceeded = False
        self.timed_out = False
        self.started = False
        self.done = False

    @property
    def refused(self) -> bool:
        return self.exceeded or self.timed_out

    async def receive(self) -> Message:
        if self.done:  # after the body: a stream waiting to hear of a disconnect
            return await self._receive()
        with anyio.move_on_after(self.timeout_s) as wait:
            message = await self._receive()
        if wait.cancelled_caught:
            self.timed_out = True
            raise _BodyTooLarge
        if message["type"] == "http.request":
            self.received += len(message.get("body", b""))
            if self.received > self.limit:
                self.exceeded = True
                raise _BodyTooLarge
            self.done = not message.get("more_body", False)
        return message

    async def send(self, message: Message) -> None:
        if self.refused:
            return  # whatever the app answers to a refused body, the refusal is the answer
        self.started = self.started or message["type"] == "http.response.start"
        await self._send(message)


# --- time to answer -----------------------------------------------------------------------------


class RequestDeadline:
    """Pure ASGI middleware: a request whose answer has not started within ``timeout_s`` is
    answered 503 (``request_timeout``, with ``Retry-After``) at that moment, and cancelled.

    Work running in a worker thread is not abandoned: AnyIO lets the thread finish before the
    cancellation reaches the handler, so a database transaction is committed or rolled back and
    its slot given back, never left half done; whatever the handler answers then is dropped.
    Once the answer has started (an event stream), the deadline no longer applies: a stream's
    own bounds are :class:`StreamSlots`.
    """

    def __init__(self, app: ASGIApp, timeout_s: float) -> None:
        self.app = app
        self.timeout_s = timeout_s

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = timed_out = False

        async def watched_send(message: Message) -> None:
            nonlocal started
            if timed_out:
                return  # the 503 was the answer
            started = started or message["type"] == "http.response.start"
            await send(message)

        async def guard(handler: anyio.CancelScope) -> None:
            nonlocal timed_out
            await anyio.sleep(self.timeout_s)
            if started:
                return
            timed_out = True
            log.warning(
                "%s %s had no answer within %g s: answered 503 and cancelled",
                scope["method"],
                scope["path"],
                self.timeout_s,
            )
            await refuse(
                send,
                status.HTTP_503_SERVICE_UNAVAILABLE,
                {
                    "error": "request_timeout",
                    "detail": f"no answer within {self.timeout_s:g} s; try again",
                },
                headers=((b"retry-after", b"5"),),
            )
            handler.cancel()

        try:
            async with anyio.create_task_group() as group:
                group.start_soon(guard, group.cancel_scope)
                await self.app(scope, receive, watched_send)
                group.cancel_scope.cancel()  # answered in time: the guard stops
        except BaseExceptionGroup as errors:  # the handler's own error, as it would be alone
            if len(errors.exceptions) == 1:
                raise errors.exceptions[0] from None
            raise


# --- notifications from threads to the event loop -----------------------------------------------


class Notifier:
    """Wakes every waiting coroutine when :meth:`bump` is called, from any thread.

    :meth:`close` (the server is stopping) wakes them for good: uvicorn waits for every open
    connection before the app's shutdown runs, and an event stream never ends by itself, so
    the streams must hear of the stop here and end (they check :attr:`closing`)."""

    def __init__(self) -> None:
        self._loop = asyncio.get_running_loop()
        self.seq = 0
        self.closing = False
        self._event = asyncio.Event()

    def _wake(self) -> None:
        self.seq += 1
        event, self._event = self._event, asyncio.Event()
        event.set()

    def bump(self) -> None:
        with contextlib.suppress(RuntimeError):  # a closed loop: nobody is waiting any more
            self._loop.call_soon_threadsafe(self._wake)

    def close(self) -> None:
        """Wake every waiter now and every later one at once; called on the loop's thread."""
        self.closing = True
        self._wake()

    async def wait(self, seq: int, timeout: float) -> int:
        """Return once ``seq`` is stale (at once if it already is, or once closing), or after
        ``timeout``."""
        if self.seq == seq and not self.closing:
            event = self._event
            with anyio.move_on_after(timeout):
                await event.wait()
        return self.seq


# --- trials' versions ---------------------------------------------------------------------------

CHANGED_STUDIES: CommitChannel[int] = CommitChannel("changed_studies")


@event.listens_for(Session, "after_flush")
def _note_trials(db: Session, _flush: Any) -> None:
    from service.db.models import Trial

    studies = {obj.study_id for obj in (*db.new, *db.dirty, *db.deleted) if isinstance(obj, Trial)}
    for study_id in studies:
        CHANGED_STUDIES.note(db, study_id)


class TrialVersions:
    """An in-memory version per study, changed after each commit that changed one of its
    trials on this engine; ``boot`` makes versions of two runs of the service differ."""

    def __init__(self, engine: Engine, notifier: Notifier) -> None:
        self.engine = engine
        self.notifier = notifier
        self.boot = uuid.uuid4().hex[:8]
        self._versions: dict[int, int] = {}
        self._lock = threading.Lock()
        self._unfollow = CHANGED_STUDIES.follow(engine, self._changed)

    def _changed(self, study_id: int) -> None:
        with self._lock:
            self._versions[study_id] = self._versions.get(study_id, 0) + 1
        self.notifier.bump()

    def of(self, study_id: int) -> str:
        with self._lock:
            return f"{self.boot}.{self._versions.get(study_id, 0)}"

    def close(self) -> None:
        self._unfollow()


# --- server-sent event streams ------------------------------------------------------------------


class StreamSlots:
    """Counts open event streams; refuses past ``per_user`` (429) or ``total`` (503)."""

    def __init__(self, per_user: int, total: int) -> None:
        self.per_user = per_user
        self.total = total
        self._open: dict[str, int] = {}
        self._lock = threading.Lock()

    def take(self, user: str) -> None:
        with self._lock:
            if self._open.get(user, 0) >= self.per_user:
                raise HTTPException(
                    status.HTTP_429_TOO_MANY_REQUESTS,
                    f"{user!r} already has {self.per_user} live event streams open; close one",
                    headers={"Retry-After": "5"},
                )
            if sum(self._open.values()) >= self.total:
                raise HTTPException(
                    status.HTTP_503_SERVICE_UNAVAILABLE,
                    f"the service already serves {self.total} live event streams; try later",
                    headers={"Retry-After": "5"},
                )
            self._open[user] = self._open.get(user, 0) + 1

    def give(self, user: str) -> None:
        with self._lock:
            left = self._open.get(user, 0) - 1
            if left > 0:
                self._open[user] = left
            else:
                self._open.pop(user, None)
