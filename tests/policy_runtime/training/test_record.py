"""`navstudy sim-record`: simulator episodes as SCAND-style ROS 1 bags that the dataset build reads.

One short seeded episode, built twice (labels from the joystick, then from /cmd_vel): both label
sources must agree, which shows the joystick went through SCAND's inverse mapping exactly, and
the plans must be consistent with the driven path.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from policy_runtime.training import record_command
from policy_runtime.training.profiles import JoystickMapping
from policy_runtime.training.shards import Dataset
from tests.policy_runtime.training.drive_bags import build


def record(out: Path, *options: str) -> int:
    parser = argparse.ArgumentParser()
    record_command.configure(parser)
    return record_command.run(parser.parse_args(["--out", str(out), *options]))


@pytest.fixture(scope="module")
def episode(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sim")
    assert record(out, "--episodes", "1", "--seed", "7", "--timeout", "6") == 0
    return out


def test_bag_has_scand_topics_and_rates(episode: Path) -> None:
    (bag,) = sorted(episode.glob("*.bag"))
    assert bag.name == "ep0000-frontal-s70000.bag"
    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
    assert counts == {
        "/odom": 300,
        "/velodyne_points": 60,
        "/image_raw/compressed": 60,
        "/joystick": 60,
        "/cmd_vel": 60,
        "/tf_static": 1,
    }
    assert types["/joystick"] == "sensor_msgs/msg/Joy"
    summary = json.loads((episode / "episodes.json").read_text())
    assert summary["episodes"][0]["approach"] == "frontal"
    assert summary["episodes"][0]["reached_goal"] is False  # 6 s is too short for 10 m


def test_joystick_and_cmd_vel_labels_agree(episode: Path, tmp_path: Path) -> None:
    bags = sorted(episode.glob("*.bag"))
    offset = ["--lidar-offset", "0", "0", "0.35"]
    assert build(bags, tmp_path / "joy", *offset) == 0
    assert build(bags, tmp_path / "cmd", *offset, "--cmd-vel-topic", "/cmd_vel") == 0
    joy = next(iter(Dataset(tmp_path / "joy").shards.values()))
    cmd = next(iter(Dataset(tmp_path / "cmd").shards.values()))
    assert len(joy) == len(cmd) > 10
    # The joystick path loses nothing: its dead zone is rescaled, not cut.
    mapping = JoystickMapping()
    through_stick = [mapping.velocity(mapping.axes_for(v, omega)) for v, omega in cmd.action]
    np.testing.assert_allclose(joy.action, through_stick, atol=1e-6)
    np.testing.assert_allclose(joy.action, cmd.action, atol=1e-5)
    assert joy.action[:, 0].max() > 0.5 and np.all(np.abs(joy.action[:, 1]) <= 0.55)
    # Waypoints lie 0.5 m apart along the path (chords of at most 0.5 m, nearly straight ahead)
    # up to its end; near the bag's end the last ones are padded at the path's end.
    steps = np.linalg.norm(np.diff(joy.waypoints, axis=1, prepend=0.0), axis=2)
    assert np.all(steps <= 0.5 + 1e-4)
    full = steps[:, -1] > 0.45
    assert np.all(steps[full] > 0.45) and full.any() and not full.all()
    for row in steps[~full]:
        short = int(np.argmax(row <= 0.45))  # the chord that reaches the path's end
        assert np.all(row[:short] > 0.45) and np.all(row[short + 1 :] < 1e-6)
    np.testing.assert_allclose(joy.goal, joy.waypoints[:, -1], atol=1e-6)
    # The LiDAR sees the walkway's floor and walls: every scan fills many cells.
    assert min(len(joy.voxel_indices(i)) for i in range(len(joy))) > 100


def test_unknown_approach_is_refused(tmp_path: Path) -> None:
    with pytest.raises(SystemExit):
        record(tmp_path, "--episodes", "1", "--approaches", "sideways")
