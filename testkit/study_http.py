"""What the system tests do through a running service's JSON API, written once."""

from __future__ import annotations

from typing import Any

import httpx

BENCH_PROTOCOL = {
    "slug": "bench",
    "title": "bench",
    "robot_id": "jackal1",
    "seed": 1,
    "goal_distance_m": 30.0,
    "trial_timeout_s": 600,
    "instrument": "pirk2022-social-navigation",
    "counterbalancing": "none",
    "planners": [{"name": "classical", "kind": "classical"}],
    "scenarios": [{"name": "one_person", "approaches": ["frontal"]}],
}
"""One classical planner, one scenario, a far goal: trials that the benchmarks run for long."""


def ok(reply: httpx.Response, status: int = 200) -> Any:
    """The JSON of ``reply`` (an object or a list), which must have ``status``; the failure
    names the request."""
    assert reply.status_code == status, f"{reply.request.url}: {reply.status_code} {reply.text}"
    return reply.json()


def new_participant_schedule(http: httpx.Client, study_id: int) -> list[dict[str, Any]]:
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
