"""One bag (ROS 1 or ROS 2, read by ``rosbags``) to the demonstration samples it holds.

Two passes over the bag, so that memory stays bounded for bags of any length: the first reads the
small streams (odometry, joystick or cmd_vel) and the *stamps* of scans and camera frames and
decides every sample and its labels; the second streams the scans and frames again and turns only
the chosen ones into voxel indices and image bytes. A sample is dropped, and counted by reason,
when its scan has no camera frame within ``max_dt``, lies outside the odometry, has less than a
minimum of path ahead, has no action in force, or a message of it is malformed; an error that
makes the bag itself unreadable raises :class:`BagError` so that the caller skips the bag.

Before either pass the bag's extrinsics are settled (:mod:`~policy_runtime.training.extrinsics`:
the options, else ``/tf_static`` from the base frame to the scans' and frames' ``frame_id``); a bag
with no LiDAR-to-base transform from either raises :class:`BagError` naming the option to give.
"""

from __future__ import annotations

import io
from collections import Counter, deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from PIL import Image as PILImage
from rosbags.highlevel import AnyReader

from policy_runtime.rosmsg import from_time, quaternion_yaw
from policy_runtime.training.extrinsics import (
    DEFAULT_BASE_FRAME,
    TF_STATIC_TOPIC,
    BagExtrinsics,
    missing_lidar_reason,
    resolve,
    static_frames,
)
from policy_runtime.training.labels import PlanSpec, Trajectory, latest_before, nearest_within
from policy_runtime.training.profiles import TopicProfile
from policy_runtime.training.shards import Sample

if TYPE_CHECKING:
    from policy_runtime.perception import VoxelSpec

Progress = Callable[[int], None]
# What deserializing or reading a damaged message raises; such a message is counted and skipped.
_MALFORMED = (ValueError, AttributeError, IndexError, TypeError, KeyError, AssertionError)


class BagError(RuntimeError):
    """A bag that cannot be used at all: unreadable, truncated, or missing a needed topic."""


PAPER_EVERY = 2
"""The paper kept every second synchronized scan: samples at about 5 Hz from a 10 Hz LiDAR.
Neighbouring 10 Hz scans are nearly the same input, so the default follows the paper."""


@dataclass(frozen=True)
class ExtractionSpec:
    """Everything besides the topics that decides which samples a bag yields, and their labels."""

    plan: PlanSpec = field(default_factory=PlanSpec)
    max_dt: float = 0.05  # scan-to-frame pairing bound, seconds (the paper's synchronizer slop)
    max_action_age: float = 1.0  # a command older than this is no longer in force, seconds
    time_source: str = "header"  # "header": message stamps (bag time where absent); "bag"
    extrinsics: tuple[tuple[float, ...], ...] | None = None  # LiDAR-to-base 4x4 from options
    every: int = PAPER_EVERY  # keep every k-th labelled scan
    camera_extrinsics: tuple[tuple[float, ...], ...] | None = None  # camera-to-base 4x4, options
    base_frame: str = DEFAULT_BASE_FRAME  # the tf frame the voxels are in, for /tf_static lookups
    ground_height: float | None = None  # base-frame z below which points are dropped (VoxelSpec)


def voxel_spec(spec: ExtractionSpec) -> VoxelSpec:
    """The grid a build with ``spec`` voxelises into: the paper's, with the spec's ground cut."""
    from policy_runtime.perception import VoxelSpec  # torch; kept out of --help

    return VoxelSpec(ground_height=spec.ground_height)


@dataclass
class BagSummary:
    """What one bag gave: its message counts, kept samples and dropped samples by reason."""

    scans: int = 0
    frames: int = 0
    kept: int = 0
    dropped: Counter[str] = field(default_factory=Counter)
    duration_s: float = 0.0
    storage: str = ""
    extrinsics: dict[str, Any] | None = None  # BagExtrinsics.to_json(); the manifest's, per bag

    def to_json(self) -> dict[str, Any]:
        return {
            "scans": self.scans,
            "frames": self.frames,
            "kept": self.kept,
            "dropped": dict(sorted(self.dropped.items())),
            "duration_s": round(self.duration_s, 3),
            "storage": self.storage,
        }


