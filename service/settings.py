"""Service settings from environment variables (``NAVSTUDY_*``) and an optional ``.env`` file.

Defaults make a laptop work out of the box: a SQLite file under the data directory and no robot
link until a zenoh config is named. A lab sets ``NAVSTUDY_DATABASE_URL`` to PostgreSQL.
"""

from __future__ import annotations

import secrets
from functools import cached_property
from pathlib import Path
from typing import Annotated

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(
        env_prefix="NAVSTUDY_", env_file=".env", env_file_encoding="utf-8", extra="ignore"
    )

    data_dir: Path = Field(default=Path("data"), description="where SQLite, plots and keys live")
    database_url: str | None = Field(
        default=None, description="SQLAlchemy URL; default sqlite:///<data_dir>/navstudy.db"
    )
    robot_id: str = Field(default="jackal1", pattern=r"^[A-Za-z0-9_-]{1,64}$")
    zenoh_config: Path | None = Field(
        default=None, description="zenoh JSON5 config; unset disables the robot link"
    )
    zenoh_connect: Annotated[list[str], NoDecode] = Field(
        default_factory=list, description="connect endpoints, comma-separated in the environment"
    )
    robot_timeout_s: float = Field(default=2.0, gt=0, description="zenoh query timeout")
    runtime_lost_abort_s: float = Field(default=1.0, gt=0)
    secret_key: str | None = Field(default=None, description="cookie signing key")
    pairing_code_ttl_s: int = Field(
        default=600, gt=0, description="how long a tablet pairing code can be used"
    )
    apply_migrations: bool = True

    @field_validator("zenoh_connect", mode="before")
    @classmethod
    def _split(cls, value: object) -> object:
        if isinstance(value, str):
            return [part for part in value.split(",") if part]
        return value

    @cached_property
    def resolved_database_url(self) -> str:
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'navstudy.db').resolve()}"

    @cached_property
    def signing_key(self) -> str:
        """The cookie signing key; generated once and kept in the data directory if not set."""
        if self.secret_key:
            return self.secret_key
        path = self.data_dir / "secret.key"
        if not path.exists():
            self.data_dir.mkdir(parents=True, exist_ok=True)
            path.write_text(secrets.token_urlsafe(32))
            path.chmod(0o600)
        return path.read_text().strip()

    @property
    def robot_link_enabled(self) -> bool:
        """The link opens when a zenoh config file or connect endpoints are given."""
        return self.zenoh_config is not None or bool(self.zenoh_connect)

    def ensure_dirs(self) -> None:
        self.data_dir.mkdir(parents=True, exist_ok=True)
