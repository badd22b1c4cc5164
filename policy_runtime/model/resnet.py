"""ResNet-18 (He et al. 2016) as the image encoder, with torchvision's state-dict key names.

Written here rather than imported so that the runtime does not need torchvision, while a user
who has torchvision's ImageNet file (``resnet18-f37072fd.pth``) can still load it with
:meth:`ResNet18.load_imagenet_weights`: every trunk key (``conv1``, ``bn1``,
``layer1.0.conv1`` ... ``layer4.1.bn2``) matches torchvision's. ``fc`` is this model's
projection of the pooled 512 features to the policy's embedding, so torchvision's 1000-class
``fc`` is skipped when loading.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn


class BasicBlock(nn.Module):
    """Two 3x3 convolutions with a residual connection, torchvision's layout and names."""

    def __init__(self, in_channels: int, channels: int, stride: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(in_channels, channels, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(channels)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = nn.Conv2d(channels, channels, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(channels)
        self.downsample: nn.Module | None = None
        if stride != 1 or in_channels != channels:
            self.downsample = nn.Sequential(
                nn.Conv2d(in_channels, channels, 1, stride, bias=False), nn.BatchNorm2d(channels)
            )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + identity)


class ResNet18(nn.Module):
    """``(B, 3, H, W)`` ImageNet-normalized images to ``(B, out_features)`` embeddings."""

    def __init__(self, out_features: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(3, 64, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        self.layer1 = nn.Sequential(BasicBlock(64, 64, 1), BasicBlock(64, 64, 1))
        self.layer2 = nn.Sequential(BasicBlock(64, 128, 2), BasicBlock(128, 128, 1))
        self.layer3 = nn.Sequential(BasicBlock(128, 256, 2), BasicBlock(256, 256, 1))
        self.layer4 = nn.Sequential(BasicBlock(256, 512, 2), BasicBlock(512, 512, 1))
        self.avgpool = nn.AdaptiveAvgPool2d(1)
        self.fc = nn.Linear(512, out_features)
        for module in self.modules():
            if isinstance(module, nn.Conv2d):
                nn.init.kaiming_normal_(module.weight, mode="fan_out", nonlinearity="relu")
        # channels_last lets oneDNN pick its fast convolution kernels on a CPU.
        self.to(memory_format=torch.channels_last)  # type: ignore[call-overload]  # torch's stubs of Module.to omit memory_format, which it accepts

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x.contiguous(memory_format=torch.channels_last)
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        x = self.layer4(self.layer3(self.layer2(self.layer1(x))))
        return self.fc(torch.flatten(self.avgpool(x), 1))

    def load_imagenet_weights(self, path: str | Path) -> None:
        """Load torchvision's ResNet-18 ImageNet file into the trunk (every key but ``fc``).

        Strict on the trunk: a missing, extra or mis-shaped key raises ``ValueError`` naming it,
        so a file of another architecture is never half-loaded.
        """
        state = torch.load(Path(path), map_location="cpu", weights_only=True)
        if not isinstance(state, dict):
            raise ValueError(f"{path}: not a state dict (got {type(state).__name__})")
        trunk = {k: v for k, v in state.items() if not k.startswith("fc.")}
        own = {k: v for k, v in self.state_dict().items() if not k.startswith("fc.")}
        # BatchNorm's num_batches_tracked is bookkeeping that older files lack; not a weight.
        missing = sorted(k for k in set(own) - set(trunk) if not k.endswith("num_batches_tracked"))
        unexpected = sorted(set(trunk) - set(own))
        if missing or unexpected:
            raise ValueError(
                f"{path}: not a torchvision ResNet-18 file; missing keys {missing[:5]}, "
                f"unexpected keys {unexpected[:5]}"
            )
        for key, value in trunk.items():
            if not isinstance(value, torch.Tensor) or value.shape != own[key].shape:
                raise ValueError(
                    f"{path}: key {key} has shape {getattr(value, 'shape', None)}, "
                    f"expected {tuple(own[key].shape)}"
                )
        self.load_state_dict(trunk, strict=False)
