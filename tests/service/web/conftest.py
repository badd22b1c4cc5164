"""Browser-test fixtures: Debian's Chromium driven by playwright, and a live service.

Chromium comes from ``scripts/ensure-chromium`` (apt), never from ``playwright install``.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from playwright.sync_api import Browser, BrowserContext, sync_playwright

from policy_runtime.node.config import RuntimeConfig
from service.settings import Settings
from testkit.api_client import create_accounts
from tests.service.web.lab import TABLET, Lab, api_client, new_context, robot_lab
from tests.service.web.live import serve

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
def exp(offline_lab: Lab) -> Iterator[httpx.Client]:
    """The experimenter's API client on the offline lab."""
    with api_client(offline_lab.url, "exp") as client:
        yield client


@pytest.fixture
def tablet_context(browser: Browser, offline_lab: Lab) -> Iterator[BrowserContext]:
    """A browser context the size of a tablet, with touch, on the offline lab."""
    context = new_context(browser, offline_lab, **TABLET)
    try:
        yield context
    finally:
        context.close()


@pytest.fixture
def sqlite_url(tmp_path: Path) -> str:
    url = f"sqlite:///{tmp_path / 'navstudy.db'}"
    create_accounts(url)
    return url


@pytest.fixture
def offline_lab(sqlite_url: str, tmp_path: Path) -> Iterator[Lab]:
    """The service with its robot link disabled (no zenoh config)."""
    settings = Settings(
        data_dir=tmp_path / "data", database_url=sqlite_url, secret_key="browser-test-key"
    )
    with serve(settings) as url:
        yield Lab(url, settings)


# The service tests' app on SQLite and PostgreSQL, for the page endpoints tested without a browser.
from tests.service.conftest import clients  # noqa: E402, F401


@pytest.fixture
def lab(sqlite_url: str, tmp_path: Path, zenoh_endpoint: str) -> Iterator[Lab]:
    """The default runtime, a robot peer that drives as told, and the service."""
    with robot_lab(
        RuntimeConfig(), sqlite_url, tmp_path, zenoh_endpoint, follow_commands=True
    ) as lab:
        yield lab
