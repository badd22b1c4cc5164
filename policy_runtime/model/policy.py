"""The paper's fusion policy: voxels and/or an image, and a local goal, to a plan and a command.

Per modality branch (as in the paper's Fig. 2): an encoder per frame (3D CNN for voxels,
ResNet-18 for images), its embedding concatenated with the goal embedding, and a GRU over the
N frames of history (a real time axis: one sample's frames only, never the batch). Then

* global plan: the RNN outputs of all branches, concatenated (fusion place 1), through an MLP
  to ``waypoints`` (B, 5, 2) in metres, base frame (the last one the goal itself, appended; see
  :class:`~policy_runtime.model.config.PolicyConfig`);
* local plan: the waypoints through another MLP to one token, each branch's RNN output to one
  token (fusion place 2), a small transformer over these 2 or 3 tokens of the same sample, and
  a final MLP to ``action`` (B, 2) = (v in m/s, omega in rad/s).

Unimodal policies are the same network with one branch. Nothing mixes samples of a batch: with
BatchNorm in eval mode (running statistics) B samples at once equal B separate calls.

The stages are separately callable so that the runtime can encode each sensor frame once, as it
arrives, and run only :meth:`FusionPolicy.decide` at the control rate over its feature history.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from pathlib import Path

import torch
from torch import nn

from policy_runtime.model.config import Modality, PolicyConfig, check_modality
from policy_runtime.model.lidar_encoder import VoxelEncoder
from policy_runtime.model.resnet import ResNet18
from policy_runtime.perception.images import ImageSpec
from policy_runtime.perception.voxels import VoxelSpec


def _mlp(*sizes: int, dropout: float = 0.0) -> nn.Sequential:
    """Linear layers with ReLU (and dropout) between them, none after the last."""
    layers: list[nn.Module] = []
    for i, (cin, cout) in enumerate(itertools.pairwise(sizes)):
        layers.append(nn.Linear(cin, cout))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU(inplace=True))
            if dropout:
                layers.append(nn.Dropout(dropout))
    return nn.Sequential(*layers)


class FusionPolicy(nn.Module):
    """``policy(voxels, image, goal) -> (waypoints (B, 5, 2), action (B, 2))``.

    ``voxels`` (B, N, 160, 120, 50) bool/float and ``image`` (B, N, 3, 224, 224) normalized
    (see :func:`policy_runtime.perception.preprocess_image`), ``None`` for the modality a
    unimodal policy lacks; ``goal`` (B, 2) metres in the base frame (2.5 m ahead on the path).
    """

    def __init__(
        self,
        modality: Modality = "multimodal",
        config: PolicyConfig | None = None,
        *,
        voxel_spec: VoxelSpec | None = None,
        image_spec: ImageSpec | None = None,
    ) -> None:
        """``None`` means the default (production) config and the paper's voxel/image specs."""
        super().__init__()
        self.modality: str = check_modality(modality)
        self.config = config = config or PolicyConfig()
        self.voxel_spec = voxel_spec or VoxelSpec()
        self.image_spec = image_spec or ImageSpec()
        self.uses_lidar = modality in ("multimodal", "lidar")
        self.uses_image = modality in ("multimodal", "rgb")
        self.goal_mlp = _mlp(2, config.goal_features, config.goal_features)
        self._build_branches(config)
        self._build_fusion(config, int(self.uses_lidar) + int(self.uses_image))

    def _build_branches(self, c: PolicyConfig) -> None:
        """Per modality used: the per-frame encoder and the GRU over frames and goal."""
        self.lidar_encoder: VoxelEncoder | None = None
        self.lidar_rnn: nn.GRU | None = None
        self.image_encoder: ResNet18 | None = None
        self.image_rnn: nn.GRU | None = None
        if self.uses_lidar:
            self.lidar_encoder = VoxelEncoder(
                self.voxel_spec.shape, c.lidar_channels, c.lidar_reduced_channels, c.lidar_features
            )
            self.lidar_rnn = nn.GRU(
                c.lidar_features + c.goal_features, c.rnn_hidden, batch_first=True
            )
        if self.uses_image:
            self.image_encoder = ResNet18(c.image_features)
            self.image_rnn = nn.GRU(
                c.image_features + c.goal_features, c.rnn_hidden, batch_first=True
            )

    def _build_fusion(self, c: PolicyConfig, branches: int) -> None:
        """The two fusion places: the plan MLP over the branches' memories, and the transformer
        over the plan token and one token per branch, to the action."""
        self.plan_mlp = _mlp(
            branches * c.rnn_hidden,
            c.fusion_hidden,
            c.fusion_hidden,
            2 * c.predicted_waypoints,
            dropout=c.dropout,
        )
        self.plan_encoder = _mlp(2 * c.waypoints, c.plan_features, c.transformer_width)
        self.branch_tokens = nn.ModuleList(
            nn.Linear(c.rnn_hidden, c.transformer_width) for _ in range(branches)
        )
        self.token_type = nn.Parameter(torch.zeros(1 + branches, c.transformer_width))
        nn.init.normal_(self.token_type, std=0.02)
        layer = nn.TransformerEncoderLayer(
            c.transformer_width,
            c.transformer_heads,
            dim_feedforward=2 * c.transformer_width,
            dropout=c.dropout,
            batch_first=True,
            norm_first=True,
        )
        self.transformer = nn.TransformerEncoder(
            layer, c.transformer_layers, enable_nested_tensor=False
        )
        self.action_mlp = _mlp((1 + branches) * c.transformer_width, c.action_hidden, 2)
        self.register_buffer(
            "action_scale", torch.tensor(c.action_scale, dtype=torch.float32), persistent=False
        )

    @property
    def history(self) -> int:
        """N, the number of frames per sample that :meth:`decide` and :meth:`forward` take."""
        return self.config.history

    def parameter_count(self) -> int:
        return sum(p.numel() for p in self.parameters())

    def load_imagenet_weights(self, path: str | Path) -> None:
        """Initialize the ResNet-18 trunk from torchvision's ImageNet file (``fc`` excluded)."""
        if self.image_encoder is None:
            raise ValueError(f"a {self.modality!r} policy has no image encoder to initialize")
        self.image_encoder.load_imagenet_weights(path)

    def encode_lidar(self, voxels: torch.Tensor) -> torch.Tensor:
        """One frame per sample: ``(B, 160, 120, 50)`` occupancy to ``(B, lidar_features)``."""
        if self.lidar_encoder is None:
            raise ValueError(f"a {self.modality!r} policy has no LiDAR encoder")
        return self.lidar_encoder(voxels)

    def encode_image(self, image: torch.Tensor) -> torch.Tensor:
        """One frame per sample: ``(B, 3, 224, 224)`` normalized to ``(B, image_features)``."""
        if self.image_encoder is None:
            raise ValueError(f"a {self.modality!r} policy has no image encoder")
        size = self.image_spec.size
        if image.dim() != 4 or tuple(image.shape[1:]) != (3, size, size):
            raise ValueError(
                f"image must have shape (B, 3, {size}, {size}), got {tuple(image.shape)}"
            )
        return self.image_encoder(image)

    def _check_inputs(self, lidar: object | None, image: object | None, kind: str) -> None:
        """A missing input the policy needs, or one it lacks a branch for, is a caller's bug."""
        for name, used, value in (
            (f"lidar {kind}", self.uses_lidar, lidar),
            (f"image {kind}", self.uses_image, image),
        ):
            if used != (value is not None):
                need = "needs" if used else "takes None for"
                raise ValueError(f"a {self.modality!r} policy {need} {name}")

    def decide(
        self,
        lidar_features: torch.Tensor | None,
        image_features: torch.Tensor | None,
        goal: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-frame features ``(B, N, D)`` (oldest frame first) and goal to the plan and action."""
        self._check_inputs(lidar_features, image_features, "features")
        branches = [
            (name, features, rnn)
            for name, features, rnn in (
                ("lidar_features", lidar_features, self.lidar_rnn),
                ("image_features", image_features, self.image_rnn),
            )
            if features is not None and rnn is not None
        ]
        for name, features, _rnn in branches:
            if features.dim() != 3 or features.shape[1] != self.history:
                raise ValueError(
                    f"{name} must have shape (B, N={self.history}, D), got {tuple(features.shape)}"
                )
        batch = branches[0][1].shape[0]
        if goal.dim() != 2 or goal.shape != (batch, 2):
            raise ValueError(f"goal must have shape ({batch}, 2), got {tuple(goal.shape)}")
        c = self.config
        goal_embedding = self.goal_mlp(goal / c.goal_scale)
        goal_sequence = goal_embedding.unsqueeze(1).expand(-1, self.history, -1)
        memories = []
        for _name, features, rnn in branches:
            outputs, _ = rnn(torch.cat((features, goal_sequence), dim=2))
            memories.append(outputs[:, -1])
        predicted = self.plan_mlp(torch.cat(memories, dim=1)).view(batch, -1, 2)
        # The goal waypoints are the goal input exactly; the plan token sees them unit-sized.
        at_goal = goal.unsqueeze(1).expand(-1, c.goal_waypoints, -1)
        waypoints = torch.cat((predicted * c.plan_scale, at_goal), dim=1)
        plan = torch.cat((predicted, at_goal / c.plan_scale), dim=1)
        tokens = [self.plan_encoder(plan.flatten(1))]
        tokens += [
            project(memory) for project, memory in zip(self.branch_tokens, memories, strict=True)
        ]
        encoded = self.transformer(torch.stack(tokens, dim=1) + self.token_type)
        action = self.action_mlp(encoded.flatten(1)) * self.action_scale
        return waypoints, action

    def forward(
        self, voxels: torch.Tensor | None, image: torch.Tensor | None, goal: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        self._check_inputs(voxels, image, "input")
        lidar_features = None if voxels is None else self._encode_frames(voxels, self.encode_lidar)
        image_features = None if image is None else self._encode_frames(image, self.encode_image)
        return self.decide(lidar_features, image_features, goal)

    def _encode_frames(
        self, frames: torch.Tensor, encode: Callable[[torch.Tensor], torch.Tensor]
    ) -> torch.Tensor:
        """(B, N, ...) frames through a per-frame encoder as one B * N batch, back to (B, N, D)."""
        if frames.dim() < 3 or frames.shape[1] != self.history:
            raise ValueError(
                f"sensor input must have shape (B, N={self.history}, ...), "
                f"got {tuple(frames.shape)}"
            )
        batch = frames.shape[0]
        features = encode(frames.flatten(0, 1))
        return features.view(batch, self.history, -1)
