"""The experimenter console: log in and out, studies, enrolment, and the session runner page.

Forms post here (each with its CSRF token) and call the same domain functions the JSON API
routes call (:mod:`service.study_creation`, :mod:`service.studies`,
:mod:`service.study_sessions`), so a rule holds the same whether a script or a person breaks
it; a refused form is shown again with the reason and what to do. The runner's buttons call the
JSON API from the page (see ``static/runner.js``). Pages show only the studies the user is a
member of (:mod:`service.access`); an admin sees all, and manages a study's members on its page.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from typing import Annotated

import yaml
from fastapi import APIRouter, Depends, File, Form, Request, UploadFile
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from pydantic import ValidationError
from sqlmodel import Session, col, func, select
from starlette.concurrency import run_in_threadpool

from service import auth
from service.access import (
    add_member,
    members_of,
    remove_member,
    visible_participant,
    visible_studies,
    visible_study,
)
from service.api.params import RowId
from service.api.schemas import EnrolRequest, StudyCreate, WithdrawRequest
from service.auth import Actor
from service.db.models import Participant, QuestionnaireResponse, Study, StudySession, Trial
from service.db.rows import stored_id
from service.deps import get_db
from service.errors import Conflict, DomainError, FieldError
from service.labels import LANGUAGE_LABELS
from service.studies import (
    enrol,
    get_study,
    participants_of,
    planners_of,
    scenarios_of,
    withdraw,
)
from service.study_creation import create_study_from_request
from service.study_sessions import open_session, open_session_of, open_sessions_of
from service.templates_catalog import template_names
from service.trials import Progress, progress
from service.web.browser_session import log_out, require_csrf, save_session, start_session
from service.web.pages import condition_label, page_user, render

router = APIRouter(include_in_schema=False)
EXPERIMENTER = page_user("experimenter")
READER = page_user("experimenter", "analyst")
ADMIN = page_user("admin")
CsrfField = Annotated[str, Form(alias="csrf_token")]
MAX_PROTOCOL_BYTES = 256 * 1024


def _safe_next(next_url: str | None) -> str:
    """Only a path on this site: a login link must not send anyone elsewhere."""
    if next_url and next_url.startswith("/") and not next_url.startswith("//"):
        return next_url
    return "/studies"


def _see_other(request: Request, url: str) -> Response:
    return save_session(request, RedirectResponse(url, status_code=303))


def describe(exc: DomainError | ValidationError) -> str:
    """A domain or validation error as one sentence for a page."""
    if isinstance(exc, ValidationError):
        error = exc.errors()[0]
        where = ".".join(str(part) for part in error["loc"])
        return f"{where}: {error['msg']}"
    return str(exc)


@router.get("/")
def home() -> Response:
    return RedirectResponse("/studies", status_code=303)


@router.get("/login", response_class=HTMLResponse)
def login_page(request: Request, next: str | None = None) -> HTMLResponse:
    return render(request, "login.html", next=_safe_next(next))


@router.post("/login")
async def login(
    request: Request,
    csrf: CsrfField = "",
    username: Annotated[str, Form()] = "",
    password: Annotated[str, Form()] = "",
    next: Annotated[str, Form()] = "/studies",
) -> Response:
    """Async, so that the password's hash waits in the hash pool (its limits, per address and
    per account, apply) holding neither a worker thread nor a database slot."""
    require_csrf(request, csrf)
    user = await auth.login(request, username.strip(), password)
    if user is None:
        return render(
            request,
            "login.html",
            status_code=401,
            next=_safe_next(next),
            username=username,
            error="Unknown user or wrong password. Check both and try again; "
            "an administrator can set a new password with 'navstudy user passwd USERNAME'.",
        )
    await run_in_threadpool(start_session, request, user)
    return _see_other(request, _safe_next(next))


@router.post("/logout")
def logout(request: Request, csrf: CsrfField = "") -> Response:
    require_csrf(request, csrf)
    log_out(request)
    return _see_other(request, "/login")


# --- studies ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class StudyRow:
    """A line of the studies page: the study, how many people it enrolled and sheets it holds."""

    study: Study
    participants: int
    responses: int


def _study_rows(db: Session, actor: Actor) -> list[StudyRow]:
    """The studies ``actor`` sees with their counts (three queries, however many studies)."""
    studies = db.exec(visible_studies(actor)).all()
    ids = [stored_id(s) for s in studies]
    enrolled = dict(
        db.exec(
            select(Participant.study_id, func.count())
            .where(col(Participant.study_id).in_(ids))
            .group_by(col(Participant.study_id))
        ).all()
    )
    answered = dict(
        db.exec(
            select(Trial.study_id, func.count())
            .select_from(QuestionnaireResponse)
            .join(Trial, col(Trial.id) == QuestionnaireResponse.trial_id)
            .where(col(Trial.study_id).in_(ids))
            .group_by(col(Trial.study_id))
        ).all()
    )
    return [
        StudyRow(s, enrolled.get(i, 0), answered.get(i, 0))
        for s, i in zip(studies, ids, strict=True)
    ]


def _studies_page(
    request: Request, actor: Actor, db: Session, status_code: int = 200, **context: object
) -> HTMLResponse:
    return render(
        request,
        "studies.html",
        actor=actor,
        status_code=status_code,
        studies=_study_rows(db, actor),
        templates=template_names(),
        **context,
    )


@router.get("/studies", response_class=HTMLResponse)
def studies_page(
    request: Request, actor: Actor = Depends(READER), db: Session = Depends(get_db)
) -> HTMLResponse:
    return _studies_page(request, actor, db)


def _protocol_text(upload: UploadFile | None) -> str | None:
    """The uploaded protocol's text; the form is parsed already, so this reads the spooled
    file (in the threadpool, as the page handlers run)."""
    if upload is None or not upload.filename:
        return None
    raw = upload.file.read(MAX_PROTOCOL_BYTES + 1)
    if len(raw) > MAX_PROTOCOL_BYTES:
        raise FieldError(["protocol_file"], "is larger than 256 KiB; is it the right file?")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise FieldError(["protocol_file"], "is not UTF-8 text (a YAML protocol)") from exc


@router.post("/studies")
def create_study_form(
    request: Request,
    csrf: CsrfField = "",
    source: Annotated[str, Form()] = "template",
    template: Annotated[str, Form()] = "",
    slug: Annotated[str, Form()] = "",
    title: Annotated[str, Form()] = "",
    protocol_file: Annotated[UploadFile | None, File()] = None,
    actor: Actor = Depends(EXPERIMENTER),
    db: Session = Depends(get_db),
) -> Response:
    """Create a study from an uploaded protocol file or a shipped template.

    A plain ``def``: creating the study is database work, so it runs in the threadpool, not
    on the event loop."""
    require_csrf(request, csrf)
    overrides = {k: v.strip() for k, v in (("slug", slug), ("title", title)) if v.strip()}
    try:
        if source == "file":
            text = _protocol_text(protocol_file)
            if text is None:
                raise FieldError(["protocol_file"], "choose a protocol file (YAML) to upload")
            body = StudyCreate(protocol_yaml=text, overrides=overrides)
        else:
            body = StudyCreate(template=template, overrides=overrides)
        created = create_study_from_request(db, body, actor.name)
        db.commit()
    except (DomainError, ValidationError) as exc:
        db.rollback()
        return _studies_page(
            request,
            actor,
            db,
            status_code=422,
            error=f"The study was not created: {describe(exc)}. "
            "Fix the protocol (or choose another slug) and submit it again.",
        )
    return _see_other(request, f"/studies/{created.id}?created=1")


def _consent_version(study: Study) -> str:
    protocol = yaml.safe_load(study.protocol_yaml) or {}
    return str(protocol.get("consent_form_version", "1.0"))


@dataclass(frozen=True)
class ParticipantRow:
    """A line of a study's participants table (``p``, the participant, as the template says)."""

    p: Participant
    progress: Progress
    open_session: StudySession | None


