"""Topic profiles of the supported bag layouts and SCAND's joystick-to-velocity mapping.

SCAND's labels are joystick axes, not velocities. The mapping below takes the reference
implementation's axes, scales and ranges (v from axis 4 and omega from axis 0, both sign-flipped,
then clipped to the range the demonstrators drove in), with its 0.02 dead zone applied the way
ROS's ``joy_node`` applies its own: rescaled, so that the stick's travel past the dead zone maps
onto the whole range. A hard cut there (the reference's) turns every |omega| below 0.031 rad/s
into 0 and takes up to 2 % off every v; rescaled, a stick at the edge of the dead zone reads 0 and
one at full travel the full scale, with nothing lost in between.
``navstudy sim-record`` writes joystick messages through :meth:`JoystickMapping.axes_for`, the
exact inverse, so that simulated and real demonstrations go through one labelling path.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any


@dataclass(frozen=True)
class JoystickMapping:
    """Joystick axes to (v, omega): ``value = scale * dead(axis)``, then clipped, where
    ``dead(a) = sign(a) * (|a| - deadzone) / (1 - deadzone)`` outside the dead zone and 0
    inside it."""

    linear_axis: int = 4
    linear_scale: float = -1.6
    angular_axis: int = 0
    angular_scale: float = -math.pi / 2
    deadzone: float = 0.02
    v_range: tuple[float, float] = (0.0, 1.6)
    omega_range: tuple[float, float] = (-0.55, 0.55)

    def __post_init__(self) -> None:
        if not 0.0 <= self.deadzone < 1.0:
            raise ValueError(f"joystick deadzone: must lie in [0, 1), got {self.deadzone}")

    @property
    def axis_count(self) -> int:
        return max(self.linear_axis, self.angular_axis) + 1

    def velocity(self, axes: Any) -> tuple[float, float]:
        """(v, omega) of one Joy message's axes; raises ValueError when an axis is missing."""
        if len(axes) < self.axis_count:
            raise ValueError(
                f"Joy.axes has {len(axes)} entries; the mapping reads axis "
                f"{self.axis_count - 1} (linear {self.linear_axis}, angular {self.angular_axis})"
            )
        return (
            _clip(self.linear_scale * self._dead(axes[self.linear_axis]), self.v_range),
            _clip(self.angular_scale * self._dead(axes[self.angular_axis]), self.omega_range),
        )

    def axes_for(self, v: float, omega: float, count: int = 8) -> list[float]:
        """Axes that :meth:`velocity` maps back to (v, omega), after clipping to the ranges."""
        axes = [0.0] * max(count, self.axis_count)
        axes[self.linear_axis] = self._live(_clip(v, self.v_range) / self.linear_scale)
        axes[self.angular_axis] = self._live(_clip(omega, self.omega_range) / self.angular_scale)
        return axes

    def _dead(self, value: float) -> float:
        """The axis with the dead zone taken out and the rest of its travel rescaled to [-1, 1]."""
        value = float(value)
        if not math.isfinite(value) or abs(value) <= self.deadzone:
            return 0.0
        return math.copysign((abs(value) - self.deadzone) / (1.0 - self.deadzone), value)

    def _live(self, value: float) -> float:
        """The inverse of :meth:`_dead`: where the stick stands for a rescaled ``value``."""
        if value == 0.0:
            return 0.0
        return math.copysign(abs(value) * (1.0 - self.deadzone) + self.deadzone, value)


def _clip(value: float, bounds: tuple[float, float]) -> float:
    return min(max(float(value), bounds[0]), bounds[1])


@dataclass(frozen=True)
class TopicProfile:
    """Which topics of a bag hold the scan, the camera, the odometry and the demonstrated action.

    Exactly one of ``joy_topic`` and ``cmd_vel_topic`` is set: the action label comes from the
    joystick through ``joystick`` or straight from a Twist/TwistStamped topic.
    """

    name: str
    lidar_topic: str
    image_topic: str
    odom_topic: str
    joy_topic: str | None = None
    cmd_vel_topic: str | None = None
    joystick: JoystickMapping = field(default_factory=JoystickMapping)

    def __post_init__(self) -> None:
        if (self.joy_topic is None) == (self.cmd_vel_topic is None):
            raise ValueError(
                f"profile {self.name!r}: set exactly one of joy_topic and cmd_vel_topic"
            )

    @property
    def action_topic(self) -> str:
        return self.joy_topic if self.joy_topic is not None else str(self.cmd_vel_topic)

    def with_overrides(
        self,
        *,
        lidar_topic: str | None = None,
        image_topic: str | None = None,
        odom_topic: str | None = None,
        joy_topic: str | None = None,
        cmd_vel_topic: str | None = None,
    ) -> TopicProfile:
        """This profile with the given topics replaced (``None`` values are ignored); setting a
        cmd_vel topic switches the label source away from the joystick and back."""
        if cmd_vel_topic is not None:
            joy, cmd_vel = None, cmd_vel_topic
        elif joy_topic is not None:
            joy, cmd_vel = joy_topic, None
        else:
            joy, cmd_vel = self.joy_topic, self.cmd_vel_topic
        return replace(
            self,
            lidar_topic=self.lidar_topic if lidar_topic is None else lidar_topic,
            image_topic=self.image_topic if image_topic is None else image_topic,
            odom_topic=self.odom_topic if odom_topic is None else odom_topic,
            joy_topic=joy,
            cmd_vel_topic=cmd_vel,
        )

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


SCAND_SPOT = TopicProfile(
    name="scand-spot",
    lidar_topic="/velodyne_points",
    image_topic="/image_raw/compressed",
    odom_topic="/odom",
    joy_topic="/joystick",
)
# The reference documents one joystick mapping for SCAND; the Jackal profile reuses it, so check
# a few labels against the bag's /jackal_velocity_controller/cmd_vel before training on it.
SCAND_JACKAL = TopicProfile(
    name="scand-jackal",
    lidar_topic="/velodyne_points",
    image_topic="/camera/rgb/image_raw/compressed",
    odom_topic="/jackal_velocity_controller/odom",
    joy_topic="/bluetooth_teleop/joy",
)
PROFILES: dict[str, TopicProfile] = {
    SCAND_SPOT.name: SCAND_SPOT,
    SCAND_JACKAL.name: SCAND_JACKAL,
    # "custom" starts from SCAND's Spot names; every topic is then given by option.
    "custom": replace(SCAND_SPOT, name="custom"),
}
