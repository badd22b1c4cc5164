"""The trial export (``trials.csv``) of a study run through the API, on SQLite and PostgreSQL.

Trials end the two ways the service knows: by the experimenter (API) and by the runtime's
``trial_ended`` event with its telemetry (the robot-events path); the simulator's metrics arrive
as the robot link hands them over. The file must join the tidy export sheet for sheet.
"""

from __future__ import annotations

import csv
import io
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from analysis import load
from analysis.behaviour import join_ratings
from analysis.behaviour_trials import COLUMNS, METRICS, TELEMETRY, load_trials
from policy_runtime import protocol as p
from service.db.engine import make_engine
from service.robot_events import DatabaseSink
from testkit.api_client import Api, add_members
from tests.service.conftest import Clients
from tests.service.test_study_flow import PROTOCOL, answers_for

ROBOT = PROTOCOL["robot_id"]
SHARED = ("study", "participant", "session", "trial", "scenario", "approach", "planner")
"""The columns both exports have, spelled the same in both."""


def metrics_of(trial_id: int) -> p.TrialMetrics:
    """Distinct metrics per trial, so a row that took another trial's would show."""
    return p.TrialMetrics(
        trial_id=str(trial_id),
        min_person_distance_m=0.5 + trial_id / 100,
        time_intimate_s=0.0,
        time_personal_s=trial_id / 10,
        collisions=trial_id % 2,
        time_to_goal_s=10.0 + trial_id,
        path_length_m=6.25,
        path_irregularity_rad=0.125,
        mean_abs_jerk=0.5,
        goal_reached=True,
    )


@dataclass
class Run:
    """The study that ran, its participants, and what the runtime reported per trial."""

    study: dict[str, Any]
    participants: list[dict[str, Any]]
    safety_stops: dict[int, int]
    metrics: dict[int, p.TrialMetrics]


def _run_trial(exp: Api, sink: DatabaseSink, trial: dict[str, Any], partner: str | None) -> int:
    """Arm, start and end one trial; every other trial is ended by the runtime's event with
    telemetry (its safety stops returned), the others by the experimenter (None)."""
    path = f"/api/trials/{trial['id']}"
    exp.check("POST", f"{path}/arm", json={"partner": partner} if partner else {})
    exp.check("POST", f"{path}/start")
    if trial["id"] % 2:
        exp.check("POST", f"{path}/complete")
        return -1
    stops = trial["id"] % 3
    telemetry = p.Telemetry(
        duration_s=12.5, path_length_m=6.0, safety_stops=stops, planner=trial["planner"]
    )
    event = p.TrialEnded(
        trial_id=str(trial["id"]), reason="goal_reached", telemetry=telemetry, time=time.time()
    )
    sink.trial_ended(ROBOT, event)
    assert exp.check("GET", path)["state"] == "awaiting_response"
    return stops


def _answer(exp: Api, trial: dict[str, Any], walker: str, salt: int) -> None:
    exp.check(
        "POST",
        f"/api/trials/{trial['id']}/responses",
        201,
        json={
            "idempotency_key": f"sheet-{trial['id']}-{walker}",
            "participant": walker,
            "instrument": PROTOCOL["instrument"],
            "answers": answers_for(trial["id"] + salt),
        },
    )


@pytest.fixture
def run(clients: Clients) -> Iterator[Run]:
    """Two participants, every trial run and rated; the last trial of each has no metrics (a
    robot without the simulator)."""
    exp = clients.experimenter
    study = exp.check("POST", "/api/studies", 201, json={"protocol": PROTOCOL})
    add_members(clients.admin, study["id"], "ana")
    enrol = {"consent_given": True, "consent_form_version": "2.1"}
    participants = [
        exp.check("POST", f"/api/studies/{study['id']}/participants", 201, json=enrol)
        for _ in range(2)
    ]
    engine = make_engine(clients.settings.database_url)
    sink = DatabaseSink(engine)
    result = Run(study, participants, {}, {})
    for participant in participants:
        exp.check("POST", f"/api/participants/{participant['id']}/sessions", 201)
        schedule = exp.check("GET", f"/api/participants/{participant['id']}/schedule")
        other = next(q["code"] for q in participants if q["id"] != participant["id"])
        for trial in schedule:
            partner = other if trial["scenario"] == "two_person" else None
            result.safety_stops[trial["id"]] = _run_trial(exp, sink, trial, partner)
            if trial is not schedule[-1]:
                result.metrics[trial["id"]] = metrics_of(trial["id"])
                sink.metrics(ROBOT, result.metrics[trial["id"]])
            _answer(exp, trial, participant["code"], 0)
            if partner:
                _answer(exp, trial, partner, 1)
    yield result
    engine.dispose()


def _csv(api: Api, study_id: int, name: str, **params: Any) -> tuple[list[dict[str, str]], str]:
    reply = api.call("GET", f"/api/studies/{study_id}/{name}", params=params)
    assert reply.status_code == 200, reply.text
    return list(csv.DictReader(io.StringIO(reply.text))), reply.headers["x-withdrawn-left-out"]


