"""The ``navstudy`` command: accounts, migrations, and the hand-over to the robot side."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import sqlalchemy as sa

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
