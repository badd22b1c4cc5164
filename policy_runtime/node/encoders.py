"""Encoder threads: each new LiDAR or camera frame is encoded for the active learned planner.

One thread per modality waits for a newer frame than the one it encoded last and, if the active
planner encodes this modality, hands the frame to the encoder process
(:mod:`.encoder_process`) and stores the feature that comes back on the planner. The thread
waits on a pipe, without the GIL, so the encoding itself costs the control loop nothing. Frames
that arrive while an encode is running are skipped (only the newest counts), so a slow encoder
lags but never queues, and the control tick only reads the stored features. An encoder that
raises, or an encoder process that dies, marks the planner faulted; the control loop stops the
robot at its next tick.

The threads run under the runtime's supervisor, so a bug outside the encode call restarts the
thread instead of silently ending the encoding. A runtime without learned planners starts
neither the threads nor the process.
"""

from __future__ import annotations

import collections
import functools
import logging
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from policy_runtime.node.encoder_errors import EncoderError, FrameRejected
from policy_runtime.node.planners import PlannerEntry
from policy_runtime.node.planners.base import FeatureEncoder, FrameExtractor, SensorKind
from policy_runtime.node.sensors import Latest, SensorHub
from policy_runtime.protocol.supervised import Supervisor

if TYPE_CHECKING:  # imports torch: only loaded when a learned planner is configured
    from policy_runtime.node.encoder_process import EncoderProcess

log = logging.getLogger(__name__)

_POLL_S = 0.5
_RATE_WINDOW_S = 2.0


class EncoderThreads:
    """The LiDAR and camera encoder threads of one runtime, and the process they feed.

    The constructor starts the encoder process (which imports torch) so that a runtime is
    ready only once its encoders are; :meth:`start` starts the threads once the control loop,
    which says which planner is active, exists.
    """

    def __init__(
        self,
        hub: SensorHub,
        planners: dict[str, PlannerEntry],
        *,
        supervisor: Supervisor,
        torch_threads: int = 1,
    ) -> None:
        self._supervisor = supervisor
        self._hub = hub
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._done: dict[SensorKind, collections.deque[float]] = {
            "lidar": collections.deque(),
            "image": collections.deque(),
        }
        self._done_lock = threading.Lock()
        self._streams: tuple[tuple[SensorKind, Latest[Any], Callable[[Any], Any]], ...] = (
            ("lidar", hub.lidar, lambda frame: frame.points),
            ("image", hub.image, lambda image: image.data),
        )
        self.process: EncoderProcess | None = None
        extractors: dict[str, FrameExtractor] = {}
        for name, entry in planners.items():
            planner = entry.planner
            if isinstance(planner, FeatureEncoder):
                extractors[name] = planner.extractor
        if not extractors:
            return
        from policy_runtime.node.encoder_process import EncoderProcess

        try:
            self.process = EncoderProcess(extractors, torch_threads=torch_threads)
        except EncoderError as exc:  # the learned planners are refused; the others still work
            log.error("encoder process did not start: %s", exc)
            for name in extractors:
                planners[name].fault = f"encoder process did not start: {exc}"
            return

    def start(self, active: Callable[[], PlannerEntry]) -> None:
        """Start encoding the frames of whichever planner ``active`` returns."""
        if self.process is None:
            return
        for modality, slot, payload in self._streams:
            follow = functools.partial(self._follow, active, modality, slot, payload)
            self._threads.append(self._supervisor.start(f"encode-{modality}", follow))

    def _follow(
        self,
        active: Callable[[], PlannerEntry],
        modality: SensorKind,
        slot: Latest[Any],
        payload: Callable[[Any], Any],
    ) -> None:
        assert self.process is not None
        seq = 0
        while not self._stop.is_set():
            if not slot.wait_newer(seq, _POLL_S):
                continue
            value, _, seq = slot.get()
            entry = active()
            planner = entry.planner
            if value is None or entry.fault is not None or not isinstance(planner, FeatureEncoder):
                continue
            if not (planner.uses_lidar if modality == "lidar" else planner.uses_image):
                continue
            try:
                planner.store(modality, self.process.encode(modality, entry.name, payload(value)))
            except FrameRejected as exc:
                self._hub.count_malformed(modality, exc)
                continue
            except Exception as exc:  # the planner is faulted; the runtime keeps running
                detail = (
                    str(exc) if isinstance(exc, EncoderError) else f"{type(exc).__name__}: {exc}"
                )
                log.error("encoder of planner %s failed: %s", entry.name, detail)
                entry.fault = f"encoder {detail}"
                continue
            self._count(modality)

    def _count(self, modality: SensorKind) -> None:
        now = time.monotonic()
        with self._done_lock:
            done = self._done[modality]
            done.append(now)
            while done[0] < now - _RATE_WINDOW_S:
                done.popleft()

    def rates_hz(self, now: float) -> dict[str, float]:
        """Frames encoded per second over the last two seconds, per modality (status)."""
        with self._done_lock:
            return {
                modality: sum(1 for t in done if t >= now - _RATE_WINDOW_S) / _RATE_WINDOW_S
                for modality, done in self._done.items()
            }

    def close(self) -> None:
        self._stop.set()
        for _, slot, _ in self._streams:
            slot.close()  # wakes the threads now rather than at their next poll
        for thread in self._threads:
            thread.join(timeout=5.0)
        if self.process is not None:
            self.process.close()
