"""A lab for the page tests: a live service (with, for the robot tests, a policy runtime and a
robot peer on zenoh), a script's API client beside the browser, and the steps a person takes in the
browser, written once."""

from __future__ import annotations

import csv
import io
import re
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import httpx
import zenoh
from playwright.sync_api import Browser, BrowserContext, Page, Route, expect

from service.settings import Settings
from testkit.api_client import PASSWORD, token_of
from testkit.processes import wait_for
from testkit.study_http import ok
from testkit.study_steps import CONSENT, TEMPLATE_STUDY
from tests.service.web.live import serve

if TYPE_CHECKING:
    from policy_runtime.node.config import RuntimeConfig
    from policy_runtime.node.node import RuntimeNode
    from testkit.robot_peer import RobotPeer

WAIT_MS = 10_000
ANALYSIS_MS = 60_000
"""An analysis page's first load runs the analysis (figures included): on two loaded cores that
takes far longer than a page."""
WATCH_SCREENS = """() => {
    window.shownScreens = [];
    const watch = new MutationObserver((records) => {
        for (const { target } of records) if (!target.hidden) window.shownScreens.push(target.id);
    });
    for (const screen of document.querySelectorAll(".screen")) {
        watch.observe(screen, { attributes: true, attributeFilter: ["hidden"] });
    }
}"""
"""Record, from now on, the id of every screen the tablet page shows, in ``shownScreens``."""
TABLET = {"viewport": {"width": 820, "height": 1180}, "has_touch": True, "is_mobile": True}
"""A tablet's size and touch, for the tablet's pages."""
ACTION_BODIES = {"abort": {"reason": "emergency stop pressed"}}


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


def api_client(base_url: str, username: str) -> httpx.Client:
    """A script's view of the service (bearer token), for checking what the pages stored."""
    return httpx.Client(
        base_url=base_url, headers={"Authorization": f"Bearer {token_of(username)}"}, timeout=10
    )


def new_context(browser: Browser, lab: Lab, **options: object) -> BrowserContext:
    """A browser context on the lab's service whose waits all end after WAIT_MS."""
    context = browser.new_context(base_url=lab.url, **options)
    context.set_default_timeout(WAIT_MS)
    return context


def log_in_page(page: Page, username: str) -> None:
    """Log in through the login form, as a person does."""
    page.goto("/studies")
    expect(page).to_have_url(re.compile(r"/login\?next=/studies$"))
    page.get_by_label("Username").fill(username)
    page.get_by_label("Password").fill(PASSWORD)
    page.get_by_role("button", name="Log in").click()
    expect(page.get_by_role("heading", name="Studies")).to_be_visible()


def csv_rows(text: str) -> list[dict[str, str]]:
    """The rows of a CSV download."""
    return list(csv.DictReader(io.StringIO(text)))


def labelled_study(exp: httpx.Client, *labels: str | None) -> tuple[dict, list[dict], int]:
    """A study, its participants (labelled as given), and a session of the first one."""
    study = ok(exp.post("/api/studies", json=TEMPLATE_STUDY), 201)
    people = []
    for label in labels:
        fields = CONSENT if label is None else {**CONSENT, "label": label}
        people.append(ok(exp.post(f"/api/studies/{study['id']}/participants", json=fields), 201))
    session = ok(exp.post(f"/api/participants/{people[0]['id']}/sessions"), 201)
    return study, people, session["id"]


def paired_tablet(
    context: BrowserContext, exp: httpx.Client, session_id: int, waiting: str | None = None
) -> Page:
    """A tablet page paired with the session through its pairing link, as the experimenter's
    QR code opens it; with ``waiting``, it must first show that waiting heading."""
    pairing = ok(exp.post(f"/api/sessions/{session_id}/pairing"), 201)
    tablet = context.new_page()
    tablet.goto(pairing["url"])
    tablet.get_by_role("button", name="Connect").tap()
    expect(tablet.locator("#pair-screen")).to_be_hidden()
    if waiting is not None:
        expect(tablet.get_by_role("heading", name=waiting)).to_be_visible()
    return tablet


@contextmanager
def thanked(tablet: Page, title: str) -> Iterator[None]:
    """The block sends a sheet; after it the tablet must have shown its thanks, under ``title``.

    The thanks gives way to the waiting screen after four seconds (``THANKS_MS`` in tablet.js):
    a test starved of CPU for that long would look too late, so the page records the screens it
    shows and the test reads that record.
    """
    tablet.evaluate(WATCH_SCREENS)
    yield
    expect(tablet.locator("#thanks-title")).to_have_text(title)
    tablet.wait_for_function(
        "() => window.shownScreens.includes('thanks-screen')", polling=100, timeout=WAIT_MS
    )


def hold_first(page: Page, url: str) -> Callable[[], Route]:
    """Hold the page's next request to ``url`` (later ones pass): a test answers it when it
    chooses, to deliver an old answer after a newer one. The returned call waits until the
    request is held and gives its route."""
    held: list[Route] = []

    def route(request: Route) -> None:
        if held:
            request.continue_()
        else:
            held.append(request)

    page.route(url, route)
    # each evaluate lets playwright hand the page's requests to the route
    return lambda: wait_for(lambda: held or page.evaluate("0"), WAIT_MS / 1000, url)[0]


def trial_of(exp: httpx.Client, participant: dict, approach: str) -> dict:
    """The participant's first trial of ``approach``."""
    schedule = ok(exp.get(f"/api/participants/{participant['id']}/schedule"))
    return next(t for t in schedule if t["approach"] == approach)


def run(exp: httpx.Client, trial: dict, partner: dict | None, *actions: str) -> None:
    """Arm ``trial`` (with ``partner`` in a two-person trial), then take each action."""
    body = {"partner": partner["code"]} if partner else {}
    ok(exp.post(f"/api/trials/{trial['id']}/arm", json=body))
    for action in actions:
        ok(exp.post(f"/api/trials/{trial['id']}/{action}", json=ACTION_BODIES.get(action)))
