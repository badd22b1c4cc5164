"""a study may have the tablet show one item at a time

Revision ID: 0009
Revises: 0008
Create Date: 2026-12-23 22:00:00

A protocol's ``tablet: {one_item_at_a_time: true}`` has the participant tablet show one item per
screen with its progress ("3 of 18") instead of the whole form on one page. Studies made before
this revision showed whole forms, and still do.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0009"
down_revision: str | None = "0008"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("study", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column(
                "tablet_one_item_at_a_time",
                sa.Boolean(),
                nullable=False,
                server_default=sa.false(),
            )
        )


def downgrade() -> None:
    with op.batch_alter_table("study", schema=None) as batch_op:
        batch_op.drop_column("tablet_one_item_at_a_time")
