"""The runner's safety and trial items (#14) in a real Chromium against a live service.

The e-stop's latch, the runtime's loss and the robot's motion come from the runtime's status, so
they survive a reload and show on every page; an aborted trial is run again; confirmations read
alike for every condition of a blinded study and name the browser's own time zone; a two-person
trial is armed only with its second participant, who is never carried over. The runtime is a
real one (classical, or a tiny learned checkpoint) over zenoh on a per-test unix socket.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from datetime import datetime
from pathlib import Path
from zoneinfo import ZoneInfo

import pytest
from playwright.sync_api import Browser, Page, expect

from policy_runtime.node.config import parse_config
from tests.service.web.lab import Lab, api_client, hold_first, log_in_page, new_context, robot_lab
from tests.service.web.seed import answered_participants

HEADER = """\
robot_id: jackal1
seed: 3
goal_distance_m: 30.0
repetitions: 1
counterbalancing: none
blinded: true
instrument: pirk2022-social-navigation
"""
ONE_PERSON = f"""\
slug: estop-web
title: E-stop (browser test)
{HEADER}planners:
  - name: classical
    kind: classical
  - name: external
    kind: external
scenarios:
  - name: one_person
    approaches: [frontal]
"""
LEARNED = f"""\
slug: blinded-web
title: LiDAR policy versus the classical planner
{HEADER}planners:
  - name: lidar
    kind: learned
    modality: lidar
    checkpoint: checkpoints/lidar.pt
  - name: classical
    kind: classical
scenarios:
  - name: one_person
    approaches: [frontal]
"""
TWO_PERSON = f"""\
slug: pairs-web
title: Two people (browser test)
{HEADER}planners:
  - name: classical
    kind: classical
scenarios:
  - name: two_person
    approaches: [direct, one_side]
