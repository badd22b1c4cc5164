"""Fixtures shared by the whole suite: isolated zenoh endpoints."""

from __future__ import annotations

import itertools
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from testkit.postgres import POSTGRES_URL, fresh_schema

_counter = itertools.count()


@pytest.fixture
def zenoh_endpoint() -> Iterator[str]:
    """A unique unix-socket endpoint for one test, so that parallel runs never cross-talk."""
    folder = Path(tempfile.mkdtemp(prefix="nzs-", dir="/tmp"))
    path = folder / f"z{os.getpid()}-{next(_counter)}.sock"
    yield f"unixsock-stream/{path}"
    shutil.rmtree(folder, ignore_errors=True)  # zenoh may leave a lock file beside the socket


# --- databases -------------------------------------------------------------------------------


def _postgres_reason() -> str | None:
    """None when the test server answers, else why not (CI requires it: no silent skips)."""
    import sqlalchemy as sa

    try:
        engine = sa.create_engine(POSTGRES_URL)
        with engine.connect() as connection:
            connection.execute(sa.text("select 1"))
        engine.dispose()
    except Exception as exc:  # any failure to connect means "no server"
        return f"PostgreSQL at {POSTGRES_URL} does not answer: {type(exc).__name__}"
    return None


@pytest.fixture(scope="session")
def postgres_available() -> str | None:
    reason = _postgres_reason()
    if reason and os.environ.get("NAVSTUDY_REQUIRE_POSTGRES") == "1":
        pytest.fail(f"{reason} (NAVSTUDY_REQUIRE_POSTGRES=1)")
    return reason


@pytest.fixture(params=["sqlite", "postgres"])
def database_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """A fresh, empty database: a SQLite file, or a PostgreSQL schema of its own."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'navstudy.db'}"
        return
    reason = request.getfixturevalue("postgres_available")
    if reason:
        pytest.skip(reason)
    with fresh_schema() as url:
        yield url


# --- markers ---------------------------------------------------------------------------------


REALTIME = (
    "tests/system/",
    "tests/policy_runtime/node/",
    "tests/policy_runtime/wires/",
    "tests/policy_runtime/sim/test_node.py",
    "tests/policy_runtime/protocol/test_supervised.py",
    "tests/policy_runtime/test_cli.py",
    "tests/service/test_robot_link.py",
    "tests/service/test_robot_link_integrity.py",
    "tests/service/test_load_and_limits.py",
)
"""Tests that hold processes or threads to wall-clock deadlines (a 10 Hz control loop, link and
heartbeat timeouts, a whole study's trials, a server under load): `make test` runs them alone,
after the rest has run on two workers, so that a deadline measures the code, not a neighbour."""


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark each test by what it needs, read from its fixtures or its file, so that `-m` selects
    truthfully: a marker written by hand is forgotten on the next test that opens a browser or a
    database."""
    root = Path(__file__).parent.parent
    for item in items:
        if item.path.relative_to(root).as_posix().startswith(REALTIME):
            item.add_marker(pytest.mark.realtime)
        fixtures = getattr(item, "fixturenames", ())
        if "browser" in fixtures:
            item.add_marker(pytest.mark.browser)
        callspec = getattr(item, "callspec", None)
        if callspec is not None and callspec.params.get("database_url") == "postgres":
            item.add_marker(pytest.mark.postgres)
