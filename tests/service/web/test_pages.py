"""The pages in a real headless Chromium against a live service, runtime and robot peer.

One study session end to end: an experimenter logs in, creates a study from an uploaded protocol
file, enrols a participant, pairs a tablet (a second browser context), arms, starts and
completes a trial against a policy runtime driving a scripted robot over zenoh; the tablet's
answers, submitted while it is offline, land once and reverse-coded in the export. Then the
analyst page, and forged or anonymous requests refused.
"""

from __future__ import annotations

import re
from pathlib import Path

import httpx
from playwright.sync_api import Browser, BrowserContext, Page, expect

from tests.service.web.lab import (
    ANALYSIS_MS,
    Lab,
    api_client,
    csv_rows,
    log_in_page,
    new_context,
    thanked,
)
from tests.service.web.seed import answered_participants

PROTOCOL = """\
slug: hallway-web
title: Hallway approach (browser test)
robot_id: jackal1
seed: 12
goal_distance_m: 30.0
repetitions: 1
counterbalancing: williams
blinded: true
instrument: pirk2022-social-navigation
consent_form_version: "2.1"
planners:
  - name: classical
    kind: classical
  - name: external
    kind: external
scenarios:
  - name: one_person
    approaches: [frontal]
  - name: two_person
    approaches: [direct, diverge, one_side]
"""
PLANNER_NAMES = ("classical", "external")
ANSWERS = {"q1": 4, "q2": 2, "q3": 5, "q4": 1}  # q5 is answered with the keyboard


def create_study(page: Page, protocol_file: Path) -> int:
    page.get_by_label("Upload a protocol file (YAML)").check()
    page.get_by_label("Protocol file", exact=True).set_input_files(protocol_file)
    page.get_by_role("button", name="Create study").click()
    expect(page.get_by_text("Study created.")).to_be_visible()
    return int(re.search(r"/studies/(\d+)", page.url).group(1))


def enrol(page: Page) -> str:
    expect(page.get_by_label("Consent form version")).to_have_value("2.1")
    page.get_by_label("The participant has read and signed the consent form").check()
    page.get_by_role("button", name="Enrol").click()
    notice = page.get_by_text(re.compile(r"Enrolled P-\w+"))
    expect(notice).to_be_visible()
    return re.search(r"P-\w+", notice.inner_text()).group(0)


def pair_tablet(console: Page, tablet: Page) -> None:
    console.get_by_role("button", name="Pair a tablet").click()
    code_box = console.locator("#pair-code")
    expect(code_box).to_have_text(re.compile(r"^[A-Z0-9]{6}$"))
    expect(console.locator("#pair-qr svg")).to_be_visible()
    expect(console.locator("#pair-expires")).to_have_text(re.compile(r"^valid until \d"))
    tablet.goto("/tablet")
    tablet.get_by_label("Pairing code").fill(code_box.inner_text().lower())
    tablet.get_by_role("button", name="Connect").click()
    expect(tablet.get_by_role("heading", name="Thank you for taking part")).to_be_visible()
    expect(console.locator("#tablet-status")).to_contain_text("Paired")


