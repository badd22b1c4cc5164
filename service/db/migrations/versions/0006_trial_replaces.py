"""a trial can replace an aborted one

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-15 19:40:00

A trial aborted by an e-stop or a fault can be run again: the replacement is a new trial with
the same scenario, approach, planner and repetition, and ``replaces_trial_id`` names the aborted
one, which stays in the record. The column is unique: a trial is replaced at most once.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("trial", schema=None) as batch_op:
        batch_op.add_column(sa.Column("replaces_trial_id", sa.Integer(), nullable=True))
        batch_op.create_unique_constraint("uq_trial_replaces_trial_id", ["replaces_trial_id"])
        batch_op.create_foreign_key(
            "fk_trial_replaces_trial_id", "trial", ["replaces_trial_id"], ["id"]
        )


def downgrade() -> None:
    with op.batch_alter_table("trial", schema=None) as batch_op:
        batch_op.drop_constraint("fk_trial_replaces_trial_id", type_="foreignkey")
        batch_op.drop_constraint("uq_trial_replaces_trial_id", type_="unique")
        batch_op.drop_column("replaces_trial_id")
