"""Membership, withdrawal with deletion and the pairing link in a real headless Chromium (#13).

An admin adds and removes a study's members on its page; a non-member's page is a 404; an
experimenter withdraws a participant and deletes their answers, confirming with their code; a
tablet opened from the pairing link reads the code from the fragment and clears it.
"""

from __future__ import annotations

import re

from playwright.sync_api import Browser, Page, expect

from tests.service.web.lab import (
    ANALYSIS_MS,
    Lab,
    api_client,
    csv_rows,
    log_in_page,
    new_context,
)
from tests.service.web.seed import answered_participants


def study_with_answers(lab: Lab) -> tuple[int, str, int]:
    """A study of ``exp`` with one participant who answered every trial (and the partner they
    walked with in the two-person trials): its id, their code, and how many answer sheets they
    gave."""
    with api_client(lab.url, "exp") as exp:
        study = exp.post("/api/studies", json={"template": "frontal-approach"}).json()
        exp.post(
            f"/api/studies/{study['id']}/participants",
            json={"consent_given": True, "consent_form_version": "1.0"},
        ).raise_for_status()
        answered_participants(lab.settings.database_url, study["id"], count=1)
        participant = exp.get(f"/api/studies/{study['id']}/participants").json()[-1]
        trials = exp.get(f"/api/studies/{study['id']}/trials").json()
        sheets = sum(t["participant"] == participant["code"] for t in trials)
    return study["id"], participant["code"], sheets


def members_shown(page: Page) -> list[str]:
    return page.locator("#member-list tbody tr").evaluate_all(
        "rows => rows.map(r => r.dataset.username)"
    )


def test_admin_manages_members_on_the_study_page(browser: Browser, offline_lab: Lab) -> None:
    lab = offline_lab
    study_id, _, sheets = study_with_answers(lab)
    admin_context, ana_context = new_context(browser, lab), new_context(browser, lab)
    try:
        admin = admin_context.new_page()
        log_in_page(admin, "admin")
        admin.goto(f"/studies/{study_id}")
        section = admin.locator("#members")
        expect(section.get_by_role("heading", name="Members")).to_be_visible()
        assert members_shown(admin) == ["exp"]
        section.get_by_label("Username").fill("nobody")
        section.get_by_role("button", name="Add member").click()
        expect(admin.get_by_role("alert")).to_contain_text("username: no user 'nobody'")
        admin.locator("#members").get_by_label("Username").fill("ana")
        admin.locator("#members").get_by_role("button", name="Add member").click()
        expect(admin.locator('#member-list tr[data-username="ana"]')).to_be_visible()
        assert members_shown(admin) == ["ana", "exp"]

        ana = ana_context.new_page()
        log_in_page(ana, "ana")
        expect(ana.get_by_role("link", name=re.compile("Frontal approach"))).to_have_count(1)
        expect(ana.locator("#members")).to_have_count(0)  # analysts do not manage members
        ana.goto(f"/studies/{study_id}/analysis", timeout=ANALYSIS_MS)
        expect(ana.get_by_text(f"{sheets} questionnaire responses in all")).to_be_visible()

        admin.get_by_role("button", name="Remove ana").click()
        expect(admin.locator('#member-list tr[data-username="ana"]')).to_have_count(0)
        reply = ana.goto(f"/studies/{study_id}")
        assert reply.status == 404
        expect(ana.locator("main")).to_contain_text(f"study {study_id} does not exist")
        ana.goto("/studies")
        expect(ana.get_by_role("link", name=re.compile("Frontal approach"))).to_have_count(0)
    finally:
        admin_context.close()
        ana_context.close()


def test_withdraw_and_delete_answers_needs_the_code(browser: Browser, offline_lab: Lab) -> None:
    lab = offline_lab
    study_id, code, sheets = study_with_answers(lab)
    context = new_context(browser, lab)
    try:
        page = context.new_page()
        log_in_page(page, "exp")
        page.goto(f"/studies/{study_id}")
        row = page.locator(f'tr[data-code="{code}"]')
        row.get_by_text("Withdraw…").click()
        row.get_by_label(re.compile(f"delete all of {code}'s answers", re.I)).check()
        row.get_by_label(re.compile("type the code")).fill("P-WRONG")
        row.get_by_role("button", name=f"Withdraw {code}").click()
        expect(page.get_by_role("alert")).to_contain_text(
            f"confirm_code: type the participant's code {code} to confirm the deletion"
        )
        row = page.locator(f'tr[data-code="{code}"]')
        expect(row.locator(".badge")).to_have_text("finished")  # nothing happened

        row.get_by_text("Withdraw…").click()
        row.get_by_label(re.compile(f"delete all of {code}'s answers", re.I)).check()
        row.get_by_label(re.compile("type the code")).fill(code.lower())
        row.get_by_role("button", name=f"Withdraw {code}").click()
        expect(page.locator(".alert-ok")).to_have_text(
            f"Withdrew {code} and deleted their {sheets} answer sheet(s)."
        )
        expect(page.locator(f'tr[data-code="{code}"] .badge')).to_have_text("withdrawn")
        with api_client(lab.url, "exp") as exp:
            everyone = exp.get(f"/api/studies/{study_id}/export.csv?include_withdrawn=true")
        assert csv_rows(everyone.text) == []
    finally:
        context.close()


def test_the_pairing_link_gives_the_code_to_the_tablet_only(
    browser: Browser, offline_lab: Lab
) -> None:
    lab = offline_lab
    with api_client(lab.url, "exp") as exp:
        study = exp.post("/api/studies", json={"template": "frontal-approach"}).json()
        participant = exp.post(
            f"/api/studies/{study['id']}/participants",
            json={"consent_given": True, "consent_form_version": "1.0"},
        ).json()
        session = exp.post(f"/api/participants/{participant['id']}/sessions").json()
        pairing = exp.post(f"/api/sessions/{session['id']}/pairing").json()
    assert pairing["url"] == f"{lab.url}/tablet#code={pairing['code']}"
    context = new_context(browser, lab)
    try:
        tablet = context.new_page()
        sent: list[str] = []
        tablet.on("request", lambda request: sent.append(request.url))
        tablet.goto(pairing["url"])
        expect(tablet.get_by_label("Pairing code")).to_have_value(pairing["code"])
        expect(tablet).to_have_url(f"{lab.url}/tablet")  # the fragment is gone from the bar
        assert not any(pairing["code"] in url for url in sent)
        tablet.get_by_role("button", name="Connect").click()
        expect(tablet.get_by_role("heading", name="Thank you for taking part")).to_be_visible()
    finally:
        context.close()
