"""Every endpoint but the health check needs a role; roles are enforced."""

from __future__ import annotations

import re

from testkit.api_client import Api, add_members, basic
from tests.service.conftest import Clients


def test_every_route_rejects_anonymous_requests(clients: Clients) -> None:
    http = clients.anonymous
    spec = http.app.openapi()  # the service's own document (not served: api_docs is off)
    checked = 0
    for path, operations in spec["paths"].items():
        concrete = re.sub(r"\{[^}]+\}", "1", path)
        for method in operations:
            reply = http.request(method.upper(), concrete, json={})
            if path == "/api/health":
                assert reply.status_code == 200
                continue
            assert reply.status_code == 401, f"{method.upper()} {path}: {reply.status_code}"
            checked += 1
    assert checked >= 25


def test_roles_are_enforced(clients: Clients) -> None:
    study = {"template": "frontal-approach"}
    clients.analyst.check("POST", "/api/studies", 403, json=study)
    created = clients.experimenter.check("POST", "/api/studies", 201, json=study)
    clients.analyst.check("GET", f"/api/studies/{created['id']}/export.csv", 404)  # no member
    add_members(clients.admin, created["id"], "ana")
    clients.analyst.check("GET", f"/api/studies/{created['id']}/export.csv")
    clients.experimenter.check("GET", f"/api/studies/{created['id']}/audit", 403)
    clients.experimenter.check("GET", "/api/users", 403)
    clients.admin.check("POST", "/api/studies", 201, json={**study, "overrides": {"slug": "b"}})


def test_tokens_and_passwords(clients: Clients) -> None:
    http = clients.anonymous
    assert http.post("/api/auth/token", headers=basic("exp", "wrong-password")).status_code == 401
    assert http.post("/api/auth/token").status_code == 401
    bogus = {"Authorization": "Bearer nst_not-a-token"}
    assert http.get("/api/studies", headers=bogus).status_code == 401
    logged_in = Api.login(http, "exp")
    me = logged_in.check("GET", "/api/me")
    assert me == {"name": "exp", "role": "experimenter", "via": "token"}
    logged_in.check("DELETE", "/api/auth/token", 204)
    assert logged_in.call("GET", "/api/me").status_code == 401
    clients.experimenter.check("GET", "/api/me")


def test_admin_creates_users_with_validated_fields(clients: Clients) -> None:
    admin = clients.admin
    user = admin.check(
        "POST",
        "/api/users",
        201,
        json={"username": "tablet-lab", "password": "long-enough-1", "role": "analyst"},
    )
    assert user["role"] == "analyst" and "password_hash" not in user
    short = admin.check(
        "POST", "/api/users", 422, json={"username": "x2", "password": "short", "role": "analyst"}
    )
    assert short["detail"][0]["loc"] == ["body", "password"]
    role = admin.check(
        "POST", "/api/users", 422, json={"username": "y2", "password": "long-enough-1", "role": "x"}
    )
    assert role["detail"][0]["loc"] == ["body", "role"]
