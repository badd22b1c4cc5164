"""Where the LiDAR and the camera sit on the robot: found per bag, recorded, checked at run time.

A dataset stores voxels in the robot's base frame, so every scan is moved by its LiDAR-to-base
transform before the crop. That transform comes, for each bag, from

* the options (``--lidar-extrinsics X Y Z ROLL PITCH YAW``, or ``--lidar-offset X Y Z`` for a
  translation alone; ``--camera-extrinsics`` likewise), which **win** when given: they are what
  the person building the dataset asserted, and a wrong or partial ``/tf_static`` in a recorded
  bag is common; or else
* the bag's ``/tf_static``: the static transforms chained from ``--base-frame`` to the scan's
  ``header.frame_id`` (and to the camera frame's).

A bag with neither is skipped, with the option to give named in the reason: identity would crop
away everything below the LiDAR (the crop is z in [0, 2.5) m of the base frame) and train on it
without a word. The manifest records per bag what was used, its source, the frame ids, and, when
options and ``/tf_static`` both spoke, what ``/tf_static`` said and whether the two differ.
:func:`trained_extrinsics` condenses that into the record a checkpoint keeps, and
:func:`mount_mismatch` is how the runtime compares its configured mount with it.

Pure numpy (no torch, no bag reading): :mod:`policy_runtime.training.demonstrations` reads the
frames and ``/tf_static`` messages, this module does the maths on them.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from policy_runtime.transforms import difference, inverse, quaternion_matrix, rigid_transform

TF_STATIC_TOPIC = "/tf_static"
DEFAULT_BASE_FRAME = "base_link"
"""The robot base's tf frame in SCAND's bags and the simulator's (``--base-frame`` changes it)."""
Source = Literal["options", "tf_static"]
SAME_M = 1e-6
SAME_RAD = 1e-6
"""Options and ``/tf_static`` closer than this are "the same" (float noise of a recorded tf)."""


def frame_name(frame_id: str) -> str:
    """A tf frame id without ROS 1's optional leading ``/`` (``/base_link`` is ``base_link``)."""
    return frame_id.lstrip("/")


@dataclass(frozen=True)
class StaticFrames:
    """A bag's static transforms: child frame -> (parent frame, parent-from-child 4x4)."""

    edges: dict[str, tuple[str, np.ndarray]] = field(default_factory=dict)

    def to_base(self, frame: str, base: str) -> np.ndarray | None:
        """The ``frame``-to-``base`` transform chained through the tree, or None when the two are
        not connected. Either may lie above the other, or both below a common ancestor."""
        ancestors = self._chain(frame)
        for ancestor, base_in_ancestor in self._chain(base).items():
            if ancestor in ancestors:
                return inverse(base_in_ancestor) @ ancestors[ancestor]
        return None

    def _chain(self, frame: str) -> dict[str, np.ndarray]:
        """Every ancestor of ``frame`` (itself included) -> the frame-to-ancestor transform; a
        cycle in a damaged tf tree ends the walk rather than looping."""
        chain = {frame: np.eye(4)}
        current, transform = frame, np.eye(4)
        while current in self.edges:
            parent, parent_from_child = self.edges[current]
            if parent in chain:
                break
            transform = parent_from_child @ transform
            chain[parent] = transform
            current = parent
        return chain


def static_frames(messages: Iterable[Any]) -> StaticFrames:
    """The tree of ``tf2_msgs/TFMessage`` messages (ROS 1 or ROS 2, as rosbags deserializes
    them), later messages replacing earlier ones for the same child frame."""
    edges: dict[str, tuple[str, np.ndarray]] = {}
    for message in messages:
        for stamped in message.transforms:
            t, q = stamped.transform.translation, stamped.transform.rotation
            rotation = quaternion_matrix(float(q.x), float(q.y), float(q.z), float(q.w))
            matrix = rigid_transform(rotation, (float(t.x), float(t.y), float(t.z)))
            edges[frame_name(stamped.child_frame_id)] = (
                frame_name(stamped.header.frame_id),
                matrix,
            )
    return StaticFrames(edges)


@dataclass(frozen=True)
class SensorExtrinsics:
    """One sensor's sensor-to-base transform as used for a bag, and where it came from."""

    frame_id: str | None
    to_base: np.ndarray | None
    source: Source | None
    tf_static: np.ndarray | None = None

    @property
    def differs_from_tf_static(self) -> bool | None:
        """Whether options overrode a different ``/tf_static`` (None unless both spoke)."""
        if self.source != "options" or self.tf_static is None or self.to_base is None:
            return None
        metres, radians = difference(self.to_base, self.tf_static)
        return metres > SAME_M or radians > SAME_RAD

    def to_json(self) -> dict[str, Any]:
        return {
            "frame_id": self.frame_id,
            "to_base": _plain(self.to_base),
            "source": self.source,
            "tf_static": _plain(self.tf_static),
            "differs_from_tf_static": self.differs_from_tf_static,
        }


def resolve(
    frame_id: str | None, base_frame: str, frames: StaticFrames, option: np.ndarray | None
) -> SensorExtrinsics:
    """The sensor's transform: the option when given, else ``/tf_static``'s, else none."""
    found = None if frame_id is None else frames.to_base(frame_name(frame_id), base_frame)
    if option is not None:
        return SensorExtrinsics(frame_id, np.asarray(option, dtype=np.float64), "options", found)
    if found is not None:
        return SensorExtrinsics(frame_id, found, "tf_static")
    return SensorExtrinsics(frame_id, None, None)


