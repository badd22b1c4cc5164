"""The console's audit log page (#13): admins only, the API's filters as a GET form, newest
first, an "older" link per page; in a real Chromium under the content security policy.

Before: no page (and no API) read the audit trail at all.
"""

from __future__ import annotations

import re
from pathlib import Path

from playwright.sync_api import Browser, expect

from service.settings import Settings
from testkit.api_client import PASSWORD, basic
from testkit.study_steps import log_in
from tests.service.conftest import Clients
from tests.service.web.live import serve

WAIT_MS = 10_000


def test_anonymous_visitors_log_in_first_and_others_are_refused(clients: Clients) -> None:
    http = clients.anonymous
    reply = http.get("/audit?action=login.", follow_redirects=False)
    assert reply.status_code == 303 and reply.headers["location"] == "/login?next=/audit"
    log_in(http, "exp")
    refused = http.get("/audit")
    assert refused.status_code == 403 and "needs one of: admin" in refused.text


def test_only_admins_see_the_audit_log_in_the_navigation(clients: Clients) -> None:
    http = clients.anonymous
    log_in(http, "exp")
    assert 'href="/audit"' not in http.get("/studies").text
    http.cookies.clear()
    log_in(http, "admin")
    assert '<a href="/audit">Audit log</a>' in http.get("/studies").text


def test_the_page_filters_and_pages_like_the_api(clients: Clients) -> None:
    http = clients.anonymous
    for i in range(3):
        http.post("/api/auth/token", headers=basic(f"nobody{i}", "wrong-password"))
    log_in(http, "admin")
    page = http.get("/audit", params={"action": "login.failed", "limit": "2", "actor": ""})
    assert page.status_code == 200
    assert page.text.count('<td class="mono">login.failed</td>') == 2
    assert "nobody2" in page.text and "nobody0" not in page.text  # newest first
    older = re.search(r'<a href="([^"]+)" rel="next"', page.text).group(1).replace("&amp;", "&")
    assert "action=login.failed" in older and "limit=2" in older and "before_id=" in older
    rest = http.get(older)
    assert "nobody0" in rest.text and 'rel="next"' not in rest.text
    assert 'value="login.failed"' in rest.text  # the form keeps the filters
    assert all(
        re.fullmatch(r"<script src=\"/static/[\w.]+\"></script>", tag)
        for tag in re.findall(r"<script[^>]*>.*?</script>", page.text, re.S)
    )


def test_a_bad_filter_is_shown_with_its_rule(clients: Clients) -> None:
    http = clients.anonymous
    log_in(http, "admin")
    for query, field in (
        ({"since": "2026-12-15T08:00:00"}, "since"),
        ({"limit": "5000"}, "limit"),
        ({"actor": "ad\x00min"}, "actor"),
        ({"study_id": "x"}, "study_id"),
    ):
        reply = http.get("/audit", params=query)
        assert reply.status_code == 422, query
        assert re.search(rf'role="alert">{field}: ', reply.text), reply.text


def test_an_admin_reads_the_trail_in_a_browser(
    browser: Browser, sqlite_url: str, tmp_path: Path, screenshots: Path
) -> None:
    settings = Settings(data_dir=tmp_path / "data", database_url=sqlite_url)
    with serve(settings) as url:
        context = browser.new_context(base_url=url, timezone_id="Asia/Tokyo")
        page = context.new_page()
        page.set_default_timeout(WAIT_MS)
        refused: list[str] = []  # what the content security policy blocked, if anything
        page.on("console", lambda m: refused.append(m.text) if "Refused" in m.text else None)
        try:
            page.goto("/audit")
            expect(page).to_have_url(re.compile(r"/login\?next=/audit$"))
            page.get_by_label("Username").fill("admin")
            page.get_by_label("Password").fill("not-the-password")
            page.get_by_role("button", name="Log in").click()
            page.get_by_label("Username").fill("admin")
            page.get_by_label("Password").fill(PASSWORD)
            page.get_by_role("button", name="Log in").click()
            expect(page.get_by_role("heading", name="Audit log")).to_be_visible()
            rows = page.locator("#audit-events tbody tr")
            expect(rows.first).to_contain_text("session.started")
            # in the browser's zone, named (Tokyo is UTC+9 all year), not the server's UTC
            expect(rows.first.locator("time")).to_contain_text(re.compile(r"GMT\+9|JST"))
            page.screenshot(path=screenshots / "audit.png", full_page=True)

            page.get_by_label("Action").fill("login.")
            page.get_by_label("Per page").fill("1")
            page.get_by_role("button", name="Show").click()
            expect(rows).to_have_count(1)
            expect(rows.first).to_contain_text("login.ok")
            page.get_by_role("link", name="Older events").click()
            expect(rows).to_have_count(1)
            expect(rows.first).to_contain_text("login.failed")
            expect(page.get_by_role("link", name="Older events")).to_have_count(0)
            expect(page.get_by_label("Action")).to_have_value("login.")

            page.get_by_label("Since").fill("yesterday")
            page.get_by_role("button", name="Show").click()
            expect(page.get_by_role("alert")).to_contain_text("since:")
        finally:
            context.close()
    assert refused == []
