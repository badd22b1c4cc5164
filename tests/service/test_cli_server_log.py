"""uvicorn's log lines for the routes pages and tablets poll are debug records; the rest, and a
poll that failed, keep their level; a request cut off by a stop is one line, no traceback."""

from __future__ import annotations

import asyncio
import logging

import pytest

from service import server_log


def access_record(method: str, path: str, status: int) -> logging.LogRecord:
    return logging.LogRecord(
        "uvicorn.access",
        logging.INFO,
        __file__,
        1,
        '%s - "%s %s HTTP/%s" %d',
        ("127.0.0.1:5000", method, path, "1.1", status),
        None,
    )


@pytest.mark.parametrize(
    ("method", "path", "status", "shown_at_info"),
    [
        ("GET", "/api/tablet/forms/next", 200, False),
        ("GET", "/api/tablet/forms/next?after=3", 200, False),
        ("GET", "/web/participants/12/runner", 200, False),
        ("GET", "/web/studies/3/robot-events", 200, False),
        ("GET", "/api/health", 200, False),
        ("GET", "/api/tablet/forms/next", 401, True),  # a failed poll is news
        ("POST", "/api/tablet/forms/next", 200, True),
        ("GET", "/api/studies", 200, True),
        ("GET", "/web/participants/12/runner/extra", 200, True),
    ],
)
def test_polling_lines_are_debug(method: str, path: str, status: int, shown_at_info: bool) -> None:
    logger = logging.getLogger("test.access")
    logger.setLevel(logging.INFO)
    record = access_record(method, path, status)
    assert server_log.PollingAtDebug(logger).filter(record) is shown_at_info
    logger.setLevel(logging.DEBUG)
    record = access_record(method, path, status)
    assert server_log.PollingAtDebug(logger).filter(record)
    assert (record.levelno == logging.INFO) is shown_at_info


def test_a_request_cut_off_by_the_stop_is_one_line() -> None:
    cancelled = asyncio.CancelledError("Task cancelled, timeout graceful shutdown exceeded")
    record = logging.LogRecord(
        "uvicorn.error",
        logging.ERROR,
        __file__,
        1,
        "Exception in ASGI application\n",
        None,
        (type(cancelled), cancelled, None),
    )
    assert server_log.CancelledInOneLine().filter(record)
    assert record.exc_info is None and record.levelno == logging.WARNING
    assert record.getMessage() == (
        "a request was cut off by the stop: Task cancelled, timeout graceful shutdown exceeded"
    )


def test_install_puts_each_filter_on_once() -> None:
    server_log.install()
    server_log.install()
    for name in ("uvicorn.access", "uvicorn.error"):
        assert len(logging.getLogger(name).filters) == 1
