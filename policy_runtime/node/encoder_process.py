"""The encoder process: LiDAR and camera frames are encoded in a child process, not a thread.

Why a process: the control tick must never wait for an encoder, and threads cannot promise that.
A ResNet-18 forward pass is a few hundred Python calls between torch kernels, each holding the
GIL; when the machine is busy the encoder thread is preempted while it holds the GIL and the
control thread waits behind it, whatever their priorities (the README's tick-jitter figures,
from ``bench/bench_runtime.py``, show the effect). In a child process the encoders have their own
GIL, and the operating system's scheduler, which knows the child is niced, is all that stands
between them and the control loop.

The child is started with the ``spawn`` method (the parent runs zenoh and torch threads, whose
locks ``fork`` would copy mid-use) and receives the planners' extractors by pickling; their torch
tensors travel as shared memory (:mod:`torch.multiprocessing`), so the weights exist once and the
head in the parent and the encoders in the child read the same ones. Each modality has its own
pipe and its own serving thread in the child, so a slow camera frame never holds up a LiDAR one.
Frames go in as numpy points or JPEG bytes; features come back as small numpy vectors.

If the child dies, every call raises :class:`EncoderError` and the planner that asked is faulted,
as for any encoder that raises; the runtime and its other planners keep running. The child exits
by itself when the parent closes its pipes, or dies (end of file on the pipes).
"""

from __future__ import annotations

import logging
import os
import signal
import threading
from collections.abc import Mapping
from multiprocessing.connection import Connection
from typing import Any, get_args

import numpy as np
import torch
import torch.multiprocessing

from policy_runtime.node.encoder_errors import EncoderError, FrameRejected
from policy_runtime.node.planners.base import FrameExtractor, SensorKind
from policy_runtime.perception.images import UndecodableImage

log = logging.getLogger(__name__)

SENSOR_KINDS: tuple[SensorKind, ...] = get_args(SensorKind)
_READY = "ready"
_CLOSE_TIMEOUT_S = 5.0


class EncoderProcess:
    """A child process that runs ``extractors[planner].lidar`` / ``.image`` on request.

    ``torch_threads`` is the child's torch CPU thread count; ``niceness`` how much lower its
    scheduling priority is than the control loop's (Linux ``nice``; no privileges needed).
    The constructor returns once the child has loaded the extractors, or raises EncoderError.
    """

    def __init__(
        self,
        extractors: Mapping[str, FrameExtractor],
        *,
        torch_threads: int,
        niceness: int = 10,
        start_timeout_s: float = 120.0,
    ) -> None:
        context = torch.multiprocessing.get_context("spawn")
        self._pipes: dict[SensorKind, Connection] = {}
        self._locks = {modality: threading.Lock() for modality in SENSOR_KINDS}
        child_ends: dict[SensorKind, Connection] = {}
        for modality in SENSOR_KINDS:
            self._pipes[modality], child_ends[modality] = context.Pipe()
        self._process = context.Process(
            target=serve,
            args=(dict(extractors), child_ends, torch_threads, niceness),
            name="navstudy-encoders",
            daemon=True,
        )
        self._process.start()
        for end in child_ends.values():
            end.close()  # the child holds its own copies: EOF reaches us when it dies
        try:
            for modality, pipe in self._pipes.items():
                if not pipe.poll(start_timeout_s) or pipe.recv() != _READY:
                    raise EncoderError(f"{modality} encoder not ready in {start_timeout_s:.0f} s")
        except (EOFError, OSError) as exc:
            self.close()
            raise EncoderError(self._gone()) from exc
        except EncoderError:
            self.close()
            raise

    @property
    def pid(self) -> int | None:
        return self._process.pid

    def encode(self, modality: SensorKind, planner: str, payload: Any) -> np.ndarray:
        """The feature of one frame (points for ``lidar``, JPEG bytes for ``image``); blocks the
        calling thread, without the GIL, until the child answers."""
        pipe = self._pipes[modality]
        with self._locks[modality]:
            try:
                pipe.send((planner, payload))
                status, value = pipe.recv()
            except (EOFError, OSError) as exc:
                raise EncoderError(self._gone()) from exc
        if status == "rejected":
            raise FrameRejected(value)
        if status != "ok":
            raise EncoderError(value)
        return value

    def _gone(self) -> str:
        self._process.join(timeout=1.0)
        return f"process exited with code {self._process.exitcode}"

    def close(self) -> None:
        """Close the pipes (the child sees EOF and exits); kill it if it does not."""
        for pipe in self._pipes.values():
            pipe.close()
        self._process.join(timeout=_CLOSE_TIMEOUT_S)
        if self._process.is_alive():
            log.warning("encoder process did not exit; killing it")
            self._process.kill()
            self._process.join(timeout=_CLOSE_TIMEOUT_S)


def serve(
    extractors: dict[str, FrameExtractor],
    pipes: dict[SensorKind, Connection],
    torch_threads: int,
    niceness: int,
) -> None:
    """The child's entry point: one thread per modality answers its pipe until EOF."""
    # Ctrl-C reaches the whole process group; the parent ends the child by closing its pipes.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        os.nice(niceness)
    except OSError as exc:  # not allowed: run at normal priority
        log.debug("could not lower the encoder process's priority: %s", exc)
    torch.set_num_threads(torch_threads)
    threads = [
        threading.Thread(target=_answer, args=(extractors, modality, pipe), name=f"{modality}")
        for modality, pipe in pipes.items()
    ]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()


def _answer(extractors: dict[str, FrameExtractor], modality: SensorKind, pipe: Connection) -> None:
    pipe.send(_READY)
    while True:
        try:
            planner, payload = pipe.recv()
        except (EOFError, OSError):  # the parent closed its end, or died
            return
        try:
            extractor = extractors[planner]
            encode = extractor.lidar if modality == "lidar" else extractor.image
            reply: tuple[str, object] = ("ok", encode(payload))
        except UndecodableImage as exc:  # the frame's fault: the parent drops it
            reply = ("rejected", str(exc))
        except Exception as exc:  # reported to the planner that asked; the child keeps serving
            reply = ("error", f"{type(exc).__name__}: {exc}")
        try:
            pipe.send(reply)
        except (EOFError, OSError):
            return
