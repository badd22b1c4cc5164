"""The runtime's YAML configuration: topics, control rate, safety limits, LiDAR mount, planners.

Every field has a default, so the runtime starts without a file; a file overrides only what it
names, except ``planners``, which, when present, is the complete list (so that renaming a
built-in, e.g. ``move_base: {kind: classical}``, does not leave the default ``classical`` around
as well). Unknown fields are refused, and every error names the field it is about, because a
typo in a safety limit must not be silently ignored on a robot.

Example::

    ros: ros2dds                    # the robot wire: ros2dds, rmw_zenoh or ros1
    bridge_namespace: bot1          # robot keys become bot1/velodyne_points, bot1/cmd_vel, ...
    control_rate_hz: 10
    safety: {max_speed_mps: 0.8, stop_distance_m: 0.6, service_loss_s: 2.0}
    lidar: {frame_id: velodyne, translation_m: [0.0, 0.0, 0.35]}
    planners:
      multimodal: {kind: learned, checkpoint: checkpoints/multimodal.pt}
      lidar: {kind: learned, checkpoint: checkpoints/lidar.pt}
      move_base: {kind: classical, max_speed_mps: 0.7}
      external: {kind: external}
      idle: {kind: idle}

``ros`` picks the robot wire (:mod:`policy_runtime.wires`): ``ros2dds`` (zenoh-bridge-ros2dds,
the default), ``rmw_zenoh`` (ROS 2 nodes on rmw_zenoh; ``ros_domain`` is their ROS domain id,
default 0) or ``ros1`` (zenoh-bridge-ros1). ``bridge_namespace`` is the bridge's namespace, or on
rmw_zenoh the robot's ROS namespace; topic names are ROS names without the leading ``/`` on
every wire.

``safety.service_loss_s`` (default 2 s) is how long a running trial outlives the study service:
when no service liveliness token (``navstudy/service``) has been present for longer than that,
the trial ends with ``service_lost`` and the robot stops; a trial cannot start without a token.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from policy_runtime.protocol import MODALITIES, Modality
from policy_runtime.protocol.ros_keys import DEFAULT_WIRE, MAX_DOMAIN_ID, WireName, ros2dds_key
from policy_runtime.protocol.zenoh_access import DATA_TOPICS
from policy_runtime.transforms import pose_matrix
from policy_runtime.wires import Wire, wire

MAX_CONTROL_RATE_HZ = 20.0


class ConfigError(ValueError):
    """A runtime configuration that cannot be used; the message names the field and the rule."""


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Topics(_Section):
    """Robot topic names, ROS names without their leading ``/``."""

    lidar: str = DATA_TOPICS["lidar"]
    image: str = DATA_TOPICS["image"]
    odom: str = DATA_TOPICS["odom"]
    external_cmd: str = DATA_TOPICS["external_cmd"]
    cmd_vel: str = DATA_TOPICS["cmd_vel"]
    plan: str = DATA_TOPICS["plan"]

    @field_validator("*")
    @classmethod
    def _relative_key(cls, value: str) -> str:
        return _check_key(value)


class SafetyConfig(_Section):
    """Limits the safety layer enforces on every planner's command (SI units)."""

    max_speed_mps: float = Field(1.0, gt=0.0, le=3.0)
    max_angular_speed_radps: float = Field(1.5, gt=0.0, le=6.0)
    max_accel_mps2: float = Field(1.0, gt=0.0, le=10.0)
    max_angular_accel_radps2: float = Field(3.0, gt=0.0, le=30.0)
    stop_distance_m: float = Field(0.5, ge=0.0, le=5.0)
    robot_half_width_m: float = Field(0.3, gt=0.0, le=2.0)
    robot_front_m: float = Field(0.25, ge=0.0, le=2.0)
    watchdog_s: float = Field(0.3, gt=0.0, le=5.0)
    goal_tolerance_m: float = Field(0.3, gt=0.0, le=5.0)
    obstacle_min_height_m: float = Field(0.05, ge=-1.0, le=3.0)
    obstacle_max_height_m: float = Field(2.0, gt=0.0, le=5.0)
    obstacle_range_m: float = Field(6.0, gt=0.0, le=50.0)
    event_interval_s: float = Field(1.0, ge=0.0, le=60.0)
    service_loss_s: float = Field(2.0, gt=0.0, le=60.0)

    @model_validator(mode="after")
    def _band(self) -> SafetyConfig:
        if self.obstacle_max_height_m <= self.obstacle_min_height_m:
            raise ValueError(
                "obstacle_max_height_m must be greater than obstacle_min_height_m "
                f"({self.obstacle_max_height_m} <= {self.obstacle_min_height_m})"
            )
        return self


