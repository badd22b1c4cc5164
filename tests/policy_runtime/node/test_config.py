"""The runtime's YAML configuration: defaults, overrides, renamed built-ins, field-naming errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from policy_runtime.node.config import (
    ConfigError,
    LearnedPlannerConfig,
    LidarMount,
    RuntimeConfig,
    load_config,
    parse_config,
    with_wire,
)

EXAMPLE = """
bridge_namespace: /bot1/
control_rate_hz: 20
safety: {max_speed_mps: 0.8, stop_distance_m: 0.6}
lidar: {translation_m: [0.1, 0.0, 0.4], rpy_rad: [0.0, 0.0, 1.5707963267948966]}
planners:
  multimodal: {kind: learned, checkpoint: ckpt/mm.pt}
  lidar_only: {kind: learned, modality: lidar, checkpoint: /abs/lidar.pt}
  move_base: {kind: classical, max_speed_mps: 0.6}
  relay: {kind: external, topic: nav/cmd_vel}
  idle: {kind: idle}
"""


def test_defaults_match_the_design() -> None:
    config = RuntimeConfig()
    assert config.topics.model_dump() == {
        "lidar": "velodyne_points",
        "image": "image_raw/compressed",
        "odom": "odom",
        "external_cmd": "move_base/cmd_vel",
        "cmd_vel": "cmd_vel",
        "plan": "navstudy/plan",
    }
    assert config.control_rate_hz == 10.0
    assert config.safety.watchdog_s == 0.3
    assert list(config.planners) == ["multimodal", "lidar", "rgb", "classical", "external", "idle"]
    assert config.start_planner == "idle"
    assert config.robot_key("cmd_vel") == "cmd_vel"
    np.testing.assert_allclose(config.lidar.matrix()[:3, 3], [0.0, 0.0, 0.35])
    learned = config.planners["lidar"]
    assert isinstance(learned, LearnedPlannerConfig)
    assert (learned.extrinsics_tolerance_m, learned.extrinsics_tolerance_rad) == (0.02, 0.01)
    assert learned.allow_extrinsics_mismatch is False


def test_lidar_mount_matrix_turns_then_shifts() -> None:
    """Yaw 90 degrees then 0.35 m up: the LiDAR's x axis is the robot's y axis."""
    mount = LidarMount(translation_m=(0.1, 0.0, 0.35), rpy_rad=(0.0, 0.0, math.pi / 2))
    np.testing.assert_allclose(
        mount.matrix() @ [1.0, 0.0, 0.0, 1.0], [0.1, 1.0, 0.35, 1.0], atol=1e-12
    )
    pitched = LidarMount(rpy_rad=(0.0, math.pi / 2, 0.0))  # x axis down: +x -> -z
    np.testing.assert_allclose(
        pitched.matrix() @ [1.0, 0.0, 0.0, 1.0], [0.0, 0.0, -0.65, 1.0], atol=1e-12
    )


def test_example_file_overrides_and_renames(tmp_path: Path) -> None:
    path = tmp_path / "runtime.yaml"
    path.write_text(EXAMPLE)
    config = load_config(path)
    assert config.robot_key(config.topics.cmd_vel) == "bot1/cmd_vel"
    assert config.safety.max_speed_mps == 0.8 and config.safety.watchdog_s == 0.3
    assert list(config.planners) == ["multimodal", "lidar_only", "move_base", "relay", "idle"]
    assert config.planners["multimodal"].checkpoint == tmp_path / "ckpt/mm.pt"
    assert config.planners["lidar_only"].checkpoint == Path("/abs/lidar.pt")
    assert (
        config.modality("lidar_only") == "lidar" and config.modality("multimodal") == "multimodal"
    )
    matrix = config.lidar.matrix()
    np.testing.assert_allclose(matrix[:3, :3] @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(matrix[:3, 3], [0.1, 0.0, 0.4])


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"control_rate_hz": 30}, "control_rate_hz: Input should be less than or equal to 20"),
        ({"safety": {"max_sped_mps": 1}}, "safety.max_sped_mps: Extra inputs are not permitted"),
        ({"safety": {"watchdog_s": 0}}, "safety.watchdog_s"),
        ({"topics": {"odom": "/odom"}}, "topics.odom: '/odom' is not a zenoh key"),
        ({"planners": {"x": {"kind": "magic"}, "idle": {"kind": "idle"}}}, "planners.x"),
        (
            {"planners": {"nav": {"kind": "learned"}, "i": {"kind": "idle"}}},
            "nav.modality: required",
        ),
        ({"planners": {"c": {"kind": "classical"}}}, "needs a planner of kind idle"),
        ({"initial_planner": "nope"}, "initial_planner: 'nope' is not in planners"),
        ({"lidar": {"translation_m": [0, 0]}}, "lidar.translation_m"),
        (
            {
                "planners": {
                    "l": {"kind": "learned", "modality": "lidar", "extrinsics_tolerance_m": -1},
                    "i": {"kind": "idle"},
                }
            },
            "l.learned.extrinsics_tolerance_m",
        ),
        (
            {"safety": {"obstacle_min_height_m": 1.0, "obstacle_max_height_m": 0.5}},
            "obstacle_max_height_m must be greater",
        ),
        ({"ros": "ros3"}, "ros: Input should be 'ros2dds', 'rmw_zenoh' or 'ros1'"),
        ({"ros_domain": 233}, "ros_domain: Input should be less than or equal to 232"),
    ],
)
def test_errors_name_the_field(data: dict, message: str) -> None:
    with pytest.raises(ConfigError) as error:
        parse_config(data, "runtime.yaml")
    assert message in str(error.value)
    assert str(error.value).startswith("runtime.yaml: ")


def test_unreadable_and_invalid_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("planners: [unclosed")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(bad)
    listed = tmp_path / "list.yaml"
    listed.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="top level must be a mapping"):
        load_config(listed)


def test_the_wire_comes_from_the_file_and_the_command_line_wins() -> None:
    assert (RuntimeConfig().ros, RuntimeConfig().ros_domain) == ("ros2dds", 0)
    config = parse_config({"ros": "rmw_zenoh", "ros_domain": 5, "bridge_namespace": "/bot1"})
    on = config.wire()
    assert (on.name, on.domain, on.namespace) == ("rmw_zenoh", 5, "bot1")
    assert on.key("cmd_vel", "geometry_msgs/msg/Twist").startswith("5/bot1/cmd_vel/")
    assert with_wire(config, None, None) is config
    overridden = with_wire(config, "ros1", None)
    assert (overridden.ros, overridden.ros_domain) == ("ros1", 5)
    assert with_wire(config, None, 9).wire().domain == 9


def test_the_shipped_example_is_valid_and_shows_the_defaults() -> None:
    path = Path(__file__).resolve().parents[3] / "policy_runtime/node/runtime.example.yaml"
    config = load_config(path)
    defaults = RuntimeConfig()
    sections = ("ros", "ros_domain", "topics", "safety", "lidar", "control_rate_hz")
    for section in (*sections, "status_rate_hz"):
        assert getattr(config, section) == getattr(defaults, section), section
    assert list(config.planners) == ["multimodal", "lidar", "move_base", "external", "idle"]
    assert config.planners["lidar"].checkpoint == path.parent / "checkpoints/lidar.pt"
