"""What the service does when a runtime reports: complete, abort, attach metrics.

Runs on the robot link's threads with a database session of its own. A report counts only for
the robot whose key it came on (``navstudy/<robot>/...``) and for a trial of that robot's study;
anything else, and a report about a trial that is not (or no longer) in the matching state, is
refused and logged as a warning naming the robot, the key and why (rate-limited: the first of a
kind, then every 100th). Events can arrive twice or late (a runtime restarting), and the
experimenter may have aborted the trial by hand already: those are refused the same way.

- ``trial_ended`` completes (``goal_reached``, ``timeout``) or aborts (any other reason, e.g.
  ``estop``, ``fault``, ``service_lost``: the runtime re-sends after a service restart what it
  ended while the service was away) a trial running on that robot. Telemetry whose planner or
  checkpoint differs from the trial's arming aborts it as ``planner_mismatch`` instead.
- The one exception: a trial the runtime ended as ``stopped`` was stopped at someone's request,
  the service's own when the experimenter completes, aborts or stops it; its event only brings
  the telemetry, to that robot's trial, once it ran, and only if it has no telemetry yet. The
  request that asked decides what becomes of the trial: were the event to complete the trial, it
  would race the experimenter's own complete or abort, which is still in flight when it arrives.
- ``metrics`` are stored once per trial of that robot that ran; a second set is refused.
- ``planner_mismatch`` (from the link, which has stopped the robot already) aborts the trial.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from sqlalchemy import Engine
from sqlmodel import Session, col, select

from policy_runtime import protocol as p
from service import audit, trials
from service.db.models import Study, Trial
from service.db.models import TrialState as S
from service.db.rows import stored_id
from service.errors import Conflict, DomainError
from service.robot_link import PlannerMismatch, WarningThrottle, short
from service.trial_end_reasons import COMPLETING, REQUESTED
from service.trial_states import ACTIVE_STATES

log = logging.getLogger(__name__)
MAX_TRIAL_ID = 2**31 - 1
REASON_CHARS = 500  # Trial.abort_reason


def _trial_id(text: str) -> int | None:
    """A trial id the service gave out (a positive integer in the id column's range), or None."""
    if not (text.isascii() and text.isdigit()) or len(text) > 10:
        return None
    value = int(text)
    return value if 0 < value <= MAX_TRIAL_ID else None


def _mismatch(trial: Trial, telemetry: p.Telemetry) -> PlannerMismatch | None:
    """The telemetry's planner or checkpoint differs from what the trial's arming acked."""
    ack = trial.ack or {}
    planner = ack.get("active")
    if not isinstance(planner, str):
        return None
    armed_sha = ack.get("checkpoint_sha256")
    sha = telemetry.checkpoint_sha256
    if telemetry.planner == planner and sha == armed_sha:
        return None
    return PlannerMismatch(
        trial_id=stored_id(trial),
        source="trial_ended event",
        armed_planner=planner,
        armed_checkpoint_sha256=armed_sha,
        planner=telemetry.planner[:64],
        checkpoint_sha256=None if sha is None else sha[:64],
    )


class DatabaseSink:
    def __init__(self, engine: Engine) -> None:
        self.engine = engine
        self._warnings = WarningThrottle(log)

    def _refuse(self, robot_id: str, leaf: str, why: str, *detail: Any) -> None:
        """Warn about a refused report: robot, key and why (``why`` is ours, never a peer's)."""
        self._warnings.warn(
            (robot_id, leaf, why),
            f"robot %s: refused a report on %s: {why}",
            robot_id,
            p.key(robot_id, leaf),
            *detail,
        )

    def _trial_of(
        self, db: Session, robot_id: str, leaf: str, what: str, text: str
    ) -> Trial | None:
        """The trial ``text`` names if it belongs to ``robot_id``'s study; else refused."""
        trial_id = _trial_id(text)
        if trial_id is None:
            self._refuse(
                robot_id, leaf, f"{what} for %s, not a trial id of this service", short(text)
            )
            return None
        trial = db.get(Trial, trial_id)
        if trial is None:
            self._refuse(robot_id, leaf, f"{what} for trial %s, which does not exist", trial_id)
            return None
        study = db.get(Study, trial.study_id)
        owner = study.robot_id if study is not None else None
        if owner != robot_id:
            why = f"{what} for trial %s, a trial of robot %s"
            self._refuse(robot_id, leaf, why, trial_id, owner)
            return None
        return trial

    # --- events --------------------------------------------------------------------------

    def trial_ended(self, robot_id: str, event: p.TrialEnded) -> None:
        actor = f"runtime:{robot_id}"
        telemetry = event.telemetry.model_dump(mode="json")
        with Session(self.engine, expire_on_commit=False) as db:
            trial = self._trial_of(db, robot_id, "events", "trial_ended", event.trial_id)
            if trial is None:
                return
            if event.reason == REQUESTED:
                self._telemetry_only(db, robot_id, trial, event, actor)
                return
            if trial.state != S.running:
                why = "trial_ended (%s) for trial %s, which is %s, not running"
                self._refuse(robot_id, "events", why, event.reason, trial.id, trial.state)
                return
            mismatch = _mismatch(trial, event.telemetry)
            try:
                if mismatch is not None:
                    self._abort_mismatched(db, robot_id, trial, mismatch)
                    trial.telemetry = telemetry
                    db.commit()
                    self._aborted(robot_id, mismatch)
                    return
                if event.reason in COMPLETING:
                    trials.complete(
                        db, stored_id(trial), actor, end_reason=event.reason, telemetry=telemetry
                    )
                else:
                    detail = f": {event.detail}" if event.detail else ""
                    reason = f"{event.reason}{detail}"[:REASON_CHARS]
                    aborted = trials.abort(db, stored_id(trial), actor, reason)
                    aborted.telemetry = telemetry
                    aborted.end_reason = event.reason
                db.commit()
            except DomainError as exc:
                db.rollback()
                log.info("trial_ended for trial %s not applied: %s", trial.id, exc)

    def _telemetry_only(
        self, db: Session, robot_id: str, trial: Trial, event: p.TrialEnded, actor: str
    ) -> None:
        """A ``stopped`` trial's event: its telemetry, once, for a trial that ran."""
        if trial.started_at is None:
            why = "trial_ended (stopped) for trial %s, which is %s and never ran"
            self._refuse(robot_id, "events", why, trial.id, trial.state)
            return
        if trial.telemetry is not None:
            why = "trial_ended (stopped) for trial %s, which has its telemetry already"
            self._refuse(robot_id, "events", why, trial.id)
            return
        mismatch = _mismatch(trial, event.telemetry)
        if mismatch is not None:
            self._refuse(robot_id, "events", "telemetry kept, but %s", mismatch.describe())
        trial.telemetry = event.telemetry.model_dump(mode="json")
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

    def metrics(self, robot_id: str, metrics: p.TrialMetrics) -> None:
        with Session(self.engine, expire_on_commit=False) as db:
            trial = self._trial_of(db, robot_id, "sim/metrics", "metrics", metrics.trial_id)
            if trial is None:
                return
            try:
                trials.store_metrics(
                    db, stored_id(trial), metrics.model_dump(mode="json"), f"simulator:{robot_id}"
                )
                db.commit()
            except Conflict as exc:
                db.rollback()
                self._refuse(robot_id, "sim/metrics", "metrics refused: %s", exc)

    def runtime_lost(self, robot_id: str) -> None:
        """Abort the robot's running trials: nothing drives them any more."""
        with Session(self.engine, expire_on_commit=False) as db:
            running = db.exec(
                select(Trial.id)
                .join(Study, col(Study.id) == col(Trial.study_id))
                .where(Study.robot_id == robot_id, Trial.state == S.running)
            ).all()
            for trial_id in running:
                if trial_id is None:  # a stored row always has its id
                    continue
                aborted = trials.abort(
                    db,
                    trial_id,
                    f"runtime:{robot_id}",
                    f"runtime_lost: the runtime of {robot_id!r} disappeared mid-trial",
                )
                aborted.end_reason = "runtime_lost"
            db.commit()

    # --- the planner check ---------------------------------------------------------------

    def planner_mismatch(self, robot_id: str, mismatch: PlannerMismatch) -> None:
        """Abort the trial the link found driven by another planner (it stopped the robot)."""
        with Session(self.engine, expire_on_commit=False) as db:
            leaf = "status" if mismatch.source == "status" else "events"
            trial = self._trial_of(db, robot_id, leaf, "planner mismatch", str(mismatch.trial_id))
            if trial is None:
                return
            if trial.state not in ACTIVE_STATES:
                log.info(
                    "planner mismatch on robot %s: trial %s is %s already, not aborted",
                    robot_id,
                    trial.id,
                    trial.state,
                )
                return
            try:
                self._abort_mismatched(db, robot_id, trial, mismatch)
                db.commit()
                self._aborted(robot_id, mismatch)
            except DomainError as exc:
                db.rollback()
                log.info("planner mismatch for trial %s not applied: %s", trial.id, exc)

    def _abort_mismatched(
        self, db: Session, robot_id: str, trial: Trial, mismatch: PlannerMismatch
    ) -> None:
        actor = f"robot-link:{robot_id}"
        reason = f"planner_mismatch: {mismatch.describe()}"[:REASON_CHARS]
        aborted = trials.abort(db, stored_id(trial), actor, reason)
        aborted.end_reason = "planner_mismatch"
        audit.record(
            db,
            actor,
            "trial.planner_mismatch",
            "trial",
            trial.id,
            study_id=trial.study_id,
            robot_id=robot_id,
            **mismatch.detail(),
        )

    @staticmethod
    def _aborted(robot_id: str, mismatch: PlannerMismatch) -> None:
        log.warning(
            "robot %s: trial %s aborted for a planner mismatch (key %s): %s",
            robot_id,
            mismatch.trial_id,
            p.key(robot_id, "status" if mismatch.source == "status" else "events"),
            mismatch.describe(),
        )

    def follow(self, update: Callable[[trials.TrialChange], None]) -> Callable[[], None]:
        """Feed ``update`` the trials armed or running now, then every committed change."""
        unfollow = trials.follow_commits(self.engine, update)
        try:
            with Session(self.engine) as db:
                active = db.exec(
                    select(Trial, Study.robot_id)
                    .join(Study, col(Study.id) == col(Trial.study_id))
                    .where(col(Trial.state).in_([s.value for s in ACTIVE_STATES]))
                ).all()
                for trial, robot_id in active:
                    change = trials.TrialChange(
                        robot_id, stored_id(trial), str(trial.state), trial.ack
                    )
                    update(change)
        except Exception:  # the link must come up; the watch fills as trials move
            log.exception("could not read the armed and running trials for the planner check")
        return unfollow