class LidarMount(_Section):
    """Where the LiDAR sits on ``base_link``: translation (m) and roll, pitch, yaw (rad)."""

    frame_id: str = "velodyne"
    translation_m: tuple[float, float, float] = (0.0, 0.0, 0.35)
    rpy_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @field_validator("translation_m", "rpy_rad")
    @classmethod
    def _finite(cls, value: tuple[float, float, float]) -> tuple[float, float, float]:
        if not all(math.isfinite(v) for v in value):
            raise ValueError("values must be finite numbers")
        return value

    def matrix(self) -> np.ndarray:
        """The 4x4 LiDAR-to-base transform (rotation R = Rz(yaw) Ry(pitch) Rx(roll))."""
        return pose_matrix(self.translation_m, self.rpy_rad)


class LearnedPlannerConfig(_Section):
    kind: Literal["learned"]
    checkpoint: Path | None = None
    modality: Modality | None = None
    seed: int = 0
    local_goal_m: float = Field(2.5, gt=0.0, le=20.0)
    extrinsics_tolerance_m: float = Field(0.02, ge=0.0, le=1.0)
    """How far ``lidar.translation_m`` may lie from the checkpoint's training mount."""
    extrinsics_tolerance_rad: float = Field(0.01, ge=0.0, le=math.pi)
    """How far ``lidar.rpy_rad`` may turn from it (0.01 rad moves a point 8 cm at 8 m)."""
    allow_extrinsics_mismatch: bool = False
    """Load a checkpoint trained with another LiDAR mount anyway (its grid then sees the world
    shifted or tilted against what it learned on)."""


class ClassicalPlannerConfig(_Section):
    """Dynamic-window planner parameters; see :mod:`.planners.classical`."""

    kind: Literal["classical"]
    max_speed_mps: float = Field(0.8, gt=0.0, le=3.0)
    horizon_s: float = Field(2.0, gt=0.2, le=6.0)
    window_s: float = Field(0.5, gt=0.0, le=2.0)
    speed_samples: int = Field(7, ge=2, le=50)
    turn_samples: int = Field(15, ge=3, le=101)
    clearance_margin_m: float = Field(0.3, ge=0.0, le=2.0)
    heading_weight: float = Field(1.0, ge=0.0)
    clearance_weight: float = Field(0.6, ge=0.0)
    progress_weight: float = Field(1.0, ge=0.0)


class ExternalPlannerConfig(_Section):
    kind: Literal["external"]
    topic: str | None = None

    @field_validator("topic")
    @classmethod
    def _relative_key(cls, value: str | None) -> str | None:
        return None if value is None else _check_key(value)


class IdlePlannerConfig(_Section):
    kind: Literal["idle"]


PlannerConfig = Annotated[
    LearnedPlannerConfig | ClassicalPlannerConfig | ExternalPlannerConfig | IdlePlannerConfig,
    Field(discriminator="kind"),
]


def _default_planners() -> dict[str, PlannerConfig]:
    planners: dict[str, PlannerConfig] = {
        name: LearnedPlannerConfig(kind="learned", modality=name) for name in MODALITIES
    }
    planners["classical"] = ClassicalPlannerConfig(kind="classical")
    planners["external"] = ExternalPlannerConfig(kind="external")
    planners["idle"] = IdlePlannerConfig(kind="idle")
    return planners


