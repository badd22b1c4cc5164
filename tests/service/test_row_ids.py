"""An id beyond what a table can hold names no row: 422 from the route, never a database error."""

from __future__ import annotations

from service.api.params import MAX_ROW_ID
from tests.service.conftest import Clients


def test_ids_out_of_range_are_refused_before_the_database(clients: Clients) -> None:
    for path in (
        "/api/trials/9223372036854775808",
        f"/api/trials/{MAX_ROW_ID + 1}",
        "/api/trials/0",
        "/api/studies/-1",
        f"/api/participants/{MAX_ROW_ID + 1}/schedule",
        f"/api/sessions/{2**64}",
    ):
        reply = clients.admin.call("GET", path)
        assert reply.status_code == 422, f"{path}: {reply.status_code} {reply.text}"
    assert clients.admin.call("GET", f"/api/trials/{MAX_ROW_ID}").status_code == 404