def _participant_rows(db: Session, study_id: int) -> list[ParticipantRow]:
    """The study's participants in enrolment order with their progress and open session
    (three queries, however many participants)."""
    participants = participants_of(db, study_id)
    ids = [stored_id(p) for p in participants]
    schedules: defaultdict[int, list[Trial]] = defaultdict(list)
    for trial in db.exec(select(Trial).where(col(Trial.participant_id).in_(ids))):
        schedules[trial.participant_id].append(trial)
    open_sessions = open_sessions_of(db, ids)
    return [
        ParticipantRow(p, progress(schedules[i]), open_sessions.get(i))
        for p, i in zip(participants, ids, strict=True)
    ]


def _study_page(
    request: Request,
    actor: Actor,
    db: Session,
    study_id: RowId,
    status_code: int = 200,
    **context: object,
) -> HTMLResponse:
    study = visible_study(db, actor, study_id)
    return render(
        request,
        "study.html",
        actor=actor,
        status_code=status_code,
        study=study,
        robot_id=study.robot_id,
        conditions=[condition_label(p, study.blinded) for p in planners_of(db, study_id)],
        scenarios=scenarios_of(db, study_id),
        participants=_participant_rows(db, study_id),
        consent_version=_consent_version(study),
        members=members_of(db, study_id) if actor.may("admin") else [],
        languages=[(code, LANGUAGE_LABELS.get(code, code)) for code in study.languages],
        language_names=LANGUAGE_LABELS,
        **context,
    )


