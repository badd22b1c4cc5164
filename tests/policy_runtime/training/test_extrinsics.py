"""Extrinsics: found in a bag's ``/tf_static`` or given by option, recorded per bag in the
manifest, condensed for the checkpoint, and checked by the runtime against its configured mount.

The bags are written with the repo's bag writer (ROS 1 and ROS 2), so ``/tf_static`` goes through
the same reader as a real bag's; the cells a rotated mount puts the scan's points in are worked out
by hand.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from policy_runtime.model import FusionPolicy, save_checkpoint
from policy_runtime.node.config import LearnedPlannerConfig, LidarMount, RuntimeConfig
from policy_runtime.node.planners.learned import build_learned
from policy_runtime.training.bag_writer import Storage
from policy_runtime.training.extrinsics import (
    StaticFrames,
    mount_mismatch,
    trained_extrinsics,
)
from policy_runtime.training.shards import Dataset
from policy_runtime.training.sim_record import RecordSettings, record_episode
from policy_runtime.transforms import (
    difference,
    matrix_quaternion,
    pose_matrix,
    quaternion_matrix,
    rpy_matrix,
)
from tests.policy_runtime.tiny_policy import TINY
from tests.policy_runtime.training.drive_bags import build, write_drive_bag

# The LiDAR 0.2 m ahead, 0.5 m up, turned 90 degrees to the right: a point 1 m along its x axis lies
# 1 m to the robot's right. Of the drive bags' SCAN_POINTS, (1.02, 0.51, 0.33) is then at base
# (0.2 + 0.51, -1.02, 0.5 + 0.33) = (0.71, -1.02, 0.83): cell (14, 39, 16) with lower (0, -3, 0)
# and 5 cm cells; (3, -1, 1) and (9, 0, 1) land behind the robot (x = -0.8) and outside the crop.
MOUNT = pose_matrix((0.2, 0.0, 0.5), (0.0, 0.0, -math.pi / 2))
MOUNT_CELLS = [[14, 39, 16]]
CAMERA = pose_matrix((0.1, 0.0, 0.4))


def cells(dataset: Path, bag: str) -> list[list[int]]:
    return Dataset(dataset).shards[bag].voxel_indices(0).tolist()


def manifest(dataset: Path) -> dict[str, Any]:
    return json.loads((dataset / "manifest.json").read_text())


def entry(dataset: Path, bag: str) -> dict[str, Any]:
    return next(e for e in manifest(dataset)["bags"] if e["name"] == bag)


# --- the rotation maths, shared by the runtime's LidarMount and the dataset build ---------------


def test_rpy_is_rz_ry_rx_and_quaternions_round_trip() -> None:
    roll, pitch, yaw = 0.1, -0.2, 0.3
    rx = np.array(
        [[1, 0, 0], [0, math.cos(roll), -math.sin(roll)], [0, math.sin(roll), math.cos(roll)]]
    )
    ry = np.array(
        [[math.cos(pitch), 0, math.sin(pitch)], [0, 1, 0], [-math.sin(pitch), 0, math.cos(pitch)]]
    )
    rz = np.array(
        [[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]]
    )
    np.testing.assert_allclose(rpy_matrix(roll, pitch, yaw), rz @ ry @ rx, atol=1e-12)
    mount = LidarMount(translation_m=(0.1, 0.2, 0.3), rpy_rad=(roll, pitch, yaw))
    np.testing.assert_allclose(mount.matrix(), pose_matrix((0.1, 0.2, 0.3), (roll, pitch, yaw)))
    # yaw 90 degrees: the quaternion (0, 0, sin 45, cos 45), and back; a 180 degree turn too
    assert matrix_quaternion(rpy_matrix(0, 0, math.pi / 2)) == pytest.approx(
        (0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5))
    )
    for angles in [(math.pi, 0.0, 0.0), (0.0, math.pi, 0.0), (0.4, 0.5, -2.9)]:
        rotation = rpy_matrix(*angles)
        np.testing.assert_allclose(
            quaternion_matrix(*matrix_quaternion(rotation)), rotation, atol=1e-12
        )
    with pytest.raises(ValueError, match="no direction"):
        quaternion_matrix(0.0, 0.0, 0.0, 0.0)


def test_difference_is_distance_and_angle() -> None:
    a = pose_matrix((0.0, 0.0, 0.35))
    assert difference(a, pose_matrix((0.03, 0.04, 0.35))) == pytest.approx((0.05, 0.0))
    assert difference(a, pose_matrix((0.0, 0.0, 0.35), (0.0, 0.0, 0.3)))[1] == pytest.approx(0.3)
    # small angles keep their precision (acos of the cosine would not)
    assert difference(a, pose_matrix((0, 0, 0.35), (1e-7, 0, 0)))[1] == pytest.approx(
        1e-7, rel=1e-6
    )


# --- the tf tree --------------------------------------------------------------------------------


def test_static_frames_chain_up_down_and_across() -> None:
    lift = pose_matrix((0.0, 0.0, 0.1))
    frames = StaticFrames(
        {
            "base_link": ("base_footprint", lift),
            "mast": ("base_link", pose_matrix((0.2, 0.0, 0.3), (0.0, 0.0, math.pi / 2))),
            "velodyne": ("mast", pose_matrix((0.0, 0.0, 0.2))),
            "camera": ("base_link", CAMERA),
        }
    )
    to_base = frames.to_base("velodyne", "base_link")
    assert to_base is not None
    np.testing.assert_allclose(to_base[:3, 3], (0.2, 0.0, 0.5), atol=1e-12)
    np.testing.assert_allclose(to_base @ [1.0, 0, 0, 1], (0.2, 1.0, 0.5, 1.0), atol=1e-12)
    footprint = frames.to_base("base_link", "base_footprint")  # upwards ...
    assert footprint is not None and np.allclose(footprint, lift)
    across = frames.to_base("velodyne", "camera")  # ... and through a common ancestor
    assert across is not None
    np.testing.assert_allclose(across[:3, 3], (0.1, 0.0, 0.1), atol=1e-12)
    assert frames.to_base("velodyne", "odom") is None
    looped = StaticFrames({"a": ("b", lift), "b": ("a", lift)})
    assert looped.to_base("a", "base_link") is None


# --- dataset build ------------------------------------------------------------------------------


@pytest.mark.parametrize("storage", ["ros1", "ros2"])
def test_tf_static_gives_the_lidar_and_camera_mounts(tmp_path: Path, storage: Storage) -> None:
    bag = tmp_path / ("rotated.bag" if storage == "ros1" else "rotated")
    # ROS 1 bags often name frames with a leading slash; both forms must chain.
    mounts = {"velodyne": MOUNT, "camera": CAMERA}
    write_drive_bag(bag, storage=storage, tf_static=mounts, tf_parent="/base_link")
    out = tmp_path / "dataset"
    assert build([bag], out, identity_mount=False) == 0
    assert cells(out, "rotated") == MOUNT_CELLS
    record = entry(out, "rotated")["extrinsics"]
    assert record["base_frame"] == "base_link"
    assert record["lidar"]["frame_id"] == "velodyne" and record["lidar"]["source"] == "tf_static"
    np.testing.assert_allclose(record["lidar"]["to_base"], MOUNT, atol=1e-9)
    assert record["lidar"]["differs_from_tf_static"] is None
    assert record["camera"]["frame_id"] == "camera" and record["camera"]["source"] == "tf_static"
    np.testing.assert_allclose(record["camera"]["to_base"], CAMERA, atol=1e-9)
    by_option = tmp_path / "by_option"
    pose = ["0.2", "0", "0.5", "0", "0", str(-math.pi / 2)]
    write_drive_bag(tmp_path / "bare.bag")
    assert build([tmp_path / "bare.bag"], by_option, "--lidar-extrinsics", *pose) == 0
    assert cells(by_option, "bare") == MOUNT_CELLS


def test_options_win_over_tf_static_and_the_manifest_records_both(tmp_path: Path) -> None:
    bag = tmp_path / "lifted.bag"
    write_drive_bag(bag, tf_static={"velodyne": pose_matrix((0.0, 0.0, 0.5))})
    out = tmp_path / "dataset"
    assert build([bag], out, "--lidar-offset", "0", "0", "0") == 0
    lidar = entry(out, "lifted")["extrinsics"]["lidar"]
    assert lidar["source"] == "options" and lidar["differs_from_tf_static"] is True
    np.testing.assert_allclose(lidar["to_base"], np.eye(4))
    np.testing.assert_allclose(lidar["tf_static"], pose_matrix((0.0, 0.0, 0.5)))
    # the option's identity: the drive bags' cells as without any mount
    assert cells(out, "lifted") == [[20, 70, 6], [60, 40, 20]]
    same = tmp_path / "same"
    assert build([bag], same, "--lidar-offset", "0", "0", "0.5") == 0
    assert entry(same, "lifted")["extrinsics"]["lidar"]["differs_from_tf_static"] is False
    assert cells(same, "lifted") == [[20, 70, 16], [60, 40, 30]]


def test_a_bag_without_extrinsics_is_skipped_naming_the_option(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    write_drive_bag(tmp_path / "bare.bag")
    write_drive_bag(tmp_path / "other.bag", tf_static={"camera": CAMERA})
    write_drive_bag(tmp_path / "good.bag", tf_static={"velodyne": MOUNT})
    out = tmp_path / "dataset"
    bags = [tmp_path / "bare.bag", tmp_path / "other.bag", tmp_path / "good.bag"]
    assert build(bags, out, identity_mount=False) == 0
    bare, other, good = (entry(out, name) for name in ("bare", "other", "good"))
    assert bare["status"] == "skipped" and "the bag has no /tf_static" in bare["error"]
    assert "--lidar-extrinsics X Y Z ROLL PITCH YAW" in bare["error"]
    assert "no chain from 'base_link' to the scans' frame 'velodyne'" in other["error"]
    assert other["extrinsics"]["camera"]["source"] == "tf_static"
    assert good["status"] == "ok"
    assert bare["extrinsics"]["camera"] == {
        "frame_id": "camera",
        "to_base": None,
        "source": None,
        "tf_static": None,
        "differs_from_tf_static": None,
    }
    # every bag refused: exit status 1, as for any build without a usable bag
    assert build(bags[:2], tmp_path / "none", identity_mount=False) == 1
    assert "--lidar-offset X Y Z" in capsys.readouterr().out
    # another base frame name: the chain from it is found
    named = tmp_path / "named"
    write_drive_bag(tmp_path / "body.bag", tf_static={"velodyne": MOUNT}, tf_parent="body")
    assert build([tmp_path / "body.bag"], named, "--base-frame", "body", identity_mount=False) == 0


def test_camera_extrinsics_option_and_exclusive_lidar_options(tmp_path: Path) -> None:
    write_drive_bag(tmp_path / "line.bag")
    out = tmp_path / "dataset"
    assert (
        build([tmp_path / "line.bag"], out, "--camera-extrinsics", "0.1", "0", "0.4", "0", "0", "0")
        == 0
    )
    camera = entry(out, "line")["extrinsics"]["camera"]
    assert camera["source"] == "options" and camera["tf_static"] is None
    np.testing.assert_allclose(camera["to_base"], CAMERA)
    with pytest.raises(SystemExit):
        build(
            [tmp_path / "line.bag"],
            tmp_path / "x",
            "--lidar-offset",
            "0",
            "0",
            "0",
            "--lidar-extrinsics",
            "0",
            "0",
            "0",
            "0",
            "0",
            "0",
        )


def test_ground_height_drops_low_points_and_is_recorded(tmp_path: Path) -> None:
    write_drive_bag(tmp_path / "line.bag")
    out = tmp_path / "dataset"
    assert build([tmp_path / "line.bag"], out, "--ground-height", "0.5") == 0
    assert manifest(out)["voxels"]["ground_height"] == 0.5
    assert cells(out, "line") == [[60, 40, 20]]  # the point at z = 0.33 is ground now
    assert build([tmp_path / "line.bag"], tmp_path / "bad", "--ground-height", "3") == 2


def test_sim_bags_carry_their_mounts(tmp_path: Path) -> None:
    settings = RecordSettings(out=tmp_path, episodes=1, seed=3, timeout_s=2.0)
    summary = record_episode(settings, 0, "frontal")
    out = tmp_path / "dataset"
    assert build([tmp_path / summary.bag], out, identity_mount=False) == 0
    record = next(iter(manifest(out)["bags"]))["extrinsics"]
    np.testing.assert_allclose(record["lidar"]["to_base"], LidarMount().matrix())
    np.testing.assert_allclose(record["camera"]["to_base"], CAMERA)
    assert record["lidar"]["source"] == record["camera"]["source"] == "tf_static"


# --- the checkpoint's record and the runtime's check ----------------------------------------------


def _manifest_entry(name: str, matrix: np.ndarray, status: str = "ok") -> dict[str, Any]:
    lidar = {"to_base": matrix.tolist(), "source": "options", "frame_id": "velodyne"}
    return {
        "name": name,
        "status": status,
        "extrinsics": {"base_frame": "base_link", "lidar": lidar},
    }


def test_trained_extrinsics_lists_the_distinct_mounts() -> None:
    high, low = pose_matrix((0, 0, 0.35)), pose_matrix((0, 0, 0.2))
    built = {
        "bags": [
            _manifest_entry("a", high),
            _manifest_entry("b", low),
            _manifest_entry("c", high.copy()),
            _manifest_entry("broken", high, status="skipped"),
        ]
    }
    record = trained_extrinsics(built, ["a", "b", "c"])
    assert record == {
        "mounts": [
            {"lidar_to_base": high.tolist(), "base_frame": "base_link", "bags": ["a", "c"]},
            {"lidar_to_base": low.tolist(), "base_frame": "base_link", "bags": ["b"]},
        ]
    }
    json.dumps(record)  # JSON-plain, as checkpoint metadata must be
    with pytest.raises(ValueError, match="'broken' is not a used bag"):
        trained_extrinsics(built, ["broken"])
    # a manifest from before the records: the build's --lidar-offset, or identity
    older = {"bags": [{"name": "a", "status": "ok"}], "extraction": {"extrinsics": high.tolist()}}
    assert trained_extrinsics(older, ["a"])["mounts"][0]["lidar_to_base"] == high.tolist()
    older["extraction"] = {"extrinsics": None}
    assert trained_extrinsics(older, ["a"])["mounts"][0]["lidar_to_base"] == np.eye(4).tolist()


def test_mount_mismatch_on_both_sides_of_the_tolerances() -> None:
    trained = pose_matrix((0.0, 0.0, 0.35))
    record = {
        "mounts": [{"lidar_to_base": trained.tolist(), "base_frame": "base_link", "bags": []}]
    }
    one_cm = pose_matrix((0.01, 0.0, 0.35))
    two_degrees = pose_matrix((0.0, 0.0, 0.35), (0.0, math.radians(2.0), 0.0))
    # 1 cm against 1.5 cm and 0.5 cm; 2 degrees (0.0349 rad) against 0.04 rad and 0.03 rad
    assert mount_mismatch(one_cm, record, 0.015, 0.01) is None
    reason = mount_mismatch(one_cm, record, 0.005, 0.01)
    assert reason is not None and "0.010 m and 0.0000 rad" in reason
    assert mount_mismatch(two_degrees, record, 0.02, 0.04) is None
    reason = mount_mismatch(two_degrees, record, 0.02, 0.03)
    assert reason is not None and "0.0349 rad" in reason and "allow_extrinsics_mismatch" in reason
    # a policy trained on two mounts serves either; no record at all is accepted
    two = {"mounts": [*record["mounts"], {"lidar_to_base": one_cm.tolist()}]}
    assert mount_mismatch(one_cm, two, 0.005, 0.01) is None
    assert mount_mismatch(one_cm, None, 0.0, 0.0) is None
    with pytest.raises(ValueError, match="malformed"):
        mount_mismatch(one_cm, {"mounts": [{"lidar_to_base": [[1.0]]}]}, 0.01, 0.01)


def test_the_runtime_refuses_a_checkpoint_trained_on_another_mount(tmp_path: Path) -> None:
    trained = {"mounts": [{"lidar_to_base": pose_matrix((0, 0, 0.5)).tolist(), "bags": ["a"]}]}
    recorded, plain = tmp_path / "recorded.pt", tmp_path / "plain.pt"
    save_checkpoint(recorded, FusionPolicy("lidar", TINY), {"extrinsics": trained})
    save_checkpoint(plain, FusionPolicy("lidar", TINY), {"note": "before records"})

    def load(checkpoint: Path, **options: Any) -> tuple[object, str | None]:
        params = LearnedPlannerConfig(kind="learned", checkpoint=checkpoint, **options)
        config = RuntimeConfig()  # the default mount: 0.35 m up
        return build_learned(params, config, modality="lidar", allow_untrained=False, device="cpu")

    planner, reason = load(recorded)
    assert planner is None and reason is not None and "0.150 m" in reason
    planner, reason = load(recorded, allow_extrinsics_mismatch=True)
    assert planner is not None and reason is None
    planner, reason = load(recorded, extrinsics_tolerance_m=0.2)
    assert planner is not None and reason is None
    planner, reason = load(plain)  # the shipped checkpoints: no record, accepted
    assert planner is not None and reason is None
