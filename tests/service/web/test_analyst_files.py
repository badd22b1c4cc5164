"""The analyst page and the analysis files API offer every file ``navstudy analyze`` writes,
from the run's own list, and the page shows what the figures cannot (a two-person study's
intervals reach beyond the scale). Runs on SQLite and PostgreSQL (the ``clients`` fixture)."""

from __future__ import annotations

import io
import re
from pathlib import Path

import pandas as pd

from analysis import run_analysis
from service.study_analysis import MEDIA_TYPES
from testkit.api_client import add_members
from testkit.study_steps import INSTRUMENT, answered_study, log_in
from tests.service.conftest import Clients


def test_page_and_api_offer_every_file_the_pipeline_writes(
    clients: Clients, tmp_path: Path
) -> None:
    study = answered_study(clients.experimenter, participants=2)
    add_members(clients.admin, study["id"], "ana")
    ana = clients.analyst
    export = ana.call("GET", f"/api/studies/{study['id']}/export.csv")
    assert export.status_code == 200
    frame = pd.read_csv(io.StringIO(export.text))
    local = run_analysis(frame, tmp_path / "local", instrument=INSTRUMENT, progress=False)
    written = [path.name for path in local.files]
    assert {"composite.png", "composite.svg", "composite.pdf", "tidy.parquet"} <= set(written)

    body = ana.check("GET", f"/api/studies/{study['id']}/analysis")
    assert list(body["files"]) == written
    small_n = "n = 2: 95% CI (t) spans beyond the scale 1..5"
    assert any(w.startswith(small_n) for w in body["warnings"])
    for name, url in body["files"].items():
        reply = ana.call("GET", url)
        assert reply.status_code == 200, (name, reply.text)
        assert reply.headers["content-type"] == MEDIA_TYPES[Path(name).suffix]
        if name.endswith((".csv", ".json", ".md")):  # summary.csv: the true limits
            assert reply.content == (tmp_path / "local" / name).read_bytes(), name
    parquet = pd.read_parquet(io.BytesIO(ana.call("GET", body["files"]["tidy.parquet"]).content))
    assert len(parquet) == len(frame)

    page = clients.anonymous
    log_in(page, "ana")
    shown = page.get(f"/studies/{study['id']}/analysis").text
    files = f"/api/studies/{study['id']}/analysis/files/"
    offered = re.findall(rf'href="{re.escape(files)}([^"?]+)\?', shown)
    assert offered == written
    assert small_n in shown
    assert "<td>9.85</td>" in shown  # multimodal's true ci95_high (3.5 + 12.71 x 0.5), not 5


def test_a_run_folder_without_its_manifest_is_analysed_again(clients: Clients) -> None:
    """A folder an older service wrote (no manifest.json) is redone, not a 500 on every view."""
    study = answered_study(clients.experimenter, participants=2)
    clients.experimenter.check("GET", f"/api/studies/{study['id']}/analysis")
    runs = clients.settings.data_dir / "analysis" / f"study-{study['id']}"
    (folder,) = [p for p in runs.iterdir() if not p.name.startswith(".")]
    (folder / "manifest.json").rename(folder / "warnings.json")
    body = clients.experimenter.check("GET", f"/api/studies/{study['id']}/analysis")
    assert "composite.pdf" in body["files"] and (folder / "manifest.json").exists()