@router.get("/studies/{study_id}", response_class=HTMLResponse)
def study_page(
    request: Request,
    study_id: RowId,
    created: bool = False,
    enrolled: str | None = None,
    withdrawn: str | None = None,
    deleted: int | None = None,
    actor: Actor = Depends(READER),
    db: Session = Depends(get_db),
) -> HTMLResponse:
    notice = None
    if created:
        notice = "Study created. Enrol the first participant below."
    elif enrolled:
        notice = f"Enrolled {enrolled}; their counterbalanced schedule is ready."
    elif withdrawn and deleted is not None:
        notice = f"Withdrew {withdrawn} and deleted their {deleted} answer sheet(s)."
    elif withdrawn:
        notice = f"Withdrew {withdrawn}; exports and the analysis leave them out."
    return _study_page(request, actor, db, study_id, notice=notice)


@router.post("/studies/{study_id}/participants")
def enrol_form(
    request: Request,
    study_id: RowId,
    csrf: CsrfField = "",
    consent_form_version: Annotated[str, Form()] = "",
    consent_given: Annotated[bool, Form()] = False,
    code: Annotated[str, Form()] = "",
    label: Annotated[str, Form()] = "",
    language: Annotated[str, Form()] = "",
    actor: Actor = Depends(EXPERIMENTER),
    db: Session = Depends(get_db),
) -> Response:
    """Enrol from the study page's form: consent, an optional code and tablet label, and the
    language (one of the study's; the form offers them, the first chosen by default) that the
    participant's forms and tablet speak."""
    require_csrf(request, csrf)
    try:
        body = EnrolRequest(
            consent_given=consent_given,
            consent_form_version=consent_form_version.strip(),
            code=code.strip() or None,
            label=label,
            language=language.strip() or None,
        )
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
    except (DomainError, ValidationError) as exc:
        db.rollback()
        return _study_page(
            request,
            actor,
            db,
            study_id,
            status_code=422,
            error=f"Not enrolled: {describe(exc)}. Record consent first, then enrol again.",
        )
    return _see_other(request, f"/studies/{study_id}?enrolled={participant.code}")


def _answer_sheets(db: Session, participant_id: int) -> int:
    query = select(func.count()).select_from(QuestionnaireResponse)
    return db.exec(query.where(QuestionnaireResponse.participant_id == participant_id)).one()


