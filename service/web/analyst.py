"""The analyst page of a study: response counts, the figures, their warnings, and downloads.

It runs the same cached analysis as ``GET /api/studies/{id}/analysis`` (see
``service.api.analysis``), so the page, the JSON and the downloaded files always agree, and it
offers every file that run wrote (the pipeline's own list, never one kept here): withdrawn
participants are left out unless ``include_withdrawn=true``, the page says how many, and each
view is audited (``analysis.read``).
"""

from __future__ import annotations

from fastapi import APIRouter, Depends, Request
from fastapi.responses import HTMLResponse
from sqlmodel import Session

from analysis import ERROR_BARS
from service.access import visible_study
from service.api.analysis import (
    analyse,
    audit_read,
    checked_error_bar,
    export_frame,
    response_counts,
)
from service.api.params import RowId
from service.api.views import INCLUDE_WITHDRAWN
from service.auth import Actor
from service.deps import get_db
from service.errors import Conflict
from service.export import withdrawn_left_out
from service.studies import planners_of, scenarios_of
from service.web.pages import page_user, render

router = APIRouter(include_in_schema=False)
READER = page_user("experimenter", "analyst")
ERROR_BAR_LABELS = {
    "ci95": "95% confidence interval",
    "within_ci95": "95% within-subject interval (Cousineau-Morey)",
    "sem": "standard error of the mean",
    "sd": "standard deviation",
}
SUMMARY_SHOWN = ("scenario", "planner", "item", "n", "mean", "sd", "ci95_low", "ci95_high")


@router.get("/studies/{study_id}/analysis", response_class=HTMLResponse)
def analysis_page(
    request: Request,
    study_id: RowId,
    error_bar: str = "ci95",
    include_withdrawn: bool = INCLUDE_WITHDRAWN,
    actor: Actor = Depends(READER),
    db: Session = Depends(get_db),
) -> HTMLResponse:
    study = visible_study(db, actor, study_id)
    error_bar = checked_error_bar(error_bar)
    frame = export_frame(db, study_id, include_withdrawn)
    counts = response_counts(db, study, frame)
    left_out = withdrawn_left_out(db, study_id, include_withdrawn)
    result, problem = None, None
    if not frame.empty:
        try:
            result = analyse(db, request.app.state.settings, study, frame, error_bar)
        except Conflict as exc:
            problem = str(exc)
    audit_read(
        db,
        actor,
        "analysis.read",
        study,
        result.export_sha256 if result else None,
        error_bar=error_bar,
        include_withdrawn=include_withdrawn,
        withdrawn_left_out=left_out,
        via="page",
    )
    table = None
    if result is not None:
        shown = result.tables["summary"].loc[:, list(SUMMARY_SHOWN)].round(2)
        table = shown.astype(object).where(shown.notna(), "—")  # a dash where n is too small
    return render(
        request,
        "analysis.html",
        actor=actor,
        study=study,
        robot_id=study.robot_id,
        planners=[p.name for p in planners_of(db, study.id)],
        scenarios=[s.name for s in scenarios_of(db, study.id)],
        counts={(c["scenario"], c["planner"]): c["responses"] for c in counts},
        total=sum(c["responses"] for c in counts),
        result=result,
        problem=problem,
        summary=table.to_dict(orient="records") if table is not None else [],
        summary_columns=SUMMARY_SHOWN,
        error_bar=error_bar,
        error_bars=[(e, ERROR_BAR_LABELS.get(e, e)) for e in ERROR_BARS],
        downloads=result.files if result is not None else [],
        files_url=f"/api/studies/{study_id}/analysis/files",
        files_query="&include_withdrawn=true" if include_withdrawn else "",
        include_withdrawn=include_withdrawn,
        withdrawn_left_out=left_out,
    )
