"""`navstudy dataset build`: bags the tests write (ROS 1 and ROS 2) to labelled shards.

The robot drives a straight line or a circle at a known speed, so the waypoints, the goal and the
labels have closed forms; a bag without a camera topic and a truncated bag must be reported and
skipped while the others build.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from policy_runtime.training.bag_writer import Stream
from policy_runtime.training.labels import PlanSpec, Trajectory
from policy_runtime.training.profiles import SCAND_SPOT, JoystickMapping
from policy_runtime.training.shards import Dataset
from tests.policy_runtime.training.drive_bags import (
    START,
    build,
    frame_index,
    write_drive_bag,
)


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> Dataset:
    """A dataset of four bags: a straight ROS 1 line, a ROS 2 circle, one without camera, one
    truncated."""
    root = tmp_path_factory.mktemp("bags")
    write_drive_bag(root / "line.bag", v=1.0, yaw0=0.7, frame_gap=(1.05, 1.15))
    write_drive_bag(root / "circle", storage="ros2", v=1.0, omega=0.5, yaw0=-2.0)
    write_drive_bag(root / "nocamera", storage="ros2", streams=("lidar", "odom", "joy"))
    write_drive_bag(root / "whole.bag")
    data = (root / "whole.bag").read_bytes()
    (root / "truncated.bag").write_bytes(data[: len(data) // 2])
    bags = [root / "line.bag", root / "circle", root / "nocamera", root / "truncated.bag"]
    assert build(bags, root / "dataset") == 0
    return Dataset(root / "dataset")


def test_unusable_bags_are_reported_and_skipped(built: Dataset) -> None:
    entries = {entry["name"]: entry for entry in built.manifest["bags"]}
    assert [name for name, e in entries.items() if e["status"] == "ok"] == ["line", "circle"]
    assert "missing topic(s) /image_raw/compressed" in entries["nocamera"]["error"]
    assert "unreadable bag" in entries["truncated"]["error"]
    assert set(built.shards) == {"line", "circle"}
    assert not list((built.folder / "shards").glob("*.partial"))
    assert built.manifest["totals"] == {
        "bags": 4,
        "bags_used": 2,
        "bags_skipped": 2,
        "samples": 37 + 38,
    }


def ahead(shard_stamps: np.ndarray, duration: float = 4.04) -> tuple[np.ndarray, np.ndarray]:
    """Arc lengths (samples, 5) of the waypoints and (samples,) of the goal past each sample's
    position, for a robot driving 1 m/s for ``duration``: 0.5 m apart and the goal 2.5 m along,
    each capped at the end of the path."""
    left = duration - (shard_stamps - START)
    goal = np.minimum(2.5, left)
    return np.minimum(np.arange(1, 6) * 0.5, goal[:, None]), goal


def test_straight_line_waypoints_goal_and_drop_counts(built: Dataset) -> None:
    shard = built.shards["line"]
    summary = built.manifest["bags"][0]["summary"]
    # 41 scans over 4.04 s of 1 m/s; the last three (t = 3.8, 3.9, 4.0 s) have less than 0.3 m of
    # path left; the scan at 1.1 s has no frame within 50 ms (the gap).
    assert summary["scans"] == 41
    assert summary["dropped"] == {
        "no camera frame within max_dt": 1,
        "less than 0.3 m of path left (end of bag)": 3,
    }
    assert len(shard) == 37
    arcs, goal = ahead(shard.arrays["stamp"])
    np.testing.assert_allclose(shard.waypoints[:, :, 0], arcs, atol=1e-5)  # straight ahead
    np.testing.assert_allclose(shard.waypoints[:, :, 1], 0.0, atol=1e-5)
    np.testing.assert_allclose(shard.goal, np.stack([goal, 0 * goal], 1), atol=1e-5)
    np.testing.assert_allclose(shard.action, np.broadcast_to([1.0, 0.0], (37, 2)), atol=1e-6)


def test_goals_near_the_end_of_a_bag_are_kept_with_the_plan_padded_at_the_goal(
    built: Dataset,
) -> None:
    shard = built.shards["line"]
    near = shard.goal[:, 0] < 2.5 - 1e-6
    # scans from t = 1.6 s on have less than 2.5 m ahead: 22 of them, down to 0.34 m
    assert near.sum() == 22 and shard.goal[near, 0].min() == pytest.approx(0.34, abs=1e-4)
    # every waypoint at or past the goal is the goal; the fifth always is (2.5 m along)
    at_goal = np.linalg.norm(shard.waypoints - shard.goal[:, None], axis=2) < 1e-9
    assert at_goal[:, 4].all()
    np.testing.assert_array_equal(at_goal[:, :4], np.arange(1, 5) * 0.5 >= shard.goal[:, :1])


def test_scans_pair_with_the_nearest_frame(built: Dataset) -> None:
    shard = built.shards["line"]
    stamps = shard.arrays["stamp"] - START
    assert 1.1 not in np.round(stamps, 3)
    for i, stamp in enumerate(stamps):
        # frames at k/30 + 0.01: the nearest to a scan at t is k = round((t - 0.01) * 30)
        assert frame_index(shard.image(i)) == round((stamp - 0.01) * 30)
        assert abs(shard.arrays["image_dt"][i]) <= 0.05


def test_circle_waypoints_in_robot_frame(built: Dataset) -> None:
    shard = built.shards["circle"]
    radius = 2.0  # v / omega
    arc, goal_arc = ahead(shard.arrays["stamp"])
    expected = np.stack([radius * np.sin(arc / radius), radius * (1 - np.cos(arc / radius))], 2)
    assert len(shard) == 38  # all but the 3 scans with less than 0.3 m of arc ahead
    np.testing.assert_allclose(shard.waypoints, expected, atol=2e-4)
    goal = np.stack([radius * np.sin(goal_arc / radius), radius * (1 - np.cos(goal_arc / radius))])
    np.testing.assert_allclose(shard.goal, goal.T, atol=2e-4)
    # The joystick went through SCAND's mapping and back: (1.0 m/s, 0.5 rad/s).
    np.testing.assert_allclose(
        shard.action, np.broadcast_to([1.0, 0.5], shard.action.shape), atol=1e-6
    )


def test_voxel_indices_are_the_cells_of_the_scan(built: Dataset) -> None:
    cells = built.shards["line"].voxel_indices(0)
    # floor((p - lower) / 0.05) with lower = (0, -3, 0); the point 9 m ahead is outside the grid
    assert cells.tolist() == [[20, 70, 6], [60, 40, 20]]


def test_manifest_records_specs_and_shard_hashes(built: Dataset) -> None:
    manifest = json.loads((built.folder / "manifest.json").read_text())
    assert manifest["profile"]["lidar_topic"] == "/velodyne_points"
    assert manifest["plan"] == PlanSpec().to_json()
    assert manifest["voxels"]["cell"] == 0.05
    built.verify()
    (built.folder / "shards" / "line" / "images.bin").write_bytes(b"changed")
    with pytest.raises(ValueError, match="sha256 differs"):
        built.verify()


def test_cmd_vel_labels_and_existing_dataset_refused(tmp_path: Path) -> None:
    streams: tuple[Stream, ...] = ("lidar", "image", "odom", "cmd_vel")
    write_drive_bag(tmp_path / "arc", storage="ros2", v=0.8, omega=-0.4, streams=streams)
    out = tmp_path / "dataset"
    assert build([tmp_path / "arc"], out, "--cmd-vel-topic", "/cmd_vel") == 0
    shard = Dataset(out).shards["arc"]
    np.testing.assert_allclose(
        shard.action, np.broadcast_to([0.8, -0.4], shard.action.shape), atol=1e-6
    )
    assert build([tmp_path / "arc"], out) == 2
    thinned = tmp_path / "thinned"
    assert build([tmp_path / "arc"], thinned, "--cmd-vel-topic", "/cmd_vel", "--every", "2") == 0
    every_other = Dataset(thinned).shards["arc"]
    np.testing.assert_array_equal(every_other.arrays["stamp"], shard.arrays["stamp"][::2])


def test_joystick_mapping_signs_deadzone_and_clips() -> None:
    mapping = JoystickMapping()
    axes = [0.0] * 8
    axes[4], axes[0] = -0.5, -0.2  # stick forward and to the right, in SCAND's convention
    # Past the 0.02 dead zone, the travel left (0.98) is rescaled onto the whole range.
    assert mapping.velocity(axes) == pytest.approx((1.6 * 0.48 / 0.98, math.pi / 2 * 0.18 / 0.98))
    axes[4], axes[0] = 0.5, -1.0  # backwards is clipped to 0; a full turn to 0.55 rad/s
    assert mapping.velocity(axes) == pytest.approx((0.0, 0.55))
    axes[4], axes[0] = -1.0, 0.0  # full travel forwards is the full scale
    assert mapping.velocity(axes) == pytest.approx((1.6, 0.0))
    axes[4], axes[0] = -0.02, 0.019  # the edge of the dead zone, and inside it
    assert mapping.velocity(axes) == (0.0, 0.0)
    axes[4], axes[0] = -0.0298, 0.0298  # just past it: small, not cut to 0 (the reference's)
    assert mapping.velocity(axes) == pytest.approx((0.016, -0.005 * math.pi))
    for v, omega in [(1.2, -0.3), (0.01, 0.02), (0.0, -0.001), (1.6, 0.55)]:
        assert mapping.velocity(mapping.axes_for(v, omega)) == pytest.approx((v, omega))
    with pytest.raises(ValueError, match="axis 4"):
        mapping.velocity([0.0, 0.0])
    with pytest.raises(ValueError, match="deadzone"):
        JoystickMapping(deadzone=1.0)


def test_trajectory_that_stands_still_has_no_plan() -> None:
    stamps = np.linspace(0.0, 10.0, 101)
    still = Trajectory(stamps, np.zeros(101), np.zeros(101), np.zeros(101))
    assert still.plan_at(1.0, PlanSpec()) is None
    assert SCAND_SPOT.with_overrides(cmd_vel_topic="/cmd_vel").joy_topic is None