@dataclass(frozen=True)
class BagExtrinsics:
    """What one bag's samples were built with: the manifest's per-bag ``"extrinsics"``."""

    base_frame: str
    lidar: SensorExtrinsics
    camera: SensorExtrinsics

    def to_json(self) -> dict[str, Any]:
        return {
            "base_frame": self.base_frame,
            "lidar": self.lidar.to_json(),
            "camera": self.camera.to_json(),
        }


def missing_lidar_reason(bag_extrinsics: BagExtrinsics, has_tf_static: bool) -> str:
    """Why a bag without a LiDAR-to-base transform is skipped, and the options that fix it."""
    frame = bag_extrinsics.lidar.frame_id
    where = (
        f"{TF_STATIC_TOPIC} has no chain from {bag_extrinsics.base_frame!r} to the scans' frame "
        f"{frame!r}"
        if has_tf_static
        else f"the bag has no {TF_STATIC_TOPIC}"
    )
    return (
        f"no LiDAR-to-base extrinsics: {where}; give --lidar-extrinsics X Y Z ROLL PITCH YAW "
        "(or --lidar-offset X Y Z), or --base-frame when the base frame is named otherwise"
    )


def trained_extrinsics(manifest: Mapping[str, Any], bags: Sequence[str]) -> dict[str, Any]:
    """The record a checkpoint keeps of the LiDAR mounts its training bags were built with.

    ``{"mounts": [{"lidar_to_base": 4x4, "base_frame": str, "bags": [names]}, ...]}``, one entry
    per distinct transform, in the order the bags are named. A bag of a manifest from before
    extrinsics were recorded counts with the build's ``--lidar-offset`` (its ``extraction``), or
    identity, which is what it was built with. Raises ValueError for a bag the manifest does not
    hold as used.
    """
    entries = {entry["name"]: entry for entry in manifest["bags"] if entry["status"] == "ok"}
    mounts: dict[tuple[tuple[float, ...], str], list[str]] = {}
    for name in bags:
        if name not in entries:
            raise ValueError(f"trained_extrinsics: bag {name!r} is not a used bag of the manifest")
        matrix, base = _bag_mount(manifest, entries[name])
        key = (tuple(np.round(matrix, 12).ravel().tolist()), base)
        mounts.setdefault(key, []).append(name)
    return {
        "mounts": [
            {"lidar_to_base": _plain(np.reshape(key[0], (4, 4))), "base_frame": key[1], "bags": b}
            for key, b in mounts.items()
        ]
    }


def _bag_mount(manifest: Mapping[str, Any], entry: Mapping[str, Any]) -> tuple[np.ndarray, str]:
    recorded = entry.get("extrinsics")
    if recorded is not None:
        return np.asarray(recorded["lidar"]["to_base"], dtype=np.float64), recorded["base_frame"]
    older = manifest.get("extraction", {}).get("extrinsics")
    matrix = np.eye(4) if older is None else np.asarray(older, dtype=np.float64)
    return matrix, DEFAULT_BASE_FRAME


def record_mounts(record: Mapping[str, Any]) -> list[np.ndarray]:
    """The LiDAR-to-base transforms of a :func:`trained_extrinsics` record, checked."""
    try:
        mounts = [np.asarray(m["lidar_to_base"], dtype=np.float64) for m in record["mounts"]]
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"checkpoint extrinsics record is malformed: {exc!r}") from exc
    if not mounts or any(m.shape != (4, 4) or not np.all(np.isfinite(m)) for m in mounts):
        raise ValueError("checkpoint extrinsics record is malformed: needs finite 4x4 mounts")
    return mounts


def mount_mismatch(
    configured: np.ndarray,
    record: Mapping[str, Any] | None,
    tolerance_m: float,
    tolerance_rad: float,
) -> str | None:
    """Why the runtime's LiDAR mount does not fit a checkpoint's, or None when it does.

    It fits when it lies within both tolerances of one of the mounts the policy was trained
    with (a policy trained on two robots serves either); a checkpoint without a record (trained
    before records were kept) fits. Raises ValueError for a malformed record.
    """
    if record is None:
        return None
    gaps = [difference(configured, mount) for mount in record_mounts(record)]
    if any(m <= tolerance_m and r <= tolerance_rad for m, r in gaps):
        return None
    metres, radians = min(
        gaps, key=lambda g: g[0] / max(tolerance_m, 1e-9) + g[1] / max(tolerance_rad, 1e-9)
    )
    return (
        f"the configured LiDAR mount (lidar.translation_m, lidar.rpy_rad) is {metres:.3f} m and "
        f"{radians:.4f} rad from the nearest mount the checkpoint was trained with (tolerance "
        f"{tolerance_m} m, {tolerance_rad} rad): configure the robot's real mount, or set "
        "allow_extrinsics_mismatch: true on the planner"
    )


def _plain(matrix: np.ndarray | None) -> list[list[float]] | None:
    """A 4x4 as JSON lists of floats (None stays None)."""
    return None if matrix is None else np.asarray(matrix, dtype=np.float64).tolist()
