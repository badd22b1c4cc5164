"""The paper's multimodal (LiDAR + RGB) navigation policy, its loss and its checkpoints.

Public API::

    PolicyConfig(history=1, ...)                     # architecture sizes; defaults = production
    FusionPolicy(modality="multimodal" | "lidar" | "rgb", config=None, *,
                 voxel_spec=None, image_spec=None)   # None: PolicyConfig(), VoxelSpec(), ...
        policy(voxels (B, N, 160, 120, 50) | None, image (B, N, 3, 224, 224) | None, goal (B, 2))
            -> (waypoints (B, 5, 2) [m, base frame], action (B, 2) [v m/s, omega rad/s])
        policy.encode_lidar(voxels (B, 160, 120, 50) bool/float) -> (B, config.lidar_features)
        policy.encode_image(image (B, 3, 224, 224)) -> (B, config.image_features)
        policy.decide(lidar_features (B, N, D_lidar) | None, image_features (B, N, D_image) | None,
                      goal (B, 2)) -> (waypoints, action)      # frames oldest first
        policy.modality, policy.history (N), policy.uses_lidar, policy.uses_image,
        policy.voxel_spec, policy.image_spec, policy.config, policy.parameter_count(),
        policy.load_imagenet_weights(path)                    # torchvision resnet18 file
    bc_loss(pred, target, lam=1.0, predicted=None)   # MSE(predicted waypoints) + lam*L1(v, w)
        -> BCLoss(total, plan, action)
    save_checkpoint(path, policy, metadata=None) -> sha256 hex
    load_checkpoint(path, map_location=None, expect_modality=None, *,
                    expect_voxel_spec=None, expect_image_spec=None)
        -> (policy in eval mode, CheckpointInfo)
    checkpoint_sha256(path) -> sha256 hex            # the checkpoint's identity
    CheckpointError(ValueError).reason in REASONS    # missing, truncated, foreign, version,
                                                     # modality, config, spec
    select_device(preference="auto") -> torch.device # auto: CUDA when available, else CPU

Missing modality inputs are ``None``; giving one a policy does not use, or omitting one it
needs, raises ``ValueError``. Call ``policy.eval()`` before inference (``load_checkpoint`` does).
"""

from policy_runtime.model.checkpoint import (
    FORMAT_VERSION,
    REASONS,
    CheckpointError,
    CheckpointInfo,
    atomic_torch_save,
    checkpoint_sha256,
    load_checkpoint,
    save_checkpoint,
)
from policy_runtime.model.config import MODALITIES, Modality, PolicyConfig
from policy_runtime.model.device import select_device
from policy_runtime.model.loss import BCLoss, bc_loss
from policy_runtime.model.policy import FusionPolicy
from policy_runtime.model.resnet import ResNet18

__all__ = [
    "FORMAT_VERSION",
    "MODALITIES",
    "REASONS",
    "BCLoss",
    "CheckpointError",
    "CheckpointInfo",
    "FusionPolicy",
    "Modality",
    "PolicyConfig",
    "ResNet18",
    "atomic_torch_save",
    "bc_loss",
    "checkpoint_sha256",
    "load_checkpoint",
    "save_checkpoint",
    "select_device",
]
