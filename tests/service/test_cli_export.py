"""``navstudy study export`` writes what the API's export gives, from the database or a running
service, as CSV or parquet; ``navstudy policy export`` copies checkpoints, and the old
``navstudy export`` is refused with where its work went. On SQLite and PostgreSQL."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import sqlalchemy as sa

import analysis
from questionnaires import load_instrument
from service.cli import main
from testkit.api_client import add_members, token_of
from testkit.processes import Processes, free_port, wait_for_http
from testkit.study_http import BENCH_PROTOCOL
from testkit.study_steps import (
    INSTRUMENT,
    answer,
    answered,
    enrolled_with_session,
    one_person_trial,
    run_trial,
)
from tests.service.conftest import Clients


def api_export(clients: Clients, study_id: int, query: str = "", name: str = "export.csv") -> str:
    reply = clients.analyst.call("GET", f"/api/studies/{study_id}/{name}{query}")
    assert reply.status_code == 200, reply.text
    return reply.text


@pytest.fixture
def study(clients: Clients) -> dict:
    """A study of one-person trials only, the analyst a member."""
    created = clients.experimenter.check(
        "POST", "/api/studies", 201, json={"protocol": BENCH_PROTOCOL}
    )
    add_members(clients.admin, created["id"], "ana")
    return created


@pytest.fixture
def answers(clients: Clients, study: dict) -> dict:
    """Two participants' answers, one of whom withdrew."""
    gone, _ = answered(clients.experimenter, study["id"], "cli-gone")
    answered(clients.experimenter, study["id"], "cli-kept")
    clients.experimenter.check(
        "POST", f"/api/participants/{gone['id']}/withdraw", json={"reason": "asked"}
    )
    return study


