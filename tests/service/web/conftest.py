"""Browser-test fixtures: Debian's Chromium driven by playwright, and a live service.

Chromium comes from ``scripts/ensure-chromium`` (apt), never from ``playwright install``.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import httpx
import pytest
import zenoh
from playwright.sync_api import Browser, sync_playwright

from service.settings import Settings
from testkit.api_client import create_accounts, token_of
from tests.service.web.live import serve

if TYPE_CHECKING:
    from policy_runtime.node.config import RuntimeConfig
    from policy_runtime.node.node import RuntimeNode
    from testkit.robot_peer import RobotPeer

CHROMIUM = Path(os.environ.get("NAVSTUDY_CHROMIUM", "/usr/bin/chromium"))
ARTIFACTS = Path(__file__).resolve().parents[3] / "artifacts" / "screenshots"


@pytest.fixture(scope="session")
def browser() -> Iterator[Browser]:
    if not CHROMIUM.exists():
        reason = f"{CHROMIUM} is missing: run scripts/ensure-chromium (Debian's chromium)"
        if os.environ.get("NAVSTUDY_REQUIRE_BROWSER") == "1":
            pytest.fail(f"{reason} (NAVSTUDY_REQUIRE_BROWSER=1)")
        pytest.skip(reason)
    with sync_playwright() as playwright:
        launched = playwright.chromium.launch(
            executable_path=str(CHROMIUM),
            args=["--no-sandbox", "--disable-gpu", "--disable-background-networking"],
        )
        try:
            yield launched
        finally:
            launched.close()


@pytest.fixture
def screenshots() -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    return ARTIFACTS


@pytest.fixture
def sqlite_url(tmp_path: Path) -> str:
    url = f"sqlite:///{tmp_path / 'navstudy.db'}"
    create_accounts(url)
    return url


@dataclass
class Lab:
    """A live service (and, for the robot tests, its runtime and robot peer)."""

    url: str
    settings: Settings
    peer: RobotPeer | None = None
    runtime: RuntimeNode | None = None


@contextmanager
def robot_lab(
    runtime_config: RuntimeConfig,
    sqlite_url: str,
    tmp_path: Path,
    zenoh_endpoint: str,
    *,
    follow_commands: bool = False,
    robot_timeout_s: float = 1.0,
) -> Iterator[Lab]:
    """A runtime listening on the endpoint, a robot peer streaming odometry (moving as it is
    told when ``follow_commands``) and LiDAR, and the service linked to them."""
    from policy_runtime.node.node import RuntimeNode
    from policy_runtime.protocol.zenoh_config import loopback_config
    from testkit.robot_peer import RobotPeer, wall_points

    runtime = RuntimeNode(
        "jackal1",
        runtime_config,
        zenoh.Config.from_json5(loopback_config(listen=[zenoh_endpoint])),
    )
    peer = None
    try:
        peer = RobotPeer(zenoh_endpoint)
        peer.stream_odom(50, follow_commands=follow_commands)
        peer.stream_lidar(10, world=wall_points())
        settings = Settings(
            data_dir=tmp_path / "data",
            database_url=sqlite_url,
            zenoh_connect=[zenoh_endpoint],
            robot_timeout_s=robot_timeout_s,
            secret_key="browser-test-signing-key",
        )
        with serve(settings) as url:
            yield Lab(url, settings, peer, runtime)
    finally:
        if peer is not None:
            peer.close()
        runtime.close()


@pytest.fixture
def offline_lab(sqlite_url: str, tmp_path: Path) -> Iterator[Lab]:
    """The service with its robot link disabled (no zenoh config)."""
    settings = Settings(
        data_dir=tmp_path / "data", database_url=sqlite_url, secret_key="browser-test-key"
    )
    with serve(settings) as url:
        yield Lab(url, settings)


def api_client(base_url: str, username: str) -> httpx.Client:
    """A script's view of the service (bearer token), for checking what the pages stored."""
    return httpx.Client(
        base_url=base_url, headers={"Authorization": f"Bearer {token_of(username)}"}, timeout=10
    )


# The service tests' app on SQLite and PostgreSQL, for the page endpoints tested without a browser.
from tests.service.conftest import clients  # noqa: E402, F401
