"""study members

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-15 18:20:00

Experimenters and analysts see only the studies they are members of (``study_member``); admins
see every study. The creator of each existing study (``study.created_by``, when it names a user)
becomes its member, so that nobody loses the studies they made when this revision runs.
"""

from collections.abc import Sequence

import sqlalchemy as sa
import sqlmodel.sql.sqltypes  # the module of AutoString, the type autogenerate writes
from alembic import op

revision: str = "0004"
down_revision: str | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "study_member",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("study_id", sa.Integer(), nullable=False),
        sa.Column("user_id", sa.Integer(), nullable=False),
        sa.Column("added_by", sqlmodel.sql.sqltypes.AutoString(length=64), nullable=False),
        sa.Column("added_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(["study_id"], ["study.id"]),
        sa.ForeignKeyConstraint(["user_id"], ["user.id"]),
        sa.PrimaryKeyConstraint("id"),
        sa.UniqueConstraint("study_id", "user_id"),
    )
    with op.batch_alter_table("study_member", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_study_member_study_id"), ["study_id"], unique=False)
        batch_op.create_index(batch_op.f("ix_study_member_user_id"), ["user_id"], unique=False)

    study = sa.table("study", sa.column("id"), sa.column("created_by"), sa.column("created_at"))
    user = sa.table("user", sa.column("id"), sa.column("username"))
    creators = sa.select(
        study.c.id, user.c.id, sa.literal("migration 0004"), study.c.created_at
    ).join(user, user.c.username == study.c.created_by)
    member = sa.table(
        "study_member",
        sa.column("study_id"),
        sa.column("user_id"),
        sa.column("added_by"),
        sa.column("added_at"),
    )
    op.execute(
        member.insert().from_select(["study_id", "user_id", "added_by", "added_at"], creators)
    )


def downgrade() -> None:
    with op.batch_alter_table("study_member", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_study_member_user_id"))
        batch_op.drop_index(batch_op.f("ix_study_member_study_id"))
    op.drop_table("study_member")
