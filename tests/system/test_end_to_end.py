"""A small study end to end: service, runtime and simulator as separate processes.

2 participants x 2 planners (the classical planner, and a LiDAR policy running untrained) x
2 scenarios; every trial must end on the runtime, carry the simulator's ground-truth metrics,
and every questionnaire must appear in the tidy export.

The runtime and the simulator speak each robot wire in turn (``--ros``; issue #18), with the
logins and the access list of that wire. The whole study runs on the default wire; on the other
two, one participant's trials of the one-person scenario (one per planner): the study logic does
not depend on the wire, and what a wire can break (sensors in, ``cmd_vel`` and the plan out,
refused keys) shows in one trial per planner. Measured on 2 shared cores: 67 s a wire for the
whole study (setup included), 18 s for the short one.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
import yaml

from policy_runtime.protocol.ros_keys import DEFAULT_WIRE, WIRE_NAMES, WireName
from testkit.api_client import create_accounts, token_of
from testkit.processes import Network, Processes, free_port, wait_for
from testkit.study_http import new_participant_schedule, ok

pytestmark = pytest.mark.slow

PROTOCOL = {
    "slug": "e2e",
    "title": "End to end",
    "robot_id": "simbot",
    "seed": 5,
    "goal_distance_m": 2.5,
    "trial_timeout_s": 8,
    "instrument": "pirk2022-social-navigation",
    "planners": [
        {"name": "classical", "kind": "classical"},
        {"name": "lidar", "kind": "learned", "modality": "lidar"},
    ],
    "scenarios": [
        {"name": "one_person", "approaches": ["frontal"]},
        {"name": "two_person", "approaches": ["diverge"]},
    ],
}
SHORT_PROTOCOL = {**PROTOCOL, "scenarios": PROTOCOL["scenarios"][:1]}
"""The other wires' study: the one-person scenario alone."""
RUNTIME_CONFIG = {
    "planners": {
        "lidar": {"kind": "learned", "modality": "lidar"},
        "classical": {"kind": "classical"},
        "idle": {"kind": "idle"},
    }
}


@pytest.fixture(params=WIRE_NAMES)
def ros(request: pytest.FixtureRequest) -> WireName:
    """The robot wire of the runtime and the simulator: each in turn."""
    wire: WireName = request.param
    return wire


@pytest.fixture
def stack(tmp_path: Path, ros: WireName) -> Iterator[httpx.Client]:
    url = f"sqlite:///{tmp_path / 'navstudy.db'}"
    create_accounts(url)
    network = Network.with_logins(
        tmp_path / "zenoh", f"tcp/127.0.0.1:{free_port()}", robot_id="simbot", ros=ros
    )
    config = tmp_path / "runtime.yaml"
    config.write_text(yaml.safe_dump(RUNTIME_CONFIG))
    processes = Processes(tmp_path)
    try:
        processes.start(
            "runtime",
            [
                "policy_runtime",
                "runtime",
                "--robot",
                "simbot",
                *network.runtime_args(),
                "--config",
                str(config),
                "--allow-untrained",
                "--log-level",
                "WARNING",
            ],
        )
        processes.start("sim", ["policy_runtime", "sim", "--robot", "simbot", *network.sim_args()])
        base = processes.start_service(
            "service", database_url=url, data_dir=tmp_path, network=network
        )
        headers = {"Authorization": f"Bearer {token_of('exp')}"}
        with httpx.Client(base_url=base, headers=headers, timeout=30) as http:

            def sensing() -> bool:
                processes.check_running()
                view = http.get("/api/robots/simbot/status").json()
                ages = (view["status"] or {}).get("sensor_age_s", {})
                return view["alive"] and all(ages.get(s) is not None for s in ("odom", "lidar"))

            wait_for(sensing, 90, "the runtime to see the simulated robot")
            yield http
    finally:
        processes.close()


def test_small_study_through_the_http_api(stack: httpx.Client, ros: WireName) -> None:
    http = stack
    protocol, participants = (PROTOCOL, 2) if ros == DEFAULT_WIRE else (SHORT_PROTOCOL, 1)
    study = ok(http.post("/api/studies", json={"protocol": protocol}), 201)
    answered = []
    schedules = [new_participant_schedule(http, study["id"]) for _ in range(participants)]
    for schedule, others in zip(schedules, reversed(schedules), strict=True):
        partner = others[0]["participant"]  # walks beside them in the two-person trials
        for trial in schedule:
            path = f"/api/trials/{trial['id']}"
            pair = {"partner": partner} if trial["scenario"] == "two_person" else {}
            armed = ok(http.post(f"{path}/arm", json=pair))
            assert armed["ack"]["active"] == trial["planner"]
            assert armed["ack"]["untrained"] is (trial["planner"] == "lidar")
            ok(http.post(f"{path}/start"))
            # The runtime's trial_ended and the simulator's metrics are two publishers' messages:
            # either may be stored first, so wait for both.
            ended = wait_for(
                lambda p=path: (
                    (t := ok(http.get(p)))["metrics"] is not None and t["state"] != "running" and t
                ),
                40,
                f"trial {trial['id']} to end with simulator metrics",
            )
            assert ended["state"] == "awaiting_response"
            assert ended["end_reason"] in {"goal_reached", "timeout"}
            assert ended["telemetry"]["planner"] == trial["planner"]
            metrics = ended["metrics"]
            assert metrics["scenario"] == trial["scenario"]
            assert metrics["goal_reached"] is (ended["end_reason"] == "goal_reached")
            assert metrics["min_person_distance_m"] is not None
            ok(
                http.post(
                    f"{path}/responses",
                    json={
                        "idempotency_key": f"e2e-sheet-{trial['id']:04d}",
                        "instrument": "pirk2022-social-navigation",
                        "answers": {"q1": 4, "q2": 2, "q3": 5, "q4": 1, "q5": 3},
                    },
                ),
                201,
            )
            answered.append(trial["id"])
    trials = participants * len(protocol["planners"]) * len(protocol["scenarios"])
    assert len(answered) == trials
    classical = [
        t for t in ok(http.get(f"/api/studies/{study['id']}/trials")) if t["planner"] == "classical"
    ]
    assert any(t["end_reason"] == "goal_reached" for t in classical)
    export = http.get(f"/api/studies/{study['id']}/export.csv").text
    rows = list(csv.DictReader(io.StringIO(export)))
    assert len(rows) == trials * 5
    assert sorted({int(r["trial"]) for r in rows}) == sorted(answered)
    assert {r["coded"] for r in rows if r["item"] == "q2"} == {"4"}
