"""pairing codes expire

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-13 11:00:00

A six-character pairing code stays usable for ``pairing_code_ttl_s`` (ten minutes by default)
instead of until it is used: one left on a console overnight cannot pair a tablet the next day.
Codes issued before this revision have no expiry and are refused, as if they had expired.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002"
down_revision: str | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("study_session", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("pairing_expires_at", sa.DateTime(timezone=True), nullable=True)
        )


def downgrade() -> None:
    with op.batch_alter_table("study_session", schema=None) as batch_op:
        batch_op.drop_column("pairing_expires_at")
