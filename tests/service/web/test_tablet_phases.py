"""The tablet page through every phase in a real headless Chromium at a tablet's size and touch:
a German participant answers the pre-study form, both per-trial instruments after each walk and
the post-study ranking and comment, in German, with the network cut once and a reload midway;
the one-item-at-a-time mode with its progress, keyboard and resume; and every item kind the
page renders (a 0-100 slider, multiple choice and a three-way ranking among them) sent as the
instrument accepts it; and issue #16's protocol from the console's enrolment form to the
analyst page's downloads.

Outside that last test the experimenter's side is driven through the API (the console's pages
have their tests); what is asserted is what the participant sees and what the service stored,
once.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import httpx
from playwright.sync_api import BrowserContext, Locator, Page, Route, expect

from questionnaires import Instrument, available_instruments, load_instrument, parse_instrument
from service.answer_sheets import WORDING
from testkit.study_http import ok
from testkit.study_steps import CONSENT
from tests.service.test_phases import DEMOGRAPHICS, PHASED, POST_STUDY_COMMENT
from tests.service.web.lab import (
    ANALYSIS_MS,
    WAIT_MS,
    Lab,
    api_client,
    csv_rows,
    log_in_page,
    new_context,
    paired_tablet,
    run,
    thanked,
)

COMFORT = "Wie wohl haben Sie sich insgesamt gefühlt, als Sie in der Nähe des Roboters gingen?"
REASONS = {"speed": "Wie schnell er sich bewegte", "giving-way": "Ob er mir ausgewichen ist"}
"""The post-study reasons ticked, by code and German label."""

FORMS_CSV = [
    *(
        ("pre_study", item, "single_choice", "", choice)
        for item, choice in DEMOGRAPHICS.items()
        if item != "gender-self-description"
    ),
    *(("post_study", "ranking-reasons", "multiple_choice", "", code) for code in REASONS),
    ("post_study", "overall-comfort", "rating", "97", ""),
]
"""forms.csv as (phase, item, kind, raw, choice): every choice and the 0-100 rating, once."""


def form_rows(rows: list[dict[str, str]]) -> list[tuple[str, ...]]:
    return [(r["phase"], r["item"], r["kind"], r["raw"], r["choice"]) for r in rows]


def sitting(exp: httpx.Client, protocol: dict[str, Any], **enrolment: Any) -> tuple[dict, int]:
    """A study of ``protocol``, a participant enrolled with ``enrolment`` and their session."""
    study = ok(exp.post("/api/studies", json={"protocol": protocol}), 201)
    path = f"/api/studies/{study['id']}/participants"
    participant = ok(exp.post(path, json={**CONSENT, **enrolment}), 201)
    session = ok(exp.post(f"/api/participants/{participant['id']}/sessions"), 201)
    return participant, session["id"]


def ratings(instrument_id: str, shift: int) -> dict[str, int]:
    """A rating of every item of the instrument on its scale, different for each ``shift``."""
    instrument = load_instrument(instrument_id)
    low, high = instrument.scale.min, instrument.scale.max
    return {
        item.id: low + (index + shift) % (high - low + 1)
        for index, item in enumerate(instrument.items)
    }


def rate(tablet: Page, answers: dict[str, int]) -> None:
    for item, value in answers.items():
        tablet.locator(f'fieldset[data-item="{item}"] input[value="{value}"]').check()


def submit(tablet: Page, name: str) -> None:
    button = tablet.get_by_role("button", name=name)
    expect(button).to_be_enabled()
    button.tap()


def answer_the_demographics_in_german(tablet: Page) -> None:
    expect(tablet.locator("html")).to_have_attribute("lang", "de")
    expect(tablet.locator("#sheet-title")).to_have_text("Angaben zu Ihrer Person")
    expect(tablet.locator("#sheet-hint")).to_have_text("Noch 4 Fragen zu beantworten.")
    expect(tablet.get_by_role("button", name="Antworten absenden")).to_be_disabled()
    tablet.get_by_role("radio", name="25-34 Jahre").check()
    tablet.get_by_role("radio", name="Ich beschreibe mich selbst (unten)").check()
    described = tablet.locator('textarea[name="gender-self-description"]')
    expect(described).to_have_attribute("maxlength", "100")  # the instrument's bound
    described.fill(DEMOGRAPHICS["gender-self-description"])
    tablet.get_by_role("radio", name="Links").check()
    tablet.reload()  # the draft survives a reload: the same sheet, its answers kept
    expect(tablet.get_by_role("radio", name="Links")).to_be_checked()
    expect(described).to_have_value(DEMOGRAPHICS["gender-self-description"])
    tablet.get_by_role("radio", name="Ein- oder wenige Male").check()
    expect(tablet.locator("#sheet-hint")).to_contain_text("Alles beantwortet")
    with thanked(tablet, "Vielen Dank!"):
        submit(tablet, "Antworten absenden")
    waiting = tablet.get_by_role("heading", name="Vielen Dank für Ihre Teilnahme")
    expect(waiting).to_be_visible(timeout=WAIT_MS)  # after the thanks


def answer_a_walk(
    tablet: Page, context: BrowserContext, shift: int, screenshots: Path, *, cut_the_network: bool
) -> None:
    """Both per-trial sheets of the walk just done: RoSAS, then Godspeed (submitted offline
    first, and pictured, when ``cut_the_network``)."""
    expect(tablet.locator("#sheet-title")).to_have_text("Wie hat sich der Roboter verhalten?")
    expect(tablet.locator("#sheet-prompt")).to_have_text(
        "Bitte bewerten Sie jede Aussage über den Durchgang, den Sie gerade gelaufen sind."
    )
    expect(tablet.locator("#sheet-instructions")).to_contain_text("Wie eng verbinden Sie")
    expect(tablet.locator('fieldset[data-item="feeling"] legend')).to_contain_text("Fühlend")
    rate(tablet, ratings("rosas", shift))
    submit(tablet, "Antworten absenden")
    godspeed = tablet.locator('fieldset[data-item="anthropomorphism-1"]')
    expect(godspeed.locator(".anchor-low")).to_have_text("Unecht")  # a differential's anchors
    expect(godspeed.locator(".anchor-high")).to_have_text("Natürlich")
    expect(godspeed.get_by_role("radio")).to_have_count(5)
    if cut_the_network:
        tablet.screenshot(path=screenshots / "tablet-godspeed-de.png")
    rate(tablet, ratings("godspeed", shift))
    if cut_the_network:
        context.set_offline(True)
    submit(tablet, "Antworten absenden")
    if cut_the_network:
        expect(tablet.locator("#sheet-status")).to_contain_text("auf diesem Tablet gespeichert")
        context.set_offline(False)


def rank_and_comment(tablet: Page, screenshots: Path | None) -> None:
    """The post-study form: B before A, ordered by tapping and then with the keyboard, two
    reasons ticked, the overall comfort set to 97 by keyboard, and a comment typed key by
    key."""
    expect(tablet.locator("#sheet-title")).to_have_text("Nach der Studie")
    pool = tablet.locator(".pool")
    pool.get_by_role("button", name="Bedingung A").tap()
    pool.get_by_role("button", name="Bedingung B").tap()
    expect(tablet.locator(".ranked .rank-label")).to_have_text(["Bedingung A", "Bedingung B"])
    tablet.get_by_role("button", name="Bedingung B nach oben").focus()
    tablet.keyboard.press("Enter")
    expect(tablet.locator(".ranked .rank-label")).to_have_text(["Bedingung B", "Bedingung A"])
    for label in REASONS.values():
        tablet.get_by_role("checkbox", name=label).tap()
    slider = tablet.get_by_role("slider", name=COMFORT)
    slider.focus()
    tablet.keyboard.press("End")
    for _ in range(3):
        tablet.keyboard.press("ArrowLeft")
    expect(tablet.locator('fieldset[data-item="overall-comfort"] output')).to_have_text(
        "97 von 100"
    )
    comment = tablet.locator('textarea[name="comment"]')
    comment.press_sequentially(POST_STUDY_COMMENT)
    expect(tablet.locator(".free-text .count")).to_have_text(
        f"{len(POST_STUDY_COMMENT)} von 2000 Zeichen"
    )
    if screenshots is not None:
        tablet.screenshot(path=screenshots / "tablet-post-study-de.png")
    submit(tablet, "Antworten absenden")
    expect(tablet.get_by_role("heading", name="Das war die letzte Frage")).to_be_visible()


def test_a_german_participant_answers_every_phase_once(
    exp: httpx.Client, tablet_context: BrowserContext, screenshots: Path
) -> None:
    participant, session_id = sitting(exp, PHASED, language="de")
    tablet = paired_tablet(tablet_context, exp, session_id)
    answer_the_demographics_in_german(tablet)
    schedule = ok(exp.get(f"/api/participants/{participant['id']}/schedule"))
    for shift, trial in enumerate(schedule):
        run(exp, trial, None, "start", "complete")
        answer_a_walk(tablet, tablet_context, shift, screenshots, cut_the_network=shift == 0)
    rank_and_comment(tablet, screenshots)

    for shift, trial in enumerate(schedule):
        sheets = ok(exp.get(f"/api/trials/{trial['id']}/responses"))
        assert [(s["instrument"], s["language"]) for s in sheets] == [
            ("rosas", "de"),
            ("godspeed", "de"),
        ]
        for sheet in sheets:
            given = {i["item"]: i["raw"] for i in sheet["items"]}
            assert given == ratings(sheet["instrument"], shift)
    forms = ok(exp.get(f"/api/participants/{participant['id']}/forms"))
    assert [(f["phase"], f["language"]) for f in forms] == [
        ("pre_study", "de"),
        ("post_study", "de"),
    ]
    assert {a["item"]: a["value"] for a in forms[0]["other_answers"]} == {
        **DEMOGRAPHICS,
        "gender-self-description": DEMOGRAPHICS["gender-self-description"].strip(),
    }
    assert forms[1]["other_answers"] == [
        {"item": "condition-ranking", "kind": "ranking", "value": ["B", "A"]},
        {"item": "ranking-reasons", "kind": "multiple_choice", "value": list(REASONS)},
        {"item": "comment", "kind": "free_text", "value": POST_STUDY_COMMENT},
    ]
    assert [(i["item"], i["raw"]) for i in forms[1]["items"]] == [("overall-comfort", 97)]

    study_id = participant["study_id"]
    assert form_rows(csv_rows(exp.get(f"/api/studies/{study_id}/forms.csv").text)) == FORMS_CSV
    texts = csv_rows(exp.get(f"/api/studies/{study_id}/free_text.csv").text)
    assert [(r["item"], r["text"], r["language"]) for r in texts] == [
        ("gender-self-description", "in meinen eigenen Worten", "de"),
        ("comment", POST_STUDY_COMMENT, "de"),
    ]
    ranks = csv_rows(exp.get(f"/api/studies/{study_id}/rankings.csv").text)
    assert [(r["rank"], r["label"], r["planner"]) for r in ranks] == [
        ("1", "B", "move_base"),
        ("2", "A", "multimodal"),
    ]


def test_one_item_at_a_time_shows_progress_works_by_keyboard_and_resumes(
    exp: httpx.Client, tablet_context: BrowserContext
) -> None:
    protocol = {**PHASED, "slug": "one-by-one", "tablet": {"one_item_at_a_time": True}}
    participant, session_id = sitting(exp, protocol)
    tablet = paired_tablet(tablet_context, exp, session_id)
    progress, items = tablet.locator("#sheet-progress"), tablet.locator("#items fieldset")
    expect(progress).to_have_text("1 of 5")
    expect(items.and_(tablet.locator(":visible"))).to_have_count(1)
    expect(tablet.get_by_role("button", name="Next")).to_be_disabled()
    expect(tablet.get_by_role("button", name="Submit answers")).to_be_hidden()

    tablet.get_by_role("radio", name="18-24").focus()
    tablet.keyboard.press("Space")  # a radio is chosen with the keyboard alone
    tablet.keyboard.press("ArrowDown")  # and moves with the arrow keys
    expect(tablet.get_by_role("radio", name="25-34")).to_be_checked()
    tablet.keyboard.press("Tab")  # Back is disabled on the first item: Next is the next stop
    expect(tablet.get_by_role("button", name="Next")).to_be_focused()
    tablet.keyboard.press("Enter")
    expect(progress).to_have_text("2 of 5")
    tablet.get_by_role("radio", name="Prefer not to say").check()
    tablet.get_by_role("button", name="Next").tap()
    expect(progress).to_have_text("3 of 5")  # optional: Next needs no answer
    expect(tablet.get_by_role("button", name="Next")).to_be_enabled()
    tablet.get_by_role("button", name="Back").tap()
    expect(progress).to_have_text("2 of 5")
    expect(tablet.get_by_role("radio", name="Prefer not to say")).to_be_checked()
    tablet.get_by_role("button", name="Next").tap()
    tablet.get_by_role("button", name="Next").tap()
    tablet.get_by_role("radio", name="Right").check()
    tablet.reload()  # resumes on the item where it was, with the answers
    expect(progress).to_have_text("4 of 5")
    expect(tablet.get_by_role("radio", name="Right")).to_be_checked()
    tablet.get_by_role("button", name="Next").tap()
    expect(progress).to_have_text("5 of 5")
    expect(tablet.get_by_role("button", name="Next")).to_be_hidden()
    tablet.get_by_role("radio", name="Never").check()
    submit(tablet, "Submit answers")

    schedule = ok(exp.get(f"/api/participants/{participant['id']}/schedule"))
    run(exp, schedule[0], None, "start", "complete")
    expect(progress).to_have_text("1 of 18")
    forms = ok(exp.get(f"/api/participants/{participant['id']}/forms"))
    assert {a["item"]: a["value"] for a in forms[0]["other_answers"]} == {
        "age": "25-34",
        "gender": "not-said",
        "handedness": "right",
        "robot-experience": "never",
    }


TABLET_JS = Path(__file__).resolve().parents[3] / "service" / "web" / "static" / "tablet.js"


def test_the_tablet_and_the_service_word_every_shipped_language_alike() -> None:
    """Each language a shipped instrument offers has the tablet's own words (tablet.js's TEXT,
    every key of the English table) and the service's sentences (answer_sheets.WORDING): a
    participant never meets a hint in another language, nor an ``undefined``."""
    script = TABLET_JS.read_text()
    table = script[script.index("const TEXT = {") : script.index("\n  };\n")]
    blocks = dict(re.findall(r"\n    (\w+): \{(.*?)\n    \},", table, flags=re.S))
    keys = {lang: set(re.findall(r"\n      (\w+):", block)) for lang, block in blocks.items()}
    offered = {lang for i in available_instruments() for lang in load_instrument(i).languages}
    assert offered <= set(keys) and offered <= set(WORDING)
    assert len(keys["en"]) > 40
    assert all(words == keys["en"] for words in keys.values())


EVERY_KIND: dict[str, Any] = {
    "id": "every-kind",
    "version": "1.0",
    "title": "Every kind",
    "scale": {"min": 1, "max": 5, "labels": {1: "Not at all", 5: "Very"}},
    "items": [
        {"id": "calm", "text": "The robot was calm."},
        {"id": "warm", "kind": "semantic_differential", "anchors": {"low": "Cold", "high": "Warm"}},
        {
            "id": "comfort",
            "kind": "visual_analogue",
            "text": "How comfortable were you?",
            "anchors": {"low": "Not at all", "high": "Completely"},
        },
        {
            "id": "seen",
            "kind": "multiple_choice",
            "text": "What did you notice?",
            "options": [
                {"code": "lights", "label": "Its lights"},
                {"code": "sound", "label": "Its sound"},
                {"code": "speed", "label": "Its speed"},
            ],
        },
        {
            "id": "again",
            "kind": "single_choice",
            "text": "Would you walk past it again?",
            "options": [{"code": "yes", "label": "Yes"}, {"code": "no", "label": "No"}],
        },
        {"id": "note", "kind": "free_text", "required": False, "text": "Anything else?"},
        {"id": "order", "kind": "ranking", "text": "Order the conditions.", "rank": "conditions"},
    ],
}
CONDITIONS = ["A", "B", "C"]


def served_form(instrument: Instrument) -> dict[str, Any]:
    """The body the service would send for ``instrument`` as a pre-study form."""
    return {
        "state": "form",
        "session_id": 1,
        "phase": "pre_study",
        "respondent": "P-TEST1",
        "respondent_label": "Participant 1",
        "language": "en",
        "trial_id": None,
        "two_person": False,
        "prompt": None,
        "conditions": CONDITIONS,
        "submit_path": "/api/tablet/forms",
        "one_item_at_a_time": False,
        "instrument": instrument.to_dict("en"),
    }


def scripted_tablet(context: BrowserContext, instrument: Instrument) -> tuple[Page, list[dict]]:
    """The tablet page against a scripted service (its routes answered here): it is offered
    ``instrument`` as a pre-study form until it sends one, then ``done``; the bodies it sent."""
    sent: list[dict[str, Any]] = []

    def next_form(route: Route) -> None:
        body = {"state": "done", "session_id": 1, "language": "en"} if sent else None
        route.fulfill(json=body or served_form(instrument))

    def stored(route: Route) -> None:
        sent.append(json.loads(route.request.post_data or "{}"))
        route.fulfill(status=201, json={"id": 1})

    tablet = context.new_page()
    tablet.route("**/api/tablet/forms/next", next_form)
    tablet.route("**/api/tablet/forms", stored)
    tablet.add_init_script("localStorage.setItem('navstudy.tablet.token', 'scripted')")
    tablet.goto("/tablet")
    return tablet, sent


def set_the_slider(tablet: Page, hint: Locator) -> None:
    """The 0-100 item: no answer at rest, one after a tap where it rests, 97 by keyboard."""
    slider = tablet.get_by_role("slider", name="How comfortable were you?")
    expect(slider).to_have_attribute(
        "aria-valuetext", "Not answered yet: tap the line or use the arrow keys."
    )
    expect(hint).to_have_text("4 questions still to answer.")  # a slider at rest is no answer
    box = slider.bounding_box()
    assert box is not None
    slider.tap(position={"x": box["width"] / 2, "y": box["height"] / 2})  # where it rests
    expect(tablet.locator('fieldset[data-item="comfort"] output')).to_have_text(
        re.compile(r"^\d+ of 100$")
    )
    expect(hint).to_have_text("3 questions still to answer.")  # a tap sets it, even there
    slider.focus()
    tablet.keyboard.press("End")
    for _ in range(3):
        tablet.keyboard.press("ArrowLeft")
    expect(tablet.locator('fieldset[data-item="comfort"] output')).to_have_text("97 of 100")
    expect(hint).to_have_text("3 questions still to answer.")


def test_every_item_kind_is_answered_and_sent_as_its_instrument_accepts(
    tablet_context: BrowserContext, screenshots: Path
) -> None:
    """A form with every kind, a slider set by a tap where it rests and then by keyboard, and
    the answers sent checked by the instrument."""
    instrument = parse_instrument(EVERY_KIND)
    tablet, sent = scripted_tablet(tablet_context, instrument)
    hint = tablet.locator("#sheet-hint")
    expect(hint).to_have_text("6 questions still to answer.")  # the comment is optional
    expect(tablet.locator('fieldset[data-item="note"] legend')).to_contain_text("(optional)")

    tablet.locator('fieldset[data-item="calm"] input[value="4"]').check()
    tablet.locator('fieldset[data-item="warm"] input[value="2"]').check()
    set_the_slider(tablet, hint)
    tablet.get_by_role("checkbox", name="Its speed").check()
    tablet.get_by_role("checkbox", name="Its lights").check()
    tablet.get_by_role("radio", name="No", exact=True).check()
    pool = tablet.locator(".pool")
    for label in ("C", "A", "B"):
        pool.get_by_role("button", name=f"Condition {label}").tap()
    tablet.get_by_role("button", name="Condition B up").focus()  # by keyboard
    tablet.keyboard.press("Enter")
    expect(tablet.locator(".ranked .rank-label")).to_have_text(
        ["Condition C", "Condition B", "Condition A"]
    )
    tablet.screenshot(path=screenshots / "tablet-every-kind.png", full_page=True)
    submit(tablet, "Submit answers")
    expect(tablet.get_by_role("heading", name="That was the last question")).to_be_visible()

    (body,) = sent
    answers = {
        "calm": 4,
        "warm": 2,
        "comfort": 97,
        "seen": ["lights", "speed"],
        "again": "no",
        "order": ["C", "B", "A"],
    }
    assert body["answers"] == answers  # the blank optional comment is left out
    assert (body["phase"], body["instrument"]) == ("pre_study", "every-kind")
    assert body["idempotency_key"].startswith("tab-")
    coded = instrument.respond(body["answers"], CONDITIONS)  # what the service would store
    assert {item: a.raw for item, a in coded.answers.items()} == {
        **answers,
        "seen": ("lights", "speed"),
        "note": None,
        "order": ("C", "B", "A"),
    }


ISSUE_16: dict[str, Any] = {
    **PHASED,
    "slug": "paper-and-rosas",
    "per_trial": ["pirk2022-social-navigation", "rosas"],
}
"""The protocol issue #16 is done with: the paper's items and RoSAS after each walk, the
demographics before, the ranking and comment after, in English and German."""


def enrol_in_the_console(console: Page, study_id: int) -> str:
    """Enrol a German participant through the study page's form; their code."""
    console.goto(f"/studies/{study_id}")
    language = console.get_by_label("Language of the forms")
    expect(language).to_have_value("en")  # the study's first language is the default
    expect(language.locator("option")).to_have_text(["English (en)", "German (de)"])
    language.select_option("de")
    console.get_by_label("The participant has read and signed the consent form").check()
    console.get_by_role("button", name="Enrol").click()
    notice = console.get_by_text(re.compile(r"Enrolled P-\w+"))
    expect(notice).to_be_visible()
    code = re.search(r"P-\w+", notice.inner_text())
    assert code is not None
    row = console.locator(f'tr[data-code="{code.group(0)}"]')
    expect(row.locator("td.language")).to_have_text("German")
    return code.group(0)


