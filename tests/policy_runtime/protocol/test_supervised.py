"""The supervisor of the runtime's and the simulator's long-lived threads, on its own."""

from __future__ import annotations

import threading
import time

import pytest

from policy_runtime.protocol.supervised import Supervisor


class Flaky:
    """A target that raises ``failures`` times, then returns; it notes when each run began."""

    def __init__(self, failures: int) -> None:
        self.failures = failures
        self.runs: list[float] = []
        self.done = threading.Event()

    def __call__(self) -> None:
        self.runs.append(time.monotonic())
        if len(self.runs) <= self.failures:
            raise RuntimeError(f"failure {len(self.runs)}")
        self.done.set()


def test_a_target_that_raises_is_restarted_with_a_doubling_bounded_back_off() -> None:
    supervisor = Supervisor(first_backoff_s=0.01, max_backoff_s=0.04)
    target = Flaky(failures=4)
    seen: list[str] = []
    thread = supervisor.start("flaky", target, on_failure=lambda exc: seen.append(str(exc)))
    assert target.done.wait(5.0)
    thread.join(timeout=5.0)
    assert not thread.is_alive() and thread.name == "flaky"  # a clean return ends it
    assert supervisor.restarts() == {"flaky": 4}
    assert seen == ["failure 1", "failure 2", "failure 3", "failure 4"]
    gaps = [later - earlier for earlier, later in zip(target.runs, target.runs[1:], strict=False)]
    for gap, backoff in zip(gaps, (0.01, 0.02, 0.04, 0.04), strict=True):
        assert gap >= backoff


def test_a_clean_return_is_not_a_restart_and_names_are_listed_from_the_start() -> None:
    supervisor = Supervisor()
    supervisor.start("quiet", lambda: None).join(timeout=5.0)
    assert supervisor.restarts() == {"quiet": 0}


def test_stop_cuts_a_back_off_short_and_nothing_restarts() -> None:
    supervisor = Supervisor(first_backoff_s=30.0, max_backoff_s=30.0)
    failed = threading.Event()
    target = Flaky(failures=1)
    thread = supervisor.start("slow", target, on_failure=lambda exc: failed.set())
    assert failed.wait(5.0)
    supervisor.stop()
    thread.join(timeout=5.0)
    assert not thread.is_alive() and len(target.runs) == 1


def test_a_failing_failure_hook_does_not_end_the_supervision() -> None:
    supervisor = Supervisor(first_backoff_s=0.01, max_backoff_s=0.01)
    target = Flaky(failures=2)

    def broken_hook(exc: Exception) -> None:
        raise ValueError("hook bug")

    thread = supervisor.start("hooked", target, on_failure=broken_hook)
    assert target.done.wait(5.0)
    thread.join(timeout=5.0)
    assert supervisor.restarts() == {"hooked": 2}


def test_system_exit_ends_the_thread_for_the_caller_to_see() -> None:
    supervisor = Supervisor()

    def leave() -> None:
        raise SystemExit(3)

    with pytest.raises(SystemExit):
        supervisor.run("leaving", leave)
    assert supervisor.restarts() == {"leaving": 0}


def test_back_off_bounds_are_checked() -> None:
    with pytest.raises(ValueError, match="0 < first <= max"):
        Supervisor(first_backoff_s=2.0, max_backoff_s=1.0)
