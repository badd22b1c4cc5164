"""A robot id is matched whole, wherever it comes in: a trailing newline is not part of one."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from service.settings import Settings
from tests.service.conftest import Clients


def test_the_robot_api_refuses_an_id_with_a_trailing_newline(clients: Clients) -> None:
    assert clients.experimenter.call("GET", "/api/robots/jackal1/status").status_code == 200
    refused = clients.experimenter.call("GET", "/api/robots/jackal1%0A/status")
    assert refused.status_code == 422 and "robot_id" in refused.text
    estop = clients.experimenter.call("POST", "/api/robots/jackal1%0A/estop", json={"engage": True})
    assert estop.status_code == 422


def test_settings_and_protocols_refuse_it_too(clients: Clients) -> None:
    with pytest.raises(ValidationError, match="robot_id"):
        Settings(robot_id="jackal1\n")
    protocol = {"template": "frontal-approach", "overrides": {"robot_id": "jackal1\n"}}
    reply = clients.experimenter.call("POST", "/api/studies", json=protocol)
    assert reply.status_code == 422 and "robot_id" in reply.text
