"""Every answer carries the headers that keep participant data out of frames and caches."""

from __future__ import annotations

from service.security_headers import CONTENT_SECURITY_POLICY
from tests.service.conftest import Clients


def test_pages_and_api_answers_are_not_framed_cached_or_sniffed(clients: Clients) -> None:
    for path in ("/login", "/api/health", "/api/studies", "/studies", "/no-such-page"):
        reply = clients.experimenter.call("GET", path, follow_redirects=False)
        assert reply.headers["content-security-policy"] == CONTENT_SECURITY_POLICY, path
        assert "frame-ancestors 'none'" in reply.headers["content-security-policy"]
        assert "'unsafe-inline'" not in reply.headers["content-security-policy"]
        assert reply.headers["x-frame-options"] == "DENY", path
        assert reply.headers["x-content-type-options"] == "nosniff", path
        assert reply.headers["referrer-policy"] == "no-referrer", path
        assert reply.headers["cache-control"] == "no-store", path


def test_static_assets_may_be_cached_and_keep_the_other_headers(clients: Clients) -> None:
    reply = clients.anonymous.get("/static/common.js")
    assert reply.status_code == 200
    assert reply.headers.get("cache-control") != "no-store"
    assert reply.headers["x-content-type-options"] == "nosniff"


def test_the_api_documents_are_off_unless_asked_for(clients: Clients) -> None:
    for path in ("/docs", "/redoc", "/openapi.json"):
        assert clients.anonymous.get(path).status_code == 404, path