@dataclass(frozen=True)
class _Plan:
    """A scan chosen in the first pass: its frame and its labels."""

    scan: int
    frame: int
    stamp: float
    image_dt: float
    waypoints: np.ndarray
    goal: np.ndarray
    action: np.ndarray


def read_demonstrations(
    path: Path,
    profile: TopicProfile,
    spec: ExtractionSpec,
    summary: BagSummary,
    progress: Progress | None = None,
) -> Iterator[Sample]:
    """Yield the bag's samples in scan order, filling ``summary`` as it goes.

    Raises :class:`BagError` for an unreadable bag or a missing topic; ``progress`` is called with
    the number of messages read since its last call (both passes), for a progress bar.
    """
    # Imported here: perception pulls in torch, which `navstudy --help` must not pay for.
    from policy_runtime.perception import points_from_pointcloud2, voxel_indices

    tick = progress or (lambda _n: None)
    try:
        with AnyReader([path]) as reader:
            summary.storage = "ros1" if path.is_file() and path.suffix == ".bag" else "ros2"
            summary.duration_s = reader.duration * 1e-9
            connections = _connections(reader, profile)
            extrinsics = _lidar_to_base(reader, connections, profile, spec, summary)
            plans = _plan_samples(reader, connections, profile, spec, summary, tick)
            grid = voxel_spec(spec)

            def voxels(msg: Any) -> np.ndarray:
                return voxel_indices(points_from_pointcloud2(msg), grid, extrinsics)

            yield from _stream_samples(
                reader,
                (connections[profile.lidar_topic], connections[profile.image_topic]),
                plans,
                voxels,
                summary,
                tick,
            )
    except BagError:
        raise
    except Exception as exc:  # rosbags raises many types for damaged bags; all mean "skip it"
        raise BagError(f"unreadable bag: {type(exc).__name__}: {exc}") from exc


def message_count(path: Path, profile: TopicProfile) -> int:
    """Messages both passes read, for sizing a progress bar (0 when the bag cannot be opened)."""
    try:
        with AnyReader([path]) as reader:
            topics = (profile.lidar_topic, profile.image_topic)
            first = sum(c.msgcount for c in reader.connections if c.topic in _topics(profile))
            return first + sum(c.msgcount for c in reader.connections if c.topic in topics)
    except Exception:  # the extraction itself reports why
        return 0


def _topics(profile: TopicProfile) -> tuple[str, ...]:
    return (profile.lidar_topic, profile.image_topic, profile.odom_topic, profile.action_topic)


def _connections(reader: AnyReader, profile: TopicProfile) -> dict[str, list[Any]]:
    found: dict[str, list[Any]] = {topic: [] for topic in _topics(profile)}
    for connection in reader.connections:
        if connection.topic in found:
            found[connection.topic].append(connection)
    missing = [topic for topic, conns in found.items() if not conns]
    if missing:
        available = sorted({c.topic for c in reader.connections})
        raise BagError(f"missing topic(s) {', '.join(missing)}; the bag has {', '.join(available)}")
    return found


def _lidar_to_base(
    reader: AnyReader,
    connections: dict[str, list[Any]],
    profile: TopicProfile,
    spec: ExtractionSpec,
    summary: BagSummary,
) -> np.ndarray:
    """The bag's LiDAR-to-base 4x4 (recorded with the camera's in ``summary.extrinsics``).

    Raises :class:`BagError` when neither the options nor ``/tf_static`` give it.
    """
    tf = [c for c in reader.connections if c.topic == TF_STATIC_TOPIC]
    frames = static_frames(_messages(reader, tf))
    found = BagExtrinsics(
        spec.base_frame,
        resolve(
            _first_frame_id(reader, connections[profile.lidar_topic]),
            spec.base_frame,
            frames,
            None if spec.extrinsics is None else np.asarray(spec.extrinsics),
        ),
        resolve(
            _first_frame_id(reader, connections[profile.image_topic]),
            spec.base_frame,
            frames,
            None if spec.camera_extrinsics is None else np.asarray(spec.camera_extrinsics),
        ),
    )
    summary.extrinsics = found.to_json()
    if found.lidar.to_base is None:
        raise BagError(missing_lidar_reason(found, has_tf_static=bool(tf)))
    return found.lidar.to_base


