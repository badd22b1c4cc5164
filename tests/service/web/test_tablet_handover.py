"""The tablet in a real headless Chromium at a tablet's size and touch (820x1180): a two-person
trial's handover by label (in English and in German), late ratings worded for their walk, the
offline message in view; and the console after a logout, where Back must show nothing of a
participant (#14).

The experimenter's side is driven through the API (the console's own pages have their tests);
what is asserted is what a participant or a passer-by sees.
"""

from __future__ import annotations

import re
from pathlib import Path

import httpx
from playwright.sync_api import Browser, BrowserContext, Page, Route, expect

from testkit.study_http import ok
from testkit.study_steps import ANSWERS, CONSENT
from tests.service.web.lab import (
    WAIT_MS,
    Lab,
    hold_first,
    labelled_study,
    log_in_page,
    new_context,
    paired_tablet,
    run,
    thanked,
    trial_of,
)

WAITING = "Thank you for taking part"


def answer_sheet(tablet: Page, submit: str = "Submit answers") -> None:
    for item, value in ANSWERS.items():
        tablet.locator(f'input[name="{item}"][value="{value}"]').tap()
    tablet.get_by_role("button", name=submit).tap()


def font_px(page: Page, selector: str) -> float:
    return page.locator(selector).evaluate("e => parseFloat(getComputedStyle(e).fontSize)")


def test_a_two_person_trial_hands_the_tablet_over_by_label(
    exp: httpx.Client, tablet_context: BrowserContext, screenshots: Path
) -> None:
    _, (anna, blue), session_id = labelled_study(exp, "Anna", "Person in blue")
    tablet = paired_tablet(tablet_context, exp, session_id, WAITING)
    trial = trial_of(exp, anna, "one_side")
    run(exp, trial, blue, "start", "complete")

    whose = tablet.locator("#sheet-who")
    expect(whose).to_have_text("This sheet is for Anna")
    assert font_px(tablet, "#sheet-who-name") >= 36  # large type, read at arm's length
    expect(tablet.locator("#sheet-prompt")).to_have_text(
        "Please rate each statement about the walk you just did."
    )
    answer_sheet(tablet)

    handover = tablet.locator("#handover-screen")
    expect(
        handover.get_by_role("heading", name="Please pass the tablet to the other participant")
    ).to_be_visible()
    expect(handover).to_contain_text("Thank you, Anna: your answers are saved.")
    expect(handover.locator("#handover-name")).to_have_text("Person in blue")
    assert font_px(tablet, "#handover-name") >= 36
    page_text = tablet.locator("body").inner_text()
    assert anna["code"] not in page_text and blue["code"] not in page_text
    tablet.screenshot(path=screenshots / "tablet_handover.png")  # docs/screenshots has a copy

    tablet.reload()  # the handover survives a reload: it is not the sheet of the one who left
    expect(handover.locator("#handover-name")).to_have_text("Person in blue")
    tablet.get_by_role("button", name="I am Person in blue: show my questions").tap()
    expect(whose).to_have_text("This sheet is for Person in blue")
    expect(whose).to_be_in_viewport()
    assert tablet.locator('#items input[type="radio"]:checked').count() == 0  # a fresh sheet
    with thanked(tablet, "Thank you!"):
        answer_sheet(tablet)

    stored = ok(exp.get(f"/api/trials/{trial['id']}/responses"))
    assert sorted(r["participant"] for r in stored) == sorted([anna["code"], blue["code"]])
    assert ok(exp.get(f"/api/trials/{trial['id']}"))["state"] == "responded"

    # The next two-person walk starts with Anna again: the tablet asks for it back, by label.
    waiting = tablet.get_by_role("heading", name="Thank you for taking part")
    expect(waiting).to_be_visible(timeout=WAIT_MS)  # after the thanks
    run(exp, trial_of(exp, anna, "direct"), blue, "start", "complete")
    expect(handover.locator("#handover-name")).to_have_text("Anna")
    expect(handover.locator("#handover-thanks")).to_be_hidden()


def test_a_german_pair_is_handed_over_in_german(
    exp: httpx.Client, tablet_context: BrowserContext
) -> None:
    """Everything the tablet says to two German participants is German: the sentence naming
    the walk, whose sheet it is, the handover, and the place of one without a label."""
    body = {"template": "frontal-approach", "overrides": {"languages": ["en", "de"]}}
    study = ok(exp.post("/api/studies", json=body), 201)
    path = f"/api/studies/{study['id']}/participants"
    anna = ok(exp.post(path, json={**CONSENT, "label": "Anna", "language": "de"}), 201)
    other = ok(exp.post(path, json={**CONSENT, "language": "de"}), 201)
    session = ok(exp.post(f"/api/participants/{anna['id']}/sessions"), 201)
    tablet = paired_tablet(tablet_context, exp, session["id"])
    run(exp, trial_of(exp, anna, "one_side"), other, "start", "complete")
    expect(tablet.locator("#sheet-who")).to_have_text("Dieser Bogen ist für Anna")
    expect(tablet.locator("#sheet-prompt")).to_have_text(
        "Bitte bewerten Sie jede Aussage über den Durchgang, den Sie gerade gelaufen sind."
    )
    expect(tablet.locator('fieldset[data-item="q1"] legend')).to_contain_text(
        "Der Roboter ist mir ausgewichen."
    )
    answer_sheet(tablet, "Antworten absenden")
    handover = tablet.locator("#handover-screen")
    expect(
        handover.get_by_role(
            "heading", name="Bitte geben Sie das Tablet an die andere Person weiter"
        )
    ).to_be_visible()
    expect(handover.locator("#handover-thanks")).to_have_text(
        "Danke, Anna: Ihre Antworten sind gespeichert."
    )
    tablet.get_by_role("button", name="Ich bin Person 2: meine Fragen zeigen").tap()
    expect(tablet.locator("#sheet-who")).to_have_text("Dieser Bogen ist für Person 2")
    with thanked(tablet, "Vielen Dank!"):
        answer_sheet(tablet, "Antworten absenden")


