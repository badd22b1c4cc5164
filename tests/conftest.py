"""Fixtures shared by the whole suite: isolated zenoh endpoints."""

from __future__ import annotations

import itertools
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

_counter = itertools.count()


@pytest.fixture
def zenoh_endpoint() -> Iterator[str]:
    """A unique unix-socket endpoint for one test, so that parallel runs never cross-talk."""
    folder = Path(tempfile.mkdtemp(prefix="nzs-", dir="/tmp"))
    path = folder / f"z{os.getpid()}-{next(_counter)}.sock"
    yield f"unixsock-stream/{path}"
    path.unlink(missing_ok=True)
    folder.rmdir()
