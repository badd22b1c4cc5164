"""The learned planners (multimodal, LiDAR-only, RGB-only fusion policies) on the control tick.

The policy is split the way the model allows: a :class:`FeatureExtractor` voxelizes /
preprocesses every new LiDAR cloud and camera frame and encodes it to a feature vector (in the
runtime's encoder process, :mod:`~policy_runtime.node.encoder_process`), the planner stores the
features, and the tick runs only ``policy.decide`` over the last ``history`` features and the
goal, the light part of the model. Until a planner has a feature of every modality it uses, and
whenever its newest one is older than ``MAX_FEATURE_AGE_S`` (an encoder that fell far behind), it
commands a stop.

The model sees the goal the way it was trained: the paper's local goal, the trial goal's
direction at most ``local_goal_m`` (2.5 m) away, not a goal 10 m off that it never saw in
training.

A checkpoint that records the LiDAR mounts it was trained with (``metadata["extrinsics"]``, see
:func:`~policy_runtime.training.extrinsics.mount_mismatch`) is refused when the configured
``lidar`` mount lies outside the planner's tolerances of all of them, unless
``allow_extrinsics_mismatch``: its grid would see the world shifted or tilted. A checkpoint without
a record (trained before they were kept, such as the shipped ones) is accepted, and the log says so.

This module imports torch; the registry imports it only when a learned planner is configured.
"""

from __future__ import annotations

import collections
import logging
import math
import threading
import time
import warnings
from dataclasses import dataclass

import numpy as np
import torch

from policy_runtime.model import CheckpointError, FusionPolicy, load_checkpoint
from policy_runtime.node.config import LearnedPlannerConfig, RuntimeConfig
from policy_runtime.node.planners.base import STOP, Observation, Plan, SensorKind
from policy_runtime.perception import preprocess_image, voxelize
from policy_runtime.protocol import Modality, PlannerKind
from policy_runtime.training.extrinsics import mount_mismatch

_log = logging.getLogger(__name__)
MAX_FEATURE_AGE_S = 1.0
_WARM_UP_CALLS = 3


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
        grid = torch.as_tensor(voxelize(points, self.policy.voxel_spec, self.lidar_to_base))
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


class _Head(torch.nn.Module):
    """``policy.decide`` with only the features the policy uses as inputs, so that it traces."""

    def __init__(self, policy: FusionPolicy) -> None:
        super().__init__()
        self.policy = policy

    def forward(self, *inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        features = list(inputs[:-1])
        lidar = features.pop(0) if self.policy.uses_lidar else None
        image = features.pop(0) if self.policy.uses_image else None
        return self.policy.decide(lidar, image, inputs[-1])


def traced_head(policy: FusionPolicy, device: torch.device) -> torch.jit.ScriptModule:
    """``decide`` traced to TorchScript for a batch of one, and warmed up.

    Why: called from Python, ``decide`` is about a hundred torch calls, and around each of them
    the control thread gives up the GIL and waits to get it back while the sensor threads run;
    the traced graph runs as one call, which shortens the plan step and its tail.
    TorchScript is deprecated in favour of ``torch.compile`` and ``torch.export``, but neither
    serves here: an exported module runs op by op from Python again, and compiling needs a C
    compiler and tens of seconds at start-up. The policy is in eval mode, so the trace has no
    dropout; the fixed-shape checks in ``decide`` hold for every call the planner makes.
    """
    c = policy.config
    examples = [
        torch.zeros(1, policy.history, size, device=device)
        for uses, size in (
            (policy.uses_lidar, c.lidar_features),
            (policy.uses_image, c.image_features),
        )
        if uses
    ]
    examples.append(torch.zeros(1, 2, device=device))
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        warnings.simplefilter("ignore", DeprecationWarning)
        head = torch.jit.trace(_Head(policy.eval()), tuple(examples), check_trace=False)
    with torch.inference_mode():
        for _ in range(_WARM_UP_CALLS):  # TorchScript optimizes the graph over its first calls
            head(*examples)
    return head


class LearnedPolicyPlanner:
    kind: PlannerKind = "learned"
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
        self.extractor = FeatureExtractor(policy, lidar_to_base, device)
        self.local_goal_m = local_goal_m
        self.device = device
        self.checkpoint_sha256 = checkpoint_sha256
        self.untrained = untrained
        self.uses_lidar = policy.uses_lidar
        self.uses_image = policy.uses_image
        self.history = policy.history
        self._head = traced_head(policy, device)
        self._lock = threading.Lock()
        self._lidar = _Features(self.history)
        self._image = _Features(self.history)

    def activate(self) -> None:
        """Forget features from before the switch: they may be minutes old."""
        with self._lock:
            self._lidar = _Features(self.history)
            self._image = _Features(self.history)

    def store(self, sensor: SensorKind, feature: np.ndarray) -> None:
        """Keep ``feature`` (from :attr:`extractor`) as the newest frame of ``sensor``."""
        tensor = torch.from_numpy(feature).to(self.device)
        with self._lock:
            features = self._lidar if sensor == "lidar" else self._image
            features.frames.append(tensor)
            features.at = time.monotonic()

    def _inputs(self, now: float) -> tuple[torch.Tensor, ...] | None:
        """The feature sequences the head takes (LiDAR first), or None while one of them is
        missing or stale."""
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
            return tuple(features.sequence(self.history) for uses, features in used if uses)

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
            waypoints, action = self._head(*inputs, goal)
        v, omega = action[0].tolist()
        return Plan(float(v), float(omega), waypoints[0].cpu().numpy().astype(np.float64))


def build_learned(
    params: LearnedPlannerConfig,
    config: RuntimeConfig,
    *,
    modality: Modality,
    allow_untrained: bool,
    device: str | torch.device,
) -> tuple[LearnedPolicyPlanner | None, str | None]:
    """The planner, or None and the reason it is unavailable (shown in status and refusals)."""
    torch_device = torch.device(device)
    if params.checkpoint is None:
        if not allow_untrained:
            return None, "no checkpoint configured"
        torch.manual_seed(params.seed)
        policy = FusionPolicy(modality).to(torch_device).eval()
        sha, untrained = None, True
    else:
        try:
            policy, info = load_checkpoint(
                params.checkpoint, map_location=torch_device, expect_modality=modality
            )
        except CheckpointError as exc:
            return None, str(exc)
        refusal = _mount_refusal(params, config, info.metadata.get("extrinsics"))
        if refusal is not None:
            return None, refusal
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


def _mount_refusal(
    params: LearnedPlannerConfig, config: RuntimeConfig, record: object
) -> str | None:
    """Why the checkpoint's training mounts rule out the configured one, or None."""
    if record is None:
        _log.info(
            "%s: the checkpoint records no training LiDAR mount (trained before they were kept); "
            "accepted with the configured one",
            params.checkpoint,
        )
        return None
    if not isinstance(record, dict):
        return f"checkpoint extrinsics record is malformed: {type(record).__name__}, not a mapping"
    try:
        reason = mount_mismatch(
            config.lidar.matrix(),
            record,
            params.extrinsics_tolerance_m,
            params.extrinsics_tolerance_rad,
        )
    except ValueError as exc:
        return str(exc)
    if reason is not None and params.allow_extrinsics_mismatch:
        _log.warning("%s: %s; loaded anyway (allow_extrinsics_mismatch)", params.checkpoint, reason)
        return None
    return reason
