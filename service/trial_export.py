"""The trial export: one row per trial and participant, with what the robot did in it.

The tidy export (:mod:`service.export`) holds what people answered; this one holds the trial's
conditions, how it ended, the simulator's ground-truth metrics (``Trial.metrics``) and the
runtime's safety stops and duration (``Trial.telemetry``). Its columns are the contract that
``analysis.behaviour_trials.COLUMNS`` defines, and its ids are spelled as the tidy export spells
them (participant code, planner name, trial id), so the two files join on trial and participant.

A two-person trial gets a row for each person who walked: the tidy export holds a sheet from each
of them, keyed by respondent, and a row per participant lets every sheet find its trial with the
same key, whoever's schedule the trial belongs to (``role``). A withdrawn participant's rows are
left out unless a caller asks for them, as in the tidy export; the other walker's row stays.
"""

from __future__ import annotations

from collections.abc import Iterable
from datetime import datetime
from typing import Any

import sqlalchemy as sa
from sqlalchemy.orm import aliased
from sqlmodel import Session, col

from analysis.behaviour_trials import COLUMNS, METRICS, TELEMETRY
from service.db.models import Participant, PlannerCondition, Scenario, Study, Trial
from service.db.rows import stored_id
from service.export import AuditedExport, csv_text, record_export


def _cell(value: Any) -> str:
    """A CSV cell: blank for what was not measured, ``true``/``false`` as in the tidy export."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


TrialQuery = sa.Select[Trial, str, str, str, str, datetime | None, str, datetime | None]
"""A trial, its study, scenario and planner, its participant's and partner's code and withdrawal
(the partner's are None where the trial has none: an outer join)."""


def _trial_query(study_id: int) -> TrialQuery:
    """The study's trials with their conditions and both walkers, in the tidy export's order."""
    owner, partner = aliased(Participant), aliased(Participant)
    return (
        sa.select(
            Trial,
            col(Study.slug),
            col(Scenario.name),
            col(PlannerCondition.name),
            col(owner.code),
            col(owner.withdrawn_at),
            col(partner.code),
            col(partner.withdrawn_at),
        )
        .join(Study, col(Study.id) == Trial.study_id)
        .join(Scenario, col(Scenario.id) == Trial.scenario_id)
        .join(PlannerCondition, col(PlannerCondition.id) == Trial.planner_id)
        .join(owner, col(owner.id) == Trial.participant_id)
        .outerjoin(partner, col(partner.id) == Trial.partner_participant_id)
        .where(col(Trial.study_id) == study_id)
        .order_by(col(Trial.participant_id), col(Trial.position))
    )


def _row(
    trial: Trial, study: str, scenario: str, planner: str, participant: str, role: str
) -> dict[str, str]:
    metrics = trial.metrics or {}
    telemetry = trial.telemetry or {}
    values: dict[str, Any] = {
        "study": study,
        "trial": trial.id,
        "participant": participant,
        "role": role,
        "session": trial.session_id,
        "position": trial.position,
        "scenario": scenario,
        "approach": trial.approach,
        "planner": planner,
        "repetition": trial.repetition,
        "replaces_trial": trial.replaces_trial_id,
        "state": trial.state,
        "end_reason": trial.end_reason,
        "aborted": trial.abort_reason is not None,
        **{name: metrics.get(name) for name in METRICS},
        **{name: telemetry.get(name) for name in TELEMETRY},
    }
    return {column: _cell(values[column]) for column in COLUMNS}


def trial_rows(
    db: Session, study_id: int, *, include_withdrawn: bool = False
) -> tuple[list[dict[str, Any]], int]:
    """The export's rows (trial order, the scheduled participant before the partner) and how
    many withdrawn participants who walked in its trials it left out."""
    rows: list[dict[str, Any]] = []
    left_out: set[str] = set()
    for trial, study, scenario, planner, *walkers in db.execute(_trial_query(study_id)):
        owner, owner_withdrawn, partner, partner_withdrawn = walkers
        for code, withdrawn, role in (
            (owner, owner_withdrawn, "scheduled"),
            (partner, partner_withdrawn, "partner"),
        ):
            if code is None:
                continue
            if withdrawn is not None and not include_withdrawn:
                left_out.add(code)
                continue
            rows.append(_row(trial, study, scenario, planner, code, role))
    return rows, len(left_out)


def trials_csv(rows: Iterable[dict[str, Any]]) -> str:
    """Rows (from :func:`trial_rows`) as CSV text, header first."""
    return csv_text(rows, COLUMNS)


def audited_trial_export(
    db: Session, study: Study, actor: str, *, include_withdrawn: bool
) -> AuditedExport:
    """The study's trial rows, with the audit event ``trials.csv`` that records who took them,
    committed together (as the tidy export's download is audited)."""
    study_id = stored_id(study)
    rows, left_out = trial_rows(db, study_id, include_withdrawn=include_withdrawn)
    return record_export(db, study_id, actor, "trials.csv", rows, include_withdrawn, left_out)
