"""uvicorn's h11 protocol with a deadline for each request's head (request line and headers).

uvicorn closes an idle keep-alive connection, but not one that has begun a request and then
stalls in its headers (slowloris): each such connection would hold a file descriptor for ever,
and a few hundred of them leave none for the e-stop. Here a connection must complete a
request's head within ``head_timeout_s`` of being opened or of its previous response, else it is
closed. A request whose head is complete is not timed here: its body has its own time-out
(:class:`service.limits.BodyLimit`), and an event stream may stay open as long as it likes.
"""

from __future__ import annotations

import asyncio

from uvicorn.protocols.http.h11_impl import H11Protocol


class HeadDeadlineProtocol(H11Protocol):
    head_timeout_s: float = 10.0

    _head_timer: asyncio.TimerHandle | None = None
    _timed_cycle: object | None = None

    @classmethod
    def with_timeout(cls, seconds: float) -> type[HeadDeadlineProtocol]:
        """The protocol class for uvicorn's ``http`` option (uvicorn makes its instances)."""
        return type(cls.__name__, (cls,), {"head_timeout_s": seconds})

    def _arm(self) -> None:
        self._disarm()
        self._head_timer = self.loop.call_later(self.head_timeout_s, self._head_timed_out)

    def _disarm(self) -> None:
        if self._head_timer is not None:
            self._head_timer.cancel()
            self._head_timer = None

    def _head_timed_out(self) -> None:
        self._head_timer = None
        if not self.transport.is_closing():
            self.transport.close()

    def connection_made(  # type: ignore[override]  # uvicorn's own narrows it to a Transport
        self, transport: asyncio.Transport
    ) -> None:
        super().connection_made(transport)
        self._arm()

    def handle_events(self) -> None:
        super().handle_events()
        if self.cycle is not None and self.cycle is not self._timed_cycle:
            self._timed_cycle = self.cycle  # a new request: its head is complete
            self._disarm()

    def on_response_complete(self) -> None:
        self._arm()  # the next request's head is due (a pipelined one, handled now, disarms)
        super().on_response_complete()

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
        super().connection_lost(exc)
