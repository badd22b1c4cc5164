"""Shards to model-ready batches: the same expansion and preprocessing as the runtime.

Voxel indices are expanded with ``dense_from_indices`` and frames go through ``preprocess_image``,
the functions the runtime uses on live data, so that a policy is trained on exactly what it will
see. Only the modalities the policy uses are decoded (a LiDAR-only run never decodes a JPEG). A
sample with history N holds the N consecutive samples of its own bag ending at it, oldest first;
the first N - 1 samples of a bag have no full history and are not targets.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import torch

from policy_runtime.perception import ImageSpec, VoxelSpec, dense_from_indices, preprocess_image
from policy_runtime.training.augment import Augmentation, augmented
from policy_runtime.training.shards import Shard


@dataclass(frozen=True)
class Batch:
    """Model inputs and targets of B samples; ``bags`` names each sample's bag."""

    voxels: torch.Tensor | None  # (B, N, X, Y, Z) bool
    image: torch.Tensor | None  # (B, N, 3, S, S) float
    goal: torch.Tensor  # (B, 2)
    waypoints: torch.Tensor  # (B, K, 2)
    action: torch.Tensor  # (B, 2)
    bags: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.bags)

    def pin_memory(self) -> Batch:
        """The batch in page-locked memory (what the loader's ``pin_memory`` calls)."""

        def pin(tensor: torch.Tensor | None) -> torch.Tensor | None:
            return None if tensor is None else tensor.pin_memory()

        return replace(
            self,
            voxels=pin(self.voxels),
            image=pin(self.image),
            goal=self.goal.pin_memory(),
            waypoints=self.waypoints.pin_memory(),
            action=self.action.pin_memory(),
        )

    def to(self, device: torch.device) -> Batch:
        def move(tensor: torch.Tensor | None) -> torch.Tensor | None:
            return None if tensor is None else tensor.to(device, non_blocking=True)

        return Batch(
            voxels=move(self.voxels),
            image=move(self.image),
            goal=self.goal.to(device),
            waypoints=self.waypoints.to(device),
            action=self.action.to(device),
            bags=self.bags,
        )


class DemonstrationSamples(torch.utils.data.Dataset):
    """The targets of some bags' shards, as (bag, sample) pairs in bag then time order."""

    def __init__(
        self,
        shards: Sequence[Shard],
        *,
        lidar: bool,
        image: bool,
        history: int,
        voxel_spec: VoxelSpec,
        image_spec: ImageSpec,
        augmentation: Augmentation | None = None,
    ) -> None:
        """The specs are the policy's own (a checkpoint's), never assumed defaults;
        ``augmentation`` applies to every sample read (the training samples only)."""
        if augmentation is not None:
            augmentation.checks(voxel_spec)
        self.augmentation = (
            augmentation if augmentation is not None and augmentation.active else None
        )
        self.epoch = 0
        self.shards = list(shards)
        self.lidar, self.image, self.history = lidar, image, history
        self.voxel_spec, self.image_spec = voxel_spec, image_spec
        self.index = [
            (bag, sample)
            for bag, shard in enumerate(self.shards)
            for sample in range(history - 1, len(shard))
        ]

    def __len__(self) -> int:
        return len(self.index)

    def set_epoch(self, epoch: int) -> None:
        """The epoch the augmentation draws for (set before each epoch's loader starts)."""
        self.epoch = epoch

    def __getitem__(self, item: int) -> dict[str, object]:
        bag, sample = self.index[item]
        shard = self.shards[bag]
        frames = range(sample - self.history + 1, sample + 1)
        entry: dict[str, object] = {
            "bag": shard.name,
            "goal": torch.from_numpy(np.asarray(shard.goal[sample], dtype=np.float32)),
            "waypoints": torch.from_numpy(np.asarray(shard.waypoints[sample], dtype=np.float32)),
            "action": torch.from_numpy(np.asarray(shard.action[sample], dtype=np.float32)),
        }
        if self.lidar:
            entry["voxels"] = torch.stack(
                [
                    torch.as_tensor(dense_from_indices(shard.voxel_indices(i), self.voxel_spec))
                    for i in frames
                ]
            )
        if self.image:
            entry["image"] = torch.stack(
                [preprocess_image(shard.image(i), spec=self.image_spec) for i in frames]
            )
        if self.augmentation is not None:
            generator = self.augmentation.generator(self.epoch, item)
            return augmented(entry, self.augmentation, generator, voxel_spec=self.voxel_spec)
        return entry

    def bag_subsets(self) -> Iterator[tuple[str, list[int]]]:
        """(bag name, the items of that bag), for per-bag losses."""
        for bag, shard in enumerate(self.shards):
            yield shard.name, [i for i, (b, _s) in enumerate(self.index) if b == bag]


def collate(entries: list[dict[str, Any]]) -> Batch:
    def stack(key: str) -> torch.Tensor:
        return torch.stack([entry[key] for entry in entries])

    def stack_if_present(key: str) -> torch.Tensor | None:
        """A modality's tensors, or None for a dataset of the other modality only."""
        return stack(key) if key in entries[0] else None

    return Batch(
        voxels=stack_if_present("voxels"),
        image=stack_if_present("image"),
        goal=stack("goal"),
        waypoints=stack("waypoints"),
        action=stack("action"),
        bags=tuple(str(entry["bag"]) for entry in entries),
    )


def loader(
    samples: torch.utils.data.Dataset,
    batch_size: int,
    *,
    shuffle_seed: int | None = None,
    items: Sequence[int] | None = None,
    workers: int = 0,
    pin_memory: bool = False,
) -> torch.utils.data.DataLoader:
    """Batches in a fixed order, or shuffled across all bags by a generator seeded with
    ``shuffle_seed`` (the same seed, the same order: that is what makes a resumed run equal an
    uninterrupted one). ``items`` restricts to a subset (one bag's samples). ``workers``
    processes decode the samples (their order stays the sampler's); ``pin_memory`` pins each
    batch so that its copy to a GPU is asynchronous."""
    subset = samples if items is None else torch.utils.data.Subset(samples, list(items))
    generator = None
    if shuffle_seed is not None:
        generator = torch.Generator().manual_seed(shuffle_seed)
    return torch.utils.data.DataLoader(
        subset,
        batch_size=batch_size,
        shuffle=shuffle_seed is not None,
        generator=generator,
        collate_fn=collate,
        num_workers=workers,
        pin_memory=pin_memory,
    )
