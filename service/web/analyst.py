"""The analyst page of a study: response counts, the figures, their warnings, and downloads.

It reads the same cached analysis as ``GET /api/studies/{id}/analysis``
(:func:`service.study_analysis.read_analysis`), so the page, the JSON and the downloaded files
always agree, and it offers every file that run wrote (the pipeline's own list, never one kept
here): withdrawn participants are left out unless ``include_withdrawn=true``, the page says how
many, and each view is audited (``analysis.read``).
"""

from __future__ import annotations

from fastapi import APIRouter, Depends, Request
from fastapi.responses import HTMLResponse
from sqlmodel import Session

from analysis import ERROR_BARS
from questionnaires import load_instrument
from service.access import visible_study
from service.api.analysis import INSTRUMENT
from service.api.params import RowId
from service.api.views import INCLUDE_WITHDRAWN
from service.auth import Actor
from service.deps import get_db
from service.study_analysis import read_analysis
from service.web.pages import page_user, render

router = APIRouter(include_in_schema=False)
READER = page_user("experimenter", "analyst")
ERROR_BAR_LABELS = {
    "ci95": "95% confidence interval",
    "within_ci95": "95% within-subject interval (Cousineau-Morey)",
    "sem": "standard error of the mean",
    "sd": "standard deviation",
}
DATA_FILES = (
    ("export.csv", "Per-trial ratings, tidy (CSV)"),
    ("trials.csv", "Trials with the robot's measured behaviour (CSV)"),
    ("forms.csv", "Pre- and post-study ratings and choices (CSV)"),
    ("free_text.csv", "Free-text answers (CSV)"),
    ("rankings.csv", "Rankings of the conditions (CSV)"),
    ("codebook", "Codebook: every item, subscale and scoring rule (JSON)"),
)
"""The study's data downloads (``service.api.studies``), whatever the analysis wrote."""
SUMMARY_SHOWN = ("scenario", "planner", "item", "n", "mean", "sd", "ci95_low", "ci95_high")


@router.get("/studies/{study_id}/analysis", response_class=HTMLResponse)
def analysis_page(
    request: Request,
    study_id: RowId,
    error_bar: str = "ci95",
    include_withdrawn: bool = INCLUDE_WITHDRAWN,
    instrument: str | None = INSTRUMENT,
    actor: Actor = Depends(READER),
    db: Session = Depends(get_db),
) -> HTMLResponse:
    study = visible_study(db, actor, study_id)
    read = read_analysis(
        db,
        request.app.state.settings,
        actor,
        study,
        error_bar=error_bar,
        include_withdrawn=include_withdrawn,
        instrument=instrument,
        via="page",
    )
    result = read.result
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
        planners=read.planners,
        scenarios=read.scenarios,
        counts={(c["scenario"], c["planner"]): c["responses"] for c in read.counts},
        total=sum(c["responses"] for c in read.counts),
        result=result,
        problem=read.problem,
        summary=table.to_dict(orient="records") if table is not None else [],
        summary_columns=SUMMARY_SHOWN,
        error_bar=read.error_bar,
        error_bars=[(e, ERROR_BAR_LABELS.get(e, e)) for e in ERROR_BARS],
        downloads=result.files if result is not None else [],
        data_files=[(f"/api/studies/{study_id}/{name}", text) for name, text in DATA_FILES],
        files_url=f"/api/studies/{study_id}/analysis/files",
        files_query=f"&instrument={read.instrument}"
        + ("&include_withdrawn=true" if include_withdrawn else ""),
        withdrawn_query="?include_withdrawn=true" if include_withdrawn else "",
        instrument=read.instrument,
        instrument_subscales=bool(load_instrument(read.instrument).subscales),
        instruments=[(i, load_instrument(i).title) for i in read.instruments],
        include_withdrawn=include_withdrawn,
        withdrawn_left_out=read.withdrawn_left_out,
    )
