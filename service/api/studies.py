"""Studies, participants, sessions and schedules.

Every route reaches its study through :mod:`service.access`: a study the caller is not a member
of answers 404, as one that does not exist. The members routes are in :mod:`service.api.members`.
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Depends
from fastapi.responses import PlainTextResponse, Response
from sqlmodel import Session, col, select

from service.access import (
    visible_participant,
    visible_session,
    visible_studies,
    visible_study,
)
from service.answer_export import ANSWER_FILES, AnswerFile, audited_answer_export
from service.api import members
from service.api.params import RowId
from service.api.schemas import (
    AuditOut,
    CodebookOut,
    DeletedDataOut,
    EnrolRequest,
    ParticipantOut,
    ResponseOut,
    SessionOut,
    StudyCreate,
    StudyOut,
    TrialOut,
    WithdrawRequest,
)
from service.api.views import (
    INCLUDE_WITHDRAWN,
    LEFT_OUT_HEADER,
    response_outs,
    study_out,
    study_outs,
    trial_outs,
)
from service.auth import Actor, require
from service.codebook import codebook
from service.db.models import AuditEvent, Participant, Study, StudySession, Trial, TrialState
from service.deps import get_db
from service.export import AuditedExport, audited_export, csv_text, tidy_csv
from service.phase_forms import forms_of
from service.studies import delete_participant_data, enrol, participants_of, schedule_of, withdraw
from service.study_creation import create_study_from_request
from service.study_sessions import close_session, open_session
from service.templates_catalog import template_names
from service.trial_export import audited_trial_export, trials_csv

router = APIRouter(prefix="/api", tags=["studies"])
EXPERIMENTER = require("experimenter")
READER = require("experimenter", "analyst")
router.include_router(members.router)


@router.get("/templates")
def list_templates(_: Actor = Depends(READER)) -> list[str]:
    return template_names()


@router.post("/studies", response_model=StudyOut, status_code=201)
def post_study(
    body: StudyCreate, actor: Actor = Depends(EXPERIMENTER), db: Session = Depends(get_db)
) -> StudyOut:
    """Create a study from a protocol (YAML text, an object, or a shipped template)."""
    study = create_study_from_request(db, body, actor.name)
    db.commit()
    db.refresh(study)
    return study_out(db, study)


@router.get("/studies", response_model=list[StudyOut])
def list_studies(actor: Actor = Depends(READER), db: Session = Depends(get_db)) -> list[StudyOut]:
    """The studies the caller is a member of (every study for an admin)."""
    return study_outs(db, db.exec(visible_studies(actor)).all())


@router.get("/studies/{study_id}", response_model=StudyOut)
def read_study(
    study_id: RowId, actor: Actor = Depends(READER), db: Session = Depends(get_db)
) -> StudyOut:
    return study_out(db, visible_study(db, actor, study_id))


@router.get("/studies/{study_id}/protocol", response_class=PlainTextResponse)
def read_protocol(
    study_id: RowId, actor: Actor = Depends(READER), db: Session = Depends(get_db)
) -> str:
    return visible_study(db, actor, study_id).protocol_yaml


@router.post("/studies/{study_id}/participants", response_model=ParticipantOut, status_code=201)
def post_participant(
    study_id: RowId,
    body: EnrolRequest,
    actor: Actor = Depends(EXPERIMENTER),
    db: Session = Depends(get_db),
) -> Participant:
    """Enrol a participant; the counterbalanced schedule is created with them."""
    participant = enrol(
        db,
        visible_study(db, actor, study_id),
        consent_form_version=body.consent_form_version,
        consent_given=body.consent_given,
        actor=actor.name,
        code=body.code,
        label=body.label,
        language=body.language,
    )
    db.commit()
    db.refresh(participant)
    return participant


@router.get("/studies/{study_id}/participants", response_model=list[ParticipantOut])
def list_participants(
    study_id: RowId, actor: Actor = Depends(READER), db: Session = Depends(get_db)
) -> list[Participant]:
    visible_study(db, actor, study_id)
    return participants_of(db, study_id)


@router.get("/participants/{participant_id}", response_model=ParticipantOut)
def read_participant(
    participant_id: RowId, actor: Actor = Depends(READER), db: Session = Depends(get_db)
) -> Participant:
    return visible_participant(db, actor, participant_id)


@router.post("/participants/{participant_id}/withdraw", response_model=ParticipantOut)
def post_withdraw(
    participant_id: RowId,
    body: WithdrawRequest,
    actor: Actor = Depends(EXPERIMENTER),
    db: Session = Depends(get_db),
) -> Participant:
    """Withdraw a participant; with ``delete_data`` their answers are deleted in the same
    transaction (the export and analysis leave a withdrawn participant out either way)."""
    participant = withdraw(
        db,
        visible_participant(db, actor, participant_id),
        body.reason,
        actor.name,
        delete_data=body.delete_data,
    )
    db.commit()
    db.refresh(participant)
    return participant


@router.post("/participants/{participant_id}/delete-data", response_model=DeletedDataOut)
def post_delete_data(
    participant_id: RowId, actor: Actor = Depends(EXPERIMENTER), db: Session = Depends(get_db)
) -> DeletedDataOut:
    """Delete the answers of a participant who withdrew earlier (409 for one still taking
    part); answers how many responses, item responses and audit events were cleared."""
    counts = delete_participant_data(db, visible_participant(db, actor, participant_id), actor.name)
    db.commit()
    return DeletedDataOut(**counts)


@router.get("/participants/{participant_id}/schedule", response_model=list[TrialOut])
def read_schedule(
    participant_id: RowId, actor: Actor = Depends(READER), db: Session = Depends(get_db)
) -> list[TrialOut]:
    visible_participant(db, actor, participant_id)
    return trial_outs(db, schedule_of(db, participant_id))


@router.post("/participants/{participant_id}/sessions", response_model=SessionOut, status_code=201)
def post_session(
    participant_id: RowId, actor: Actor = Depends(EXPERIMENTER), db: Session = Depends(get_db)
) -> StudySession:
    """Open a session (a sitting) for a participant; at most one is open at a time."""
    session = open_session(db, visible_participant(db, actor, participant_id), actor.name)
    db.commit()
    db.refresh(session)
    return session


@router.get("/sessions/{session_id}", response_model=SessionOut)
def read_session(
    session_id: RowId, actor: Actor = Depends(READER), db: Session = Depends(get_db)
) -> StudySession:
    return visible_session(db, actor, session_id)


@router.post("/sessions/{session_id}/end", response_model=SessionOut)
def end_session(
    session_id: RowId, actor: Actor = Depends(EXPERIMENTER), db: Session = Depends(get_db)
) -> StudySession:
    """End a session: its tablet is unpaired and its pairing code void."""
    session = close_session(db, visible_session(db, actor, session_id), actor.name)
    db.commit()
    db.refresh(session)
    return session


@router.get("/studies/{study_id}/trials", response_model=list[TrialOut])
def list_trials(
    study_id: RowId,
    state: TrialState | None = None,
    actor: Actor = Depends(READER),
    db: Session = Depends(get_db),
) -> list[TrialOut]:
    visible_study(db, actor, study_id)
    query = select(Trial).where(Trial.study_id == study_id)
    if state is not None:
        query = query.where(Trial.state == state)
    query = query.order_by(col(Trial.participant_id), col(Trial.position))
    return trial_outs(db, db.exec(query).all())


@router.get(
    "/studies/{study_id}/export.csv",
    response_class=Response,
    responses={200: {"content": {"text/csv": {}}, "description": "the tidy export (CSV)"}},
)
def export_csv(
    study_id: RowId,
    include_withdrawn: bool = INCLUDE_WITHDRAWN,
    actor: Actor = Depends(READER),
    db: Session = Depends(get_db),
) -> Response:
    """The tidy export: one row per item response (the format ``analysis`` reads). Withdrawn
    participants are left out unless ``include_withdrawn``; the ``X-Withdrawn-Left-Out`` header
    says how many were. The download is audited (``export.csv``)."""
    study = visible_study(db, actor, study_id)
    export = audited_export(
        db, study, actor.name, "export.csv", include_withdrawn=include_withdrawn
    )
    return _csv_download(study, "tidy", tidy_csv(export.rows), export)


def _csv_download(study: Study, name: str, text: str, export: AuditedExport) -> Response:
    """A CSV download named after the study, saying how many withdrawn participants it left
    out: every export's answer."""
    return Response(
        text,
        media_type="text/csv; charset=utf-8",
        headers={
            "Content-Disposition": f'attachment; filename="{study.slug}-{name}.csv"',
            LEFT_OUT_HEADER: str(export.withdrawn_left_out),
        },
    )


