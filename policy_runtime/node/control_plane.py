"""The study control plane of one robot: queryables ``planner``, ``trial`` and ``estop``.

Each queryable has a FIFO handler read by its own thread (never work inside a zenoh callback).
A request is parsed with the shared protocol; a malformed one is answered with an
:class:`ErrorReply` naming the field, and nothing changes. A valid one is handed to the control
loop, which applies it between two ticks; the reply is sent only once the loop has answered.
"""

from __future__ import annotations

import logging
import threading
from typing import Any

import zenoh

from policy_runtime.node.loop import ControlLoop
from policy_runtime.protocol import (
    ErrorReply,
    EstopRequest,
    Keys,
    Message,
    PlannerRequest,
    ProtocolError,
    TrialRequest,
    decode,
)

log = logging.getLogger(__name__)

_QUEUE = 64


class ControlPlane:
    """Declares the three queryables and serves them until :meth:`close`."""

    def __init__(self, session: zenoh.Session, keys: Keys, loop: ControlLoop) -> None:
        self.loop = loop
        self._queryables: list[zenoh.Queryable] = []
        self._threads: list[threading.Thread] = []
        for key, schema in (
            (keys.planner, PlannerRequest),
            (keys.trial, TrialRequest),
            (keys.estop, EstopRequest),
        ):
            queryable = session.declare_queryable(key, zenoh.handlers.FifoChannel(_QUEUE))
            thread = threading.Thread(
                target=self._serve,
                args=(queryable.handler, schema),
                name=f"query-{key.rsplit('/', 1)[-1]}",
                daemon=True,
            )
            self._queryables.append(queryable)
            self._threads.append(thread)
            thread.start()

    def _serve(self, handler: zenoh.Handler, schema: Any) -> None:
        while True:
            try:
                query = handler.recv()
            except zenoh.ZError:  # the queryable was undeclared: shutting down
                return
            with query:  # dropping the query sends the final reply marker
                reply = self.answer(query.payload.to_bytes() if query.payload else b"", schema)
                try:
                    query.reply(query.key_expr, reply.to_bytes())
                except zenoh.ZError as exc:  # the asker went away; nothing to do about it
                    log.info("could not reply on %s: %s", query.key_expr, exc)

    def answer(self, payload: bytes, schema: Any) -> Message:
        if not payload:
            return ErrorReply(error='payload: missing (send a JSON request with "v": 1)')
        try:
            request = decode(payload, schema)
        except ProtocolError as exc:
            return ErrorReply(error=str(exc))
        return self.loop.submit(request)

    def close(self) -> None:
        for queryable in self._queryables:
            queryable.undeclare()
        for thread in self._threads:
            thread.join(timeout=2.0)