def test_participants_without_labels_are_named_by_their_place_in_the_trial(
    exp: httpx.Client, tablet_context: BrowserContext
) -> None:
    _, (owner, partner), session_id = labelled_study(exp, None, None)
    tablet = paired_tablet(tablet_context, exp, session_id, WAITING)
    run(exp, trial_of(exp, owner, "diverge"), partner, "start", "complete")
    expect(tablet.locator("#sheet-who")).to_have_text("This sheet is for Participant 1")
    answer_sheet(tablet)
    expect(tablet.locator("#handover-name")).to_have_text("Participant 2")
    expect(tablet.locator("#handover-thanks")).to_have_text(
        "Thank you, Participant 1: your answers are saved."
    )
    assert owner["code"] not in tablet.locator("body").inner_text()


def test_a_late_rating_names_the_walk_it_rates(
    exp: httpx.Client, tablet_context: BrowserContext
) -> None:
    study, (owner,), session_id = labelled_study(exp, None)
    codes = {p["name"]: p["code"] for p in study["planners"]}
    tablet = paired_tablet(tablet_context, exp, session_id, WAITING)
    trial = trial_of(exp, owner, "frontal")
    run(exp, trial, None, "start", "abort", "request-response")
    prompt = tablet.locator("#sheet-prompt")
    expect(prompt).to_have_text(
        f"Please rate each statement about the walk with condition {codes[trial['planner']]}, "
        "one person walking straight towards the robot."
    )
    expect(tablet.locator("#sheet-screen")).not_to_contain_text("the walk you just did")
    expect(tablet.locator("#sheet-who")).to_be_hidden()  # one person: nobody to tell apart


def test_the_offline_message_is_in_view_where_submit_was_tapped(
    exp: httpx.Client, tablet_context: BrowserContext
) -> None:
    _, (owner,), session_id = labelled_study(exp, None)
    tablet = paired_tablet(tablet_context, exp, session_id, WAITING)
    run(exp, trial_of(exp, owner, "frontal"), None, "start", "complete")
    for item, value in ANSWERS.items():
        tablet.locator(f'input[name="{item}"][value="{value}"]').tap()
    tablet.evaluate("window.scrollTo(0, document.documentElement.scrollHeight)")
    tablet_context.set_offline(True)
    with thanked(tablet, "Thank you!"):
        tablet.get_by_role("button", name="Submit answers").tap()
        status = tablet.locator("#sheet-status")
        expect(status).to_contain_text("saved on this tablet")
        expect(status).to_be_in_viewport()
        tablet.evaluate("window.scrollTo(0, 0)")  # wherever the participant scrolls
        expect(status).to_be_in_viewport()
        tablet_context.set_offline(False)


def test_a_poll_answered_across_a_send_is_dropped_and_the_thanks_shown(
    exp: httpx.Client, tablet_context: BrowserContext
) -> None:
    """A poll asked while the sheet is shown and answered once the sheet is stored says
    "waiting": taken as current, it put the waiting screen over the send and the participant was
    never thanked (seen in CI on two loaded cores). The network is timed here so that the stale
    answer arrives before the send's own."""
    _, (owner,), session_id = labelled_study(exp, None)
    tablet = paired_tablet(tablet_context, exp, session_id, WAITING)
    trial = trial_of(exp, owner, "frontal")
    run(exp, trial, None, "start", "complete")
    expect(tablet.locator("#sheet-screen")).to_be_visible()
    held = hold_first(tablet, "**/api/tablet/forms/next")
    stale = held()  # the next poll, asked while the sheet is shown

    def answer_the_poll_first(route: Route) -> None:
        stored = route.fetch()  # the sheet is stored now
        stale.fulfill(response=stale.fetch())  # asked before the send: "waiting"
        route.fulfill(response=stored)

    tablet.route("**/api/trials/*/responses", answer_the_poll_first)
    with thanked(tablet, "Thank you!"):
        answer_sheet(tablet)
    expect(tablet.get_by_role("heading", name=WAITING)).to_be_visible(timeout=WAIT_MS)
    assert len(ok(exp.get(f"/api/trials/{trial['id']}/responses"))) == 1


def test_after_logout_back_shows_nothing_of_a_participant(
    browser: Browser, offline_lab: Lab, exp: httpx.Client
) -> None:
    _, (owner,), _ = labelled_study(exp, "Anna")
    context = new_context(browser, offline_lab)
    try:
        page = context.new_page()
        log_in_page(page, "exp")
        page.goto(f"/participants/{owner['id']}/run")
        expect(page.locator("main")).to_contain_text(owner["code"])
        page.get_by_role("button", name="Log out").click()
        expect(page).to_have_url(re.compile(r"/login"))
        page.go_back()
        expect(page).to_have_url(re.compile(r"/login\?next="))
        expect(page.get_by_label("Username")).to_be_visible()
        assert owner["code"] not in page.content()
    finally:
        context.close()


def test_the_favicon_is_linked_and_served(tablet_context: BrowserContext) -> None:
    page = tablet_context.new_page()
    page.goto("/tablet")
    href = page.locator('link[rel="icon"]').get_attribute("href")
    reply = page.request.get(href)
    assert reply.status == 200 and reply.headers["content-type"].startswith("image/svg+xml")
