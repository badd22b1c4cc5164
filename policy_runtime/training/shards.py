"""The on-disk dataset: one shard per bag, written as it streams, read by memory mapping.

A shard is a folder of three files, so that a bag of any length is written without holding it in
memory and a training run reads one sample without loading the rest:

- ``voxels.i16``: the occupied-cell indices ``(M, 3)`` int16 of every sample, concatenated;
- ``images.bin``: the camera frames' compressed bytes (JPEG/PNG as recorded), concatenated;
- ``samples.npz``: per-sample offsets into both files and the labels (stamps, the image's time
  offset, waypoints, goal, action).

A shard is written under a ``.partial`` name and renamed when complete, so a crash never leaves
something that looks like a finished shard. The dataset's ``manifest.json`` lists the shards with
the sha256 of each file; its own sha256 is the dataset's identity, recorded in checkpoints.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

MANIFEST = "manifest.json"
FORMAT = "navstudy-demonstrations/1"
_VOXELS = "voxels.i16"
_IMAGES = "images.bin"
_SAMPLES = "samples.npz"
SHARD_FILES = (_VOXELS, _IMAGES, _SAMPLES)


@dataclass(frozen=True)
class Sample:
    """One demonstration: what the robot perceived at ``stamp`` and what the demonstrator did."""

    stamp: float
    image_dt: float  # image stamp minus scan stamp, seconds
    voxel_indices: np.ndarray  # (M, 3) int16
    image: bytes  # compressed, as recorded
    waypoints: np.ndarray  # (K, 2) robot frame, metres
    goal: np.ndarray  # (2,) robot frame, metres
    action: np.ndarray  # (2,) v m/s, omega rad/s


class ShardWriter:
    """Appends samples of one bag to a shard folder; :meth:`commit` makes it visible."""

    def __init__(self, folder: Path, waypoint_count: int) -> None:
        self.folder = folder
        self.waypoint_count = waypoint_count
        self.partial = folder.with_name(folder.name + ".partial")
        shutil.rmtree(self.partial, ignore_errors=True)
        self.partial.mkdir(parents=True)
        self._voxels: BinaryIO = open(self.partial / _VOXELS, "wb")  # noqa: SIM115 - closed in commit/abort
        self._images: BinaryIO = open(self.partial / _IMAGES, "wb")  # noqa: SIM115
        self._columns: dict[str, list[Any]] = {
            key: [] for key in ("stamp", "image_dt", "waypoints", "goal", "action")
        }
        self._voxel_offsets = [0]
        self._image_offsets = [0]

    def __len__(self) -> int:
        return len(self._columns["stamp"])

    def append(self, sample: Sample) -> None:
        cells = np.ascontiguousarray(sample.voxel_indices, dtype="<i2").reshape(-1, 3)
        self._voxels.write(cells.tobytes())
        self._images.write(sample.image)
        self._voxel_offsets.append(self._voxel_offsets[-1] + len(cells))
        self._image_offsets.append(self._image_offsets[-1] + len(sample.image))
        for key in self._columns:
            self._columns[key].append(getattr(sample, key))

    def commit(self) -> dict[str, str]:
        """Finish the shard, move it into place, return the sha256 of each of its files."""
        self._close()
        np.savez(
            self.partial / _SAMPLES,
            stamp=np.asarray(self._columns["stamp"], dtype=np.float64),
            image_dt=np.asarray(self._columns["image_dt"], dtype=np.float64),
            waypoints=np.asarray(self._columns["waypoints"], dtype=np.float32).reshape(
                -1, self.waypoint_count, 2
            ),
            goal=np.asarray(self._columns["goal"], dtype=np.float32).reshape(-1, 2),
            action=np.asarray(self._columns["action"], dtype=np.float32).reshape(-1, 2),
            voxel_offsets=np.asarray(self._voxel_offsets, dtype=np.int64),
            image_offsets=np.asarray(self._image_offsets, dtype=np.int64),
        )
        shutil.rmtree(self.folder, ignore_errors=True)
        self.partial.rename(self.folder)
        return {name: sha256_file(self.folder / name) for name in SHARD_FILES}

    def abort(self) -> None:
        self._close()
        shutil.rmtree(self.partial, ignore_errors=True)

    def _close(self) -> None:
        self._voxels.close()
        self._images.close()


class Shard:
    """Read access to one committed shard; files are memory-mapped, samples decoded on demand."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.name = folder.name
        with np.load(folder / _SAMPLES) as arrays:
            self.arrays = {key: arrays[key] for key in arrays.files}
        self._voxels = _memmap(folder / _VOXELS, np.dtype("<i2"))
        self._images = _memmap(folder / _IMAGES, np.dtype(np.uint8))

    def __len__(self) -> int:
        return len(self.arrays["stamp"])

    @property
    def waypoints(self) -> np.ndarray:
        return self.arrays["waypoints"]

    @property
    def goal(self) -> np.ndarray:
        return self.arrays["goal"]

    @property
    def action(self) -> np.ndarray:
        return self.arrays["action"]

    def voxel_indices(self, index: int) -> np.ndarray:
        start, stop = self.arrays["voxel_offsets"][index : index + 2]
        return np.asarray(self._voxels[3 * start : 3 * stop]).reshape(-1, 3)

    def image(self, index: int) -> bytes:
        start, stop = self.arrays["image_offsets"][index : index + 2]
        return self._images[start:stop].tobytes()

    def sample(self, index: int) -> Sample:
        return Sample(
            stamp=float(self.arrays["stamp"][index]),
            image_dt=float(self.arrays["image_dt"][index]),
            voxel_indices=self.voxel_indices(index),
            image=self.image(index),
            waypoints=self.waypoints[index],
            goal=self.goal[index],
            action=self.action[index],
        )

    def __iter__(self) -> Iterator[Sample]:
        return (self.sample(i) for i in range(len(self)))


