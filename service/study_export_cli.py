"""``navstudy study export``: a study's tidy export (or another of its downloads, ``--file``)
into a file, for an analyst's laptop.

Two sources, the same bytes: a running service, asked with an API token (``--url``, ``--token``
or ``NAVSTUDY_TOKEN``), which checks that the token's user may see the study and audits the
download itself; or the database, read directly (``--data-dir`` / ``--database-url``, as the
other commands), audited as the ``cli``. Either way the rows are the service's export
(:mod:`service.export`): withdrawn participants are left out unless ``--include-withdrawn``.
Parquet is the same data with its types, as ``analysis`` reads it (:func:`analysis.load_each`);
it is offered for the tidy export only, the one file whose columns the analysis types. The other
files (``trials.csv`` for ``analyze --trials``, ``forms.csv``, ``free_text.csv``,
``rankings.csv``) are the service's downloads of the same names, byte for byte.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import os
import sys
import tempfile
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args

from tqdm import tqdm

TOKEN_ENV = "NAVSTUDY_TOKEN"
ExportFormat = Literal["csv", "parquet"]
FORMATS: tuple[ExportFormat, ...] = get_args(ExportFormat)
ExportFile = Literal["export.csv", "trials.csv", "forms.csv", "free_text.csv", "rankings.csv"]
FILES: tuple[ExportFile, ...] = get_args(ExportFile)
TIDY: ExportFile = "export.csv"
LEFT_OUT_HEADER = "X-Withdrawn-Left-Out"
PROG = "navstudy study export"
CHUNK_BYTES = 64 * 1024
T = TypeVar("T")


class Refused(Exception):
    """Bad input or a refusal: ``argument`` names what to change, the message why (exit 2)."""

    def __init__(self, argument: str, message: str) -> None:
        super().__init__(f"{argument}: {message}")


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("study", metavar="STUDY", help="the study's id or slug")
    parser.add_argument("--out", type=Path, required=True, metavar="FILE", help="file to write")
    parser.add_argument(
        "--file",
        choices=FILES,
        default=TIDY,
        help="which download (default: export.csv, the tidy ratings; trials.csv is what "
        "navstudy analyze --trials reads)",
    )
    parser.add_argument(
        "--format", choices=FORMATS, default="csv", help="default: csv (parquet: export.csv)"
    )
    parser.add_argument(
        "--include-withdrawn",
        action="store_true",
        help="keep the answers of participants who withdrew (left out by default)",
    )
    remote = parser.add_argument_group("from a running service")
    remote.add_argument("--url", help="the service's address, e.g. http://127.0.0.1:8000")
    remote.add_argument("--token", help=f"an API token (default: ${TOKEN_ENV})")
    local = parser.add_argument_group("from the database, directly")
    local.add_argument("--data-dir", help="overrides NAVSTUDY_DATA_DIR")
    local.add_argument("--database-url", help="overrides NAVSTUDY_DATABASE_URL")


def run(args: argparse.Namespace) -> int:
    try:
        _check_format(args.format, args.file)
        if args.url:
            if args.data_dir or args.database_url:
                raise Refused("--url", "reads a service; --data-dir and --database-url a database")
            text, left_out, slug = _from_service(args)
        else:
            if args.token:
                raise Refused("--token", "is for a service: give its --url too")
            text, left_out, slug = _from_database(args)
        rows = _write(text, args.out, args.format)
    except Refused as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    note = f"; {left_out} withdrawn participant(s) left out" if left_out else ""
    print(f"wrote {args.out}: {rows} rows of study '{slug}' ({args.format}){note}")
    return 0


def _check_format(form: ExportFormat, name: ExportFile) -> None:
    if form == "parquet" and name != TIDY:
        raise Refused(
            "--format parquet",
            f"is for export.csv, whose types the analysis knows; {name} is written as CSV",
        )


def _progress(items: Iterable[T], **options: Any) -> Iterator[T]:
    """A tqdm bar on stderr where it is a terminal (nothing in scripts and logs)."""
    yield from tqdm(items, disable=None, leave=False, **options)


# --- from the database --------------------------------------------------------------------------


def _from_database(args: argparse.Namespace) -> tuple[str, int, str]:
    from sqlmodel import Session, col, select

    from service.cli import settings_of
    from service.db.engine import make_engine
    from service.db.models import Study

    settings = settings_of(args)
    engine = make_engine(settings.resolved_database_url)
    try:
        with Session(engine) as db:
            studies = db.exec(select(Study).order_by(col(Study.id))).all()
            study = _pick(studies, args.study, lambda s: (s.id, s.slug))
            text, left_out = _database_file(db, study, args)
            return text, left_out, study.slug
    finally:
        engine.dispose()


def _database_file(db: Any, study: Any, args: argparse.Namespace) -> tuple[str, int]:
    """The CSV text of ``args.file`` for ``study`` and how many withdrawn participants it left
    out, audited as the service audits the download (actor ``cli``)."""
    from service.answer_export import ANSWER_FILES, audited_answer_export
    from service.export import audited_export, csv_text, tidy_csv
    from service.trial_export import audited_trial_export, trials_csv

    keep = args.include_withdrawn
    if args.file == TIDY:
        export = audited_export(
            db,
            study,
            "cli",
            f"export.{args.format}",
            include_withdrawn=keep,
            progress=lambda rows: _progress(rows, desc="export", unit="row"),
        )
        return tidy_csv(export.rows), export.withdrawn_left_out
    if args.file == "trials.csv":
        export = audited_trial_export(db, study, "cli", include_withdrawn=keep)
        return trials_csv(export.rows), export.withdrawn_left_out
    export = audited_answer_export(db, study, args.file, "cli", include_withdrawn=keep)
    return csv_text(export.rows, ANSWER_FILES[args.file].columns), export.withdrawn_left_out


def _pick(studies: Iterable[Any], wanted: str, key: Any) -> Any:
    """The study whose id or slug is ``wanted``; refused naming the ones there are."""
    known = [(key(study), study) for study in studies]
    for (study_id, slug), study in known:
        if wanted in (str(study_id), slug):
            return study
    listed = ", ".join(f"{slug} ({study_id})" for (study_id, slug), _ in known) or "none"
    raise Refused("STUDY", f"no study {wanted!r} here (studies: {listed})")


# --- from a running service ---------------------------------------------------------------------


def _from_service(args: argparse.Namespace) -> tuple[str, int, str]:
    base = args.url.rstrip("/")
    if urllib.parse.urlsplit(base).scheme not in ("http", "https"):
        raise Refused("--url", f"{args.url!r} is not an http:// or https:// address")
    token = args.token or os.environ.get(TOKEN_ENV)
    if not token:
        raise Refused(
            "--token", f"needed with --url (or set {TOKEN_ENV}); make one with POST /api/auth/token"
        )
    studies = json.loads(_get(base, "/api/studies", token).read())
    study = _pick(studies, args.study, lambda s: (s["id"], s["slug"]))
    query = urllib.parse.urlencode({"include_withdrawn": str(args.include_withdrawn).lower()})
    with _get(base, f"/api/studies/{study['id']}/{args.file}?{query}", token) as reply:
        left_out = int(reply.headers.get(LEFT_OUT_HEADER) or 0)
        size = reply.headers.get("Content-Length")
        chunks = iter(lambda: reply.read(CHUNK_BYTES), b"")
        body = b"".join(
            _progress(chunks, desc="download", unit="B", total=int(size) if size else None)
        )
    return body.decode("utf-8"), left_out, study["slug"]


def _get(base: str, path: str, token: str) -> Any:
    request = urllib.request.Request(base + path, headers={"Authorization": f"Bearer {token}"})
    try:
        return urllib.request.urlopen(request, timeout=60)
    except urllib.error.HTTPError as exc:
        if exc.code == 401:
            raise Refused("--token", "refused by the service (expired, revoked or wrong)") from exc
        detail = exc.read().decode(errors="replace")[:200]
        raise Refused("--url", f"{path} answered {exc.code}: {detail}") from exc
    except (urllib.error.URLError, OSError) as exc:
        reason = getattr(exc, "reason", exc)
        raise Refused("--url", f"cannot reach {base}: {reason}") from exc


# --- the file -----------------------------------------------------------------------------------


def _write(text: str, out: Path, form: ExportFormat) -> int:
    """Write the export's CSV ``text`` as ``form`` into ``out``; the number of rows."""
    if not out.parent.is_dir():
        raise Refused("--out", f"no folder {out.parent}")
    if form == "csv":
        out.write_text(text, encoding="utf-8")
        return max(sum(1 for _ in csv.reader(io.StringIO(text))) - 1, 0)
    from analysis.loading import TidyDataError, read_export

    with tempfile.TemporaryDirectory() as scratch:
        csv_path = Path(scratch) / "tidy.csv"
        csv_path.write_text(text, encoding="utf-8")
        try:
            frame = read_export(csv_path)
        except TidyDataError as exc:
            raise Refused("STUDY", f"its export cannot be read as tidy data: {exc}") from exc
    frame.to_parquet(out, index=False)
    return len(frame)