def pair_from_the_runner(console: Page, code: str, tablet: Page) -> None:
    """Open the participant's session from the study page and pair the tablet with the code
    the runner shows."""
    console.locator(f'tr[data-code="{code}"]').get_by_role("button", name="Run session").click()
    console.get_by_role("button", name="Pair a tablet").click()
    pairing_code = console.locator("#pair-code")
    expect(pairing_code).to_have_text(re.compile(r"^[A-Z0-9]{6}$"))
    tablet.goto("/tablet")
    tablet.get_by_label("Pairing code").fill(pairing_code.inner_text())
    tablet.get_by_role("button", name="Connect").click()
    expect(tablet.locator("#pair-screen")).to_be_hidden()


def downloads(analyst: Page, study_id: int) -> dict[str, str]:
    """The analyst page's data downloads, fetched through its links as the analyst: name to
    body."""
    analyst.goto(f"/studies/{study_id}/analysis", timeout=ANALYSIS_MS)
    links = analyst.locator("#data-files a")
    expect(links).to_have_count(6)
    fetched = {}
    for href in links.evaluate_all("links => links.map(a => a.getAttribute('href'))"):
        reply = analyst.request.get(href)
        assert reply.status == 200, (href, reply.text())
        fetched[href.rsplit("/", 1)[-1]] = reply.text()
    return fetched


