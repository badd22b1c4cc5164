"""Learned planners in the runtime: untrained models on request, checkpoints by sha256, refusals.

Sensor frames are encoded on the runtime's encoder threads; these tests check that the tick then
drives from them (a plan is published during a trial) and that acks and telemetry carry the
checkpoint's identity.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
import torch
import zenoh
from PIL import Image

from policy_runtime import rosmsg
from policy_runtime.model import FusionPolicy, save_checkpoint
from policy_runtime.node.clearance import EMPTY
from policy_runtime.node.config import parse_config
from policy_runtime.node.node import RuntimeNode
from policy_runtime.node.planners.base import STOP, Observation
from policy_runtime.node.planners.learned import LearnedPolicyPlanner
from policy_runtime.node.sensors import decode_camera_frame
from policy_runtime.protocol.zenoh_config import loopback_config
from testkit.robot_peer import RobotPeer, person_points
from tests.policy_runtime.tiny_policy import TINY


@pytest.fixture(autouse=True)
def _two_threads() -> None:
    torch.set_num_threads(2)


def runtime(endpoint: str, config: dict, **kwargs: object) -> RuntimeNode:
    zenoh_config = zenoh.Config.from_json5(loopback_config(listen=[endpoint]))
    return RuntimeNode("jackal1", parse_config(config), zenoh_config, **kwargs)


@pytest.fixture
def lidar_checkpoint(tmp_path: Path) -> tuple[Path, str]:
    torch.manual_seed(0)
    path = tmp_path / "lidar.pt"
    return path, save_checkpoint(path, FusionPolicy("lidar", TINY), {"note": "test"})


def drive_trial(robot: RobotPeer, trial_id: str) -> dict:
    """Stream sensors, run a short trial, and return its trial_ended event."""
    robot.stream_odom(rate_hz=50)
    robot.stream_lidar(rate_hz=10, points=person_points(3.0, 1.0))
    robot.stream_image(rate_hz=10)
    robot.wait_status(lambda s: s["sensor_age_s"]["image"] is not None, timeout=10.0)
    assert robot.start_trial(trial_id, goal_distance_m=5.0)["ok"]
    _, waypoints = robot.wait_until(robot.plans, 20.0, "a plan from the learned planner")[0]
    assert waypoints.shape == (5, 2)
    assert robot.stop_trial(trial_id)["ok"]
    return robot.wait_event(lambda e: e["event"] == "trial_ended")


def test_untrained_multimodal_only_with_explicit_permission(zenoh_endpoint: str) -> None:
    config = {"planners": {"multimodal": {"kind": "learned"}, "idle": {"kind": "idle"}}}
    with runtime(zenoh_endpoint, config, allow_untrained=True), RobotPeer(zenoh_endpoint) as robot:
        robot.wait_until(robot.runtime_alive, 5.0, "runtime liveliness")
        ack = robot.switch("multimodal")
        assert ack["ok"] and ack["untrained"] is True and ack["checkpoint_sha256"] is None
        ended = drive_trial(robot, "t-untrained")
        assert ended["reason"] == "stopped" and ended["telemetry"]["planner"] == "multimodal"


def test_checkpoints_are_loaded_checked_and_identified(
    zenoh_endpoint: str, tmp_path: Path, lidar_checkpoint: tuple[Path, str]
) -> None:
    path, sha = lidar_checkpoint
    config = {
        "planners": {
            "lidar": {"kind": "learned", "checkpoint": str(path)},
            "rgb": {"kind": "learned", "checkpoint": str(path)},
            "gone": {"kind": "learned", "modality": "lidar", "checkpoint": str(tmp_path / "x.pt")},
            "multimodal": {"kind": "learned"},
            "idle": {"kind": "idle"},
        }
    }
    with runtime(zenoh_endpoint, config, allow_untrained=False), RobotPeer(zenoh_endpoint) as robot:
        robot.wait_until(robot.runtime_alive, 5.0, "runtime liveliness")
        assert "is a 'lidar' policy, expected 'rgb'" in robot.switch("rgb")["error"]
        assert "checkpoint missing" in robot.switch("gone")["error"]
        assert "no checkpoint configured" in robot.switch("multimodal")["error"]
        ack = robot.switch("lidar")
        assert ack["ok"] and ack["checkpoint_sha256"] == sha and ack["untrained"] is False
        status = robot.wait_status(lambda s: s["active"] == "lidar")
        listed = {p["name"]: p for p in status["planners"]}
        assert listed["lidar"]["checkpoint_sha256"] == sha and listed["lidar"]["available"]
        assert listed["rgb"]["available"] is False and "modality" in listed["rgb"]["reason"]
        ended = drive_trial(robot, "t-ckpt")
        assert ended["telemetry"]["checkpoint_sha256"] == sha


def camera_jpeg() -> bytes:
    buffer = io.BytesIO()
    pixels = np.random.default_rng(0).integers(0, 255, (120, 160, 3), dtype=np.uint8)
    Image.fromarray(pixels).save(buffer, "JPEG")
    return buffer.getvalue()


@pytest.mark.parametrize("modality", ["lidar", "rgb", "multimodal"])
def test_the_traced_head_gets_the_local_goal_and_matches_decide(modality: str) -> None:
    torch.manual_seed(0)
    policy = FusionPolicy(modality, TINY).eval()  # type: ignore[arg-type]
    planner = LearnedPolicyPlanner(
        policy,
        lidar_to_base=np.eye(4),
        device=torch.device("cpu"),
        checkpoint_sha256=None,
        untrained=True,
    )
    observation = Observation(0.0, (8.0, 6.0), np.empty((0, 2)), EMPTY, (0.0, 0.0))
    assert planner.plan(observation) == STOP  # no LiDAR feature yet: it does not guess
    sequences: dict[str, torch.Tensor | None] = {"lidar": None, "image": None}
    frames = {"lidar": person_points(2.0, 0.0), "image": camera_jpeg()}
    for name, uses in (("lidar", policy.uses_lidar), ("image", policy.uses_image)):
        if uses:
            feature = getattr(planner.extractor, name)(frames[name])
            planner.store(name, feature)  # type: ignore[arg-type]
            sequences[name] = torch.from_numpy(feature).view(1, 1, -1)

    def eager(goal: tuple[float, float]) -> tuple[np.ndarray, list[float]]:
        with torch.inference_mode():
            waypoints, action = policy.decide(
                sequences["lidar"], sequences["image"], torch.tensor([goal])
            )
        return waypoints[0].numpy(), action[0].tolist()

    for goal, local in (((8.0, 6.0), (2.0, 1.5)), ((1.0, -0.5), (1.0, -0.5))):  # 2.5 m at most
        plan = planner.plan(Observation(0.0, goal, np.empty((0, 2)), EMPTY, (0.0, 0.0)))
        waypoints, action = eager(local)
        assert plan.waypoints is not None and plan.waypoints.shape == (5, 2)
        np.testing.assert_allclose(plan.waypoints, waypoints, atol=1e-5)
        assert [plan.v, plan.omega] == pytest.approx(action, abs=1e-5)
    assert eager((2.0, 1.5))[1] != pytest.approx(eager((1.0, -0.5))[1], abs=1e-5)


def test_a_truncated_camera_frame_is_dropped_and_the_planner_keeps_driving(
    zenoh_endpoint: str,
) -> None:
    config = {"planners": {"rgb": {"kind": "learned"}, "idle": {"kind": "idle"}}}
    with runtime(zenoh_endpoint, config, allow_untrained=True), RobotPeer(zenoh_endpoint) as robot:
        robot.wait_until(robot.runtime_alive, 5.0, "runtime liveliness")
        assert robot.switch("rgb")["ok"]
        robot.stream_odom(rate_hz=50)
        robot.stream_lidar(rate_hz=10, points=person_points(3.0, 1.0))
        noise = np.random.default_rng(0).integers(0, 255, (240, 320, 3), dtype=np.uint8)
        buffer = io.BytesIO()
        Image.fromarray(noise).save(buffer, "JPEG")
        truncated = buffer.getvalue()[: len(buffer.getvalue()) * 3 // 4]
        decode_camera_frame(rosmsg.encode_compressed_image(truncated, 0.0))  # its header reads
        robot.publish_image(truncated)
        dropped = robot.wait_status(lambda s: s["malformed"]["image"] >= 1, timeout=10.0)
        assert dropped["state"] != "faulted"
        listed = {p["name"]: p for p in dropped["planners"]}
        assert listed["rgb"]["available"], listed["rgb"]
        ended = drive_trial(robot, "t-after-a-bad-frame")
        assert ended["reason"] == "stopped"