def _messages(reader: AnyReader, connections: list[Any]) -> Iterator[Any]:
    """Every message of ``connections``, deserialized (none for none: rosbags reads the whole
    bag when given an empty list)."""
    if not connections:
        return
    for connection, _bag_ns, raw in reader.messages(connections=connections):
        yield reader.deserialize(raw, connection.msgtype)


def _first_frame_id(reader: AnyReader, connections: list[Any]) -> str | None:
    """The ``header.frame_id`` of the stream's first readable message (None if there is none)."""
    if not connections:
        return None
    for connection, _bag_ns, raw in reader.messages(connections=connections):
        try:
            message: Any = reader.deserialize(raw, connection.msgtype)
            return str(message.header.frame_id)
        except _MALFORMED:
            continue
    return None


def _stamp(msg: Any, bag_ns: int, time_source: str) -> float:
    """The message's header stamp, or the bag's record time where it has none (Twist) or a zero
    stamp (joystick drivers often leave it unset), or always with ``time_source="bag"``."""
    header = getattr(msg, "header", None)
    if time_source == "header" and header is not None:
        stamp = from_time(header.stamp)
        if stamp > 0.0:
            return stamp
    return bag_ns * 1e-9


def _action(msg: Any, profile: TopicProfile) -> tuple[float, float]:
    if profile.joy_topic is not None:
        return profile.joystick.velocity(msg.axes)
    twist = msg.twist if hasattr(msg, "twist") else msg  # TwistStamped or Twist
    return float(twist.linear.x), float(twist.angular.z)


def _plan_samples(
    reader: AnyReader,
    connections: dict[str, list[Any]],
    profile: TopicProfile,
    spec: ExtractionSpec,
    summary: BagSummary,
    tick: Progress,
) -> list[_Plan]:
    odom: list[tuple[float, float, float, float]] = []
    actions: list[tuple[float, float, float]] = []
    frames: list[float] = []
    scans: list[float] = []
    wanted = [c for topic in _topics(profile) for c in connections[topic]]
    for connection, bag_ns, raw in reader.messages(connections=wanted):
        tick(1)
        topic = connection.topic
        try:
            # rosbags builds the message classes at run time: their fields are not typed
            msg: Any = reader.deserialize(raw, connection.msgtype)
            stamp = _stamp(msg, bag_ns, spec.time_source)
            if topic == profile.lidar_topic:
                scans.append(stamp)
            elif topic == profile.image_topic:
                frames.append(stamp)
            elif topic == profile.odom_topic:
                pose = msg.pose.pose
                odom.append(
                    (stamp, pose.position.x, pose.position.y, quaternion_yaw(pose.orientation))
                )
            else:
                actions.append((stamp, *_action(msg, profile)))
        except _MALFORMED:
            summary.dropped[f"malformed {topic}"] += 1
            if topic == profile.lidar_topic:  # keep scan numbering aligned with the second pass
                scans.append(float("nan"))
            elif topic == profile.image_topic:
                frames.append(float("nan"))
    summary.scans, summary.frames = len(scans), len(frames)
    track = _trajectory(odom)
    frame_order = np.argsort(np.asarray(frames, dtype=np.float64), kind="stable")
    frame_stamps = np.asarray(frames, dtype=np.float64)[frame_order]
    action_array = np.asarray(sorted(actions), dtype=np.float64).reshape(-1, 3)
    plans: list[_Plan] = []
    for index, stamp in enumerate(scans):
        if not np.isfinite(stamp):
            continue
        reason, plan = _label(index, stamp, track, frame_stamps, frame_order, action_array, spec)
        if plan is None:
            summary.dropped[reason] += 1
        else:
            plans.append(plan)
    if spec.every > 1:
        summary.dropped[f"thinned (--every {spec.every})"] += len(plans) - len(plans[:: spec.every])
        plans = plans[:: spec.every]
    return plans


def _trajectory(odom: list[tuple[float, float, float, float]]) -> Trajectory:
    array = np.asarray(sorted(odom), dtype=np.float64).reshape(-1, 4)
    return Trajectory(array[:, 0], array[:, 1], array[:, 2], array[:, 3])


