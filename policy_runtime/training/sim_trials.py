"""Closed-loop trials in the simulator: does a planner reach the goal, and how close do people get?

Test loss says how well a policy imitates; a study needs to know how it drives. Here each planner
drives seeded one-person (or two-person) trials with the runtime's own pieces: the learned
planner class of the runtime node (``LearnedPolicyPlanner``, encoding each sensor frame as it
arrives), the dynamic-window planner, the LiDAR mount, the obstacle extraction and the safety
layer, at the runtime's 10 Hz; the simulator's ``TrialRecorder`` measures the trial.

Every planner gets the trial goal in the robot frame, as in the runtime; the learned planner
itself turns it into the local goal the model was trained on (its direction, at most
``PlanSpec.goal_distance`` = 2.5 m away).
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from policy_runtime import rosmsg
from policy_runtime.model import FusionPolicy, load_checkpoint
from policy_runtime.model.config import check_modality
from policy_runtime.node.clearance import clearance_field
from policy_runtime.node.config import ClassicalPlannerConfig, LidarMount, SafetyConfig
from policy_runtime.node.obstacles import obstacle_points
from policy_runtime.node.planners.base import FeatureEncoder, Observation, Planner
from policy_runtime.node.planners.classical import DynamicWindowPlanner
from policy_runtime.node.planners.learned import LearnedPolicyPlanner
from policy_runtime.node.safety import SafetyLayer
from policy_runtime.node.trial import to_robot_frame
from policy_runtime.protocol import APPROACH_SCENARIO, Approach, Point2, TrialMetrics
from policy_runtime.sim.metrics import TrialRecorder
from policy_runtime.sim.simulation import Simulation
from policy_runtime.training.evaluation import CLASSICAL
from policy_runtime.training.labels import PlanSpec
from policy_runtime.training.sim_record import CONTROL_EVERY, DEFAULT_APPROACH, episode_seed

UNTRAINED = "untrained:"


@dataclass(frozen=True)
class TrialSettings:
    approach: Approach = DEFAULT_APPROACH
    trials: int = 20
    seed: int = 2  # the recorded demonstrations of the shipped checkpoints used seed 1
    goal_distance_m: float = 10.0
    timeout_s: float = 40.0


@dataclass(frozen=True)
class TrialOutcome:
    planner: str
    checkpoint_sha256: str
    approach: Approach
    seed: int
    goal_reached: bool
    time_to_goal_s: float | None
    min_person_distance_m: float | None
    collisions: int
    time_intimate_s: float
    path_length_m: float


def make_planner(spec: str, device: torch.device) -> tuple[str, str, Planner]:
    """(label, checkpoint sha256, planner) for ``classical``, a checkpoint path, or
    ``untrained:PATH`` (the checkpoint's architecture, freshly initialized, seed 0)."""
    if spec == CLASSICAL:
        planner = DynamicWindowPlanner(ClassicalPlannerConfig(kind="classical"), SafetyConfig())
        return CLASSICAL, "", planner
    untrained = spec.startswith(UNTRAINED)
    path = Path(spec.removeprefix(UNTRAINED))
    policy, info = load_checkpoint(path, map_location=device)
    if untrained:
        torch.manual_seed(0)
        policy = FusionPolicy(
            check_modality(info.modality),
            info.config,
            voxel_spec=info.voxel_spec,
            image_spec=info.image_spec,
        ).to(device)
        policy.eval()
    learned = LearnedPolicyPlanner(
        policy,
        lidar_to_base=LidarMount().matrix(),
        device=device,
        checkpoint_sha256=None if untrained else info.sha256,
        untrained=untrained,
        local_goal_m=PlanSpec().goal_distance,
    )
    label = f"untrained {info.modality}" if untrained else info.modality
    return label, "" if untrained else info.sha256, learned


def run_trial(planner: Planner, settings: TrialSettings, trial: int) -> TrialMetrics:
    """One seeded trial of ``planner``; the simulator's metrics of it."""
    scenario = APPROACH_SCENARIO[settings.approach]
    seed = episode_seed(settings.seed, trial)
    sim = Simulation(base_seed=settings.seed)
    sim.load(scenario, settings.approach, seed=seed)
    safety_config = SafetyConfig()
    safety = SafetyLayer(safety_config, period_s=sim.dt * CONTROL_EVERY)
    mount = LidarMount().matrix()
    goal = Point2(x=settings.goal_distance_m, y=0.0)
    recorder = TrialRecorder(
        f"{settings.approach}-{seed}", (goal.x, goal.y), scenario, settings.approach
    )
    planner.activate()
    command = (0.0, 0.0)
    while sim.time < settings.timeout_s:
        r = sim.robot
        odom = rosmsg.Odom(sim.time, r.x, r.y, r.yaw, r.v, r.omega)
        if math.hypot(goal.x - r.x, goal.y - r.y) <= safety_config.goal_tolerance_m:
            break
        points = sim.lidar_points()[:, :3]
        obstacles = obstacle_points(points, mount, safety_config)
        if isinstance(planner, FeatureEncoder):
            if planner.uses_lidar:
                planner.store("lidar", planner.extractor.lidar(points))
            if planner.uses_image:
                planner.store("image", planner.extractor.image(sim.camera_jpeg()))
        target = to_robot_frame(goal, odom)
        observation = Observation(
            time.monotonic(), target, obstacles, clearance_field(obstacles), command
        )
        plan = planner.plan(observation)
        verdict = safety.apply(
            plan.v,
            plan.omega,
            previous=command,
            lidar_age_s=0.0,
            odom_age_s=0.0,
            obstacles=obstacles,
            estop=False,
        )
        command = (verdict.v, verdict.omega)
        for _ in range(CONTROL_EVERY):
            sim.step(*command)
            sim.record(recorder)
    return recorder.finish()


def run_trials(
    specs: Sequence[str],
    settings: TrialSettings,
    device: torch.device,
    report: Callable[[TrialOutcome], None] | None = None,
) -> list[TrialOutcome]:
    outcomes = []
    for spec in specs:
        label, sha256, planner = make_planner(spec, device)
        for trial in range(settings.trials):
            metrics = run_trial(planner, settings, trial)
            outcome = TrialOutcome(
                planner=label,
                checkpoint_sha256=sha256,
                approach=settings.approach,
                seed=episode_seed(settings.seed, trial),
                goal_reached=metrics.goal_reached,
                time_to_goal_s=metrics.time_to_goal_s,
                min_person_distance_m=metrics.min_person_distance_m,
                collisions=metrics.collisions,
                time_intimate_s=metrics.time_intimate_s,
                path_length_m=metrics.path_length_m,
            )
            outcomes.append(outcome)
            if report is not None:
                report(outcome)
    return outcomes


def summarize(outcomes: Sequence[TrialOutcome]) -> list[dict[str, Any]]:
    """Per planner: trials, goals reached, median and smallest distance to a person, collisions."""
    rows = []
    for planner in dict.fromkeys(o.planner for o in outcomes):
        mine = [o for o in outcomes if o.planner == planner]
        distances = [o.min_person_distance_m for o in mine if o.min_person_distance_m is not None]
        times = [o.time_to_goal_s for o in mine if o.time_to_goal_s is not None]
        rows.append(
            {
                "planner": planner,
                "trials": len(mine),
                "goal_reached": sum(o.goal_reached for o in mine),
                "median_min_person_distance_m": float(np.median(distances)) if distances else None,
                "min_person_distance_m": min(distances) if distances else None,
                "collisions": sum(o.collisions for o in mine),
                "median_time_to_goal_s": float(np.median(times)) if times else None,
            }
        )
    return rows


def write_csv(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def outcome_rows(outcomes: Sequence[TrialOutcome]) -> list[dict[str, Any]]:
    return [asdict(o) for o in outcomes]
