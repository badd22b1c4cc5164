"""Simulator demonstrations written as SCAND-style ROS 1 bags, one bag per seeded episode.

The simulator (``policy_runtime.sim``, no zenoh) is stepped at its fixed dt with the scripted
:class:`~policy_runtime.training.expert.SocialExpert` in control at 10 Hz. The bag gets odometry
at the physics rate (50 Hz), a VLP-16 scan (``velodyne`` frame, 0.35 m above base) at 10 Hz, a
camera frame at 10 Hz 40 ms after each scan (as the simulator node publishes them), and the
expert's command as SCAND's joystick message (inverse mapping) and as ``/cmd_vel``, and, first,
a ``/tf_static`` with the simulator's LiDAR and camera mounts on ``base_link``, so that ``navstudy
dataset build`` of these bags needs no extrinsics option.

The executed command carries a little seeded noise while the recorded label is the expert's clean
command: the demonstrations then show how to recover from small deviations, which plain
behaviour cloning otherwise never sees (the remedy of DART, Laskey et al. 2017).
The expert drives on past the trial goal, so the samples near the goal keep a full 2.5 m plan.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from policy_runtime.protocol import APPROACH_SCENARIO, Approach
from policy_runtime.sim.robot import RobotState
from policy_runtime.sim.scenarios import check_approach
from policy_runtime.sim.simulation import Simulation
from policy_runtime.training.bag_writer import DemonstrationBagWriter
from policy_runtime.training.expert import SocialExpert
from policy_runtime.transforms import pose_matrix

BAG_EPOCH_S = 1_700_000_000.0  # bag clock of t = 0, a plausible wall time like a real bag's
CONTROL_EVERY = 5  # physics steps per expert command and LiDAR scan (10 Hz at dt 0.02)
CAMERA_PHASE = 2  # physics steps from a scan to its camera frame
DEFAULT_APPROACH: Approach = "frontal"
"""The approach recorded and driven when none is named: the one-person scenario's."""


@dataclass(frozen=True)
class RecordSettings:
    out: Path
    episodes: int
    seed: int = 0
    approaches: tuple[Approach, ...] = (DEFAULT_APPROACH,)
    goal_distance_m: float = 10.0
    overrun_m: float = 3.0  # the expert drives this far past the goal
    timeout_s: float = 30.0
    start_jitter: tuple[float, float] = (0.4, 0.25)  # |y| m, |yaw| rad of the start pose
    noise_radps: float = 0.12  # OU noise on the executed omega
    noise_mps: float = 0.05  # and on the executed v


@dataclass(frozen=True)
class EpisodeSummary:
    bag: str
    scenario: str
    approach: str
    seed: int
    reached_goal: bool
    duration_s: float
    min_person_clearance_m: float


def episode_seed(seed: int, episode: int) -> int:
    return seed * 10_000 + episode


def record(
    settings: RecordSettings, progress: Callable[[EpisodeSummary], None] | None = None
) -> list[EpisodeSummary]:
    """Record every episode into ``settings.out`` and write ``episodes.json`` beside the bags."""
    for approach in settings.approaches:
        check_approach(APPROACH_SCENARIO.get(approach, "?"), approach)
    settings.out.mkdir(parents=True, exist_ok=True)
    summaries = []
    for episode in range(settings.episodes):
        approach = settings.approaches[episode % len(settings.approaches)]
        summary = record_episode(settings, episode, approach)
        summaries.append(summary)
        if progress is not None:
            progress(summary)
    (settings.out / "episodes.json").write_text(
        json.dumps(
            {"settings": _plain(asdict(settings)), "episodes": [asdict(s) for s in summaries]},
            indent=2,
        )
        + "\n"
    )
    return summaries


def _plain(value: object) -> object:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return str(value) if isinstance(value, Path) else value


def sensor_mounts(sim: Simulation) -> dict[str, np.ndarray]:
    """The simulator's sensor frames (as its scans and frames name them) to ``base_link``."""
    camera = sim.camera.mount
    return {
        "velodyne": pose_matrix((0.0, 0.0, sim.lidar.mount_height)),
        "camera": pose_matrix((camera.x, camera.y, camera.z)),
    }


def record_episode(settings: RecordSettings, episode: int, approach: Approach) -> EpisodeSummary:
    scenario = APPROACH_SCENARIO[approach]
    seed = episode_seed(settings.seed, episode)
    rng = np.random.default_rng(seed)
    sim = Simulation(base_seed=settings.seed)
    sim.load(scenario, approach, seed=seed)
    jitter_y, jitter_yaw = settings.start_jitter
    sim.robot = RobotState(
        y=float(rng.uniform(-jitter_y, jitter_y)), yaw=float(rng.uniform(-jitter_yaw, jitter_yaw))
    )
    goal = (settings.goal_distance_m, 0.0)
    far_goal = (settings.goal_distance_m + settings.overrun_m, 0.0)
    expert = SocialExpert()
    name = f"ep{episode:04d}-{approach}-s{seed}.bag"
    noise = np.zeros(2)
    theta, dt = 1.0, sim.dt * CONTROL_EVERY
    label = executed = (0.0, 0.0)
    reached, nearest = False, math.inf
    with DemonstrationBagWriter(
        settings.out / name, streams=("lidar", "image", "odom", "joy", "cmd_vel", "tf_static")
    ) as bag:
        bag.write_static_transforms(BAG_EPOCH_S, sensor_mounts(sim))
        while sim.time < settings.timeout_s:
            stamp = BAG_EPOCH_S + sim.time
            r = sim.robot
            bag.write_odom(stamp, r.x, r.y, r.yaw, r.v, r.omega)
            phase = sim.steps % CONTROL_EVERY
            if phase == 0:
                bag.write_scan(stamp, sim.lidar_points())
                label = expert.command(sim.robot, sim.people, far_goal)
                bag.write_joystick(stamp, *label)
                bag.write_cmd_vel(stamp, *label)
                sigma = np.array([settings.noise_mps, settings.noise_radps])
                noise += -theta * noise * dt + sigma * math.sqrt(2 * theta * dt) * rng.normal(
                    size=2
                )
                executed = (max(label[0] + noise[0], 0.0), label[1] + noise[1])
            elif phase == CAMERA_PHASE:
                bag.write_frame(stamp, sim.camera_jpeg())
            sim.step(*executed)
            clearances = sim.person_clearances()
            nearest = min([nearest, *clearances])
            reached = reached or math.hypot(sim.robot.x - goal[0], sim.robot.y - goal[1]) <= 0.3
            if math.hypot(sim.robot.x - far_goal[0], sim.robot.y - far_goal[1]) <= 0.3:
                break
    return EpisodeSummary(name, scenario, approach, seed, reached, round(sim.time, 3), nearest)