class RuntimeConfig(_Section):
    """The whole runtime configuration; see the module docstring for the YAML form."""

    ros: WireName = DEFAULT_WIRE
    ros_domain: int = Field(0, ge=0, le=MAX_DOMAIN_ID)
    bridge_namespace: str = ""
    topics: Topics = Topics()
    control_rate_hz: float = Field(10.0, ge=1.0, le=MAX_CONTROL_RATE_HZ)
    status_rate_hz: float = Field(5.0, gt=0.0, le=20.0)
    safety: SafetyConfig = SafetyConfig()
    lidar: LidarMount = LidarMount()
    planners: dict[str, PlannerConfig] = Field(default_factory=_default_planners)
    initial_planner: str | None = None

    @field_validator("bridge_namespace")
    @classmethod
    def _namespace(cls, value: str) -> str:
        value = value.strip("/")
        return _check_key(value) if value else value

    @field_validator("planners")
    @classmethod
    def _planner_names(cls, value: dict[str, PlannerConfig]) -> dict[str, PlannerConfig]:
        if not value:
            raise ValueError("at least one planner is needed")
        for name, planner in value.items():
            if not 1 <= len(name) <= 64:
                raise ValueError(f"{name!r}: a planner name has 1 to 64 characters")
            if (
                isinstance(planner, LearnedPlannerConfig)
                and planner.modality is None
                and name not in MODALITIES
            ):
                raise ValueError(
                    f"{name}.modality: required when the planner is not named "
                    f"{', '.join(MODALITIES)}"
                )
        return value

    @model_validator(mode="after")
    def _initial(self) -> RuntimeConfig:
        if self.initial_planner is None:
            idle = [n for n, p in self.planners.items() if isinstance(p, IdlePlannerConfig)]
            if not idle:
                raise ValueError(
                    "planners: needs a planner of kind idle (active at start), "
                    "or name another one in initial_planner"
                )
        elif self.initial_planner not in self.planners:
            raise ValueError(f"initial_planner: {self.initial_planner!r} is not in planners")
        return self

    @property
    def start_planner(self) -> str:
        if self.initial_planner is not None:
            return self.initial_planner
        return next(n for n, p in self.planners.items() if isinstance(p, IdlePlannerConfig))

    def robot_key(self, topic: str) -> str:
        """The zenoh-bridge-ros2dds key of a robot topic: the bridge namespace as prefix, if any
        (the other wires' keys carry the type as well: :meth:`wire`)."""
        return ros2dds_key(self.bridge_namespace, topic)

    def wire(self) -> Wire:
        """The robot wire this configuration names, for its namespace and domain."""
        return wire(self.ros, namespace=self.bridge_namespace, domain=self.ros_domain)

    def modality(self, name: str) -> Modality:
        """The modality of learned planner ``name`` (its own field, else its name, which the
        validation made sure is a modality)."""
        planner = self.planners[name]
        assert isinstance(planner, LearnedPlannerConfig)
        if planner.modality is not None:
            return planner.modality
        return next(modality for modality in MODALITIES if modality == name)


def _check_key(value: str) -> str:
    if not value or value.startswith("/") or value.endswith("/") or any(c in value for c in "*$?#"):
        raise ValueError(
            f"{value!r} is not a zenoh key: non-empty, no leading or trailing '/', no wildcards"
        )
    return value


def parse_config(data: object, source: str = "runtime config") -> RuntimeConfig:
    """Validate a mapping (parsed YAML) into a :class:`RuntimeConfig`, or raise ConfigError."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: the top level must be a mapping, got {type(data).__name__}")
    try:
        return RuntimeConfig.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(part) for part in first["loc"]) or "(top level)"
        message = first["msg"].removeprefix("Value error, ")
        raise ConfigError(f"{source}: {where}: {message}") from exc


def load_config(path: str | Path | None) -> RuntimeConfig:
    """The configuration in a YAML file, or the defaults when ``path`` is None."""
    if path is None:
        return RuntimeConfig()
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror}") from exc
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from exc
    config = parse_config(data, str(path))
    return with_checkpoints_relative_to(config, path.parent)


def with_wire(config: RuntimeConfig, ros: WireName | None, domain: int | None) -> RuntimeConfig:
    """``config`` with the command line's ``--ros`` and ``--ros-domain`` over the file's, where
    given (argparse has checked them against the same choices and bounds)."""
    update = {
        name: value for name, value in (("ros", ros), ("ros_domain", domain)) if value is not None
    }
    return config.model_copy(update=update) if update else config


def with_checkpoints_relative_to(config: RuntimeConfig, folder: Path) -> RuntimeConfig:
    """Relative checkpoint paths resolved against ``folder`` (the config file's), so that a
    config and its checkpoints can be moved together and started from any working directory."""
    planners = {
        name: planner.model_copy(update={"checkpoint": folder / planner.checkpoint})
        if isinstance(planner, LearnedPlannerConfig)
        and planner.checkpoint is not None
        and not planner.checkpoint.is_absolute()
        else planner
        for name, planner in config.planners.items()
    }
    return config.model_copy(update={"planners": planners})
