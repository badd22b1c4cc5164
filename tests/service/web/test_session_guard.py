"""A console page restored from the browser's back-forward cache after a logout shows nothing of
a participant: it hides, asks the service again, and lands on the login (#14).

Chromium keeps no ``no-store`` page in that cache when automated, so the restore is the event a
browser that did keep one fires on Back: ``pageshow`` with ``persisted``.
"""

from __future__ import annotations

import re

from playwright.sync_api import Browser, expect

from tests.service.web.lab import Lab, api_client, labelled_study, log_in_page, new_context

RESTORED = "window.dispatchEvent(new PageTransitionEvent('pageshow', {persisted: true}))"


def test_a_page_restored_after_logout_goes_to_the_login(browser: Browser, offline_lab: Lab) -> None:
    with api_client(offline_lab.url, "exp") as exp:
        _, (owner,), _ = labelled_study(exp, "Anna")
    context = new_context(browser, offline_lab)
    try:
        runner, other = context.new_page(), context.new_page()
        log_in_page(runner, "exp")
        runner.goto(f"/participants/{owner['id']}/run")
        expect(runner.locator("main")).to_contain_text(owner["code"])
        other.goto("/studies")
        other.get_by_role("button", name="Log out").click()  # the runner stays on screen
        expect(other).to_have_url(re.compile(r"/login"))

        runner.evaluate(RESTORED)
        expect(runner).to_have_url(re.compile(r"/login\?next=/participants/"))
        expect(runner.get_by_label("Username")).to_be_visible()
        assert owner["code"] not in runner.content()
    finally:
        context.close()
