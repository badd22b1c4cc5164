"""The figures of an analysis drawn in a second process, beside the statistics and exports.

Drawing the figure files is, after reading the export, the longest stage of ``navstudy analyze``,
and matplotlib holds the GIL while it draws, so a thread would not help. A helper process that
imports matplotlib while this one reads the export, and draws while this one computes the tests,
models and exports, takes the figures off the critical path on a machine with a second core. It
is handed the plot input (summary tables of a few kB), never the export.

The pipes carry pickles between this process and the child it started, nothing else. A figure
that fails raises its error here, as if it had been drawn here; a helper that cannot start or
dies leaves its job to be drawn in this process: slower, never lost.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

if TYPE_CHECKING:
    from analysis.plotting import PlotInput

CLOSE_TIMEOUT_S = 10.0
"""How long a helper whose input was closed may take to exit before it is killed."""


@dataclass(frozen=True)
class FigureJob:
    """One call of :func:`analysis.plotting.plot_files`, as it travels to the helper."""

    inp: PlotInput
    out: Path
    error_bar: str
    points: bool | None

    def draw(self) -> list[Path]:
        # Imported here: this module is what the CLI loads first, before pandas and matplotlib.
        from analysis.plotting import plot_files

        return plot_files(self.inp, self.out, self.error_bar, self.points)


def cores() -> int:
    """The cores this process may run on (what a second process could use)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class FigureProcess:
    """A helper process for one analysis run; its jobs are drawn one at a time, in order.

    Use it as a context manager: leaving it closes the helper's input, so that it exits, and
    kills it if it does not; leaving it on an error (Ctrl-C included) kills it at once.
    """

    def __init__(self) -> None:
        self._child: subprocess.Popen[bytes] | None = subprocess.Popen(
            [sys.executable, "-c", "from analysis.figure_process import main; main()"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
        )

    def __enter__(self) -> FigureProcess:
        return self

    def __exit__(self, kind: type[BaseException] | None, *_: object) -> None:
        if kind is None:
            self.close()
        else:
            self._stop()

    def draw(self, job: FigureJob) -> Callable[[], list[Path]]:
        """Send ``job`` now; the returned call waits for its files (jobs are answered in the
        order they were sent, so call them in that order)."""
        child = self._child
        if child is None or not _send(child, job):
            self._stop()
            return job.draw
        return lambda: self._result(job)

    def _result(self, job: FigureJob) -> list[Path]:
        child = self._child
        reply = None if child is None else _receive(child)
        if reply is None:  # the helper died: this job and any sent after it are drawn here
            self._stop()
            return job.draw()
        ok, value = reply
        if not ok:
            raise value
        return value

    def close(self) -> None:
        """Let the helper finish and exit (its input closes); kill it after a timeout."""
        child, self._child = self._child, None
        if child is None:
            return
        _close_quietly(child.stdin)
        try:
            child.wait(timeout=CLOSE_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()
        _close_quietly(child.stdout)

    def _stop(self) -> None:
        child, self._child = self._child, None
        if child is not None:
            child.kill()
            child.wait()
            _close_quietly(child.stdin)
            _close_quietly(child.stdout)


def _send(child: subprocess.Popen[bytes], job: FigureJob) -> bool:
    if child.stdin is None:
        return False
    try:
        pickle.dump(job, child.stdin, protocol=pickle.HIGHEST_PROTOCOL)
        child.stdin.flush()
    except OSError:  # a broken pipe: the helper is gone
        return False
    return True


def _receive(child: subprocess.Popen[bytes]) -> tuple[bool, Any] | None:
    if child.stdout is None:
        return None
    try:
        reply: tuple[bool, Any] = pickle.load(child.stdout)
    except (EOFError, OSError, pickle.UnpicklingError):
        return None
    return reply


def _close_quietly(stream: IO[bytes] | None) -> None:
    if stream is not None:
        with contextlib.suppress(OSError):  # a helper that died leaves a broken pipe to flush
            stream.close()


def serve(jobs: IO[bytes], replies: IO[bytes]) -> None:
    """The helper's loop: draw each job read from ``jobs`` until it closes; answer each with
    ``(True, files)`` or ``(False, the error)``."""
    # Everything a job needs, imported while the parent imports its own modules and reads the
    # export; the first job then only draws.
    import matplotlib.figure  # noqa: F401
    from matplotlib.backends import backend_agg, backend_pdf, backend_svg  # noqa: F401

    import analysis.plotting  # noqa: F401

    while True:
        try:
            job: FigureJob = pickle.load(jobs)
        except EOFError:
            return
        try:
            reply: tuple[bool, Any] = (True, job.draw())
        except Exception as exc:  # every error goes back to the caller, which raises it
            reply = (False, exc)
        pickle.dump(reply, replies, protocol=pickle.HIGHEST_PROTOCOL)
        replies.flush()


def main() -> None:
    """The helper process: jobs on stdin, replies on stdout, and anything printed while drawing
    on stderr (the parent's, which it inherits)."""
    replies = sys.stdout.buffer
    sys.stdout = sys.stderr
    serve(sys.stdin.buffer, replies)
