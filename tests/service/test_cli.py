"""The ``navstudy`` command: accounts, migrations, and the hand-over to the robot side."""

from __future__ import annotations

import gc
import re
import subprocess
import sys
from datetime import UTC, datetime
from pathlib import Path

import pytest
import sqlalchemy as sa
from uvicorn.protocols.http.h11_impl import H11Protocol

from service.cli import main
from service.security import verify_password


def test_user_add_and_db_upgrade(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    url = f"sqlite:///{tmp_path / 'cli.db'}"
    assert main(["db", "upgrade", "--database-url", url]) == 0
    monkeypatch.setenv("LAB_PASSWORD", "a-long-password")
    args = ["user", "add", "alice", "--role", "experimenter", "--password-env", "LAB_PASSWORD"]
    assert main([*args, "--database-url", url]) == 0
    engine = sa.create_engine(url)
    with engine.connect() as connection:
        role, password_hash = connection.execute(
            sa.text("select role, password_hash from user where username = 'alice'")
        ).one()
    engine.dispose()
    assert role == "experimenter" and verify_password(password_hash, "a-long-password")
    assert main([*args, "--database-url", url]) == 2
    assert "username: 'alice' exists already" in capsys.readouterr().err


def test_user_passwd_disable_enable_list(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    url = f"sqlite:///{tmp_path / 'cli.db'}"
    db = ["--database-url", url]
    monkeypatch.setenv("LAB_PASSWORD", "a-long-password")
    assert (
        main(["user", "add", "bob", "--role", "analyst", "--password-env", "LAB_PASSWORD", *db])
        == 0
    )
    monkeypatch.setenv("WEAK", "12345678")
    assert main(["user", "passwd", "bob", "--password-env", "WEAK", *db]) == 2
    assert "password: must be at least 10 characters long" in capsys.readouterr().err
    monkeypatch.setenv("COMMON", "password1234")
    assert main(["user", "passwd", "bob", "--password-env", "COMMON", *db]) == 2
    assert "most common passwords" in capsys.readouterr().err
    monkeypatch.setenv("NEW", "another-long-one")
    assert main(["user", "passwd", "bob", "--password-env", "NEW", *db]) == 0
    assert main(["user", "passwd", "nobody", "--password-env", "NEW", *db]) == 2
    assert "no user 'nobody'" in capsys.readouterr().err
    assert main(["user", "disable", "bob", *db]) == 0
    assert main(["user", "list", *db]) == 0
    assert re.search(r"bob\s+analyst\s+disabled", capsys.readouterr().out)
    assert main(["user", "enable", "bob", *db]) == 0
    assert main(["user", "list", *db]) == 0
    assert re.search(r"bob\s+analyst\s+enabled", capsys.readouterr().out)
    engine = sa.create_engine(url)
    with engine.connect() as connection:
        password_hash = connection.execute(
            sa.text("select password_hash from user where username = 'bob'")
        ).scalar_one()
        audited = connection.execute(
            sa.text("select action from audit_event where actor = 'cli' order by id")
        ).scalars()
        actions = list(audited)
    engine.dispose()
    assert verify_password(password_hash, "another-long-one")
    assert actions == ["user.created", "user.password_changed", "user.disabled", "user.enabled"]
    monkeypatch.setenv("NL", "a-long-password")
    newline = ["user", "add", "exp1\n", "--role", "analyst", "--password-env", "NL", *db]
    assert main(newline) == 2
    assert "username: must be one line of text: no control characters" in capsys.readouterr().err


def test_user_role_and_end_sessions_are_audited_as_the_cli(
    database_url: str, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    db = ["--database-url", database_url]
    monkeypatch.setenv("LAB_PASSWORD", "a-long-password")
    assert (
        main(["user", "add", "carol", "--role", "analyst", "--password-env", "LAB_PASSWORD", *db])
        == 0
    )
    engine = sa.create_engine(database_url)
    with engine.begin() as connection:
        user_id = connection.execute(
            sa.text("select id from \"user\" where username = 'carol'")
        ).scalar_one()
        connection.execute(
            sa.text(
                "insert into login_session (user_id, token_hash, created_at, last_seen_at)"
                " values (:user, 'live', :now, :now)"
            ),
            {"user": user_id, "now": datetime.now(UTC)},
        )
    assert main(["user", "role", "carol", "experimenter", *db]) == 0
    assert main(["user", "end-sessions", "carol", *db]) == 0
    assert "1 browser session(s) of carol ended" in capsys.readouterr().out
    assert main(["user", "role", "nobody", "analyst", *db]) == 2
    with pytest.raises(SystemExit):
        main(["user", "role", "carol", "root", *db])  # argparse names the choices
    with engine.connect() as connection:
        role = connection.execute(
            sa.text("select role from \"user\" where username = 'carol'")
        ).scalar_one()
        ended = connection.execute(sa.text("select end_reason from login_session")).scalar_one()
        audited = connection.execute(
            sa.text(
                "select action, entity_id, study_id from audit_event where actor = 'cli'"
                " order by id"
            )
        ).all()
    engine.dispose()
    assert role == "experimenter" and ended == "ended_by_admin"
    assert [tuple(row) for row in audited] == [
        ("user.created", user_id, None),
        ("user.role_changed", user_id, None),
        ("user.sessions_ended", user_id, None),
    ]


def test_serve_bounds_connections_and_trusts_only_the_configured_proxies(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from service.cli import StoppingServer

    seen: dict = {}
    monkeypatch.setattr(StoppingServer, "run", lambda self: seen.update(vars(self.config)))
    monkeypatch.setattr(gc, "freeze", lambda: None)  # not this test process's objects
    monkeypatch.setenv("NAVSTUDY_FORWARDED_ALLOW_IPS", "10.0.0.7,192.168.1.0/24")
    assert main(["serve", "--data-dir", str(tmp_path), "--port", "8123"]) == 1  # never started
    assert seen["forwarded_allow_ips"] == "10.0.0.7,192.168.1.0/24" and seen["proxy_headers"]
    assert issubclass(seen["http"], H11Protocol) and seen["http"].head_timeout_s == 10
    assert seen["h11_max_incomplete_event_size"] == 16 * 1024
    assert seen["timeout_keep_alive"] == 5 and seen["timeout_graceful_shutdown"] > 0
    assert seen["limit_concurrency"] is None  # it would refuse the e-stop too


def test_settings_come_from_the_environment_and_a_dotenv_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from service.settings import Settings

    monkeypatch.chdir(tmp_path)
    (tmp_path / ".env").write_text(
        "NAVSTUDY_DATA_DIR=labdata\nNAVSTUDY_ROBOT_ID=bot7\nNAVSTUDY_ZENOH_CONNECT=tcp/a:1,tcp/b:2\n"
    )
    settings = Settings()
    assert settings.robot_id == "bot7"
    assert settings.zenoh_connect == ["tcp/a:1", "tcp/b:2"]
    assert settings.resolved_database_url == f"sqlite:///{tmp_path / 'labdata' / 'navstudy.db'}"
    monkeypatch.setenv("NAVSTUDY_DATABASE_URL", "postgresql+psycopg://lab@db/navstudy")
    assert Settings().resolved_database_url == "postgresql+psycopg://lab@db/navstudy"


@pytest.mark.parametrize("command", ["runtime", "sim"])
def test_robot_commands_run_in_the_policy_runtime(command: str) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "service.cli", command, "--help"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert "--robot" in result.stdout and "--zenoh-config" in result.stdout


def test_training_commands_run_in_the_policy_runtime() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "service.cli", "train", "--help"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert "--modality" in result.stdout
