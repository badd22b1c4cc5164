"""torchvision's ResNet-18 ImageNet file as torchvision lays it out, written from its published
layer table (He et al. 2016, torchvision.models.resnet18), not from our model: the keys and
shapes a user's ``resnet18-*.pth`` holds, with seeded values in place of the trained ones."""

from __future__ import annotations

import torch

PARAMETERS = 11_689_512
"""torchvision's documented parameter count of resnet18 (weights and biases, not the BatchNorm
buffers)."""


def _batch_norm(prefix: str, channels: int) -> dict[str, tuple[int, ...]]:
    shapes: dict[str, tuple[int, ...]] = {
        f"{prefix}.{name}": (channels,)
        for name in ("weight", "bias", "running_mean", "running_var")
    }
    return {**shapes, f"{prefix}.num_batches_tracked": ()}


def _stage(layer: int, inputs: int, channels: int) -> dict[str, tuple[int, ...]]:
    """Two basic blocks; the first of stages 2-4 halves the resolution and has a 1x1 shortcut."""
    shapes: dict[str, tuple[int, ...]] = {}
    for block in (0, 1):
        prefix = f"layer{layer}.{block}"
        first_in = inputs if block == 0 else channels
        shapes[f"{prefix}.conv1.weight"] = (channels, first_in, 3, 3)
        shapes |= _batch_norm(f"{prefix}.bn1", channels)
        shapes[f"{prefix}.conv2.weight"] = (channels, channels, 3, 3)
        shapes |= _batch_norm(f"{prefix}.bn2", channels)
        if block == 0 and inputs != channels:
            shapes[f"{prefix}.downsample.0.weight"] = (channels, inputs, 1, 1)
            shapes |= _batch_norm(f"{prefix}.downsample.1", channels)
    return shapes


SHAPES: dict[str, tuple[int, ...]] = {
    "conv1.weight": (64, 3, 7, 7),
    **_batch_norm("bn1", 64),
    **_stage(1, 64, 64),
    **_stage(2, 64, 128),
    **_stage(3, 128, 256),
    **_stage(4, 256, 512),
    "fc.weight": (1000, 512),
    "fc.bias": (1000,),
}


def torchvision_resnet18_state(seed: int = 0) -> dict[str, torch.Tensor]:
    """A state dict in torchvision's layout, every tensor seeded (batch counts as int64)."""
    generator = torch.Generator().manual_seed(seed)
    state = {}
    for key, shape in SHAPES.items():
        if key.endswith("num_batches_tracked"):
            state[key] = torch.tensor(100, dtype=torch.int64)
        else:
            state[key] = torch.rand(shape, generator=generator) + 0.5  # positive: valid variances
    return state
