"""Browser sessions (login cookie, CSRF, logout) and the study analysis endpoint, no browser."""

from __future__ import annotations

import pytest

from testkit.api_client import PASSWORD, add_members
from testkit.study_steps import answered_study, csrf_of, log_in
from tests.service.conftest import Clients


def test_cookie_sessions_need_the_csrf_token_for_every_change(clients: Clients) -> None:
    http = clients.anonymous
    assert (
        http.get("/studies", follow_redirects=False).headers["location"] == "/login?next=/studies"
    )
    anonymous_csrf = csrf_of(http.get("/login").text)
    no_token = {"username": "exp", "password": PASSWORD}
    assert http.post("/login", data=no_token, follow_redirects=False).status_code == 403
    wrong = http.post("/login", data={**no_token, "csrf_token": anonymous_csrf, "password": "x"})
    assert wrong.status_code == 401 and "wrong password" in wrong.text

    csrf = log_in(http, "exp")
    assert csrf != anonymous_csrf  # a new token once logged in
    assert http.get("/api/me").json() == {"name": "exp", "role": "experimenter", "via": "cookie"}
    study = {"template": "frontal-approach"}
    refused = http.post("/api/studies", json=study)
    assert refused.status_code == 403 and "security token" in refused.json()["detail"]
    assert http.post("/api/studies", json=study, headers={"X-CSRF-Token": "x"}).status_code == 403
    assert http.post("/api/studies", json=study, headers={"X-CSRF-Token": csrf}).status_code == 201

    signed = http.cookies["navstudy_session"]
    tampered = signed.replace(".", ".x", 1)
    assert http.get("/api/me", headers={"Cookie": f"navstudy_session={signed}"}).status_code == 200
    forged = http.get("/api/me", headers={"Cookie": f"navstudy_session={tampered}"})
    assert forged.status_code == 401  # a tampered cookie is nobody
    assert (
        http.post("/logout", data={"csrf_token": csrf}, follow_redirects=False).status_code == 303
    )
    assert http.get("/api/me").status_code == 401


def test_the_analysis_endpoint_summarizes_the_live_data(clients: Clients) -> None:
    exp, ana = clients.experimenter, clients.analyst
    empty = exp.check(
        "POST",
        "/api/studies",
        201,
        json={"template": "frontal-approach", "overrides": {"slug": "empty"}},
    )
    add_members(clients.admin, empty["id"], "ana")
    nothing = ana.check("GET", f"/api/studies/{empty['id']}/analysis")
    assert nothing["responses"] == 0 and nothing["summary"] == []
    assert {c["responses"] for c in nothing["counts"]} == {0}
    ana.check("GET", f"/api/studies/{empty['id']}/analysis/files/summary.csv", 409)

    study = answered_study(exp, participants=3)
    add_members(clients.admin, study["id"], "ana")
    body = ana.check("GET", f"/api/studies/{study['id']}/analysis?error_bar=within_ci95")
    assert body["responses"] == 9 and body["error_bar"] == "within_ci95"
    one_person = {
        c["planner"]: c["responses"] for c in body["counts"] if c["scenario"] == "one_person"
    }
    assert one_person == {"multimodal": 3, "lidar": 3, "move_base": 3}
    means = {(r["planner"], r["item"]): r["mean"] for r in body["summary"]}  # one scenario
    assert means[("multimodal", "q1")] - means[("lidar", "q1")] == pytest.approx(1.0)
    assert means[("lidar", "q2")] == pytest.approx(6 - (2 + 3 + 2) / 3)  # coded, reversed item
    assert {r["test"] for r in body["tests"]} >= {"friedman", "wilcoxon"}
    assert body["files"]["per_question.svg"].endswith(
        "error_bar=within_ci95&instrument=pirk2022-social-navigation"
    )

    files = f"/api/studies/{study['id']}/analysis/files"
    png = ana.call("GET", f"{files}/per_question.png")
    assert png.status_code == 200 and png.content.startswith(b"\x89PNG")
    assert "attachment" in png.headers["content-disposition"]
    summary = ana.call("GET", f"{files}/summary.csv").text
    assert summary.splitlines()[0].startswith("scenario,planner,item,n,mean,sd,sem")
    ana.check("GET", f"{files}/secret.key", 404)
    ana.check("GET", f"/api/studies/{study['id']}/analysis?error_bar=whiskers", 422)
    assert clients.anonymous.get(f"/api/studies/{study['id']}/analysis").status_code == 401

    page = clients.anonymous
    log_in(page, "ana")
    shown = page.get(f"/studies/{study['id']}/analysis").text
    assert "9 questionnaire responses in all" in shown and "per_question.png" in shown
