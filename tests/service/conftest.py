"""Service fixtures: an app on a fresh database with an admin, an experimenter and an analyst."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from service.app import create_app
from service.settings import Settings
from testkit.api_client import Api, create_accounts


@dataclass
class Clients:
    admin: Api
    experimenter: Api
    analyst: Api
    anonymous: TestClient
    settings: Settings


@pytest.fixture
def clients(database_url: str, tmp_path: Path) -> Iterator[Clients]:
    create_accounts(database_url)
    settings = Settings(data_dir=tmp_path / "data", database_url=database_url)
    with TestClient(create_app(settings)) as http:
        yield Clients(
            admin=Api.as_user(http, "admin"),
            experimenter=Api.as_user(http, "exp"),
            analyst=Api.as_user(http, "ana"),
            anonymous=http,
            settings=settings,
        )
