"""A study's analysis from its live data: the same pipeline as ``navstudy analyze`` on a CSV.

The tidy export is read from the database and handed to :func:`analysis.run_analysis`; the files
land in ``<data_dir>/analysis/study-<id>/<export digest>-<error bar>/``. The digest of the export
names the folder, so a page view re-runs the analysis only when a response was added since, and
two analysts never see tables and plots of different data. A run writes into a temporary folder
that is renamed when complete, so a reader never sees half-written files. Its ``manifest.json``
keeps the run's list of files and its warnings: the page and the API offer exactly the files the
pipeline wrote, whatever it writes.

Withdrawn participants are left out unless ``include_withdrawn=true`` (the answer says how many
were); every answer and file download is audited (``analysis.read``, ``analysis.file``) in the
transaction that commits before the answer is sent.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd
from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import FileResponse
from sqlmodel import Session

from analysis import ERROR_BARS, TidyDataError, run_analysis
from service import audit
from service.access import visible_study
from service.api.params import RowId
from service.api.views import INCLUDE_WITHDRAWN, LEFT_OUT_HEADER
from service.auth import Actor, require
from service.db.models import Study
from service.deps import get_db
from service.errors import Conflict, FieldError, NotFound
from service.export import TIDY_COLUMNS, tidy_rows, withdrawn_left_out
from service.settings import Settings
from service.studies import planners_of, scenarios_of

router = APIRouter(prefix="/api", tags=["analysis"])
READER = require("experimenter", "analyst")
TABLES = ("summary", "tests", "reliability")
KEEP_RUNS = 4  # analyses of older exports kept per study (a download may still be reading one)
MANIFEST = "manifest.json"
"""Written last into a run's folder: its files (the pipeline's list, in order) and warnings."""
MEDIA_TYPES: dict[str, str] = {
    ".csv": "text/csv; charset=utf-8",
    ".json": "application/json",
    ".md": "text/markdown; charset=utf-8",
    ".png": "image/png",
    ".svg": "image/svg+xml",
    ".pdf": "application/pdf",
    ".parquet": "application/vnd.apache.parquet",
}
"""By file suffix; a file of another kind the pipeline may write is sent as bytes."""


@dataclass
class StudyAnalysis:
    """The analysed tables of one export, and where their files are."""

    folder: Path
    export_sha256: str
    error_bar: str
    tables: dict[str, pd.DataFrame]
    warnings: list[str]
    files: list[str]
    """The names of the files the pipeline wrote, in its order: what may be downloaded."""

    def media_type(self, name: str) -> str:
        return MEDIA_TYPES.get(Path(name).suffix, "application/octet-stream")


def response_counts(db: Session, study: Study, frame: pd.DataFrame) -> list[dict[str, Any]]:
    """Stored answer sheets per scenario and planner, zeros included (what is still missing)."""
    sheets = frame.drop_duplicates(["trial", "participant"])
    counted = sheets.groupby(["scenario", "planner"]).size().to_dict() if len(sheets) else {}
    return [
        {"scenario": s.name, "planner": p.name, "responses": int(counted.get((s.name, p.name), 0))}
        for s in scenarios_of(db, study.id)
        for p in planners_of(db, study.id)
    ]


def export_frame(db: Session, study_id: int, include_withdrawn: bool) -> pd.DataFrame:
    rows = tidy_rows(db, study_id, include_withdrawn=include_withdrawn)
    return pd.DataFrame(list(rows), columns=list(TIDY_COLUMNS))


def audit_read(
    db: Session, actor: Actor, action: str, study: Study, export_sha256: str | None, **detail: Any
) -> None:
    """Record that ``actor`` read the study's analysis (an answer, a page or a file), and
    commit: the record exists before the data leaves."""
    audit.record(
        db,
        actor.name,
        action,
        "study",
        study.id,
        study_id=study.id,
        export_sha256=export_sha256,
        **detail,
    )
    db.commit()


def checked_error_bar(error_bar: str) -> str:
    if error_bar not in ERROR_BARS:
        raise FieldError(["error_bar"], f"must be one of {', '.join(ERROR_BARS)}")
    return error_bar


def analyse(
    db: Session, settings: Settings, study: Study, frame: pd.DataFrame, error_bar: str
) -> StudyAnalysis:
    """Run (or reuse) the analysis of ``frame``; ``frame`` must hold at least one response."""
    digest = hashlib.sha256(frame.to_csv(index=False).encode()).hexdigest()
    root = settings.data_dir / "analysis" / f"study-{study.id}"
    folder = root / f"{digest[:16]}-{error_bar}"
    if not (folder / MANIFEST).exists():
        for part in (root.parent, root):  # <data_dir>/analysis/study-<id>/, 0750
            part.mkdir(mode=0o750, exist_ok=True)
        # A complete run always holds its manifest (it is renamed into place with it), so a
        # folder without one is an older service's run: redo it, with today's figures.
        shutil.rmtree(folder, ignore_errors=True)
        scratch = Path(tempfile.mkdtemp(prefix=".run-", dir=root))
        try:
            result = run_analysis(
                frame,
                scratch,
                error_bar=error_bar,
                instrument=study.instrument_id,
                planners=[p.name for p in planners_of(db, study.id)],
                progress=False,
            )
            manifest = {"files": [p.name for p in result.files], "warnings": result.warnings}
            (scratch / MANIFEST).write_text(json.dumps(manifest))
            _restrict(scratch)
            scratch.rename(folder)
            _prune(root)
        except TidyDataError as exc:
            raise Conflict(f"the study's data cannot be analysed: {exc}") from exc
        except OSError:
            if not (folder / MANIFEST).exists():  # not a concurrent run that won
                raise
        finally:
            shutil.rmtree(scratch, ignore_errors=True)
    manifest = json.loads((folder / MANIFEST).read_text())
    return StudyAnalysis(
        folder=folder,
        export_sha256=digest,
        error_bar=error_bar,
        tables={name: pd.read_csv(folder / f"{name}.csv") for name in TABLES},
        warnings=manifest["warnings"],
        files=manifest["files"],
    )


def _restrict(folder: Path) -> None:
    """The results are the study's data: the owner writes them, the group reads, others nothing
    (files 0640, folders 0750), whatever the process's umask."""
    for path in folder.rglob("*"):
        if not path.is_symlink():
            path.chmod(0o750 if path.is_dir() else 0o640)
    folder.chmod(0o750)


