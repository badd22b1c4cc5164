"""The learned planners (multimodal, LiDAR-only, RGB-only fusion policies) on the control tick.

The policy is split the way the model allows: a :class:`FeatureExtractor` voxelises /
preprocesses every new LiDAR cloud and camera frame and encodes it to a feature vector (in the
runtime's encoder process, :mod:`~policy_runtime.node.encoder_process`), the planner stores the
features, and the tick runs only ``policy.decide`` over the last ``history`` features and the
goal, a few milliseconds. Until a planner has a feature of every modality it uses, and whenever
its newest one is older than ``MAX_FEATURE_AGE_S`` (an encoder that fell far behind), it commands
a stop.

The model sees the goal the way it was trained: the paper's local goal, the trial goal's
direction at most ``local_goal_m`` (2.5 m) away, not a goal 10 m off that it never saw in
training.

This module imports torch; the registry imports it only when a learned planner is configured.
"""

from __future__ import annotations

import collections
import math
import threading
import time
from dataclasses import dataclass

import numpy as np
import torch

from policy_runtime.model import CheckpointError, FusionPolicy, load_checkpoint
from policy_runtime.node.config import LearnedPlanner as LearnedParams
from policy_runtime.node.config import RuntimeConfig
from policy_runtime.node.planners.base import STOP, Modality, Observation, Plan
from policy_runtime.perception import preprocess_image, voxelize

MAX_FEATURE_AGE_S = 1.0


@dataclass(frozen=True, eq=False)
class FeatureExtractor:
    """Sensor frame to feature vector for one policy: the slow, stateless half of a learned
    planner. It holds nothing but the policy and the LiDAR mount, so it pickles into the
    encoder process (the weights travel as shared memory, not as a copy)."""

    policy: FusionPolicy
    lidar_to_base: np.ndarray
    device: torch.device

    def lidar(self, points: np.ndarray) -> np.ndarray:
        """The LiDAR feature of one cloud (``(N, 3+)`` points in the LiDAR frame)."""
        grid = voxelize(points, self.policy.voxel_spec, self.lidar_to_base, as_torch=True)
        with torch.inference_mode():
            feature = self.policy.encode_lidar(grid.unsqueeze(0).to(self.device))[0]
        return feature.cpu().numpy()

    def image(self, jpeg: bytes) -> np.ndarray:
        """The camera feature of one compressed frame."""
        pixels = preprocess_image(jpeg, spec=self.policy.image_spec)
        with torch.inference_mode():
            feature = self.policy.encode_image(pixels.unsqueeze(0).to(self.device))[0]
        return feature.cpu().numpy()


class _Features:
    """The newest ``history`` feature vectors of one modality, with the time of the newest."""

    def __init__(self, history: int) -> None:
        self.frames: collections.deque[torch.Tensor] = collections.deque(maxlen=history)
        self.at: float | None = None

    def sequence(self, history: int) -> torch.Tensor:
        """``(1, history, D)``, oldest first; padded with the oldest frame until full."""
        frames = list(self.frames)
        frames = [frames[0]] * (history - len(frames)) + frames
        return torch.stack(frames).unsqueeze(0)


class LearnedPolicyPlanner:
    kind = "learned"
    needs_goal = True

    def __init__(
        self,
        policy: FusionPolicy,
        *,
        lidar_to_base: np.ndarray,
        device: torch.device,
        checkpoint_sha256: str | None,
        untrained: bool,
        local_goal_m: float = 2.5,
    ) -> None:
        self.policy = policy
        self.extractor = FeatureExtractor(policy, lidar_to_base, device)
        self.local_goal_m = local_goal_m
        self.device = device
        self.checkpoint_sha256 = checkpoint_sha256
        self.untrained = untrained
        self.uses_lidar = policy.uses_lidar
        self.uses_image = policy.uses_image
        self.history = policy.history
        self._lock = threading.Lock()
        self._lidar = _Features(self.history)
        self._image = _Features(self.history)

    def activate(self) -> None:
        """Forget features from before the switch: they may be minutes old."""
        with self._lock:
            self._lidar = _Features(self.history)
            self._image = _Features(self.history)

    def store(self, modality: Modality, feature: np.ndarray) -> None:
        """Keep ``feature`` (from :attr:`extractor`) as the newest frame of ``modality``."""
        tensor = torch.from_numpy(feature).to(self.device)
        with self._lock:
            features = self._lidar if modality == "lidar" else self._image
            features.frames.append(tensor)
            features.at = time.monotonic()

    def _inputs(self, now: float) -> tuple[torch.Tensor | None, torch.Tensor | None] | None:
        """The feature sequences for ``decide``, or None while one it needs is missing/stale."""
        with self._lock:
            used = [
                (uses, features)
                for uses, features in (
                    (self.uses_lidar, self._lidar),
                    (self.uses_image, self._image),
                )
            ]
            for uses, features in used:
                if uses and (features.at is None or now - features.at > MAX_FEATURE_AGE_S):
                    return None
            return tuple(  # type: ignore[return-value]
                features.sequence(self.history) if uses else None for uses, features in used
            )

    def plan(self, observation: Observation) -> Plan:
        if observation.goal is None:
            return STOP
        inputs = self._inputs(observation.now)
        if inputs is None:
            return STOP
        gx, gy = observation.goal
        scale = min(1.0, self.local_goal_m / max(math.hypot(gx, gy), 1e-9))
        goal = torch.tensor([[gx * scale, gy * scale]], dtype=torch.float32, device=self.device)
        with torch.inference_mode():
            waypoints, action = self.policy.decide(inputs[0], inputs[1], goal)
        v, omega = action[0].tolist()
        return Plan(float(v), float(omega), waypoints[0].cpu().numpy().astype(np.float64))


def build_learned(
    params: LearnedParams,
    config: RuntimeConfig,
    *,
    modality: str,
    allow_untrained: bool,
    device: str | torch.device,
) -> tuple[LearnedPolicyPlanner | None, str | None]:
    """The planner, or None and the reason it is unavailable (shown in status and refusals)."""
    torch_device = torch.device(device)
    if params.checkpoint is None:
        if not allow_untrained:
            return None, "no checkpoint configured"
        torch.manual_seed(params.seed)
        policy = FusionPolicy(modality).to(torch_device).eval()  # type: ignore[arg-type]
        sha, untrained = None, True
    else:
        try:
            policy, info = load_checkpoint(
                params.checkpoint, map_location=torch_device, expect_modality=modality
            )
        except CheckpointError as exc:
            return None, str(exc)
        sha, untrained = info.sha256, False
    planner = LearnedPolicyPlanner(
        policy,
        lidar_to_base=config.lidar.matrix(),
        device=torch_device,
        checkpoint_sha256=sha,
        untrained=untrained,
        local_goal_m=params.local_goal_m,
    )
    return planner, None