def test_a_session_from_login_to_the_export(
    browser: Browser, lab: Lab, tmp_path: Path, screenshots: Path
) -> None:
    protocol_file = tmp_path / "hallway.yaml"
    protocol_file.write_text(PROTOCOL)
    console_context = new_context(browser, lab, viewport={"width": 1440, "height": 1000})
    tablet_context = new_context(browser, lab, viewport={"width": 1280, "height": 800})
    console, tablet = console_context.new_page(), tablet_context.new_page()
    experimenter = api_client(lab.url, "exp")
    try:
        log_in_page(console, "exp")
        study_id = create_study(console, protocol_file)
        code = enrol(console)
        console.screenshot(path=screenshots / "study.png")
        console.locator(f'tr[data-code="{code}"]').get_by_role("button", name="Run session").click()
        expect(console.locator("#robot-alive")).to_have_text("Runtime alive")
        pair_tablet(console, tablet)

        card = console.locator("#trial-card")
        expect(card.locator("#trial-condition")).to_have_text(re.compile(r"^Condition [AB]$"))
        expect(card.locator("#trial-instruction")).to_contain_text(re.compile("walk", re.I))
        # seed 12 puts one person first (two-person arming: tests/service/web/test_runner_safety.py)
        expect(card.locator("#trial-scenario")).to_have_text("One person")
        card.get_by_role("button", name="Arm").click()
        expect(card.locator("#trial-ack")).to_contain_text("Runtime confirmed: Condition")
        condition = card.locator("#trial-condition").inner_text()
        expect(console.locator("#robot-active")).to_have_text(condition)
        card.get_by_role("button", name="Start").click()
        expect(card.locator("#trial-state")).to_have_text("Running")
        expect(console.locator("#robot-state")).to_have_text("Moving")
        expect(card.locator("#robot-moving")).to_be_visible()
        lab.peer.wait_command(lambda c: c.v > 0.05, timeout=5)
        console.screenshot(path=screenshots / "console.png")
        for name in PLANNER_NAMES:  # blinded: the console names no planner
            assert name not in console.locator("main").inner_text()
        trial_id = first_trial(experimenter, study_id)
        card.get_by_role("button", name="Complete").click()
        expect(card.locator("#trial-state")).to_have_text("Waiting for the questionnaire")
        expect(card.locator("#trial-ack")).to_contain_text("Waiting for the participant's answers")

        answer_on_the_tablet(tablet, screenshots)
        submit_offline_then_online(tablet_context, tablet, experimenter, trial_id)

        expect(console.locator("#schedule tr").first).to_contain_text("Answered")
        export = csv_rows(experimenter.get(f"/api/studies/{study_id}/export.csv").text)
        rows = {r["item"]: r for r in export if r["trial"] == str(trial_id)}
        assert len([r for r in export if r["trial"] == str(trial_id)]) == 5
        assert {i: int(r["raw"]) for i, r in rows.items()} == {**ANSWERS, "q5": 4}
        assert {i: int(r["coded"]) for i, r in rows.items()} == {
            "q1": 4,
            "q2": 4,
            "q3": 5,
            "q4": 5,
            "q5": 4,
        }
        assert rows["q2"]["reversed"] == "true" and rows["q1"]["reversed"] == "false"
        assert rows["q1"]["participant"] == code

        engage_and_release_the_estop(console)
        arm_with_the_runtime_gone(console, lab)
        answered = (rows["q1"]["scenario"], rows["q1"]["planner"])
        analyst_page(browser, lab, study_id, answered, screenshots)
    finally:
        experimenter.close()
        console_context.close()
        tablet_context.close()


def first_trial(api: httpx.Client, study_id: int) -> int:
    trials = api.get(f"/api/studies/{study_id}/trials").json()
    return min(trials, key=lambda t: t["position"])["id"]


def answer_on_the_tablet(tablet: Page, screenshots: Path) -> None:
    sheet = tablet.locator("#sheet-screen")
    expect(sheet).to_be_visible()
    text = tablet.locator("body").inner_text()
    assert "Condition" not in text and not any(n in text for n in PLANNER_NAMES)
    expect(sheet.get_by_role("group")).to_have_count(5)  # a fieldset with a legend per item
    expect(sheet.get_by_role("radio")).to_have_count(25)
    expect(sheet.get_by_text("Strongly disagree").first).to_be_visible()
    box = sheet.locator("label.option").first.bounding_box()
    assert box["height"] >= 48 and box["width"] >= 48
    submit = tablet.get_by_role("button", name="Submit answers")
    for item, value in ANSWERS.items():
        expect(submit).to_be_disabled()
        tablet.locator(f'input[name="{item}"][value="{value}"]').check()
    tablet.locator('input[name="q5"][value="3"]').focus()
    tablet.keyboard.press("ArrowRight")  # a radio group moves with the arrow keys
    expect(tablet.locator('input[name="q5"][value="4"]')).to_be_checked()
    expect(submit).to_be_enabled()
    tablet.screenshot(path=screenshots / "tablet.png", full_page=True)
    tablet.set_viewport_size({"width": 800, "height": 1280})  # portrait: still every option
    expect(tablet.locator('input[name="q1"][value="5"]')).to_be_in_viewport(ratio=0.5)
    tablet.screenshot(path=screenshots / "tablet-portrait.png")
    tablet.set_viewport_size({"width": 1280, "height": 800})