def _prune(root: Path) -> None:
    """Drop all but the newest runs: every new response makes a new folder."""
    runs = sorted(
        (p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")),
        key=lambda p: p.stat().st_mtime,
        reverse=True,
    )
    for old in runs[KEEP_RUNS:]:
        shutil.rmtree(old, ignore_errors=True)


def _records(table: pd.DataFrame) -> list[dict[str, Any]]:
    """Rows as JSON objects; NaN (a test that could not run) becomes null."""
    return json.loads(table.to_json(orient="records"))


@router.get("/studies/{study_id}/analysis")
def study_analysis(
    study_id: RowId,
    request: Request,
    error_bar: str = Query("ci95", description=f"one of {', '.join(ERROR_BARS)}"),
    include_withdrawn: bool = INCLUDE_WITHDRAWN,
    actor: Actor = Depends(READER),
    db: Session = Depends(get_db),
) -> dict[str, Any]:
    """Counts, summary, tests and reliability of the study's responses so far, as JSON;
    ``withdrawn_left_out`` says how many withdrawn participants' answers were left out."""
    study = visible_study(db, actor, study_id)
    frame = export_frame(db, study_id, include_withdrawn)
    body: dict[str, Any] = {
        "study": study.slug,
        "error_bar": checked_error_bar(error_bar),
        "include_withdrawn": include_withdrawn,
        "withdrawn_left_out": withdrawn_left_out(db, study_id, include_withdrawn),
        "responses": int(frame.drop_duplicates(["trial", "participant"]).shape[0]),
        "counts": response_counts(db, study, frame),
    }
    read = {k: body[k] for k in ("error_bar", "include_withdrawn", "withdrawn_left_out")}
    if frame.empty:
        audit_read(db, actor, "analysis.read", study, None, **read)
        return {**body, "export_sha256": None, "warnings": [], **{t: [] for t in TABLES}}
    result = analyse(db, request.app.state.settings, study, frame, error_bar)
    audit_read(db, actor, "analysis.read", study, result.export_sha256, **read)
    query = f"error_bar={error_bar}" + ("&include_withdrawn=true" if include_withdrawn else "")
    return {
        **body,
        "export_sha256": result.export_sha256,
        "warnings": result.warnings,
        **{name: _records(table) for name, table in result.tables.items()},
        "files": {
            name: f"/api/studies/{study_id}/analysis/files/{name}?{query}" for name in result.files
        },
    }


@router.get("/studies/{study_id}/analysis/files/{name}")
def analysis_file(
    study_id: RowId,
    name: str,
    request: Request,
    error_bar: str = "ci95",
    download: bool = True,
    include_withdrawn: bool = INCLUDE_WITHDRAWN,
    actor: Actor = Depends(READER),
    db: Session = Depends(get_db),
) -> FileResponse:
    """One file of the current analysis: any file ``navstudy analyze`` writes (tables, codebook,
    report, figures in PNG/SVG/PDF, tidy.parquet where pyarrow is installed); the
    ``X-Withdrawn-Left-Out`` header says how many withdrawn participants it leaves out."""
    study = visible_study(db, actor, study_id)
    frame = export_frame(db, study_id, include_withdrawn)
    if frame.empty:
        raise Conflict("no responses yet: the analysis runs once a questionnaire is stored")
    result = analyse(db, request.app.state.settings, study, frame, checked_error_bar(error_bar))
    if name not in result.files:
        raise NotFound(f"no analysis file {name!r}; known: {', '.join(result.files)}")
    left_out = withdrawn_left_out(db, study_id, include_withdrawn)
    audit_read(
        db,
        actor,
        "analysis.file",
        study,
        result.export_sha256,
        name=name,
        error_bar=error_bar,
        include_withdrawn=include_withdrawn,
        withdrawn_left_out=left_out,
    )
    return FileResponse(
        result.folder / name,
        media_type=result.media_type(name),
        filename=f"{study.slug}-{name}",
        content_disposition_type="attachment" if download else "inline",
        headers={LEFT_OUT_HEADER: str(left_out)},
    )
