"""Study membership, managed by admins: who (besides admins) may see and work on a study.

The rule itself, and adding and removing members, live in :mod:`service.access`; these routes
are included by :mod:`service.api.studies` under ``/api``.
"""

from __future__ import annotations

from fastapi import APIRouter, Depends
from pydantic import BaseModel, ConfigDict, Field
from sqlmodel import Session

from service.access import add_member, members_of, remove_member, visible_study
from service.api.params import RowId
from service.auth import Admin
from service.db.models import StudyMember, User
from service.db.rows import stored_id
from service.deps import get_db
from service.timestamps import utc_iso

router = APIRouter(tags=["members"])


class MemberAdd(BaseModel):
    model_config = ConfigDict(extra="forbid")
    username: str = Field(min_length=1, max_length=64, description="a user account's name")


class MemberOut(BaseModel):
    user_id: int
    username: str
    role: str
    added_by: str
    added_at: str = Field(description="ISO 8601, UTC")


def member_out(member: StudyMember, user: User) -> MemberOut:
    return MemberOut(
        user_id=stored_id(user),
        username=user.username,
        role=user.role,
        added_by=member.added_by,
        added_at=utc_iso(member.added_at),
    )


@router.get("/studies/{study_id}/members", response_model=list[MemberOut])
def list_members(study_id: RowId, actor: Admin, db: Session = Depends(get_db)) -> list[MemberOut]:
    visible_study(db, actor, study_id)
    return [member_out(m, u) for m, u in members_of(db, study_id)]


@router.post("/studies/{study_id}/members", response_model=MemberOut, status_code=201)
def post_member(
    study_id: RowId, body: MemberAdd, actor: Admin, db: Session = Depends(get_db)
) -> MemberOut:
    """Make a user a member (201; a member already is one, and is answered as such)."""
    member, user = add_member(db, visible_study(db, actor, study_id), body.username, actor.name)
    db.commit()
    return member_out(member, user)


@router.delete("/studies/{study_id}/members/{user_id}", status_code=204)
def delete_member(
    study_id: RowId, user_id: RowId, actor: Admin, db: Session = Depends(get_db)
) -> None:
    remove_member(db, visible_study(db, actor, study_id), user_id, actor.name)
    db.commit()