@router.post("/participants/{participant_id}/withdraw")
def withdraw_form(
    request: Request,
    participant_id: RowId,
    csrf: CsrfField = "",
    reason: Annotated[str, Form()] = "",
    delete_data: Annotated[bool, Form()] = False,
    confirm_code: Annotated[str, Form()] = "",
    actor: Actor = Depends(EXPERIMENTER),
    db: Session = Depends(get_db),
) -> Response:
    """Withdraw a participant; deleting their answers as well must be confirmed by typing
    their code (it cannot be undone)."""
    require_csrf(request, csrf)
    participant = visible_participant(db, actor, participant_id)
    code, study_id = participant.code, participant.study_id
    sheets = _answer_sheets(db, participant_id)
    try:
        if delete_data and confirm_code.strip().upper() != code.upper():
            raise FieldError(
                ["confirm_code"], f"type the participant's code {code} to confirm the deletion"
            )
        body = WithdrawRequest(reason=reason.strip() or None, delete_data=delete_data)
        withdraw(db, participant, body.reason, actor.name, delete_data=body.delete_data)
        db.commit()
    except (DomainError, ValidationError) as exc:
        db.rollback()
        status_code = 422 if isinstance(exc, FieldError | ValidationError) else 409
        return _study_page(
            request,
            actor,
            db,
            study_id,
            status_code=status_code,
            error=f"{code} was not withdrawn: {describe(exc)}.",
        )
    done = f"withdrawn={code}" + (f"&deleted={sheets}" if delete_data else "")
    return _see_other(request, f"/studies/{study_id}?{done}")


@router.post("/studies/{study_id}/members")
def add_member_form(
    request: Request,
    study_id: RowId,
    csrf: CsrfField = "",
    username: Annotated[str, Form()] = "",
    actor: Actor = Depends(ADMIN),
    db: Session = Depends(get_db),
) -> Response:
    require_csrf(request, csrf)
    try:
        add_member(db, visible_study(db, actor, study_id), username.strip(), actor.name)
        db.commit()
    except FieldError as exc:
        db.rollback()
        return _study_page(
            request,
            actor,
            db,
            study_id,
            status_code=422,
            error=f"Not added: {describe(exc)}. Give the username of an existing account.",
        )
    return _see_other(request, f"/studies/{study_id}#members")


@router.post("/studies/{study_id}/members/{user_id}/remove")
def remove_member_form(
    request: Request,
    study_id: RowId,
    user_id: RowId,
    csrf: CsrfField = "",
    actor: Actor = Depends(ADMIN),
    db: Session = Depends(get_db),
) -> Response:
    require_csrf(request, csrf)
    remove_member(db, visible_study(db, actor, study_id), user_id, actor.name)
    db.commit()
    return _see_other(request, f"/studies/{study_id}#members")


@router.post("/participants/{participant_id}/sessions")
def open_session_form(
    request: Request,
    participant_id: RowId,
    csrf: CsrfField = "",
    actor: Actor = Depends(EXPERIMENTER),
    db: Session = Depends(get_db),
) -> Response:
    """Open a session and go to its runner (an already open one is simply resumed)."""
    require_csrf(request, csrf)
    participant = visible_participant(db, actor, participant_id)
    try:
        open_session(db, participant, actor.name)
        db.commit()
    except Conflict as exc:
        db.rollback()
        if participant.withdrawn_at is not None:
            return _study_page(
                request, actor, db, participant.study_id, status_code=409, error=str(exc)
            )
    return _see_other(request, f"/participants/{participant_id}/run")


@router.get("/participants/{participant_id}/run", response_class=HTMLResponse)
def runner_page(
    request: Request,
    participant_id: RowId,
    actor: Actor = Depends(EXPERIMENTER),
    db: Session = Depends(get_db),
) -> HTMLResponse:
    """The session runner: schedule, current trial, robot status, tablet pairing, e-stop."""
    participant = visible_participant(db, actor, participant_id)
    study = get_study(db, participant.study_id)
    partners = db.exec(
        select(Participant.code).where(
            Participant.study_id == participant.study_id,
            Participant.id != participant_id,
            col(Participant.withdrawn_at).is_(None),
        )
    ).all()
    return render(
        request,
        "runner.html",
        actor=actor,
        study=study,
        robot_id=study.robot_id,
        participant=participant,
        session=open_session_of(db, participant_id),
        partners=partners,
        link_enabled=request.app.state.robot is not None,
    )
