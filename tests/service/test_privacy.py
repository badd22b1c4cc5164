"""Participants' privacy (#13): withdrawn participants out of the results, deleting their answers
(all or nothing, the audit trail's raw answers included), audited exports, and enrolments that
race without a clash. On SQLite and PostgreSQL."""

from __future__ import annotations

import csv
import io
import threading

import pytest
from sqlmodel import Session, select

from service import audit
from service.db.engine import make_engine
from service.db.models import AuditEvent, ItemResponse, QuestionnaireResponse
from service.studies import enrol, get_study
from testkit.api_client import Api, add_members
from testkit.study_steps import ANSWERS, answered
from tests.service.conftest import Clients


def exported(api: Api, study_id: int, query: str = "") -> tuple[list[dict], str]:
    reply = api.call("GET", f"/api/studies/{study_id}/export.csv{query}")
    assert reply.status_code == 200, reply.text
    return list(csv.DictReader(io.StringIO(reply.text))), reply.headers["x-withdrawn-left-out"]


@pytest.fixture
def study(clients: Clients) -> dict:
    created = clients.experimenter.check(
        "POST", "/api/studies", 201, json={"template": "frontal-approach"}
    )
    add_members(clients.admin, created["id"], "ana")
    return created


def test_withdrawn_participants_are_left_out_unless_asked(clients: Clients, study: dict) -> None:
    exp, ana = clients.experimenter, clients.analyst
    participant, _ = answered(exp, study["id"], "k-withdrawn")
    answered(exp, study["id"], "k-staying")
    assert len(exported(ana, study["id"])[0]) == 10
    exp.check("POST", f"/api/participants/{participant['id']}/withdraw", json={"reason": "asked"})

    rows, left_out = exported(ana, study["id"])
    assert len(rows) == 5 and left_out == "1"
    assert {r["participant"] for r in rows} != {participant["code"]}
    rows, left_out = exported(ana, study["id"], "?include_withdrawn=true")
    assert len(rows) == 10 and left_out == "0"

    path = f"/api/studies/{study['id']}/analysis"
    analysis = ana.check("GET", path)
    assert analysis["responses"] == 1 and analysis["withdrawn_left_out"] == 1
    everyone = ana.check("GET", f"{path}?include_withdrawn=true")
    assert everyone["responses"] == 2 and everyone["withdrawn_left_out"] == 0
    assert everyone["export_sha256"] != analysis["export_sha256"]
    assert "include_withdrawn=true" in everyone["files"]["summary.csv"]
    summary = ana.call("GET", f"{path}/files/summary.csv")
    assert summary.status_code == 200 and summary.headers["x-withdrawn-left-out"] == "1"


def test_withdraw_and_delete_data_removes_answers_and_raw_audit(
    clients: Clients, study: dict, database_url: str
) -> None:
    exp, admin = clients.experimenter, clients.admin
    participant, trial = answered(exp, study["id"], "k-gone")
    answered(exp, study["id"], "k-kept")
    recorded = [
        e
        for e in admin.check("GET", f"/api/studies/{study['id']}/audit")
        if e["action"] == "response.recorded"
    ]
    assert all(e["detail"]["raw"] == ANSWERS for e in recorded)

    exp.check(
        "POST",
        f"/api/participants/{participant['id']}/withdraw",
        json={"reason": "asked for deletion", "delete_data": True},
    )
    assert exp.check("GET", f"/api/trials/{trial['id']}/responses") == []
    engine = make_engine(database_url)
    with Session(engine) as db:
        assert len(db.exec(select(QuestionnaireResponse)).all()) == 1  # the other participant's
        assert len(db.exec(select(ItemResponse)).all()) == 5
    engine.dispose()
    rows, left_out = exported(clients.analyst, study["id"], "?include_withdrawn=true")
    assert len(rows) == 5 and participant["code"] not in {r["participant"] for r in rows}
    assert left_out == "0"

    events = admin.check("GET", f"/api/studies/{study['id']}/audit")
    recorded = {e["entity_id"]: e["detail"] for e in events if e["action"] == "response.recorded"}
    deleted = [d for d in recorded.values() if d.get("data_deleted")]
    assert deleted == [{"trial_id": trial["id"], "data_deleted": True}]
    assert sum("raw" in d for d in recorded.values()) == 1  # the other participant's
    (fact,) = [e for e in events if e["action"] == "participant.data_deleted"]
    assert fact["entity_id"] == participant["id"]  # the study's audit: its study_id is set
    assert fact["actor"] == "exp"
    assert {k: fact["detail"][k] for k in ("responses", "item_responses", "audit_events")} == {
        "responses": 1,
        "item_responses": 5,
        "audit_events": 1,
    }


