"""protocols name instruments per phase and offer languages; answers of every kind are stored

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-23 21:30:00

A study records each phase's instruments (``phases``) and its offered languages; a participant
their language. A questionnaire response may be a pre- or post-study form without a trial
(``trial_id`` null), unique per participant, phase and instrument (a partial unique index); a
per-trial sheet is unique per trial, respondent and instrument, since a study may ask several
instruments after each trial. Answers that are not ratings go to ``item_answer``.

Studies made before this revision asked one English rating sheet per trial: their phases say
so, and every existing participant and response is English.
"""

from collections.abc import Sequence

import sqlalchemy as sa
import sqlmodel.sql.sqltypes  # the module of AutoString, the type autogenerate writes
from alembic import op

revision: str = "0008"
down_revision: str | None = "0007"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

FORM_ONCE = sa.text("trial_id IS NULL")
OLD_UNIQUE = {  # the unnamed unique key of 0001, as each database named it
    "postgresql": "questionnaire_response_trial_id_participant_id_key",
    "sqlite": "uq_questionnaire_response_trial_id_participant_id",
}
SQLITE_NAMES = {"uq": "uq_%(table_name)s_%(column_0_N_name)s"}


def upgrade() -> None:
    _study_phases_and_languages()
    _participant_language()
    _responses_by_phase(op.get_bind().dialect.name)
    _item_answers()


def _study_phases_and_languages() -> None:
    """Each existing study asked its one instrument after every trial, in English."""
    with op.batch_alter_table("study", schema=None) as batch_op:
        batch_op.add_column(sa.Column("phases", sa.JSON(), nullable=True))
        batch_op.add_column(sa.Column("languages", sa.JSON(), nullable=True))
    study = sa.table(
        "study",
        sa.column("id", sa.Integer()),
        sa.column("instrument_id", sa.String()),
        sa.column("phases", sa.JSON()),
        sa.column("languages", sa.JSON()),
    )
    connection = op.get_bind()
    for study_id, instrument_id in connection.execute(sa.select(study.c.id, study.c.instrument_id)):
        phases = {"pre_study": [], "per_trial": [instrument_id], "post_study": []}
        connection.execute(
            study.update().where(study.c.id == study_id).values(phases=phases, languages=["en"])
        )
    with op.batch_alter_table("study", schema=None) as batch_op:
        batch_op.alter_column("phases", existing_type=sa.JSON(), nullable=False)
        batch_op.alter_column("languages", existing_type=sa.JSON(), nullable=False)


def _participant_language() -> None:
    with op.batch_alter_table("participant", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column(
                "language",
                sqlmodel.sql.sqltypes.AutoString(length=16),
                nullable=False,
                server_default="en",
            )
        )


def _responses_by_phase(dialect: str) -> None:
    """A response names its phase and language; forms have no trial, and a trial may have one
    sheet per instrument and respondent."""
    with op.batch_alter_table(
        "questionnaire_response", schema=None, naming_convention=SQLITE_NAMES
    ) as batch_op:
        batch_op.drop_constraint(OLD_UNIQUE[dialect], type_="unique")
        batch_op.alter_column("trial_id", existing_type=sa.Integer(), nullable=True)
        batch_op.add_column(
            sa.Column(
                "phase",
                sqlmodel.sql.sqltypes.AutoString(length=16),
                nullable=False,
                server_default="per_trial",
            )
        )
        batch_op.add_column(
            sa.Column(
                "language",
                sqlmodel.sql.sqltypes.AutoString(length=16),
                nullable=False,
                server_default="en",
            )
        )
        batch_op.create_unique_constraint(
            "uq_questionnaire_response_sheet", ["trial_id", "participant_id", "instrument_id"]
        )
    op.create_index(
        "ux_questionnaire_response_form",
        "questionnaire_response",
        ["participant_id", "phase", "instrument_id"],
        unique=True,
        sqlite_where=FORM_ONCE,
        postgresql_where=FORM_ONCE,
    )


def _item_answers() -> None:
    op.create_table(
        "item_answer",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("response_id", sa.Integer(), nullable=False),
        sa.Column("position", sa.Integer(), nullable=False),
        sa.Column("item", sqlmodel.sql.sqltypes.AutoString(length=64), nullable=False),
        sa.Column("kind", sqlmodel.sql.sqltypes.AutoString(length=32), nullable=False),
        sa.Column("value", sa.JSON(), nullable=False),
        sa.ForeignKeyConstraint(["response_id"], ["questionnaire_response.id"]),
        sa.PrimaryKeyConstraint("id"),
        sa.UniqueConstraint("response_id", "item"),
    )
    with op.batch_alter_table("item_answer", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_item_answer_response_id"), ["response_id"], unique=False
        )


def downgrade() -> None:
    """Back to one per-trial sheet: refused while forms or non-rating answers are stored, since
    the old schema cannot hold them and dropping them would lose answers (a second per-trial
    sheet of a trial and respondent makes the old unique key fail, which rolls it all back)."""
    connection = op.get_bind()
    forms = connection.execute(
        sa.text("select count(*) from questionnaire_response where trial_id is null")
    ).scalar_one()
    if forms or connection.execute(sa.text("select count(*) from item_answer")).scalar_one():
        raise RuntimeError("pre/post-study forms or non-rating answers are stored: not dropped")
    dialect = connection.dialect.name
    with op.batch_alter_table("item_answer", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_item_answer_response_id"))
    op.drop_table("item_answer")
    op.drop_index("ux_questionnaire_response_form", table_name="questionnaire_response")
    with op.batch_alter_table("questionnaire_response", schema=None) as batch_op:
        batch_op.drop_constraint("uq_questionnaire_response_sheet", type_="unique")
        batch_op.drop_column("language")
        batch_op.drop_column("phase")
        batch_op.alter_column("trial_id", existing_type=sa.Integer(), nullable=False)
        batch_op.create_unique_constraint(OLD_UNIQUE[dialect], ["trial_id", "participant_id"])
    with op.batch_alter_table("participant", schema=None) as batch_op:
        batch_op.drop_column("language")
    with op.batch_alter_table("study", schema=None) as batch_op:
        batch_op.drop_column("languages")
        batch_op.drop_column("phases")
