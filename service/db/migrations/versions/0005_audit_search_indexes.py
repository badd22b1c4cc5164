"""indexes for the admin's audit log: by action and by actor, newest first

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-15 19:00:00

``GET /api/audit`` and the ``/audit`` page filter by action or actor and read by descending id;
without these indexes each page scanned the whole trail.
"""

from collections.abc import Sequence

from alembic import op

revision: str = "0005"
down_revision: str | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("audit_event", schema=None) as batch_op:
        batch_op.create_index("ix_audit_event_action_id", ["action", "id"], unique=False)
        batch_op.create_index("ix_audit_event_actor_id", ["actor", "id"], unique=False)


def downgrade() -> None:
    with op.batch_alter_table("audit_event", schema=None) as batch_op:
        batch_op.drop_index("ix_audit_event_actor_id")
        batch_op.drop_index("ix_audit_event_action_id")
