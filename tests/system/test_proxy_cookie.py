"""``navstudy serve`` behind a TLS-terminating reverse proxy (#13), as its own process.

The session cookie is ``Secure`` when a trusted proxy says the browser came over HTTPS
(``X-Forwarded-Proto``), not when anyone else says so, and always when the lab forces it; a
trusted proxy's ``X-Forwarded-For`` is the address the login limits and the audit trail see.
Before: the cookie was never ``Secure``, and a connection that stalled in its headers stayed
open for ever. uvicorn's own bounds hold too: headers that never end are refused past 16 KiB,
and an idle keep-alive connection is closed.
"""

from __future__ import annotations

import json
import socket
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest
import sqlalchemy as sa

from testkit.api_client import basic
from testkit.processes import Processes, free_port, wait_for_http

SERVERS = {
    "trusting": {},  # the default: the proxy on this machine (127.0.0.1) is trusted
    "distrusting": {"NAVSTUDY_FORWARDED_ALLOW_IPS": "192.0.2.1"},
    "forced": {"NAVSTUDY_COOKIE_SECURE": "always", "NAVSTUDY_HEADER_TIMEOUT_S": "1"},
}
HTTPS = {"X-Forwarded-Proto": "https"}


@dataclass(frozen=True)
class Servers:
    urls: dict[str, str]
    folder: Path

    def database(self, name: str) -> str:
        return f"sqlite:///{self.folder / name / 'navstudy.db'}"


@pytest.fixture(scope="module")
def servers(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Servers]:
    """The three services, started together (each its own SQLite file)."""
    folder = tmp_path_factory.mktemp("proxy")
    processes = Processes(folder)
    urls = {}
    try:
        for name, env in SERVERS.items():
            port = free_port()
            processes.start(
                name,
                ["service.cli", "serve", "--port", str(port)],
                env={"NAVSTUDY_DATA_DIR": str(folder / name), **env},
            )
            urls[name] = f"http://127.0.0.1:{port}"
        for url in urls.values():
            wait_for_http(f"{url}/api/health", processes, timeout=60)
        yield Servers(urls, folder)
    finally:
        processes.close()


def cookie_flags(url: str, headers: dict[str, str] | None = None) -> set[str]:
    """The attributes of the session cookie a first visit to the login page gets."""
    reply = httpx.get(f"{url}/login", headers=headers, timeout=10)
    assert reply.status_code == 200
    (cookie,) = [v for k, v in reply.headers.multi_items() if k == "set-cookie"]
    name, *attributes = (part.strip() for part in cookie.split(";"))
    assert name.startswith("navstudy_session=")
    return {attribute.split("=")[0].lower() for attribute in attributes}


def test_https_through_a_trusted_proxy_makes_the_cookie_secure(servers: Servers) -> None:
    secure = cookie_flags(servers.urls["trusting"], HTTPS)
    assert {"secure", "httponly", "samesite"} <= secure
    assert "secure" not in cookie_flags(
        servers.urls["trusting"]
    )  # plain HTTP: the browser's choice
    assert "secure" not in cookie_flags(servers.urls["trusting"], {"X-Forwarded-Proto": "http"})


def test_an_untrusted_forwarded_header_is_ignored(servers: Servers) -> None:
    assert "secure" not in cookie_flags(servers.urls["distrusting"], HTTPS)


def test_a_lab_can_force_the_secure_flag(servers: Servers) -> None:
    assert "secure" in cookie_flags(servers.urls["forced"])


def _failed_login_address(servers: Servers, name: str) -> str:
    headers = {**basic("mallory", "wrong-password"), "X-Forwarded-For": "203.0.113.9"}
    assert httpx.post(f"{servers.urls[name]}/api/auth/token", headers=headers).status_code == 401
    engine = sa.create_engine(servers.database(name))
    with engine.connect() as connection:
        detail = connection.execute(
            sa.text("select detail from audit_event where action = 'login.failed'")
        ).scalar_one()
    engine.dispose()
    return json.loads(detail)["address"]


def test_the_audit_sees_the_client_behind_a_trusted_proxy_only(servers: Servers) -> None:
    assert _failed_login_address(servers, "trusting") == "203.0.113.9"
    assert _failed_login_address(servers, "distrusting") == "127.0.0.1"


def _connect(url: str) -> socket.socket:
    host, port = url.removeprefix("http://").split(":")
    return socket.create_connection((host, int(port)), timeout=15)


def test_headers_that_never_end_are_refused_past_the_bound(servers: Servers) -> None:
    with _connect(servers.urls["trusting"]) as connection:
        connection.sendall(b"GET /api/health HTTP/1.1\r\nHost: x\r\nX-Pad: " + b"a" * 20_000)
        answer = connection.recv(4096)
    assert answer.startswith(b"HTTP/1.1 4"), answer[:80]


def test_an_idle_keep_alive_connection_is_closed(servers: Servers) -> None:
    with _connect(servers.urls["trusting"]) as connection:
        connection.sendall(b"GET /api/health HTTP/1.1\r\nHost: x\r\n\r\n")
        answer = b""
        while b'"ok"' not in answer:
            answer += connection.recv(4096)
        assert connection.recv(4096) == b""  # closed by the server (5 s), not our 15 s time-out


def test_a_connection_that_stalls_in_its_headers_is_closed(servers: Servers) -> None:
    with _connect(servers.urls["forced"]) as connection:  # 1 s for a request's head
        connection.sendall(b"GET /api/health HTTP/1.1\r\nHost: x\r\n")
        assert connection.recv(4096) == b""  # closed, well before our 15 s time-out
    with _connect(servers.urls["forced"]) as connection:  # a complete head is answered
        connection.sendall(b"GET /api/health HTTP/1.1\r\nHost: x\r\n\r\n")
        assert connection.recv(4096).startswith(b"HTTP/1.1 200")