def _memmap(path: Path, dtype: np.dtype) -> np.ndarray:
    # np.memmap refuses empty files; a shard of a bag with no kept sample is still valid.
    if path.stat().st_size == 0:
        return np.zeros(0, dtype=dtype)
    return np.memmap(path, dtype=dtype, mode="r")


class Dataset:
    """A built dataset folder: its manifest and its shards, in the manifest's order."""

    def __init__(self, folder: Path | str) -> None:
        self.folder = Path(folder)
        path = self.folder / MANIFEST
        try:
            raw = path.read_bytes()
            self.manifest: dict[str, Any] = json.loads(raw)
        except (OSError, ValueError) as exc:
            raise DatasetError(f"{path}: not a readable dataset manifest ({exc})") from exc
        if self.manifest.get("format") != FORMAT:
            raise DatasetError(f"{path}: format is {self.manifest.get('format')!r}, not {FORMAT!r}")
        self.sha256 = hashlib.sha256(raw).hexdigest()
        self.shards = {
            entry["name"]: Shard(self.folder / entry["shard"])
            for entry in self.manifest["bags"]
            if entry["status"] == "ok"
        }

    def verify(self) -> None:
        """Check every shard file against the manifest's sha256 (a copied dataset, a bad disk)."""
        for entry in self.manifest["bags"]:
            for name, digest in entry.get("sha256", {}).items():
                path = self.folder / entry["shard"] / name
                if sha256_file(path) != digest:
                    raise DatasetError(f"{path}: sha256 differs from the manifest")


class DatasetError(ValueError):
    """A dataset folder that cannot be used: missing or foreign manifest, damaged shard."""


def unique_name(base: str, taken: set[str]) -> str:
    """``base``, else ``base-2``, ``base-3``, ...: the first not in ``taken``, which it joins."""
    name, number = base, 2
    while name in taken:
        name, number = f"{base}-{number}", number + 1
    taken.add(name)
    return name


def sha256_file(path: Path) -> str:
    with open(path, "rb") as handle:
        return hashlib.file_digest(handle, "sha256").hexdigest()


def write_manifest(folder: Path, manifest: dict[str, Any]) -> str:
    """Write ``manifest.json`` (atomically) and return its sha256, the dataset's identity."""
    data = (json.dumps(manifest, indent=2, sort_keys=True) + "\n").encode()
    temporary = folder / (MANIFEST + ".partial")
    temporary.write_bytes(data)
    temporary.replace(folder / MANIFEST)
    return hashlib.sha256(data).hexdigest()
