"""Writes that follow an answer instead of delaying it (the e-stop's audit event).

Each runs as a task on the event loop, referenced until it ends (the loop keeps only weak
references to tasks), and the app's shutdown waits for those still under way, so that a clean
stop loses none; one that cannot finish in time is logged with what it would have written.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Coroutine
from typing import Any

log = logging.getLogger(__name__)


class AfterAnswer:
    """The writes under way, each with a description of what it writes."""

    def __init__(self) -> None:
        self._tasks: dict[asyncio.Task[None], str] = {}

    def spawn(self, write: Coroutine[Any, Any, None], what: str) -> None:
        task = asyncio.get_running_loop().create_task(write)
        self._tasks[task] = what
        task.add_done_callback(self._ended)

    def _ended(self, task: asyncio.Task[None]) -> None:
        what = self._tasks.pop(task)
        if not task.cancelled() and task.exception() is not None:
            log.error("could not write %s", what, exc_info=task.exception())

    @property
    def pending(self) -> int:
        return len(self._tasks)

    async def drain(self, timeout_s: float) -> int:
        """Wait up to ``timeout_s`` for the writes under way; how many did not finish (each is
        logged as an error, with what it would have written)."""
        tasks = list(self._tasks)
        if not tasks:
            return 0
        log.info("waiting up to %g s for %d write(s) that follow answers", timeout_s, len(tasks))
        _, left = await asyncio.wait(tasks, timeout=timeout_s)
        for task in left:
            log.error("shutting down before writing %s", self._tasks.get(task, "?"))
            task.cancel()
        return len(left)
