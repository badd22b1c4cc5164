"""What the system tests do through a running service's JSON API, written once."""

from __future__ import annotations

import httpx


def ok(reply: httpx.Response, status: int = 200) -> dict:
    """The JSON of ``reply``, which must have ``status``; the failure names the request."""
    assert reply.status_code == status, f"{reply.request.url}: {reply.status_code} {reply.text}"
    return reply.json()


def new_participant_schedule(http: httpx.Client, study_id: int) -> list[dict]:
    """Enrol a consenting participant in ``study_id``, open their session, and return the
    trials of their schedule in order."""
    participant = ok(
        http.post(
            f"/api/studies/{study_id}/participants",
            json={"consent_given": True, "consent_form_version": "1"},
        ),
        201,
    )
    ok(http.post(f"/api/participants/{participant['id']}/sessions"), 201)
    return ok(http.get(f"/api/participants/{participant['id']}/schedule"))
