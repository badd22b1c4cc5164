"""participants may have a label for the tablet

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-15 19:45:00

In a two-person trial the tablet passes from one participant to the other; it names each by the
label the experimenter gave at enrolment (a first name, "Person in blue"), since nobody knows
their pseudonymous code. Participants enrolled before this revision have none, and the tablet
calls them "Participant 1" and "Participant 2" by their place in the trial.
"""

from collections.abc import Sequence

import sqlalchemy as sa
import sqlmodel.sql.sqltypes  # the module of AutoString, the type autogenerate writes
from alembic import op

revision: str = "0007"
down_revision: str | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("participant", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("label", sqlmodel.sql.sqltypes.AutoString(length=40), nullable=True)
        )


def downgrade() -> None:
    with op.batch_alter_table("participant", schema=None) as batch_op:
        batch_op.drop_column("label")