@router.get(
    "/studies/{study_id}/trials.csv",
    response_class=Response,
    responses={200: {"content": {"text/csv": {}}, "description": "the trial export (CSV)"}},
)
def trials_export_csv(
    study_id: RowId,
    include_withdrawn: bool = INCLUDE_WITHDRAWN,
    actor: Actor = Depends(READER),
    db: Session = Depends(get_db),
) -> Response:
    """The trial export: one row per trial and participant, with its state, end reason, the
    simulator's metrics and the runtime's safety stops (what ``analysis`` joins with the tidy
    export). Withdrawn participants are left out as in ``export.csv``; audited (``trials.csv``)."""
    study = visible_study(db, actor, study_id)
    export = audited_trial_export(db, study, actor.name, include_withdrawn=include_withdrawn)
    return _csv_download(study, "trials", trials_csv(export.rows), export)


def _csv_doc(what: str) -> dict[int | str, dict[str, Any]]:
    return {200: {"content": {"text/csv": {}}, "description": what}}


def _answer_route(name: str, answer_file: AnswerFile) -> None:
    """``GET /studies/{id}/<name>``: one of the answer downloads (:data:`ANSWER_FILES`), with
    withdrawn participants left out as in ``export.csv``, audited under its name."""

    def download(
        study_id: RowId,
        include_withdrawn: bool = INCLUDE_WITHDRAWN,
        actor: Actor = Depends(READER),
        db: Session = Depends(get_db),
    ) -> Response:
        study = visible_study(db, actor, study_id)
        export = audited_answer_export(
            db, study, name, actor.name, include_withdrawn=include_withdrawn
        )
        text = csv_text(export.rows, answer_file.columns)
        return _csv_download(study, name.removesuffix(".csv"), text, export)

    router.add_api_route(
        f"/studies/{{study_id}}/{name}",
        download,
        methods=["GET"],
        name=f"{name.removesuffix('.csv')}_export_csv",
        response_class=Response,
        responses=_csv_doc(f"{answer_file.description} (CSV)"),
        description=f"{answer_file.description}; withdrawn participants are left out as in "
        f"export.csv; audited ({name}).",
    )


