"""What the service does when a runtime reports: complete, abort, attach metrics.

Runs on the robot link's threads with a database session of its own. A report about a trial
that is not (or no longer) in the matching state is logged and ignored: events can arrive twice or
late (a runtime restarting), and the experimenter may have aborted the trial by hand already.

A trial the runtime ended as ``stopped`` was stopped at someone's request, the service's own when
the experimenter completes, aborts or stops it; its event only brings the telemetry. The request
that asked decides what becomes of the trial: were the event to complete the trial, it would race
the experimenter's own complete or abort, which is still in flight when the event arrives.
"""

from __future__ import annotations

import logging

from sqlalchemy import Engine
from sqlmodel import Session, select

from policy_runtime import protocol as p
from service import audit, trials
from service.db.models import Study, Trial
from service.db.models import TrialState as S
from service.errors import DomainError

log = logging.getLogger(__name__)
COMPLETING = {"goal_reached", "timeout"}
REQUESTED = "stopped"


def _trial_id(text: str) -> int | None:
    return int(text) if text.isdigit() else None


class DatabaseSink:
    def __init__(self, engine: Engine) -> None:
        self.engine = engine

    def trial_ended(self, robot_id: str, event: p.TrialEnded) -> None:
        trial_id = _trial_id(event.trial_id)
        if trial_id is None:
            return
        actor = f"runtime:{robot_id}"
        telemetry = event.telemetry.model_dump(mode="json")
        with Session(self.engine, expire_on_commit=False) as db:
            trial = db.get(Trial, trial_id)
            if trial is None:
                return
            if trial.state != S.running or event.reason == REQUESTED:
                # The experimenter ended it, or is ending it: keep what the robot measured.
                if trial.telemetry is None and trial.started_at is not None:
                    trial.telemetry = telemetry
                    db.add(trial)
                    audit.record(
                        db,
                        actor,
                        "trial.telemetry",
                        "trial",
                        trial.id,
                        study_id=trial.study_id,
                        reason=event.reason,
                    )
                    db.commit()
                return
            try:
                if event.reason in COMPLETING:
                    trials.complete(
                        db, trial_id, actor, end_reason=event.reason, telemetry=telemetry
                    )
                else:
                    detail = f": {event.detail}" if event.detail else ""
                    aborted = trials.abort(db, trial_id, actor, f"{event.reason}{detail}")
                    aborted.telemetry = telemetry
                    aborted.end_reason = event.reason
                db.commit()
            except DomainError as exc:
                db.rollback()
                log.info("trial_ended for trial %s not applied: %s", trial_id, exc)

    def metrics(self, robot_id: str, metrics: p.TrialMetrics) -> None:
        trial_id = _trial_id(metrics.trial_id)
        if trial_id is None:
            return
        with Session(self.engine, expire_on_commit=False) as db:
            if db.get(Trial, trial_id) is None:
                return
            trials.store_metrics(
                db, trial_id, metrics.model_dump(mode="json"), f"simulator:{robot_id}"
            )
            db.commit()

    def runtime_lost(self, robot_id: str) -> None:
        """Abort the robot's running trials: nothing drives them any more."""
        with Session(self.engine, expire_on_commit=False) as db:
            running = db.exec(
                select(Trial.id)
                .join(Study, Study.id == Trial.study_id)
                .where(Study.robot_id == robot_id, Trial.state == S.running)
            ).all()
            for trial_id in running:
                trials.abort(
                    db,
                    trial_id,
                    f"runtime:{robot_id}",
                    f"runtime_lost: the runtime of {robot_id!r} disappeared mid-trial",
                )
                trial = db.get(Trial, trial_id)
                trial.end_reason = "runtime_lost"
            db.commit()
