"""A study's analysis from its live data: the same pipeline as ``navstudy analyze`` on a CSV.

The tidy export is read from the database and handed to :func:`analysis.run_analysis`; the files
land in ``<data_dir>/analysis/study-<id>/<export digest>-<error bar>/``. The digest of the export
names the folder, so a read re-runs the analysis only when a response was added since, and two
analysts never see tables and plots of different data. A run writes into a temporary folder that
is renamed when complete, so a reader never sees half-written files. Its ``manifest.json`` keeps
the run's list of files and its warnings: the page and the API offer exactly the files the
pipeline wrote, whatever it writes.

The API (``service.api.analysis``) and the analyst page (``service.web.analyst``) both read it
through :func:`read_analysis` and :func:`read_analysis_file`, so the page, the JSON and the
downloaded files always agree. Withdrawn participants are left out unless ``include_withdrawn``
(the read says how many were); every read and file download is audited (``analysis.read``,
``analysis.file``) in a transaction that commits before the data leaves.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, TypedDict, get_args

import pandas as pd
from sqlmodel import Session

from analysis import ERROR_BARS, TidyDataError, run_analysis
from questionnaires import load_instrument
from service import audit
from service.auth import Actor
from service.db.models import Study
from service.db.rows import stored_id
from service.errors import Conflict, FieldError, NotFound
from service.export import TIDY_COLUMNS, tidy_rows, withdrawn_left_out
from service.phases import PER_TRIAL
from service.settings import Settings
from service.studies import planners_of, scenarios_of
from service.study_forms import phase_instruments

TableName = Literal["summary", "tests", "reliability"]
"""The tables of a run that a read returns (each is ``<name>.csv`` in the run's folder)."""
TABLES: tuple[TableName, ...] = get_args(TableName)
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
ReadAction = Literal["analysis.read", "analysis.file"]
"""The audit actions of a read: an answer or page, or a downloaded file."""
ReadVia = Literal["api", "page"]
"""Who reads: the API answers a run the data cannot make with 409; the page shows the problem."""


class ResponseCount(TypedDict):
    """Stored answer sheets of one scenario and planner."""

    scenario: str
    planner: str
    responses: int


@dataclass(frozen=True)
class StudyAnalysis:
    """The analyzed tables of one export, and where their files are."""

    folder: Path
    export_sha256: str
    error_bar: str
    tables: dict[TableName, pd.DataFrame]
    warnings: list[str]
    files: list[str]
    """The names of the files the pipeline wrote, in its order: what may be downloaded."""


@dataclass(frozen=True)
class AnalysisRead:
    """What one audited read of a study's analysis saw: the counts, and the run if any.

    ``result`` is None while no response is stored, or (on the page) when the data cannot be
    analyzed, which ``problem`` then says."""

    error_bar: str
    instrument: str
    instruments: list[str]
    """The study's per-trial rating instruments, each of which can be analysed."""
    include_withdrawn: bool
    withdrawn_left_out: int
    planners: list[str]
    scenarios: list[str]
    responses: int
    counts: list[ResponseCount]
    result: StudyAnalysis | None
    problem: str | None


@dataclass(frozen=True)
class AnalysisFile:
    """One file of the current run, audited as downloaded."""

    path: Path
    media_type: str
    withdrawn_left_out: int


def analysable_instruments(study: Study) -> list[str]:
    """The per-trial instruments that rate every item on one scale, in the protocol's order:
    what the analysis reads (a study may ask the paper's items and RoSAS after each trial)."""
    return [i for i in phase_instruments(study, PER_TRIAL) if load_instrument(i).rates_every_item]


def checked_instrument(study: Study, instrument: str | None) -> str:
    """``instrument`` (default: the study's first per-trial sheet) if it can be analysed, else
    a 422 naming the field."""
    if instrument is None:
        return study.instrument_id
    known = analysable_instruments(study)
    if instrument not in known:
        raise FieldError(["instrument"], f"must be one of the study's rated instruments {known}")
    return instrument


def checked_error_bar(error_bar: str) -> str:
    """``error_bar`` if the pipeline draws it, else a 422 naming the field."""
    if error_bar not in ERROR_BARS:
        raise FieldError(["error_bar"], f"must be one of {', '.join(ERROR_BARS)}")
    return error_bar


def read_analysis(
    db: Session,
    settings: Settings,
    actor: Actor,
    study: Study,
    *,
    error_bar: str,
    include_withdrawn: bool,
    instrument: str | None = None,
    via: ReadVia = "api",
) -> AnalysisRead:
    """Counts and the (cached) analysis of the study's responses so far to ``instrument``
    (default: its first per-trial sheet), audited as ``analysis.read`` and committed before
    the caller answers."""
    error_bar = checked_error_bar(error_bar)
    instrument = checked_instrument(study, instrument)
    frame = export_frame(db, study, include_withdrawn, instrument)
    planners = [p.name for p in planners_of(db, stored_id(study))]
    scenarios = [s.name for s in scenarios_of(db, stored_id(study))]
    left_out = withdrawn_left_out(db, stored_id(study), include_withdrawn)
    result, problem = None, None
    if not frame.empty:
        try:
            result = analyze(settings, study, frame, error_bar, planners, instrument)
        except Conflict as exc:
            if via == "api":
                raise
            problem = str(exc)
    _audit_read(
        db,
        actor,
        "analysis.read",
        study,
        result.export_sha256 if result else None,
        error_bar=error_bar,
        instrument=instrument,
        include_withdrawn=include_withdrawn,
        withdrawn_left_out=left_out,
        **({"via": via} if via != "api" else {}),
    )
    return AnalysisRead(
        error_bar=error_bar,
        instrument=instrument,
        instruments=analysable_instruments(study),
        include_withdrawn=include_withdrawn,
        withdrawn_left_out=left_out,
        planners=planners,
        scenarios=scenarios,
        responses=_sheets(frame),
        counts=_response_counts(frame, planners, scenarios),
        result=result,
        problem=problem,
    )


def read_analysis_file(
    db: Session,
    settings: Settings,
    actor: Actor,
    study: Study,
    name: str,
    *,
    error_bar: str,
    include_withdrawn: bool,
    instrument: str | None = None,
) -> AnalysisFile:
    """The file ``name`` of the current analysis of ``instrument``, audited as
    ``analysis.file`` (committed): 409 while no response is stored, 404 for a file the run did
    not write."""
    instrument = checked_instrument(study, instrument)
    frame = export_frame(db, study, include_withdrawn, instrument)
    if frame.empty:
        raise Conflict("no responses yet: the analysis runs once a questionnaire is stored")
    planners = [p.name for p in planners_of(db, stored_id(study))]
    result = analyze(settings, study, frame, checked_error_bar(error_bar), planners, instrument)
    if name not in result.files:
        raise NotFound(f"no analysis file {name!r}; known: {', '.join(result.files)}")
    left_out = withdrawn_left_out(db, stored_id(study), include_withdrawn)
    _audit_read(
        db,
        actor,
        "analysis.file",
        study,
        result.export_sha256,
        name=name,
        error_bar=error_bar,
        instrument=instrument,
        include_withdrawn=include_withdrawn,
        withdrawn_left_out=left_out,
    )
    media_type = MEDIA_TYPES.get(Path(name).suffix, "application/octet-stream")
    return AnalysisFile(result.folder / name, media_type, left_out)


def export_frame(
    db: Session, study: Study, include_withdrawn: bool, instrument: str
) -> pd.DataFrame:
    """The study's tidy export of one instrument as a frame (the columns even when there is no
    row)."""
    rows = tidy_rows(
        db, stored_id(study), include_withdrawn=include_withdrawn, instrument=instrument
    )
    return pd.DataFrame(list(rows), columns=list(TIDY_COLUMNS))


def analyze(
    settings: Settings,
    study: Study,
    frame: pd.DataFrame,
    error_bar: str,
    planners: list[str],
    instrument: str,
) -> StudyAnalysis:
    """Run (or reuse) the analysis of ``frame`` (``instrument``'s rows; its digest names the
    folder, so each instrument has its own); ``frame`` must hold at least one response."""
    digest = hashlib.sha256(frame.to_csv(index=False).encode()).hexdigest()
    root = settings.data_dir / "analysis" / f"study-{study.id}"
    folder = root / f"{digest[:16]}-{error_bar}"
    if not (folder / MANIFEST).exists():
        _run(frame, error_bar, planners, instrument, root, folder)
    manifest = json.loads((folder / MANIFEST).read_text())
    return StudyAnalysis(
        folder=folder,
        export_sha256=digest,
        error_bar=error_bar,
        tables={name: pd.read_csv(folder / f"{name}.csv") for name in TABLES},
        warnings=manifest["warnings"],
        files=manifest["files"],
    )


def _run(
    frame: pd.DataFrame,
    error_bar: str,
    planners: list[str],
    instrument: str,
    root: Path,
    folder: Path,
) -> None:
    """Run the pipeline into a scratch folder under ``root`` and rename it to ``folder``; a
    concurrent run that got there first wins, and the older runs are pruned."""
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
            instrument=instrument,
            planners=planners,
            progress=False,
        )
        manifest = {"files": [p.name for p in result.files], "warnings": result.warnings}
        (scratch / MANIFEST).write_text(json.dumps(manifest))
        _restrict(scratch)
        scratch.rename(folder)
        _prune(root)
    except TidyDataError as exc:
        raise Conflict(f"the study's data cannot be analyzed: {exc}") from exc
    except OSError:
        if not (folder / MANIFEST).exists():  # not a concurrent run that won
            raise
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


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


def _sheets(frame: pd.DataFrame) -> int:
    """How many answer sheets (trial and respondent) the export holds."""
    return int(frame.drop_duplicates(["trial", "participant"]).shape[0])


def _response_counts(
    frame: pd.DataFrame, planners: list[str], scenarios: list[str]
) -> list[ResponseCount]:
    """Stored answer sheets per scenario and planner, zeros included (what is still missing)."""
    sheets = frame.drop_duplicates(["trial", "participant"])
    counted = sheets.groupby(["scenario", "planner"]).size().to_dict() if len(sheets) else {}
    return [
        {"scenario": s, "planner": p, "responses": int(counted.get((s, p), 0))}
        for s in scenarios
        for p in planners
    ]


def _audit_read(
    db: Session,
    actor: Actor,
    action: ReadAction,
    study: Study,
    export_sha256: str | None,
    **detail: Any,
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
