"""Encoder threads: each new LiDAR or camera frame is encoded for the active learned planner.

One thread per modality waits for a newer frame than the one it encoded last, then hands it to
the active planner if that planner encodes this modality. Frames that arrive while an encode is
running are skipped (only the newest counts), so a slow encoder lags but never queues, and the
control tick only reads the cached features. An encoder that raises marks its planner faulted;
the control loop stops the robot at its next tick.

Encoder threads lower their own scheduling priority (Linux ``nice`` +10, no privileges needed),
so that on a small computer a busy encoder yields the CPU to the control loop, not the reverse.
"""

from __future__ import annotations

import logging
import os
import threading
from collections.abc import Callable
from typing import TypeVar

from policy_runtime import rosmsg
from policy_runtime.node.planners import PlannerEntry
from policy_runtime.node.planners.base import FeatureEncoder
from policy_runtime.node.sensors import Latest, LidarFrame, SensorHub

log = logging.getLogger(__name__)

T = TypeVar("T")

_POLL_S = 0.5
_NICENESS = 10


def _lower_priority() -> None:
    """Make the calling thread yield the CPU to the control loop (best effort, Linux)."""
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), _NICENESS)
    except (AttributeError, OSError) as exc:  # not Linux, or not allowed: run at normal priority
        log.debug("could not lower the encoder thread's priority: %s", exc)


class EncoderThreads:
    """The LiDAR and camera encoder threads of one runtime."""

    def __init__(self, hub: SensorHub, active: Callable[[], PlannerEntry]) -> None:
        self.hub = hub
        self.active = active
        self._stop = threading.Event()
        self._threads = [
            threading.Thread(target=self._lidar, name="encode-lidar", daemon=True),
            threading.Thread(target=self._image, name="encode-image", daemon=True),
        ]
        for thread in self._threads:
            thread.start()

    def _lidar(self) -> None:
        def encode(planner: FeatureEncoder, frame: LidarFrame) -> None:
            if planner.uses_lidar:
                planner.encode_lidar(frame.points)

        self._follow(self.hub.lidar, encode)

    def _image(self) -> None:
        def encode(planner: FeatureEncoder, image: rosmsg.Image) -> None:
            if planner.uses_image:
                planner.encode_image(image)

        self._follow(self.hub.image, encode)

    def _follow(self, slot: Latest[T], encode: Callable[[FeatureEncoder, T], None]) -> None:
        _lower_priority()
        seq = 0
        while not self._stop.is_set():
            if not slot.wait_newer(seq, _POLL_S):
                continue
            value, _, seq = slot.get()
            entry = self.active()
            planner = entry.planner
            if value is None or entry.fault is not None or not isinstance(planner, FeatureEncoder):
                continue
            try:
                encode(planner, value)
            except Exception as exc:  # the planner is faulted; the runtime keeps running
                log.exception("encoder of planner %s raised", entry.name)
                entry.fault = f"encoder {type(exc).__name__}: {exc}"

    def close(self) -> None:
        self._stop.set()
        for slot in (self.hub.lidar, self.hub.image):
            slot.close()
        for thread in self._threads:
            thread.join(timeout=5.0)