def analysed(analyst: Page, instrument: str) -> list[dict[str, str]]:
    """The summary of ``instrument``'s analysis, chosen with the page's instrument selector."""
    selector = analyst.get_by_label("Instrument")
    if selector.input_value() != instrument:
        with analyst.expect_navigation(url=f"**instrument={instrument}**", timeout=ANALYSIS_MS):
            selector.select_option(instrument)
    expect(selector).to_have_value(instrument)
    summary = analyst.locator("#analysis-files a", has_text=re.compile(r"^summary\.csv$"))
    reply = analyst.request.get(summary.get_attribute("href") or "")
    assert reply.status == 200, reply.text()
    return csv_rows(reply.text())


def the_downloads_hold_the_answers(
    files: dict[str, str],
    summaries: dict[str, list[dict[str, str]]],
    schedule: list[dict],
    code: str,
) -> None:
    """Each download holds exactly what participant ``code`` answered on the tablet, once."""
    tidy = csv_rows(files["export.csv"])
    expected = {
        (trial["id"], instrument, item): str(value)
        for shift, trial in enumerate(schedule)
        for instrument in ISSUE_16["per_trial"]
        for item, value in ratings(instrument, shift).items()
    }
    assert {(int(r["trial"]), r["instrument"], r["item"]): r["raw"] for r in tidy} == expected
    assert len(tidy) == len(expected)  # each rating once
    assert {r["participant"] for r in tidy} == {code}
    trials = csv_rows(files["trials.csv"])
    assert sorted(int(r["trial"]) for r in trials) == sorted(t["id"] for t in schedule)
    choices = csv_rows(files["forms.csv"])
    assert form_rows(choices) == FORMS_CSV
    assert {r["language"] for r in choices} == {"de"}
    texts = csv_rows(files["free_text.csv"])
    assert [(r["item"], r["text"]) for r in texts] == [
        ("gender-self-description", "in meinen eigenen Worten"),
        ("comment", POST_STUDY_COMMENT),
    ]
    ranks = csv_rows(files["rankings.csv"])
    assert [(r["rank"], r["label"], r["planner"]) for r in ranks] == [
        ("1", "B", "move_base"),
        ("2", "A", "multimodal"),
    ]
    for instrument, summary in summaries.items():
        items = {item.id for item in load_instrument(instrument).items}
        assert items <= {row["item"] for row in summary}, instrument
        assert {row["n"] for row in summary if row["item"] in items} == {"1"}
    book = json.loads(files["codebook"])
    assert [i["id"] for i in book["instruments"]] == [
        "navstudy-demographics",
        "pirk2022-social-navigation",
        "rosas",
        "navstudy-post-study",
    ]


