"""3D CNN over the binary voxel grid (VoxNet-style, Maturana & Scherer 2015), built to be cheap.

The reference implementation convolved the full-resolution grid without strides and flattened
158,400 features into a 162-million-parameter matrix (the README compares the two encoders'
timings). Here the grid is reduced early instead: a 4x4x4 stride-4 "patch" convolution turns
each 20 cm cube of 64 binary cells into learned features (the occupancy is sparse, so little is
lost), two stride-2 3x3x3 convolutions with BatchNorm follow, a 1x1x1 convolution narrows the
channels, and the small remaining grid (10 x 8 x 4 for the paper's 160 x 120 x 50) is
flattened, keeping where things are, into one linear projection.
"""

from __future__ import annotations

import torch
from torch import nn


def _conv_bn_relu(cin: int, cout: int, kernel: int, stride: int, padding: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv3d(cin, cout, kernel, stride, padding, bias=False),
        nn.BatchNorm3d(cout),
        nn.ReLU(inplace=True),
    )


def _reduced(size: int, kernel: int, stride: int, padding: int) -> int:
    return (size + 2 * padding - kernel) // stride + 1


class VoxelEncoder(nn.Module):
    """``(B, X, Y, Z)`` occupancy (bool or float) to ``(B, out_features)`` embeddings."""

    PATCH = 4

    def __init__(
        self,
        grid_shape: tuple[int, int, int],
        channels: tuple[int, int, int],
        reduced_channels: int,
        out_features: int,
    ) -> None:
        super().__init__()
        self.grid_shape = tuple(grid_shape)
        c1, c2, c3 = channels
        # Padding 1 on the patch stem keeps the grid's edge cells inside a patch (50 -> 13 in z).
        self.stem = _conv_bn_relu(1, c1, self.PATCH, self.PATCH, 1)
        self.down1 = _conv_bn_relu(c1, c2, 3, 2, 1)
        self.down2 = _conv_bn_relu(c2, c3, 3, 2, 1)
        self.reduce = _conv_bn_relu(c3, reduced_channels, 1, 1, 0)
        cells = 1
        for size in self.grid_shape:
            size = _reduced(size, self.PATCH, self.PATCH, 1)
            size = _reduced(_reduced(size, 3, 2, 1), 3, 2, 1)
            if size < 1:
                raise ValueError(f"voxel grid {self.grid_shape} is too small for the 3D CNN")
            cells *= size
        self.project = nn.Sequential(
            nn.Flatten(), nn.Linear(reduced_channels * cells, out_features), nn.ReLU(inplace=True)
        )

    def forward(self, voxels: torch.Tensor) -> torch.Tensor:
        if tuple(voxels.shape[1:]) != self.grid_shape:
            raise ValueError(
                f"voxels must have shape (B, {', '.join(map(str, self.grid_shape))}), "
                f"got {tuple(voxels.shape)}"
            )
        x = voxels.to(dtype=next(self.stem.parameters()).dtype).unsqueeze(1)
        x = self.reduce(self.down2(self.down1(self.stem(x))))
        return self.project(x)