def _label(
    scan: int,
    stamp: float,
    track: Trajectory,
    frame_stamps: np.ndarray,
    frame_order: np.ndarray,
    actions: np.ndarray,
    spec: ExtractionSpec,
) -> tuple[str, _Plan | None]:
    nearest = nearest_within(frame_stamps, stamp, spec.max_dt)
    if nearest is None:
        return "no camera frame within max_dt", None
    if not track.covers(stamp):
        return "outside odometry", None
    plan = track.plan_at(stamp, spec.plan)
    if plan is None:
        return f"less than {spec.plan.min_goal_distance} m of path left (end of bag)", None
    command = latest_before(actions[:, 0], stamp, spec.max_action_age)
    if command is None:
        return "no action in force", None
    waypoints, goal = plan
    return "", _Plan(
        scan=scan,
        frame=int(frame_order[nearest]),
        stamp=stamp,
        image_dt=float(frame_stamps[nearest] - stamp),
        waypoints=waypoints,
        goal=goal,
        action=actions[command, 1:],
    )


def _stream_samples(
    reader: AnyReader,
    streams: tuple[list[Any], list[Any]],
    plans: list[_Plan],
    voxels: Callable[[Any], np.ndarray],
    summary: BagSummary,
    tick: Progress,
) -> Iterator[Sample]:
    """Second pass: voxelize the chosen scans and keep the chosen frames, yielding in scan order.

    A scan and its frame may arrive in either order; the few that wait for their partner are
    buffered (the pairing bound keeps that to a handful).
    """
    by_scan = {plan.scan: plan for plan in plans}
    wanted_frames = Counter(plan.frame for plan in plans)
    pending: deque[tuple[_Plan, np.ndarray | None]] = deque()
    images: dict[int, bytes | None] = {}
    counts = {"scan": 0, "frame": 0}
    lidar = {c.id for c in streams[0]}
    for connection, _bag_ns, raw in reader.messages(connections=[*streams[0], *streams[1]]):
        tick(1)
        kind = "scan" if connection.id in lidar else "frame"
        index = counts[kind]
        counts[kind] += 1
        if kind == "scan" and index in by_scan:
            pending.append((by_scan[index], _voxelize(reader, connection, raw, voxels)))
        elif kind == "frame" and index in wanted_frames:
            images[index] = _image_bytes(reader, connection, raw)
        while pending and pending[0][0].frame in images:
            plan, cells = pending.popleft()
            sample = _sample(plan, cells, images, wanted_frames, summary)
            if sample is not None:
                yield sample
    # Frames that the first pass saw but the second did not (cannot happen for a bag that is
    # not modified while read); counted rather than silently lost.
    if pending:
        summary.dropped["frame unreadable"] += len(pending)


def _sample(
    plan: _Plan,
    cells: np.ndarray | None,
    images: dict[int, bytes | None],
    wanted_frames: Counter[int],
    summary: BagSummary,
) -> Sample | None:
    image = images[plan.frame]
    wanted_frames[plan.frame] -= 1
    if wanted_frames[plan.frame] == 0:  # no other scan pairs with it: free it
        del images[plan.frame]
    if cells is None:
        summary.dropped["malformed scan"] += 1
        return None
    if image is None:
        summary.dropped["undecodable camera frame"] += 1
        return None
    summary.kept += 1
    return Sample(
        stamp=plan.stamp,
        image_dt=plan.image_dt,
        voxel_indices=cells,
        image=image,
        waypoints=plan.waypoints,
        goal=plan.goal,
        action=plan.action,
    )


def _voxelize(
    reader: AnyReader, connection: Any, raw: bytes, voxels: Callable[[Any], np.ndarray]
) -> np.ndarray | None:
    try:
        return voxels(reader.deserialize(raw, connection.msgtype))
    except _MALFORMED:
        return None


def _image_bytes(reader: AnyReader, connection: Any, raw: bytes) -> bytes | None:
    """The frame's compressed bytes when they decode as an image (checked, not decoded fully)."""
    try:
        message: Any = reader.deserialize(raw, connection.msgtype)  # built at run time
        data = bytes(message.data)
        with PILImage.open(io.BytesIO(data)) as image:
            image.verify()
        return data
    except Exception:  # PIL raises many types for a damaged frame
        return None