def test_issue_16_from_the_console_s_enrolment_to_the_analyst_s_downloads(
    browser: Any, offline_lab: Lab, exp: httpx.Client, tablet_context: BrowserContext
) -> None:
    """The protocol of issue #16 through the pages: the experimenter enrols a German participant
    in the console and pairs the tablet from the runner, the participant answers every phase
    on the tablet, and the analyst finds exactly those answers in the page's downloads and an
    analysis of each per-trial instrument."""
    study = ok(exp.post("/api/studies", json={"protocol": ISSUE_16}), 201)
    with api_client(offline_lab.url, "admin") as admin:
        ok(admin.post(f"/api/studies/{study['id']}/members", json={"username": "ana"}), 201)
    console_context, analyst_context = new_context(browser, offline_lab), None
    try:
        console = console_context.new_page()
        log_in_page(console, "exp")
        code = enrol_in_the_console(console, study["id"])
        tablet = tablet_context.new_page()
        pair_from_the_runner(console, code, tablet)
        answer_the_demographics_in_german(tablet)
        participant = next(
            p for p in ok(exp.get(f"/api/studies/{study['id']}/participants")) if p["code"] == code
        )
        schedule = ok(exp.get(f"/api/participants/{participant['id']}/schedule"))
        for shift, trial in enumerate(schedule):
            run(exp, trial, None, "start", "complete")
            expect(tablet.locator("#sheet-title")).to_have_text(
                "Wie hat sich der Roboter verhalten?"
            )
            expect(tablet.locator('fieldset[data-item="q1"] legend')).to_contain_text(
                "Der Roboter ist mir ausgewichen."
            )
            for instrument in ISSUE_16["per_trial"]:
                rate(tablet, ratings(instrument, shift))
                submit(tablet, "Antworten absenden")
        rank_and_comment(tablet, None)

        analyst_context = new_context(browser, offline_lab)
        analyst = analyst_context.new_page()
        log_in_page(analyst, "ana")
        files = downloads(analyst, study["id"])
        options = analyst.get_by_label("Instrument").locator("option")
        assert options.evaluate_all("all => all.map(o => o.value)") == ISSUE_16["per_trial"]
        summaries = {i: analysed(analyst, i) for i in ISSUE_16["per_trial"]}
    finally:
        console_context.close()
        if analyst_context is not None:
            analyst_context.close()

    the_downloads_hold_the_answers(files, summaries, schedule, code)
