"""A study's analysis as JSON and its files as downloads (see :mod:`service.study_analysis`).

Withdrawn participants are left out unless ``include_withdrawn=true`` (the answer says how many
were); every answer and file download is audited before it is sent.
"""

from __future__ import annotations

import json
from typing import Any

import pandas as pd
from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import FileResponse
from sqlmodel import Session

from analysis import ERROR_BARS
from service.access import visible_study
from service.api.params import RowId
from service.api.schemas import AnalysisOut, ResponseCountOut
from service.api.views import INCLUDE_WITHDRAWN, LEFT_OUT_HEADER
from service.auth import Actor, require
from service.deps import get_db
from service.study_analysis import TABLES, read_analysis, read_analysis_file

router = APIRouter(prefix="/api", tags=["analysis"])
READER = require("experimenter", "analyst")
INSTRUMENT = Query(
    None,
    max_length=64,
    description="one of the study's per-trial rating instruments (default: its first)",
)


@router.get("/studies/{study_id}/analysis", response_model=AnalysisOut)
def study_analysis(
    study_id: RowId,
    request: Request,
    error_bar: str = Query("ci95", description=f"one of {', '.join(ERROR_BARS)}"),
    include_withdrawn: bool = INCLUDE_WITHDRAWN,
    instrument: str | None = INSTRUMENT,
    actor: Actor = Depends(READER),
    db: Session = Depends(get_db),
) -> AnalysisOut:
    """Counts, summary, tests and reliability of the study's responses so far to one of its
    per-trial rating instruments (``instruments`` lists them), as JSON; ``withdrawn_left_out``
    says how many withdrawn participants' answers were left out."""
    study = visible_study(db, actor, study_id)
    read = read_analysis(
        db,
        request.app.state.settings,
        actor,
        study,
        error_bar=error_bar,
        include_withdrawn=include_withdrawn,
        instrument=instrument,
    )
    result = read.result
    query = f"error_bar={read.error_bar}&instrument={read.instrument}" + (
        "&include_withdrawn=true" if include_withdrawn else ""
    )
    files = f"/api/studies/{study_id}/analysis/files"
    return AnalysisOut(
        study=study.slug,
        error_bar=read.error_bar,
        instrument=read.instrument,
        instruments=read.instruments,
        include_withdrawn=include_withdrawn,
        withdrawn_left_out=read.withdrawn_left_out,
        responses=read.responses,
        counts=[ResponseCountOut(**count) for count in read.counts],
        export_sha256=result.export_sha256 if result else None,
        warnings=result.warnings if result else [],
        **{name: _records(result.tables[name]) if result else [] for name in TABLES},
        files={name: f"{files}/{name}?{query}" for name in result.files} if result else {},
    )


@router.get("/studies/{study_id}/analysis/files/{name}")
def analysis_file(
    study_id: RowId,
    name: str,
    request: Request,
    error_bar: str = "ci95",
    download: bool = True,
    include_withdrawn: bool = INCLUDE_WITHDRAWN,
    instrument: str | None = INSTRUMENT,
    actor: Actor = Depends(READER),
    db: Session = Depends(get_db),
) -> FileResponse:
    """One file of the current analysis: any file ``navstudy analyze`` writes (tables, codebook,
    report, figures in PNG/SVG/PDF, tidy.parquet); the
    ``X-Withdrawn-Left-Out`` header says how many withdrawn participants it leaves out."""
    study = visible_study(db, actor, study_id)
    found = read_analysis_file(
        db,
        request.app.state.settings,
        actor,
        study,
        name,
        error_bar=error_bar,
        include_withdrawn=include_withdrawn,
        instrument=instrument,
    )
    return FileResponse(
        found.path,
        media_type=found.media_type,
        filename=f"{study.slug}-{name}",
        content_disposition_type="attachment" if download else "inline",
        headers={LEFT_OUT_HEADER: str(found.withdrawn_left_out)},
    )


def _records(table: pd.DataFrame) -> list[dict[str, Any]]:
    """Rows as JSON objects; NaN (a test that could not run) becomes null."""
    records: list[dict[str, Any]] = json.loads(table.to_json(orient="records"))
    return records
