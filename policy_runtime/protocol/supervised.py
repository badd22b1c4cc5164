"""Supervised long-lived threads: a thread that raises is logged, counted and started again.

A node's serving threads (queryables, sensor decoding, the control loop) are what keep a robot
answerable; one that dies on an input nobody foresaw leaves the process alive but deaf, which is
worse than a crash because nothing restarts it. So each of them runs its target under a
:class:`Supervisor`: a clean return ends the thread (the normal way to shut down), an exception
is logged with its traceback, counted under the thread's name (a node reports the counts in its
status, so a restart is never silent) and the target runs again after a back-off that doubles up
to a bound, so that a target that fails at once on every run does not spin a core. ``stop``
ends the supervision: a back-off in progress is cut short and nothing restarts.

Only :class:`Exception` is caught. ``SystemExit`` and the like end the thread as they would end
any thread; a caller that must know (the simulator) catches them around :meth:`Supervisor.run`.

Plain threading, no zenoh or torch: the service may import it with the protocol.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

log = logging.getLogger(__name__)

FIRST_BACKOFF_S = 0.05
MAX_BACKOFF_S = 1.0

Target = Callable[[], None]
OnFailure = Callable[[Exception], None]


class Supervisor:
    """Runs targets in threads, restarts those that raise, and counts restarts per thread name."""

    def __init__(
        self, *, first_backoff_s: float = FIRST_BACKOFF_S, max_backoff_s: float = MAX_BACKOFF_S
    ) -> None:
        if not 0.0 < first_backoff_s <= max_backoff_s:
            raise ValueError(
                f"back-off: need 0 < first <= max, got {first_backoff_s} and {max_backoff_s}"
            )
        self.first_backoff_s = first_backoff_s
        self.max_backoff_s = max_backoff_s
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._restarts: dict[str, int] = {}

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    def start(
        self, name: str, target: Target, *, on_failure: OnFailure | None = None
    ) -> threading.Thread:
        """A started daemon thread called ``name`` that runs ``target`` under supervision."""
        thread = threading.Thread(
            target=self.run,
            args=(name, target),
            kwargs={"on_failure": on_failure},
            name=name,
            daemon=True,
        )
        thread.start()
        return thread

    def run(self, name: str, target: Target, *, on_failure: OnFailure | None = None) -> None:
        """Run ``target`` in the calling thread until it returns or :meth:`stop` is called.

        ``on_failure`` runs right after a failure, before the back-off: the place to make the
        failure safe at once (the control loop sends a zero command there), since the target
        itself is not running while its thread waits to restart it.
        """
        with self._lock:
            self._restarts.setdefault(name, 0)
        backoff = self.first_backoff_s
        while True:
            began = time.monotonic()
            try:
                target()
                return
            except Exception as exc:  # the point of supervision: any bug, any input
                log.exception("thread %s failed; restarting it", name)
                if on_failure is not None:
                    try:
                        on_failure(exc)
                    except Exception:  # a broken hook must not end the supervision
                        log.exception("thread %s: its failure hook failed too", name)
            if self._stop.is_set():
                return
            if time.monotonic() - began > self.max_backoff_s:
                backoff = self.first_backoff_s  # it ran well for a while: a fresh failure
            with self._lock:
                self._restarts[name] += 1
            if self._stop.wait(backoff):
                return
            backoff = min(2.0 * backoff, self.max_backoff_s)

    def restarts(self) -> dict[str, int]:
        """Restarts so far per thread name (every supervised name, 0 when it never failed)."""
        with self._lock:
            return dict(self._restarts)

    def stop(self) -> None:
        """No more restarts; wakes every thread waiting out a back-off."""
        self._stop.set()