"""
NEW_YORK = "America/New_York"


def study_with(lab: Lab, protocol: str, people: int) -> tuple[dict, list[dict]]:
    """A study from ``protocol`` with ``people`` enrolled and a session open for the first."""
    with api_client(lab.url, "exp") as exp:
        study = exp.post("/api/studies", json={"protocol_yaml": protocol}).json()
        enrolled = [
            exp.post(
                f"/api/studies/{study['id']}/participants",
                json={"consent_given": True, "consent_form_version": "1.0"},
            ).json()
            for _ in range(people)
        ]
        exp.post(f"/api/participants/{enrolled[0]['id']}/sessions").raise_for_status()
    return study, enrolled


@contextmanager
def runner_page(browser: Browser, lab: Lab, person: dict) -> Iterator[Page]:
    """The runner of ``person``'s session, the experimenter logged in, in a desktop window that
    is closed after the block."""
    context = new_context(browser, lab, viewport={"width": 1440, "height": 1000})
    try:
        page = context.new_page()
        log_in_page(page, "exp")
        page.goto(f"/participants/{person['id']}/run")
        yield page
    finally:
        context.close()


def csrf_of(page: Page) -> dict[str, str]:
    return {"X-CSRF-Token": page.locator('meta[name="csrf-token"]').get_attribute("content")}


RECORD = """([selector, attribute]) => {
    const node = document.querySelector(selector);
    window.recorded = [];
    const read = () => (attribute ? node.getAttribute(attribute) : node.textContent);
    const what = attribute
        ? { attributes: true, attributeFilter: [attribute] }
        : { childList: true, characterData: true, subtree: true };
    new MutationObserver(() => window.recorded.push(read())).observe(node, what);
}"""


def record(page: Page, selector: str, attribute: str | None = None) -> Callable[[], set[str]]:
    """Record, from now on, every value the element takes (``attribute``, or its text); the
    returned call gives the values taken so far."""
    page.evaluate(RECORD, [selector, attribute])
    return lambda: set(page.evaluate("window.recorded"))


def test_a_status_read_before_the_estop_never_shows_after_it(browser: Browser, lab: Lab) -> None:
    """The banner reads the robot's status every 0.7 s, and the e-stop button reads it once
    more: a read asked before the e-stop and answered after that one (a slow service) must not
    put the state from before the e-stop back over the latch, not even until the next read."""
    _, (person,) = study_with(lab, ONE_PERSON, 1)
    with runner_page(browser, lab, person) as page:
        expect(page.locator("#robot-alive")).to_have_text("Runtime alive")
        stale = hold_first(page, "**/api/robots/*/status")()
        before = stale.fetch()  # the service's answer from before the e-stop
        assert before.json()["safety"]["state"] != "estop"
        page.get_by_role("button", name="Emergency stop").click()
        banner = page.locator("#safety")
        expect(banner).to_contain_text("E-stop latched")
        states = record(page, "#safety", "data-state")
        with page.expect_response(lambda response: response.request == stale.request):
            stale.fulfill(response=before)
        with page.expect_response("**/api/robots/*/status"):
            pass  # a later read has come back too: the stale one was handled before it
        assert states() <= {"estop"}
        expect(banner).to_contain_text("E-stop latched")


def test_a_runner_view_fetched_before_an_action_never_shows_after_it(
    browser: Browser, lab: Lab
) -> None:
    """Pairing a tablet fetches the runner's view, and so does Arm: the pairing's fetch, answered
    last, must not put the trial back to before it was armed (with Arm enabled again)."""
    _, (person,) = study_with(lab, ONE_PERSON, 1)
    with runner_page(browser, lab, person) as page:
        card = page.locator("#trial-card")
        expect(card.get_by_role("button", name="Arm")).to_be_enabled()
        held = hold_first(page, "**/web/participants/*/runner")
        page.get_by_role("button", name="Pair a tablet").click()
        stale = held()
        before = stale.fetch()  # the view from before Arm
        card.get_by_role("button", name="Arm").click()
        expect(card.locator("#trial-state")).to_have_text("Armed")
        states = record(page, "#trial-state")
        with page.expect_request(lambda request: "/pairing" in request.url):
            stale.fulfill(response=before)  # the pairing polls once its (stale) fetch is handled
        assert states() <= {"Armed"}
        expect(card.get_by_role("button", name="Arm")).to_be_disabled()


def test_a_latched_estop_shows_everywhere_until_released_and_its_trial_runs_again(
    browser: Browser, lab: Lab, screenshots: Path
) -> None:
    study, (person,) = study_with(lab, ONE_PERSON, 1)
    with runner_page(browser, lab, person) as page:
        expect(page.locator("#robot-alive")).to_have_text("Runtime alive")
        card, banner = page.locator("#trial-card"), page.locator("#safety")
        expect(banner).to_be_hidden()
        card.get_by_role("button", name="Arm").click()
        expect(card.locator("#trial-state")).to_have_text("Armed")
        first_condition = card.locator("#trial-condition").inner_text()
        card.get_by_role("button", name="Start").click()
        expect(card.locator("#robot-moving")).to_be_visible()
        expect(banner).to_contain_text("Robot moving")

        page.get_by_role("button", name="Emergency stop").click()
        expect(banner).to_contain_text("E-stop latched")
        expect(card.locator("#robot-moving")).to_be_hidden()
        expect(page.locator("#rerun-text")).to_have_text(
            "Trial 1 was aborted (Emergency stop). Run it again with the same conditions?"
        )
        expect(page.locator("#progress")).to_have_text(
            "0 of 2 trials done, 1 aborted and not run again"
        )
        page.get_by_role("button", name="Run it again next").click()
        expect(card.locator("#trial-heading")).to_have_text("Trial 2 of 3")
        expect(card.locator("#trial-condition")).to_have_text(first_condition)
        expect(page.locator("#rerun-offer")).to_be_hidden()
        expect(page.locator("#progress")).to_have_text("0 of 2 trials done")
        expect(page.locator("#schedule tr").first).to_contain_text("Aborted run again")
        arm = card.get_by_role("button", name="Arm")
        expect(arm).to_be_disabled()
        expect(card.locator("#trial-blocked")).to_contain_text("the e-stop is latched")

        page.reload()  # the latch is the runtime's, not the page's
        expect(banner).to_contain_text("E-stop latched")
        release = banner.get_by_role("button", name="Release e-stop")
        expect(release).to_be_visible()
        expect(arm).to_be_disabled()
        expect(card.locator("#trial-blocked")).to_be_visible()
        page.screenshot(path=screenshots / "estop-banner.png")  # docs/screenshots has a copy
        page.goto("/studies")
        expect(banner).to_contain_text("E-stop latched")
        expect(release).to_be_visible()

        page.goto(f"/participants/{person['id']}/run")
        runner = page.request.get(f"/web/participants/{person['id']}/runner").json()
        armed = page.request.post(
            f"/api/trials/{runner['current']}/arm",
            data={"session_id": runner["session_id"]},
            headers=csrf_of(page),
        )
        assert armed.ok, armed.text()
        start = card.get_by_role("button", name="Start")
        expect(card.locator("#trial-state")).to_have_text("Armed")
        expect(start).to_be_disabled()
        start.evaluate("b => { b.disabled = false; b.click(); }")  # the runtime's own refusal
        message = card.locator("#trial-message")
        expect(message).to_contain_text("e-stop engaged")
        expect(message).to_contain_text("Release the e-stop")
        assert "planner configuration" not in message.inner_text()

        release.click()
        expect(page.locator("#estop-result")).to_have_text(
            "E-stop released: confirmed by the runtime."
        )
        expect(banner).to_be_hidden()
        expect(start).to_be_enabled()
        with api_client(lab.url, "exp") as exp:
            listed = exp.get(f"/api/studies/{study['id']}/trials").json()
        assert sorted((t["position"], t["state"]) for t in listed) == [
            (1, "aborted"),
            (2, "armed"),
            (3, "scheduled"),
        ]

        lab.runtime.close()
        expect(banner).to_contain_text("Runtime lost", timeout=2000)


@pytest.fixture
def learned_lab(sqlite_url: str, tmp_path: Path, zenoh_endpoint: str) -> Iterator[Lab]:
    """A runtime with a tiny LiDAR checkpoint (so its acks carry a sha256) and the classical
    planner, a robot peer, and the service."""
    import torch

    from policy_runtime.model import FusionPolicy, save_checkpoint
    from tests.policy_runtime.tiny_policy import TINY

    torch.manual_seed(0)
    checkpoint = tmp_path / "lidar.pt"
    save_checkpoint(checkpoint, FusionPolicy("lidar", TINY), {"note": "browser test"})
    planners = {
        "lidar": {"kind": "learned", "checkpoint": str(checkpoint)},
        "idle": {"kind": "idle"},
    }
    config = parse_config({"planners": {**planners, "classical": {"kind": "classical"}}})
    with robot_lab(config, sqlite_url, tmp_path, zenoh_endpoint, robot_timeout_s=5.0) as lab:
        yield lab


def confirmation(page: Page, exp_trial: dict, zone: str) -> str:
    """The card's confirmation, its condition's code and time taken out once its time (the
    runtime's ``switched_at``, epoch seconds) is checked in ``zone``."""
    ack = page.locator("#trial-ack")
    expect(ack).to_contain_text("Runtime confirmed")
    switched = datetime.fromtimestamp(exp_trial["ack"]["switched_at"], ZoneInfo(zone))
    text = ack.inner_text()
    assert text.endswith(f"at {switched:%H:%M:%S} {switched:%Z}."), text
    return re.sub(
        r"Condition [A-Z]", "Condition ?", text.removesuffix(f"{switched:%H:%M:%S} {switched:%Z}.")
    )


def test_a_blinded_confirmation_reads_alike_for_every_condition_in_local_time(
    browser: Browser, learned_lab: Lab
) -> None:
    lab = learned_lab
    study, (person,) = study_with(lab, LEARNED, 1)
    context = new_context(
        browser, lab, timezone_id=NEW_YORK, viewport={"width": 1440, "height": 1000}
    )
    page = context.new_page()
    exp = api_client(lab.url, "exp")
    try:
        log_in_page(page, "exp")
        expect(page.locator("main")).to_contain_text("Blinded study blinded-web")
        assert "LiDAR" not in page.locator("main").inner_text()
        page.goto(f"/studies/{study['id']}")
        expect(page.get_by_role("heading", level=1)).to_have_text("Blinded study blinded-web")
        consent = page.locator("#participants time").first
        expect(consent).to_contain_text(re.compile(r"\bE[SD]T$"))

        page.goto(f"/participants/{person['id']}/run")
        expect(page.locator("#robot-alive")).to_have_text("Runtime alive")
        card = page.locator("#trial-card")
        texts, checkpoints = [], []
        for position in (1, 2):
            expect(card.locator("#trial-heading")).to_have_text(f"Trial {position} of 2")
            card.get_by_role("button", name="Arm").click()
            expect(card.locator("#trial-state")).to_have_text("Armed")
            runner = page.request.get(f"/web/participants/{person['id']}/runner").json()
            stored = exp.get(f"/api/trials/{runner['current']}").json()
            texts.append(confirmation(page, stored, NEW_YORK))
            checkpoints.append(stored["ack"]["checkpoint_sha256"])
            body = page.locator("main").inner_text()
            assert "checkpoint" not in body and "lidar" not in body.lower()
            page.get_by_label("Abort reason").fill("blinding test")
            card.get_by_role("button", name="Abort trial").click()
        assert texts[0] == texts[1]  # the same confirmation, whichever condition
        assert checkpoints[0] is not None and re.fullmatch(r"[0-9a-f]{64}", checkpoints[0])
        assert checkpoints[1] is None  # the hash is stored on the trial, never shown
        assert checkpoints[0][:12] not in page.content()
    finally:
        exp.close()
        context.close()


def test_a_two_person_trial_arms_only_with_its_partner_who_is_never_carried_over(
    browser: Browser, offline_lab: Lab
) -> None:
    lab = offline_lab
    study, (person, partner, finished) = study_with(lab, TWO_PERSON, 3)
    with runner_page(browser, lab, person) as page:
        card = page.locator("#trial-card")
        expect(card.locator("#trial-heading")).to_have_text("Trial 1 of 2")
        expect(card.get_by_label("Second participant")).to_be_visible()
        card.get_by_role("button", name="Arm").click()
        expect(card.locator("#trial-message")).to_contain_text(
            "partner: a two-person trial needs the second participant"
        )
        expect(card.locator("#trial-state")).to_have_text("Scheduled")
        card.get_by_label("Second participant").select_option(partner["code"])
        card.get_by_role("button", name="Arm").click()
        expect(card.locator("#trial-state")).to_have_text("Armed")
        expect(card.locator("#trial-partner")).to_have_text(partner["code"])
        expect(card.locator("#trial-scenario")).to_have_text("Two people")
        for raw in ("two_person", "one_side", "direct"):
            assert raw not in page.locator("main").inner_text()
        page.get_by_label("Abort reason").fill("partner left")
        card.get_by_role("button", name="Abort trial").click()
        expect(card.locator("#trial-heading")).to_have_text("Trial 2 of 2")
        expect(card.get_by_label("Second participant")).to_have_value("")
        expect(page.locator("#partner-fact")).to_be_hidden()
        card.get_by_role("button", name="Arm").click()
        expect(card.locator("#trial-message")).to_contain_text("needs the second participant")

        answered_participants(lab.settings.database_url, study["id"], count=1)
        page.goto(f"/studies/{study['id']}")
        rows = page.locator("#participants tbody tr")
        done = rows.last  # the seeded participant, every trial answered
        expect(done).to_contain_text("finished")
        expect(done).to_contain_text("2 / 2 trials")
        expect(done.get_by_role("button", name="Run session")).to_have_count(0)
        waiting = rows.filter(has_text=finished["code"])
        expect(waiting.get_by_role("button", name="Run session")).to_be_visible()