def test_delete_data_of_an_earlier_withdrawal_and_only_then(clients: Clients, study: dict) -> None:
    exp = clients.experimenter
    participant, trial = answered(exp, study["id"], "k-later")
    path = f"/api/participants/{participant['id']}"
    refused = exp.check("POST", f"{path}/delete-data", 409)
    assert "has not withdrawn" in refused["detail"]
    assert len(exp.check("GET", f"/api/trials/{trial['id']}/responses")) == 1
    exp.check("POST", f"{path}/withdraw", json={})
    counts = exp.check("POST", f"{path}/delete-data")
    assert counts == {"responses": 1, "item_responses": 5, "item_answers": 0, "audit_events": 1}
    assert exp.check("GET", f"/api/trials/{trial['id']}/responses") == []
    clients.analyst.check("POST", f"{path}/delete-data", 403)
    refused = exp.check("POST", f"{path}/withdraw", 422, json={"delete_data": "perhaps"})
    assert refused["detail"][0]["loc"] == ["body", "delete_data"]


def test_withdraw_with_deletion_is_all_or_nothing(
    clients: Clients, study: dict, database_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    exp = clients.experimenter
    participant, trial = answered(exp, study["id"], "k-atomic")
    real_record = audit.record

    def failing(db: Session, actor: str, action: str, *args: object, **kwargs: object) -> None:
        if action == "participant.data_deleted":
            raise RuntimeError("the disk is full")
        real_record(db, actor, action, *args, **kwargs)

    monkeypatch.setattr(audit, "record", failing)
    with pytest.raises(RuntimeError):
        exp.call(
            "POST", f"/api/participants/{participant['id']}/withdraw", json={"delete_data": True}
        )
    monkeypatch.undo()
    assert exp.check("GET", f"/api/participants/{participant['id']}")["withdrawn_at"] is None
    assert len(exp.check("GET", f"/api/trials/{trial['id']}/responses")) == 1
    engine = make_engine(database_url)
    with Session(engine) as db:
        assert len(db.exec(select(ItemResponse)).all()) == 5
        event = db.exec(select(AuditEvent).where(AuditEvent.action == "response.recorded")).one()
        assert event.detail["raw"] == ANSWERS
    engine.dispose()


def test_exports_and_analysis_reads_are_audited(clients: Clients, study: dict) -> None:
    ana = clients.analyst
    answered(clients.experimenter, study["id"], "k-audit")
    exported(ana, study["id"])
    ana.check("GET", f"/api/studies/{study['id']}/analysis?error_bar=sem")
    reply = ana.call("GET", f"/api/studies/{study['id']}/analysis/files/report.md")
    assert reply.status_code == 200
    events = clients.admin.check("GET", f"/api/studies/{study['id']}/audit")
    reads = {e["action"]: e for e in events if e["actor"] == "ana"}  # events with its study_id
    assert set(reads) == {"export.csv", "analysis.read", "analysis.file"}
    assert reads["export.csv"]["detail"]["rows"] == 5
    assert reads["analysis.read"]["detail"]["error_bar"] == "sem"
    assert reads["analysis.file"]["detail"]["name"] == "report.md"


def test_concurrent_enrolments_get_distinct_indices(
    clients: Clients, study: dict, database_url: str
) -> None:
    """Real threads, each with its own connection, enrol into one study at the same moment."""
    count = 8
    engine = make_engine(database_url, pool_size=count)
    barrier = threading.Barrier(count)
    errors: list[BaseException] = []

    def enrol_one() -> None:
        try:
            with Session(engine) as db:
                target = get_study(db, study["id"])
                barrier.wait(timeout=30)
                enrol(db, target, consent_form_version="1.0", consent_given=True, actor="exp")
                db.commit()
        except BaseException as exc:  # reported below, with the test's failure
            errors.append(exc)

    threads = [threading.Thread(target=enrol_one) for _ in range(count)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=60)
    engine.dispose()
    assert not errors, errors
    participants = clients.experimenter.check("GET", f"/api/studies/{study['id']}/participants")
    assert sorted(p["enrolment_index"] for p in participants) == list(range(count))
    assert len({p["code"] for p in participants}) == count
