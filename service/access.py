"""Who may see which study: the one access rule, and the membership that decides it.

Admins see and manage every study. Experimenters and analysts see only the studies they are
members of (:class:`service.db.models.StudyMember`); the creator of a study is its first member,
an admin adds and removes the others. Every router and page reaches a study, or a participant,
session or trial of one, through the ``visible_*`` functions here, and lists studies through
:func:`visible_studies`, so that the rule has one definition.

A study someone may not see answers exactly as a study that does not exist (404, the same
message): a non-member learns nothing, not even that the id is taken.
"""

from __future__ import annotations

from sqlalchemy import Exists, exists
from sqlalchemy.orm import Mapped
from sqlmodel import Session, col, select
from sqlmodel.sql.expression import SelectOfScalar

from service import audit
from service.auth import Actor
from service.db.models import (
    Participant,
    Role,
    Study,
    StudyMember,
    StudySession,
    Trial,
    User,
)
from service.db.rows import stored_id
from service.errors import FieldError, NotFound
from service.users import check_username


def sees_every_study(actor: Actor) -> bool:
    return actor.role == Role.admin


def _membership(actor: Actor, study_id: int | Mapped[int | None]) -> Exists:
    """SQL: ``actor`` is a member of the study whose id is ``study_id`` (a column or a value)."""
    return exists().where(
        col(StudyMember.study_id) == study_id, col(StudyMember.user_id) == actor.user_id
    )


def may_see(db: Session, actor: Actor, study_id: int) -> bool:
    if sees_every_study(actor):
        return True
    if actor.user_id is None:  # a paired tablet reaches its own session's trials only
        return False
    member: bool = db.exec(select(_membership(actor, study_id))).one()
    return member


def visible_studies(actor: Actor) -> SelectOfScalar[Study]:
    """The studies ``actor`` may see, in creation order (a query, to be refined or executed)."""
    query = select(Study).order_by(col(Study.id))
    if sees_every_study(actor):
        return query
    return query.where(_membership(actor, col(Study.id)))


def _hidden(noun: str, row_id: int) -> NotFound:
    """The answer for a row that does not exist and for one the caller may not see: the same."""
    return NotFound(f"{noun} {row_id} does not exist")


def _check(db: Session, actor: Actor, study_id: int | None, noun: str, row_id: int) -> None:
    if study_id is None or not may_see(db, actor, study_id):
        raise _hidden(noun, row_id)


def visible_study(db: Session, actor: Actor, study_id: int) -> Study:
    """The study, if ``actor`` may see it; else 404 as for a study that does not exist."""
    study = db.get(Study, study_id)
    if study is None:
        raise _hidden("study", study_id)
    _check(db, actor, study.id, "study", study_id)
    return study


def visible_participant(db: Session, actor: Actor, participant_id: int) -> Participant:
    participant = db.get(Participant, participant_id)
    if participant is None:
        raise _hidden("participant", participant_id)
    _check(db, actor, participant.study_id, "participant", participant_id)
    return participant


def visible_session(db: Session, actor: Actor, session_id: int) -> StudySession:
    session = db.get(StudySession, session_id)
    if session is None:
        raise _hidden("session", session_id)
    _check(db, actor, session.study_id, "session", session_id)
    return session


def check_trial(db: Session, actor: Actor, trial_id: int) -> None:
    """404 unless ``actor`` may see the trial's study. Reads only the study id, so the trial
    functions that then load (and lock) the trial find no stale copy of it in the session."""
    study_id = db.exec(select(Trial.study_id).where(col(Trial.id) == trial_id)).first()
    _check(db, actor, study_id, "trial", trial_id)


# --- membership ----------------------------------------------------------------------------------


def members_of(db: Session, study_id: int) -> list[tuple[StudyMember, User]]:
    query = (
        select(StudyMember, User)
        .join(User, col(User.id) == col(StudyMember.user_id))
        .where(col(StudyMember.study_id) == study_id)
        .order_by(col(User.username))
    )
    return list(db.exec(query))


def _member_row(db: Session, study_id: int, user_id: int) -> StudyMember | None:
    query = select(StudyMember).where(
        col(StudyMember.study_id) == study_id, col(StudyMember.user_id) == user_id
    )
    return db.exec(query).first()


def add_member(db: Session, study: Study, username: str, actor: str) -> tuple[StudyMember, User]:
    """Make the user a member of ``study`` (idempotent); 422 naming ``username`` for anyone who
    is not a user account (an unknown name, a tablet)."""
    check_username(username)
    user = db.exec(select(User).where(col(User.username) == username)).first()
    if user is None:
        raise FieldError(["username"], f"no user {username!r}: only user accounts can be members")
    member = _member_row(db, stored_id(study), stored_id(user))
    if member is None:
        member = StudyMember(study_id=stored_id(study), user_id=stored_id(user), added_by=actor)
        db.add(member)
        db.flush()
        audit.record(
            db,
            actor,
            "study.member_added",
            "study",
            study.id,
            study_id=study.id,
            username=user.username,
            role=user.role,
        )
    return member, user


def join_as_creator(db: Session, study: Study, actor: str) -> None:
    """The user who created ``study`` becomes its member (a CLI or demo actor that names no
    user account makes none)."""
    user = db.exec(select(User).where(col(User.username) == actor)).first()
    if user is not None:
        db.add(StudyMember(study_id=stored_id(study), user_id=stored_id(user), added_by=actor))


def remove_member(db: Session, study: Study, user_id: int, actor: str) -> None:
    member = _member_row(db, stored_id(study), user_id)
    if member is None:
        raise NotFound(f"user {user_id} is not a member of study {study.id}")
    user = db.get_one(User, user_id)  # a member row's user exists (foreign key)
    db.delete(member)
    audit.record(
        db,
        actor,
        "study.member_removed",
        "study",
        study.id,
        study_id=study.id,
        username=user.username,
    )
