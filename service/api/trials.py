"""Trial actions (arm, start, stop, complete, abort, run again) and questionnaire responses.

Each route first checks, through :func:`service.access.check_trial`, that the caller may see the
trial's study (404 otherwise); a paired tablet instead reaches only its own session's trials.
"""

from __future__ import annotations

from fastapi import APIRouter, Depends, HTTPException, Request, Response
from pydantic import BaseModel, ConfigDict
from sqlmodel import Session

from service import trials
from service.access import check_trial
from service.api.params import RowId
from service.api.schemas import AbortRequest, ArmRequest, ResponseCreate, ResponseOut, TrialOut
from service.api.views import response_out, response_outs, trial_out
from service.auth import Actor, require
from service.db.models import Trial
from service.deps import get_db
from service.responses import record_response, responses_to

router = APIRouter(prefix="/api/trials", tags=["trials"])
EXPERIMENTER = require("experimenter")
RESPONDENT = require("experimenter", "tablet")


def robot_of(request: Request) -> trials.Robot | None:
    return getattr(request.app.state, "robot", None)


def _done(db: Session, trial: Trial) -> TrialOut:
    db.commit()
    db.refresh(trial)
    return trial_out(db, trial)


@router.get("/{trial_id}", response_model=TrialOut)
def read_trial(
    trial_id: RowId,
    actor: Actor = Depends(require("experimenter", "analyst")),
    db: Session = Depends(get_db),
) -> TrialOut:
    check_trial(db, actor, trial_id)
    return trial_out(db, trials.get_trial(db, trial_id))


@router.post("/{trial_id}/arm", response_model=TrialOut)
def arm(
    trial_id: RowId,
    request: Request,
    body: ArmRequest | None = None,
    actor: Actor = Depends(EXPERIMENTER),
    db: Session = Depends(get_db),
) -> TrialOut:
    """Switch the robot to the trial's planner; the runtime's acknowledgement is stored."""
    body = body or ArmRequest()
    check_trial(db, actor, trial_id)
    trial = trials.arm(
        db,
        trial_id,
        actor.name,
        robot_of(request),
        session_id=body.session_id,
        partner=body.partner,
    )
    return _done(db, trial)


@router.post("/{trial_id}/disarm", response_model=TrialOut)
def disarm(
    trial_id: RowId, actor: Actor = Depends(EXPERIMENTER), db: Session = Depends(get_db)
) -> TrialOut:
    check_trial(db, actor, trial_id)
    return _done(db, trials.disarm(db, trial_id, actor.name))


@router.post("/{trial_id}/start", response_model=TrialOut)
def start(
    trial_id: RowId,
    request: Request,
    actor: Actor = Depends(EXPERIMENTER),
    db: Session = Depends(get_db),
) -> TrialOut:
    """Send the goal (the protocol's distance ahead) and let the robot drive."""
    check_trial(db, actor, trial_id)
    return _done(db, trials.start(db, trial_id, actor.name, robot_of(request)))


@router.post("/{trial_id}/stop", response_model=TrialOut)
def stop(
    trial_id: RowId,
    request: Request,
    actor: Actor = Depends(EXPERIMENTER),
    db: Session = Depends(get_db),
) -> TrialOut:
    """Stop the robot; the trial stays running until it is completed or aborted."""
    check_trial(db, actor, trial_id)
    return _done(db, trials.stop_robot(db, trial_id, actor.name, robot_of(request)))


@router.post("/{trial_id}/complete", response_model=TrialOut)
def complete(
    trial_id: RowId,
    request: Request,
    actor: Actor = Depends(EXPERIMENTER),
    db: Session = Depends(get_db),
) -> TrialOut:
    """Complete a running trial: the robot stops, the questionnaire opens."""
    check_trial(db, actor, trial_id)
    return _done(db, trials.complete(db, trial_id, actor.name, robot_of(request)))


@router.post("/{trial_id}/abort", response_model=TrialOut)
def abort(
    trial_id: RowId,
    body: AbortRequest,
    request: Request,
    actor: Actor = Depends(EXPERIMENTER),
    db: Session = Depends(get_db),
) -> TrialOut:
    check_trial(db, actor, trial_id)
    return _done(db, trials.abort(db, trial_id, actor.name, body.reason, robot_of(request)))


class RerunRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    when: trials.RerunWhen


@router.post("/{trial_id}/rerun", response_model=TrialOut, status_code=201)
def rerun(
    trial_id: RowId,
    body: RerunRequest,
    actor: Actor = Depends(EXPERIMENTER),
    db: Session = Depends(get_db),
) -> TrialOut:
    """Run an aborted trial again: a new trial with its conditions, next or at the end; the
    aborted one stays in the record. 409 for a trial that was not aborted or is run again."""
    check_trial(db, actor, trial_id)
    return _done(db, trials.rerun(db, trial_id, actor.name, body.when))


@router.post("/{trial_id}/request-response", response_model=TrialOut)
def request_response(
    trial_id: RowId, actor: Actor = Depends(EXPERIMENTER), db: Session = Depends(get_db)
) -> TrialOut:
    """Ask for the questionnaire of an aborted trial anyway."""
    check_trial(db, actor, trial_id)
    return _done(db, trials.request_response(db, trial_id, actor.name))


@router.post("/{trial_id}/responses", response_model=ResponseOut, status_code=201)
def post_response(
    trial_id: RowId,
    body: ResponseCreate,
    response: Response,
    actor: Actor = Depends(RESPONDENT),
    db: Session = Depends(get_db),
) -> ResponseOut:
    """Store one answer sheet; a retry with the same idempotency key returns it again (200).

    A paired tablet may answer only for trials of its own session.
    """
    if actor.role != "tablet":
        check_trial(db, actor, trial_id)
    elif trials.get_trial(db, trial_id).session_id != actor.session_id:
        raise HTTPException(403, "this tablet is paired with another session")
    stored = record_response(
        db,
        trial_id,
        idempotency_key=body.idempotency_key,
        participant_code=body.participant,
        instrument_id=body.instrument,
        answers=body.answers,
        actor=actor.name,
    )
    if not stored.created:
        response.status_code = 200
    return response_out(db, stored)


@router.get("/{trial_id}/responses", response_model=list[ResponseOut])
def list_responses(
    trial_id: RowId,
    actor: Actor = Depends(require("experimenter", "analyst")),
    db: Session = Depends(get_db),
) -> list[ResponseOut]:
    check_trial(db, actor, trial_id)
    return response_outs(db, responses_to(db, trial_id))