def test_study_export_from_the_database_is_the_apis_export(
    clients: Clients,
    answers: dict,
    database_url: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    db = ["--database-url", database_url]
    out = tmp_path / "tidy.csv"
    assert main(["study", "export", answers["slug"], "--out", str(out), *db]) == 0
    assert out.read_text() == api_export(clients, answers["id"])
    printed = capsys.readouterr().out
    assert f"wrote {out}: 5 rows of study 'bench' (csv)" in printed
    assert "1 withdrawn participant(s) left out" in printed

    everyone = tmp_path / "everyone.csv"
    by_id = ["study", "export", str(answers["id"]), "--out", str(everyone), *db]
    assert main([*by_id, "--include-withdrawn"]) == 0
    assert everyone.read_text() == api_export(clients, answers["id"], "?include_withdrawn=true")

    parquet = tmp_path / "tidy.parquet"
    as_parquet = ["--out", str(parquet), "--format", "parquet", *db]
    assert main(["study", "export", str(answers["id"]), *as_parquet]) == 0
    (tmp_path / "api.csv").write_text(api_export(clients, answers["id"]))
    expected = analysis.load(tmp_path / "api.csv").frame
    pd.testing.assert_frame_equal(pd.read_parquet(parquet), expected)

    engine = sa.create_engine(database_url)
    with engine.connect() as connection:
        audited = connection.execute(
            sa.text("select action, study_id from audit_event where actor = 'cli' order by id")
        ).all()
    engine.dispose()
    assert [tuple(row) for row in audited] == [
        ("export.csv", answers["id"]),
        ("export.csv", answers["id"]),
        ("export.parquet", answers["id"]),
    ]


@pytest.mark.parametrize("name", ["trials.csv", "forms.csv", "free_text.csv", "rankings.csv"])
def test_every_download_exports_from_the_database_as_the_api_gives_it(
    clients: Clients, answers: dict, database_url: str, tmp_path: Path, name: str
) -> None:
    out = tmp_path / name
    db = ["--database-url", database_url]
    assert main(["study", "export", answers["slug"], "--file", name, "--out", str(out), *db]) == 0
    assert out.read_text() == api_export(clients, answers["id"], name=name)
    header = out.read_text().splitlines()[0]
    assert header.startswith("study,") and ("participant" in header)
    if name == "trials.csv":
        assert len(out.read_text().splitlines()) > 1  # the kept participant's trials


def test_a_parquet_export_holds_every_instrument_in_export_order(
    clients: Clients, database_url: str, tmp_path: Path
) -> None:
    protocol = {**BENCH_PROTOCOL, "slug": "two-sheets", "per_trial": [INSTRUMENT, "rosas"]}
    protocol.pop("instrument", None)
    study = clients.experimenter.check("POST", "/api/studies", 201, json={"protocol": protocol})
    participant, _ = enrolled_with_session(clients.experimenter, study["id"])
    trial = run_trial(clients.experimenter, one_person_trial(clients.experimenter, participant))
    answer(clients.experimenter, trial, "sheet-paper-1")
    rosas = {
        "idempotency_key": "sheet-rosas-1",
        "instrument": "rosas",
        "answers": dict.fromkeys(load_instrument("rosas").item_ids, 5),
    }
    clients.experimenter.check("POST", f"/api/trials/{trial['id']}/responses", 201, json=rosas)
    parquet = tmp_path / "both.parquet"
    args = ["--format", "parquet", "--database-url", database_url, "--out", str(parquet)]
    assert main(["study", "export", "two-sheets", *args]) == 0
    frame = pd.read_parquet(parquet)
    assert list(pd.unique(frame["instrument"])) == [INSTRUMENT, "rosas"]
    assert len(frame) == 5 + 18
    csv_copy = tmp_path / "both.csv"
    assert main(["study", "export", "two-sheets", "--out", str(csv_copy), *args[2:4]]) == 0
    assert frame["item"].astype(str).tolist() == pd.read_csv(csv_copy)["item"].tolist()


def test_study_export_refuses_bad_input_in_one_line(
    clients: Clients, study: dict, database_url: str, tmp_path: Path, capsys
) -> None:
    out = str(tmp_path / "x.csv")
    db = ["--database-url", database_url]
    cases = [
        (["nope", "--out", out, *db], "STUDY: no study 'nope' here (studies: bench"),
        (["1", "--out", str(tmp_path / "no" / "x.csv"), *db], "--out: no folder"),
        (["1", "--out", out, "--token", "nst_x", *db], "--token: is for a service"),
        (["1", "--out", out, "--url", "http://127.0.0.1:1", *db], "--url: reads a service"),
        (["1", "--out", out, "--url", "ftp://host"], "--url: 'ftp://host' is not an http"),
        (
            ["1", "--out", out, "--file", "trials.csv", "--format", "parquet", *db],
            "--format parquet: is for export.csv",
        ),
    ]
    for args, message in cases:
        assert main(["study", "export", *args]) == 2, args
        err = capsys.readouterr().err
        assert err.startswith(f"navstudy study export: {message}"), err
        assert err.count("\n") == 1 and "Traceback" not in err


def test_study_export_from_a_running_service_with_a_token(
    clients: Clients,
    answers: dict,
    database_url: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    processes = Processes(tmp_path)
    port = free_port()
    processes.start(
        "service",
        ["service.cli", "serve", "--port", str(port)],
        env={"NAVSTUDY_DATABASE_URL": database_url, "NAVSTUDY_DATA_DIR": str(tmp_path / "d")},
    )
    try:
        base = f"http://127.0.0.1:{port}"
        wait_for_http(f"{base}/api/health", processes, timeout=60)
        out = tmp_path / "remote.csv"
        remote = ["study", "export", answers["slug"], "--url", base, "--out", str(out)]
        assert main([*remote, "--token", token_of("ana")]) == 0
        assert out.read_text() == api_export(clients, answers["id"])
        assert "1 withdrawn participant(s) left out" in capsys.readouterr().out
        trials = tmp_path / "trials.csv"
        by_file = ["study", "export", answers["slug"], "--url", base, "--file", "trials.csv"]
        assert main([*by_file, "--out", str(trials), "--token", token_of("ana")]) == 0
        assert trials.read_text() == api_export(clients, answers["id"], name="trials.csv")

        monkeypatch.setenv("NAVSTUDY_TOKEN", token_of("ana"))
        parquet = tmp_path / "remote.parquet"
        everyone = ["study", "export", str(answers["id"]), "--url", base, "--out", str(parquet)]
        assert main([*everyone, "--format", "parquet", "--include-withdrawn"]) == 0
        (tmp_path / "api.csv").write_text(
            api_export(clients, answers["id"], "?include_withdrawn=true")
        )
        expected = analysis.load(tmp_path / "api.csv").frame
        pd.testing.assert_frame_equal(pd.read_parquet(parquet), expected)

        assert main([*remote, "--token", "nst_wrong"]) == 2
        assert "--token: refused by the service" in capsys.readouterr().err
        monkeypatch.delenv("NAVSTUDY_TOKEN")
        assert main(remote) == 2
        assert "--token: needed with --url (or set NAVSTUDY_TOKEN)" in capsys.readouterr().err
        processes.check_running()
    finally:
        processes.close()


def test_the_old_export_command_is_refused_with_the_new_names() -> None:
    old = subprocess.run(
        [sys.executable, "-m", "service.cli", "export", "a.pt", "b.pt"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert old.returncode == 2 and old.stdout == ""
    assert old.stderr.count("\n") == 1
    assert "navstudy policy export SOURCE TARGET" in old.stderr
    assert "navstudy study export STUDY --out FILE" in old.stderr
    new = subprocess.run(
        [sys.executable, "-m", "service.cli", "policy", "export", "--help"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert new.returncode == 0, new.stderr
    assert "usage: navstudy policy export" in new.stdout and "--half" in new.stdout
