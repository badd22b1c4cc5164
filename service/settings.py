"""Service settings from environment variables (``NAVSTUDY_*``) and an optional ``.env`` file.

Defaults make a laptop work out of the box: a SQLite file under the data directory and no robot
link until a zenoh config is named. A lab sets ``NAVSTUDY_DATABASE_URL`` to PostgreSQL.
"""

from __future__ import annotations

import os
import secrets
from functools import cached_property
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from policy_runtime.protocol import ROBOT_ID_PATTERN

PRIORITY_SLOTS = 2  # database slots kept for the e-stop's own lane


def env_int(name: str, default: int) -> int:
    """The integer in environment variable ``name``; ``default`` when unset or not a number.

    For the module constants read once at import (the log-in time-outs and lock-outs of
    :mod:`service.auth` and :mod:`service.login_limits`)."""
    try:
        return int(os.environ.get(name, default))
    except ValueError:
        return default


def default_db_concurrency(cores: int | None) -> int:
    """Two database slots a core, 2 to 16. More requests in the database at once than that do
    not go faster (SQLite has one writer; PostgreSQL's work is bounded by the same cores), and
    each one is a thread holding the GIL against the event loop that answers the e-stop."""
    return min(16, max(2, 2 * (cores or 1)))


class Settings(BaseSettings):
    model_config = SettingsConfigDict(
        env_prefix="NAVSTUDY_", env_file=".env", env_file_encoding="utf-8", extra="ignore"
    )

    data_dir: Path = Field(default=Path("data"), description="where SQLite, plots and keys live")
    database_url: str | None = Field(
        default=None, description="SQLAlchemy URL; default sqlite:///<data_dir>/navstudy.db"
    )
    robot_id: str = Field(default="jackal1", pattern=ROBOT_ID_PATTERN)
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
    api_docs: bool = Field(
        default=False,
        description="serve /docs and /openapi.json (the page loads Swagger UI from a CDN)",
    )
    forwarded_allow_ips: str = Field(
        default="127.0.0.1",
        description="reverse proxies (comma-separated addresses or networks, '*' any) whose "
        "X-Forwarded-Proto and X-Forwarded-For uvicorn believes",
    )
    cookie_secure: Literal["auto", "always"] = Field(
        default="auto",
        description="'auto': the session cookie is Secure when the request came over HTTPS "
        "(directly or from a trusted proxy); 'always': Secure even over plain HTTP",
    )

    # --- limits: what one client, or a busy lab, can take from the service -----------------------
    max_body_bytes: int = Field(
        default=64 * 1024, gt=0, description="largest request body, refused with 413 before parsing"
    )
    max_upload_bytes: int = Field(
        default=1024 * 1024, gt=0, description="largest body of the protocol upload routes"
    )
    body_timeout_s: float = Field(
        default=30.0, gt=0, description="longest wait for the next chunk of a body (else 408)"
    )
    header_timeout_s: float = Field(
        default=10.0,
        gt=0,
        description="longest a connection may take to send a request's line and headers "
        "(else it is closed): from its opening, or from the previous response",
    )
    db_concurrency: int = Field(
        default_factory=lambda: default_db_concurrency(os.cpu_count()),
        gt=0,
        description="requests using the database at once; the rest queue (default: two a core)",
    )
    request_timeout_s: float = Field(
        default=60.0, gt=0, description="longest a request may take to start its answer (else 503)"
    )
    db_wait_s: float = Field(
        default=20.0, gt=0, description="longest a request queues for the database (else 503)"
    )
    worker_threads: int = Field(
        default=40, gt=0, description="AnyIO worker threads (at least db_concurrency + 8)"
    )
    event_streams_per_user: int = Field(
        default=16,
        gt=0,
        description="server-sent event streams one user may hold (else 429); an experimenter "
        "keeps a few tabs open and reloads them, and a closed stream is noticed within a second",
    )
    event_streams_total: int = Field(
        default=64, gt=0, description="server-sent event streams in all (else 503)"
    )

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

    @property
    def pool_size(self) -> int:
        """Connections: one per database slot, the e-stop lane's, and the robot link's threads."""
        return self.db_concurrency + PRIORITY_SLOTS + 4

    @property
    def thread_count(self) -> int:
        """Worker threads: never fewer than the slots that may hold them, plus headroom."""
        return max(self.worker_threads, self.db_concurrency + PRIORITY_SLOTS + 8)

    def ensure_dirs(self) -> None:
        """The data directory, readable by its owner (and group) only, and its files 0600."""
        self.data_dir.mkdir(parents=True, exist_ok=True, mode=0o750)
        for path in self.data_dir.iterdir():
            if path.is_file() and not path.is_symlink():
                path.chmod(0o600)
