"""The runtime's view of the study service: is its liveliness token ``navstudy/service`` up?

A trial is the service's: it started it and it is the one that records how it ended. A service
that crashed or lost its link can neither stop the robot nor learn the outcome, so the runtime
follows the service's token (a liveliness subscriber with history, so a token declared before the
runtime started counts too) and the control loop acts on it: no trial starts without a token, a
running trial ends with ``service_lost`` once the token has been gone for
``safety.service_loss_s``, and the trial-ended events sent meanwhile are re-sent when a token
appears again (:class:`~policy_runtime.node.loop.ControlLoop`).

Zenoh reports the key, not each token: the first token of a key brings a PUT and the last one to
go a DELETE, so "present" is simply the kind of the newest sample. The samples go through a
``RingChannel`` (zenoh's thread never waits for us; the newest sample is the one that matters)
to a supervised thread of ours.
"""

from __future__ import annotations

import logging
import threading
import time

import zenoh

from policy_runtime.protocol import SERVICE_TOKEN
from policy_runtime.protocol.supervised import Supervisor

log = logging.getLogger(__name__)

_RING = 16


class ServiceWatch:
    """Whether the study service's token is present, since when, and how often it came back."""

    def __init__(self, session: zenoh.Session, supervisor: Supervisor) -> None:
        self._session = session
        self._lock = threading.Lock()
        self._present = False
        self._since = time.monotonic()  # absent since the runtime started
        self._appearances = 0
        self._samples = 0
        self._subscriber = session.liveliness().declare_subscriber(
            SERVICE_TOKEN, zenoh.handlers.RingChannel(_RING), history=True
        )
        self._thread = supervisor.start("service-watch", self._follow)

    def _follow(self) -> None:
        handler = self._subscriber.handler
        while True:
            try:
                sample = handler.recv()
            except zenoh.ZError:  # the subscriber was undeclared: shutting down
                return
            with self._lock:
                self._samples += 1
            self._set(sample.kind == zenoh.SampleKind.PUT)

    def _set(self, present: bool, *, unless_sampled_since: int | None = None) -> None:
        with self._lock:
            if unless_sampled_since is not None and self._samples != unless_sampled_since:
                return  # the subscriber heard of a change meanwhile: its word is newer
            if present == self._present:
                return
            self._present, self._since = present, time.monotonic()
            if present:
                self._appearances += 1
        log.info("study service %s", "present" if present else "gone")

    def state(self, now: float) -> tuple[float | None, int]:
        """(seconds the token has been absent, None while present; how often it appeared)."""
        with self._lock:
            absent = None if self._present else max(0.0, now - self._since)
            return absent, self._appearances

    def present(self) -> bool:
        with self._lock:
            return self._present

    def confirm(self, timeout_s: float = 0.5) -> bool:
        """Ask the network now whether a token is up (from a thread of ours, never a callback).

        For the request that needs the answer at once (a trial start): a token declared a moment
        ago may not have reached the subscriber's thread yet.
        """
        with self._lock:
            if self._present:
                return True
            samples = self._samples
        replies = self._session.liveliness().get(SERVICE_TOKEN, timeout=timeout_s)
        if any(reply.ok is not None for reply in replies):
            self._set(True, unless_sampled_since=samples)
        return self.present()

    def close(self) -> None:
        self._subscriber.undeclare()
        self._thread.join(timeout=2.0)