def submit_offline_then_online(
    context: BrowserContext, tablet: Page, api: httpx.Client, trial_id: int
) -> None:
    context.set_offline(True)
    with thanked(tablet, "Thank you!"):
        tablet.get_by_role("button", name="Submit answers").dblclick()  # a double tap, offline
        expect(tablet.locator("#sheet-status")).to_contain_text("saved on this tablet")
        assert api.get(f"/api/trials/{trial_id}/responses").json() == []
        context.set_offline(False)
    stored = api.get(f"/api/trials/{trial_id}/responses").json()
    assert len(stored) == 1 and stored[0]["idempotency_key"].startswith("tab-")
    assert tablet.evaluate("localStorage.getItem('navstudy.tablet.sheet')") is None
    expect(tablet.get_by_role("heading", name="Thank you for taking part")).to_be_visible()


def engage_and_release_the_estop(console: Page) -> None:
    console.get_by_role("button", name="Emergency stop").click()
    expect(console.locator("#estop-result")).to_have_text(
        "E-stop engaged: confirmed by the runtime."
    )
    expect(console.locator("#robot-state")).to_have_text("E-stop latched")
    expect(console.locator("#safety")).to_contain_text("E-stop latched")
    console.get_by_role("button", name="Release e-stop").click()
    expect(console.locator("#estop-result")).to_have_text(
        "E-stop released: confirmed by the runtime."
    )


def arm_with_the_runtime_gone(console: Page, lab: Lab) -> None:
    lab.runtime.close()
    expect(console.locator("#robot-alive")).to_contain_text("Runtime not reachable")
    card = console.locator("#trial-card")
    expect(card.locator("#trial-heading")).to_have_text("Trial 2 of 8")
    card.get_by_role("button", name="Arm").click()
    message = card.locator("#trial-message")
    expect(message).to_contain_text("robot 'jackal1' is not reachable")
    expect(message).to_contain_text("Check that the runtime is running on the robot")
    expect(card.locator("#trial-state")).to_have_text("Scheduled")


def analyst_page(
    browser: Browser, lab: Lab, study_id: int, answered: tuple[str, str], screenshots: Path
) -> None:
    """Seven more participants answer every trial; the analyst, made a member by an admin,
    sees counts, figure, files."""
    answered_participants(lab.settings.database_url, study_id, count=7)
    with api_client(lab.url, "admin") as admin:
        added = admin.post(f"/api/studies/{study_id}/members", json={"username": "ana"})
        assert added.status_code == 201, added.text
    context = new_context(browser, lab, viewport={"width": 1280, "height": 1180})
    try:
        page = context.new_page()
        log_in_page(page, "ana")
        page.goto(f"/studies/{study_id}/analysis", timeout=ANALYSIS_MS)
        expect(page.get_by_text("57 questionnaire responses in all")).to_be_visible()
        figure = page.locator("#per-question-figure")
        expect(figure).to_be_visible()
        page.wait_for_function("document.getElementById('per-question-figure').naturalWidth > 0")
        page.screenshot(path=screenshots / "analyst.png")  # counts and figure
        # the selector applies at once (a script of /static: the page allows no inline handler)
        page.select_option("select[name=error_bar]", "sem")
        page.wait_for_url("**error_bar=sem**")
        expect(page.locator("select[name=error_bar]")).to_have_value("sem")
        files = f"/api/studies/{study_id}/analysis/files"
        for name, kind in (("per_question.svg", "image/svg+xml"), ("per_question.pdf", "pdf")):
            reply = page.request.get(f"{files}/{name}")
            assert reply.ok and kind in reply.headers["content-type"]
        body = page.request.get(f"/api/studies/{study_id}/analysis").json()
        assert body["responses"] == 1 + 7 * 8  # the browser's participant once, 7 seeded
        approaches = {"one_person": 1, "two_person": 3}
        assert {(c["scenario"], c["planner"]): c["responses"] for c in body["counts"]} == {
            (s, p): 7 * approaches[s] + ((s, p) == answered)
            for s in approaches
            for p in PLANNER_NAMES
        }
        assert {r["planner"] for r in body["summary"]} == set(PLANNER_NAMES)
    finally:
        context.close()