def test_the_trial_export_joins_the_tidy_export_sheet_for_sheet(clients: Clients, run: Run) -> None:
    study_id = run.study["id"]
    tidy, _ = _csv(clients.analyst, study_id, "export.csv")
    trials, left_out = _csv(clients.analyst, study_id, "trials.csv")
    assert left_out == "0"
    assert list(trials[0]) == list(COLUMNS)
    by_key = {(row["trial"], row["participant"]): row for row in trials}
    assert len(by_key) == len(trials) == 2 * (3 + 3 * 2)  # a row per walker of every trial
    sheets = {(row["trial"], row["participant"]): row for row in tidy}
    assert set(sheets) == set(by_key)
    for key, sheet in sheets.items():
        assert {c: by_key[key][c] for c in SHARED} == {c: sheet[c] for c in SHARED}
    for row in trials:
        trial_id = int(row["trial"])
        assert (row["state"], row["aborted"]) == ("responded", "false")
        stops = run.safety_stops[trial_id]
        assert row["safety_stops"] == ("" if stops < 0 else str(stops))
        assert row["end_reason"] == ("completed_by_experimenter" if stops < 0 else "goal_reached")
        stored = run.metrics.get(trial_id)
        expected = stored.model_dump(mode="json") if stored else {}
        assert {m: row[m] for m in METRICS} == {
            m: "" if m not in expected else "true" if expected[m] is True else str(expected[m])
            for m in METRICS
        }


def test_roles_name_whose_schedule_holds_the_trial(clients: Clients, run: Run) -> None:
    trials, _ = _csv(clients.analyst, run.study["id"], "trials.csv")
    for participant in run.participants:
        own = {str(t["id"]) for t in clients.experimenter.check(
            "GET", f"/api/participants/{participant['id']}/schedule"
        )}  # fmt: skip
        mine = [row for row in trials if row["participant"] == participant["code"]]
        assert {r["trial"] for r in mine if r["role"] == "scheduled"} == own
        walked_along = [r for r in mine if r["role"] == "partner"]
        assert len(walked_along) == 3
        assert {r["scenario"] for r in walked_along} == {"two_person"}


def test_the_analysis_reads_and_joins_both_files(
    clients: Clients, run: Run, tmp_path: Path
) -> None:
    for name in ("export.csv", "trials.csv"):
        text = clients.analyst.check("GET", f"/api/studies/{run.study['id']}/{name}")
        (tmp_path / name).write_text(text, encoding="utf-8")
    data = load(tmp_path / "export.csv")
    joined, warnings = join_ratings(data, load_trials(tmp_path / "trials.csv"))
    assert warnings == []
    assert joined["composite"].notna().all()
    by_runtime = joined["trial"].astype(int).map(run.safety_stops) >= 0
    assert (joined["safety_stops"].notna() == by_runtime).all()
    measured = joined["trial"].astype(int).isin(list(run.metrics))
    assert not measured.all()
    assert (joined["min_person_distance_m"].notna() == measured).all()


def test_withdrawn_participants_are_left_out_unless_asked(clients: Clients, run: Run) -> None:
    study_id = run.study["id"]
    gone, stays = run.participants
    clients.experimenter.check(
        "POST", f"/api/participants/{gone['id']}/withdraw", json={"reason": "asked"}
    )
    tidy, tidy_left_out = _csv(clients.analyst, study_id, "export.csv")
    trials, left_out = _csv(clients.analyst, study_id, "trials.csv")
    assert left_out == tidy_left_out == "1"
    assert {r["participant"] for r in trials} == {stays["code"]}
    assert {(r["trial"], r["participant"]) for r in trials} == {
        (r["trial"], r["participant"]) for r in tidy
    }
    everyone, none_left_out = _csv(
        clients.analyst, study_id, "trials.csv", include_withdrawn="true"
    )
    assert none_left_out == "0"
    assert len(everyone) == 18
    audit = clients.admin.check("GET", f"/api/studies/{study_id}/audit")
    reads = [e for e in audit if e["action"] == "trials.csv"]
    assert [
        (e["actor"], e["detail"]["rows"], e["detail"]["withdrawn_left_out"]) for e in reads
    ] == [
        ("ana", 9, 1),
        ("ana", 18, 0),
    ]


def test_the_trial_export_needs_a_member_who_may_read(clients: Clients) -> None:
    study = clients.experimenter.check("POST", "/api/studies", 201, json={"protocol": PROTOCOL})
    paths = [f"/api/studies/{study['id']}/{name}" for name in ("trials.csv", "export.csv")]
    assert [clients.anonymous.get(path).status_code for path in paths] == [401, 401]
    assert [clients.analyst.call("GET", path).status_code for path in paths] == [404, 404]
    add_members(clients.admin, study["id"], "ana")
    assert [clients.analyst.call("GET", path).status_code for path in paths] == [200, 200]


def test_the_metric_columns_are_the_protocols() -> None:
    """The analysis names the columns (it imports nothing of the runtime); they must be the
    simulator's metrics and the runtime's telemetry fields, or a metric would export as blank."""
    envelope = {*p.Message.model_fields, "trial_id", "scenario", "approach"}
    assert set(METRICS) == set(p.TrialMetrics.model_fields) - envelope
    assert set(TELEMETRY) <= set(p.Telemetry.model_fields)
