"""The study control plane of one robot: queryables ``planner``, ``trial`` and ``estop``.

Each queryable has its own ``RingChannel`` read by its own supervised thread (never work inside a
zenoh callback). A ring, not a FIFO: when a flood of queries outruns the thread, zenoh drops the
oldest (its asker gets an empty reply at once) instead of blocking zenoh's own thread, which
would stall every other key of the session, the e-stop's included.

A request is bounded before it is read (the payload's size is checked before its bytes are
copied out of zenoh) and parsed with the shared protocol; anything malformed is answered with an
:class:`ErrorReply` naming the field or the bound, counted per key (``malformed`` in the
status), and nothing changes. A valid planner or trial request is handed to the control loop,
which applies it between two ticks; the reply is sent once the loop has answered. The e-stop
never waits for the loop: its thread applies it directly (:meth:`ControlLoop.set_estop`), so
planner and trial traffic, however heavy, cannot delay it.
"""

from __future__ import annotations

import functools
import logging
import threading
from collections.abc import Callable
from typing import Any

import zenoh

from policy_runtime.node.link import ServiceWatch
from policy_runtime.node.loop import ControlLoop
from policy_runtime.protocol import (
    MAX_PAYLOAD_BYTES,
    ErrorReply,
    EstopRequest,
    Keys,
    Message,
    PlannerRequest,
    ProtocolError,
    TrialRequest,
    TrialStart,
    decode,
)
from policy_runtime.protocol.supervised import Supervisor

log = logging.getLogger(__name__)

_RING = 32
MISSING = 'payload: missing (send a JSON request with "v": 1)'


def read_payload(payload: zenoh.ZBytes | None) -> bytes:
    """The bytes of a request, refused with :class:`ProtocolError` when empty or too large;
    the size is read from zenoh's buffer, so a huge payload is never copied."""
    size = 0 if payload is None else len(payload)
    if size == 0 or payload is None:
        raise ProtocolError(MISSING)
    if size > MAX_PAYLOAD_BYTES:
        raise ProtocolError(f"(body): {size} bytes, more than the {MAX_PAYLOAD_BYTES} allowed")
    return payload.to_bytes()


class ControlPlane:
    """Declares the three queryables and serves them until :meth:`close`."""

    def __init__(
        self,
        session: zenoh.Session,
        keys: Keys,
        loop: ControlLoop,
        service: ServiceWatch,
        supervisor: Supervisor,
    ) -> None:
        self.loop = loop
        self.service = service
        self._lock = threading.Lock()
        self._malformed = {"planner": 0, "trial": 0, "estop": 0}
        self._queryables: list[zenoh.Queryable] = []
        self._threads: list[threading.Thread] = []
        routes: tuple[tuple[str, str, Any, Callable[[Any], Message]], ...] = (
            ("planner", keys.planner, PlannerRequest, loop.submit),
            ("trial", keys.trial, TrialRequest, self._trial),
            ("estop", keys.estop, EstopRequest, self._estop),
        )
        for leaf, key, schema, handle in routes:
            queryable = session.declare_queryable(key, zenoh.handlers.RingChannel(_RING))
            self._queryables.append(queryable)
            serve = functools.partial(self._serve, leaf, queryable.handler, schema, handle)
            self._threads.append(supervisor.start(f"query-{leaf}", serve))

    def _serve(
        self,
        leaf: str,
        handler: zenoh.Handler,
        schema: Any,
        handle: Callable[[Any], Message],
    ) -> None:
        while True:
            try:
                query = handler.recv()
            except zenoh.ZError:  # the queryable was undeclared: shutting down
                return
            with query:  # dropping the query sends the final reply marker
                reply = self.answer(leaf, query.payload, schema, handle)
                try:
                    query.reply(query.key_expr, reply.to_bytes())
                except zenoh.ZError as exc:  # the asker went away; nothing to do about it
                    log.info("could not reply on %s: %s", query.key_expr, exc)

    def answer(
        self,
        leaf: str,
        payload: zenoh.ZBytes | None,
        schema: Any,
        handle: Callable[[Any], Message],
    ) -> Message:
        """The reply to one request on ``leaf``: an ErrorReply for anything malformed."""
        try:
            request = decode(read_payload(payload), schema)
        except ProtocolError as exc:
            with self._lock:
                self._malformed[leaf] += 1
            log.debug("refused a malformed %s request: %s", leaf, exc)
            return ErrorReply(error=str(exc))
        try:
            return handle(request)
        except Exception as exc:  # a bug answering one request must not cost the next ones
            log.exception("failed to answer %r", request)
            return ErrorReply(error=f"internal error: {type(exc).__name__}: {exc}")

    def _trial(self, request: Any) -> Message:
        if isinstance(request, TrialStart):
            self.service.confirm()  # a token declared a moment ago counts (see ServiceWatch)
        return self.loop.submit(request)

    def _estop(self, request: EstopRequest) -> Message:
        return self.loop.set_estop(request.engage)

    def malformed_counts(self) -> dict[str, int]:
        """Malformed requests refused so far, per key leaf (``planner``, ``trial``, ``estop``)."""
        with self._lock:
            return dict(self._malformed)

    def close(self) -> None:
        for queryable in self._queryables:
            queryable.undeclare()
        for thread in self._threads:
            thread.join(timeout=2.0)
