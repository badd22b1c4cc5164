"""The study service dies mid-trial: the robot stops by itself, and the trial reads aborted
once the service is back.

Service, runtime and simulator run as separate processes with their logins. The service is
killed (SIGKILL: no goodbye on the network, no database write); the runtime notices that the
service's liveliness token is gone, and after ``safety.service_loss_s`` ends the trial and sends
only zero commands. A new service on the same database hears the runtime re-send the trial's
end and aborts the trial it had left running.
"""

from __future__ import annotations

import signal
import threading
import time
from pathlib import Path

import httpx
import pytest
import yaml
import zenoh
from sqlmodel import Session

from policy_runtime import rosmsg
from service.db.engine import make_engine
from service.db.models import Trial, TrialState
from testkit.api_client import create_accounts, token_of
from testkit.processes import Network, Processes, free_port, wait_for
from testkit.study_http import new_participant_schedule, ok

pytestmark = pytest.mark.slow

ROBOT = "lossbot"
SERVICE_LOSS_S = 1.0
PROTOCOL = {
    "slug": "link-loss",
    "title": "Link loss",
    "robot_id": ROBOT,
    "seed": 3,
    "goal_distance_m": 40.0,
    "trial_timeout_s": 300,
    "instrument": "pirk2022-social-navigation",
    "counterbalancing": "none",
    "planners": [{"name": "classical", "kind": "classical"}],
    "scenarios": [{"name": "one_person", "approaches": ["frontal"]}],
}


def test_service_killed_mid_trial_stops_the_robot_and_the_trial_reads_aborted(
    tmp_path: Path,
) -> None:
    url = f"sqlite:///{tmp_path / 'navstudy.db'}"
    create_accounts(url)
    network = Network.with_logins(tmp_path / "zenoh", f"tcp/127.0.0.1:{free_port()}", ROBOT)
    config = tmp_path / "runtime.yaml"
    config.write_text(
        yaml.safe_dump(
            {
                "safety": {"service_loss_s": SERVICE_LOSS_S},
                "planners": {"classical": {"kind": "classical"}, "idle": {"kind": "idle"}},
            }
        )
    )
    processes = Processes(tmp_path)
    twists: list[tuple[float, float, float]] = []
    heard = threading.Condition()

    def on_twist(sample: zenoh.Sample) -> None:
        with heard:
            twists.append((time.monotonic(), *rosmsg.decode_twist(sample.payload.to_bytes())))
            heard.notify_all()

    try:
        runtime = ["policy_runtime", "runtime", "--robot", ROBOT, *network.runtime_args()]
        processes.start("runtime", [*runtime, "--config", str(config), "--log-level", "WARNING"])
        processes.start("sim", ["policy_runtime", "sim", "--robot", ROBOT, *network.sim_args()])
        serve = {"database_url": url, "data_dir": tmp_path, "network": network}
        base = processes.start_service("service", **serve)
        headers = {"Authorization": f"Bearer {token_of('exp')}"}
        with (
            zenoh.open(network.config("observer")) as observer,
            httpx.Client(base_url=base, headers=headers, timeout=30) as http,
        ):
            subscriber = observer.declare_subscriber("cmd_vel", on_twist)

            def sensing() -> bool:
                processes.check_running()
                status = http.get(f"/api/robots/{ROBOT}/status").json()["status"] or {}
                return status.get("sensor_age_s", {}).get("lidar") is not None

            wait_for(sensing, 90, "the runtime to see the simulated robot")
            study = ok(http.post("/api/studies", json={"protocol": PROTOCOL}), 201)
            trial = new_participant_schedule(http, study["id"])[0]
            path = f"/api/trials/{trial['id']}"
            ok(http.post(f"{path}/arm", json={}))
            ok(http.post(f"{path}/start"))
            with heard:  # the robot drives
                assert heard.wait_for(lambda: any(v > 0.05 for _, v, _ in twists), 20)
            service = processes.children.pop("service")
            service.send_signal(signal.SIGKILL)
            service.wait()
            killed = time.monotonic()

            def stopped_for_good() -> float | None:
                """When the last non-zero command went out, once a second of zeros follows."""
                moving = [at for at, v, w in twists if (v, w) != (0.0, 0.0)]
                last = max(moving, default=killed)
                return last if twists[-1][0] - last > 1.0 else None

            with heard:
                assert heard.wait_for(stopped_for_good, 15), "the robot kept driving"
                last_motion = stopped_for_good()
            assert last_motion is not None
            assert last_motion - killed < SERVICE_LOSS_S + 0.5  # the loss time, plus ticks
            subscriber.undeclare()
        engine = make_engine(url)
        with Session(engine) as db:  # nobody could tell the database
            assert db.get(Trial, trial["id"]).state == TrialState.running
        engine.dispose()

        base = processes.start_service("service-again", **serve)
        with httpx.Client(base_url=base, headers=headers, timeout=30) as http:
            ended = wait_for(
                lambda: (t := ok(http.get(path)))["state"] != "running" and t,
                30,
                "the restarted service to learn that the trial ended",
            )
        assert ended["state"] == "aborted"
        assert ended["end_reason"] == "service_lost"
    finally:
        processes.close()