def test_forged_anonymous_and_wrong_role_requests_are_refused(
    browser: Browser, offline_lab: Lab
) -> None:
    lab = offline_lab
    experimenter = api_client(lab.url, "exp")
    created = experimenter.post("/api/studies", json={"template": "frontal-approach"}).json()
    participant = experimenter.post(
        f"/api/studies/{created['id']}/participants",
        json={"consent_given": True, "consent_form_version": "1.0"},
    ).json()
    partner = experimenter.post(
        f"/api/studies/{created['id']}/participants",
        json={"consent_given": True, "consent_form_version": "1.0"},
    ).json()
    experimenter.post(f"/api/participants/{participant['id']}/sessions")
    trial_id = first_trial(experimenter, created["id"])
    experimenter.close()
    exp_context, ana_context = new_context(browser, lab), new_context(browser, lab)
    try:
        page = exp_context.new_page()
        log_in_page(page, "exp")
        arm = f"/api/trials/{trial_id}/arm"
        no_token = page.request.post(arm, data={})
        assert no_token.status == 403 and "security token" in no_token.json()["detail"]
        forged = page.request.post(arm, data={}, headers={"X-CSRF-Token": "forged"})
        assert forged.status == 403
        forged_form = page.request.post("/studies", form={"source": "template"})
        assert forged_form.status == 403
        anonymous = httpx.post(f"{lab.url}{arm}", json={})
        assert anonymous.status_code == 401

        analyst = ana_context.new_page()
        log_in_page(analyst, "ana")
        csrf = analyst.locator('meta[name="csrf-token"]').get_attribute("content")
        refused = analyst.request.post(arm, data={}, headers={"X-CSRF-Token": csrf})
        assert refused.status == 403 and "analyst" in refused.json()["detail"]
        expect(analyst.get_by_role("button", name="Emergency stop")).to_have_count(0)

        page.goto(f"/participants/{participant['id']}/run")
        expect(page.locator("#robot-alive")).to_contain_text("Robot link disabled")
        page.get_by_label("Second participant").select_option(partner["code"])  # two people
        page.get_by_role("button", name="Arm").click()
        expect(page.locator("#trial-ack")).to_contain_text("Armed without a robot link")
        # Enable and click in one step: a refresh in between (the event stream hears the arm)
        # would disable the button again before a separate click.
        page.get_by_role("button", name="Arm").evaluate("b => { b.disabled = false; b.click(); }")
        expect(page.locator("#trial-message")).to_contain_text("cannot arm a trial that is armed")
        page.get_by_role("button", name="Abort trial").click()
        expect(page.locator("#trial-message")).to_contain_text("Type the reason for aborting")
        page.get_by_label("Abort reason").fill("participant felt unwell")
        page.get_by_role("button", name="Abort trial").click()
        expect(page.locator("#schedule tr").first).to_contain_text("Aborted")
        expect(page.locator("#trial-heading")).to_have_text(re.compile(r"^Trial 2 of"))
        page.get_by_role("button", name="Ask for the rating of trial 1").click()
        expect(page.locator("#schedule tr").first).to_contain_text("Waiting for the questionnaire")
        page.get_by_role("button", name="Emergency stop").click()
        expect(page.locator("#estop-result")).to_contain_text("NOT confirmed")
    finally:
        exp_context.close()
        ana_context.close()
