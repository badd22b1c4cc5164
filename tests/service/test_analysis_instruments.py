"""A study that rates two instruments after each trial (the paper's items and RoSAS): the
analysis reads either one, the first per-trial sheet by default, each from its own rows and on
its own scale, and its files are that instrument's; an instrument the study does not rate is
refused naming the field. On SQLite and PostgreSQL (the ``clients`` fixture)."""

from __future__ import annotations

from typing import Any

import pytest

from testkit.api_client import Api
from testkit.study_steps import (
    ANSWERS,
    INSTRUMENT,
    enrolled_with_session,
    log_in,
    run_trial,
    schedule_of,
)
from tests.service.conftest import Clients

ROSAS_ITEMS = [
    "feeling", "happy", "organic", "compassionate", "social", "emotional",
    "capable", "responsive", "interactive", "reliable", "competent", "knowledgeable",
    "scary", "strange", "awkward", "dangerous", "awful", "aggressive",
]  # fmt: skip
PROTOCOL: dict[str, Any] = {
    "slug": "two-sheets",
    "title": "The paper's items and RoSAS after each trial",
    "robot_id": "jackal1",
    "seed": 3,
    "goal_distance_m": 8.0,
    "languages": ["en", "de"],
    "per_trial": [INSTRUMENT, "rosas"],
    "planners": [
        {"name": "multimodal", "kind": "learned", "modality": "multimodal"},
        {"name": "move_base", "kind": "external"},
    ],
    "scenarios": [{"name": "one_person", "approaches": ["frontal"]}],
}


def _answered_study(exp: Api, participants: int) -> int:
    """Every participant's trials run and both sheets answered, RoSAS warmth higher for the
    learned planner so that the two analyses differ."""
    study_id: int = exp.check("POST", "/api/studies", 201, json={"protocol": PROTOCOL})["id"]
    for index in range(participants):
        participant, _ = enrolled_with_session(exp, study_id)
        for trial in schedule_of(exp, participant):
            run_trial(exp, trial)
            warmth = 3 + 4 * (trial["planner"] == "multimodal") + index % 2
            sheets = {
                INSTRUMENT: ANSWERS,
                "rosas": {item: warmth if n < 6 else 4 for n, item in enumerate(ROSAS_ITEMS)},
            }
            for instrument, answers in sheets.items():
                body = {
                    "idempotency_key": f"sheet-{instrument}-{trial['id']:04d}",
                    "instrument": instrument,
                    "answers": answers,
                }
                exp.check("POST", f"/api/trials/{trial['id']}/responses", 201, json=body)
    return study_id


@pytest.fixture
def study_id(clients: Clients) -> int:
    return _answered_study(clients.experimenter, 3)


def test_the_analysis_reads_the_first_sheet_by_default_and_lists_both(
    clients: Clients, study_id: int
) -> None:
    read = clients.experimenter.check("GET", f"/api/studies/{study_id}/analysis")
    assert (read["instrument"], read["instruments"]) == (INSTRUMENT, [INSTRUMENT, "rosas"])
    assert {row["item"] for row in read["summary"]} == {"q1", "q2", "q3", "q4", "q5", "composite"}
    assert read["responses"] == 6


def test_rosas_is_analysed_from_its_own_rows_with_its_subscales(
    clients: Clients, study_id: int
) -> None:
    exp = clients.experimenter
    read = exp.check("GET", f"/api/studies/{study_id}/analysis", params={"instrument": "rosas"})
    assert read["instrument"] == "rosas"
    means = {
        (row["planner"], row["item"]): row["mean"]
        for row in read["summary"]
        if row["item"] in ("warmth", "competence", "discomfort")
    }
    assert means[("multimodal", "warmth")] == pytest.approx(7 + 1 / 3)
    assert means[("move_base", "warmth")] == pytest.approx(3 + 1 / 3)
    assert means[("move_base", "competence")] == 4
    assert "composite" not in {row["item"] for row in read["summary"]}
    summary = exp.call("GET", read["files"]["summary.csv"])
    assert summary.status_code == 200 and "warmth" in summary.text and "q1" not in summary.text
    paper = exp.check("GET", f"/api/studies/{study_id}/analysis")
    assert paper["export_sha256"] != read["export_sha256"]


def test_an_instrument_the_study_does_not_rate_is_refused_naming_the_field(
    clients: Clients, study_id: int
) -> None:
    for path in ("analysis", "analysis/files/summary.csv"):
        reply = clients.experimenter.call(
            "GET", f"/api/studies/{study_id}/{path}", params={"instrument": "godspeed"}
        )
        assert reply.status_code == 422, reply.text
        (error,) = reply.json()["detail"]
        assert error["loc"][-1] == "instrument" and "rosas" in error["msg"]


def test_the_analyst_page_offers_each_instrument_and_every_download(
    clients: Clients, study_id: int
) -> None:
    http = clients.anonymous
    log_in(http, "exp")  # the study's creator, a member of it
    page = http.get(f"/studies/{study_id}/analysis", params={"instrument": "rosas"})
    assert page.status_code == 200, page.text
    html = page.text
    assert '<option value="rosas" selected>Robotic Social Attributes Scale (RoSAS)</option>' in html
    assert f'<option value="{INSTRUMENT}" >' in html
    for name in ("export.csv", "trials.csv", "forms.csv", "free_text.csv", "rankings.csv"):
        assert f'href="/api/studies/{study_id}/{name}"' in html
    assert f'href="/api/studies/{study_id}/codebook"' in html
    assert "summary.csv?error_bar=ci95&amp;instrument=rosas" in html
    assert 'id="scores-figure"' in html and "each subscale" in html
    figure = http.get(
        f"/api/studies/{study_id}/analysis/files/composite.png",
        params={"instrument": "rosas", "download": "false"},
    )
    assert figure.status_code == 200 and figure.content.startswith(b"\x89PNG")
