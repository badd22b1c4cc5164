"""Extrinsic-noise augmentation: occupied cells moved by one seeded random rigid transform and
voxelised again with the sample's own grid.

The samples are hand-made occupancy grids (real torch tensors through the real voxeliser), with
single cells far from the crop's edges, so that where a cell goes has a closed form.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from policy_runtime.perception import VoxelSpec
from policy_runtime.training.augment import Augmentation, augmented, mount_error, moved_voxels
from policy_runtime.transforms import pose_matrix

SPEC = VoxelSpec()


def sample(*cells: tuple[int, int, int], frames: int = 1) -> dict[str, torch.Tensor]:
    voxels = torch.zeros((frames, *SPEC.shape), dtype=torch.bool)
    for x, y, z in cells:
        voxels[:, x, y, z] = True
    return {"voxels": voxels, "goal": torch.tensor([2.5, 0.0])}


def occupied(voxels: torch.Tensor) -> list[list[int]]:
    return voxels.nonzero().tolist()


def test_zero_noise_and_the_identity_transform_change_nothing() -> None:
    entry = sample((80, 60, 25), (3, 7, 40), (159, 119, 49), (0, 0, 0), frames=2)
    assert not Augmentation().active and Augmentation(extrinsic_noise_rad=0.01).active
    same = augmented(entry, Augmentation(), torch.Generator().manual_seed(0), voxel_spec=SPEC)
    assert torch.equal(same["voxels"], entry["voxels"])
    # re-voxelising the cell centres is exact, corners of the grid included
    assert torch.equal(moved_voxels(entry["voxels"], SPEC, np.eye(4)), entry["voxels"])


def test_a_translation_moves_cells_by_whole_cells_and_drops_those_leaving_the_crop() -> None:
    entry = sample((80, 60, 25), (159, 60, 25))
    moved = moved_voxels(entry["voxels"], SPEC, pose_matrix((0.1, -0.05, 0.0)))
    assert occupied(moved) == [[0, 82, 59, 25]]  # +2 cells in x, -1 in y; x = 161 is gone


def test_the_moved_cell_is_where_the_drawn_transform_puts_its_centre() -> None:
    noise = Augmentation(extrinsic_noise_m=0.05, extrinsic_noise_rad=0.01)
    entry = sample((100, 30, 20))
    out = augmented(entry, noise, torch.Generator().manual_seed(11), voxel_spec=SPEC)
    replay = torch.Generator().manual_seed(11)
    torch.rand(3, generator=replay)  # the draws every sample makes first
    error = mount_error(noise, replay)
    centre = (np.array([100, 30, 20]) + 0.5) * SPEC.cell + np.array(SPEC.lower)
    moved = error[:3, :3] @ centre + error[:3, 3]
    expected = np.floor((moved - np.array(SPEC.lower)) / SPEC.cell).astype(int)
    assert occupied(out["voxels"]) == [[0, *expected.tolist()]]


NEAR = VoxelSpec(lower=(6.0, -1.0, 0.5), upper=(8.0, 1.0, 2.0))
"""A small crop 6-8 m ahead (40 x 40 x 30 cells), so that hundreds of draws take no time."""
CENTRE = (20, 20, 15)
"""Its middle cell, centred at (7.025, 0.025, 1.275) m."""


def _displacements(noise: Augmentation, count: int) -> np.ndarray:
    moves = []
    for item in range(count):
        grid = torch.zeros((1, *NEAR.shape), dtype=torch.bool)
        grid[(0, *CENTRE)] = True
        out = augmented({"voxels": grid}, noise, noise.generator(0, item), voxel_spec=NEAR)
        (where,) = occupied(out["voxels"])
        moves.append(np.subtract(where[1:], CENTRE))
    return np.asarray(moves, dtype=np.float64)


def test_noise_moves_cells_by_about_its_standard_deviation() -> None:
    # 0.1 m on each axis is 2 cells: the cell offsets' spread is about sqrt(2^2 + 1/12)
    shifts = _displacements(Augmentation(extrinsic_noise_m=0.1, seed=1), 300)
    assert np.all((shifts.std(axis=0) > 1.7) & (shifts.std(axis=0) < 2.4))
    assert np.all(np.abs(shifts.mean(axis=0)) < 0.4)
    # 0.02 rad of yaw and pitch at 7 m ahead is 0.14 m (2.8 cells) sideways and up; along x only
    # the pitch of the cell's 1.3 m height counts, 0.026 m (half a cell)
    turns = _displacements(Augmentation(extrinsic_noise_rad=0.02, seed=2), 300)
    spread = turns.std(axis=0)
    assert 2.3 < spread[1] < 3.3 and 2.3 < spread[2] < 3.3 and 0.3 < spread[0] < 0.9


def test_noise_is_seeded_per_sample_and_the_same_for_every_frame() -> None:
    noise = Augmentation(extrinsic_noise_m=0.1, extrinsic_noise_rad=0.02, seed=5)
    entry = sample((80, 60, 25), (40, 20, 10), frames=3)
    first = augmented(entry, noise, noise.generator(3, 7), voxel_spec=SPEC)
    again = augmented(entry, noise, noise.generator(3, 7), voxel_spec=SPEC)
    other = augmented(entry, noise, noise.generator(3, 8), voxel_spec=SPEC)
    assert torch.equal(first["voxels"], again["voxels"])
    assert not torch.equal(first["voxels"], other["voxels"])
    assert all(torch.equal(first["voxels"][0], frame) for frame in first["voxels"])
    assert torch.equal(first["goal"], entry["goal"])  # labels are untouched
    assert torch.equal(entry["voxels"], sample((80, 60, 25), (40, 20, 10), frames=3)["voxels"])


def test_noise_settings_are_validated() -> None:
    for field, value in [
        ("extrinsic_noise_m", -0.01),
        ("extrinsic_noise_m", 2.0),
        ("extrinsic_noise_rad", math.nan),
        ("extrinsic_noise_rad", 1.0),
    ]:
        with pytest.raises(ValueError, match=field):
            Augmentation(**{field: value})
    with pytest.raises(ValueError, match="voxel_spec"):
        augmented(sample((1, 1, 1)), Augmentation(extrinsic_noise_m=0.01), torch.Generator())
