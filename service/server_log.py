"""uvicorn's log as a lab reads it: no lines for routes that are polled, no traceback for a stop.

**Polling.**
A paired tablet asks for its next questionnaire every few seconds, an open runner keeps an event
stream and refreshes its schedule, the demo and load balancers ask for health: at the info level
their lines bury everything else (the demo's URL and login scroll away in a minute). Those
routes' lines are logged at debug level instead (``navstudy serve --log-level debug`` shows
them); a poll that failed (status 400 or more) stays at its level, since that is news.

**Requests cut off by a stop.** A request still running when the graceful time-out of a stop
ends is cancelled, and uvicorn logs each one as an error with the ``CancelledError``'s
traceback: that is what a stop does, not a fault, so it is one line naming the request.
"""

from __future__ import annotations

import asyncio
import logging
import re

POLLING_ROUTES: tuple[tuple[str, str], ...] = (
    ("GET", r"/api/health"),
    ("GET", r"/api/tablet/forms/next"),
    ("GET", r"/api/sessions/\d+/pairing"),
    ("GET", r"/api/robots/[^/]+/status"),
    ("GET", r"/web/participants/\d+/runner"),
    ("GET", r"/web/studies/\d+/robot-events"),
)
"""``(method, path regex)`` of every route polled while a page or a tablet is open."""

_POLLING = [(method, re.compile(path)) for method, path in POLLING_ROUTES]


def is_polling(method: str, path: str) -> bool:
    """Whether ``path`` (its query string ignored) is one of :data:`POLLING_ROUTES`."""
    path = path.partition("?")[0]
    return any(method == m and pattern.fullmatch(path) for m, pattern in _POLLING)


class PollingAtDebug(logging.Filter):
    """A filter for ``uvicorn.access``: its polling lines become debug records, dropped unless
    the logger is enabled for debug. uvicorn's record args are ``(client, method, path,
    http_version, status)``."""

    def __init__(self, logger: logging.Logger) -> None:
        super().__init__()
        self._logger = logger

    def filter(self, record: logging.LogRecord) -> bool:
        args = record.args
        if not (isinstance(args, tuple) and len(args) == 5):
            return True
        _client, method, path, _version, status = args
        if not (isinstance(status, int) and status < 400 and is_polling(str(method), str(path))):
            return True
        record.levelno, record.levelname = logging.DEBUG, logging.getLevelName(logging.DEBUG)
        return self._logger.isEnabledFor(logging.DEBUG)


class CancelledInOneLine(logging.Filter):
    """A filter for ``uvicorn.error``: a request cancelled by the stop loses its traceback."""

    def filter(self, record: logging.LogRecord) -> bool:
        if record.exc_info and isinstance(record.exc_info[1], asyncio.CancelledError):
            record.msg, record.args = "a request was cut off by the stop: %s", (record.exc_info[1],)
            record.exc_info = record.exc_text = None
            record.levelno, record.levelname = (
                logging.WARNING,
                logging.getLevelName(logging.WARNING),
            )
        return True


def install() -> None:
    """Put the filters on uvicorn's loggers (after uvicorn configured logging, which replaces a
    logger's handlers but keeps its filters); once, however often it is called."""
    access, error = logging.getLogger("uvicorn.access"), logging.getLogger("uvicorn.error")
    for logger, wanted in ((access, PollingAtDebug(access)), (error, CancelledInOneLine())):
        if not any(type(present) is type(wanted) for present in logger.filters):
            logger.addFilter(wanted)