for _name, _answer_file in ANSWER_FILES.items():
    _answer_route(_name, _answer_file)


@router.get("/studies/{study_id}/codebook", response_model=CodebookOut)
def read_codebook(
    study_id: RowId, actor: Actor = Depends(READER), db: Session = Depends(get_db)
) -> CodebookOut:
    """Every item, subscale and scoring rule of the study's instruments, with the download
    that holds each answer, and the blinded condition labels with their planners."""
    return CodebookOut.model_validate(codebook(db, visible_study(db, actor, study_id)))


@router.get("/participants/{participant_id}/forms", response_model=list[ResponseOut])
def list_forms(
    participant_id: RowId, actor: Actor = Depends(READER), db: Session = Depends(get_db)
) -> list[ResponseOut]:
    """The participant's pre- and post-study forms, as stored."""
    visible_participant(db, actor, participant_id)
    return response_outs(db, forms_of(db, participant_id))


@router.get("/studies/{study_id}/audit", response_model=list[AuditOut])
def read_audit(
    study_id: RowId, actor: Actor = Depends(require("admin")), db: Session = Depends(get_db)
) -> list[AuditEvent]:
    visible_study(db, actor, study_id)
    query = select(AuditEvent).where(AuditEvent.study_id == study_id)
    return list(db.exec(query.order_by(col(AuditEvent.id))))
