"""``navstudy demo``: the service, the runtime and the simulator on one machine, on SQLite.

The three run as separate processes, exactly as in a lab (the runtime would run on the robot):
the runtime listens on a loopback zenoh endpoint, the simulator and the service connect to it,
each logging in with its own identity (passwords made on the first start, kept in
``<data-dir>/zenoh/users.txt``, 0600), and the runtime enforces the access-control list. The
simulated robot speaks the wire of ``--ros`` (and ``--ros-domain``), which the demo hands to the
runtime and the simulator alike and the access list grants, so that a lab can see its own robot's
wire (ROS 1, ROS 2 with rmw_zenoh, or behind zenoh-bridge-ros2dds) drive a trial before a robot
is there.
Children get their own process groups, so Ctrl-C reaches only this process, which stops them
all and waits for them (a second Ctrl-C kills them at once). A child that exits by itself (a
runtime that crashed, say) is restarted, and the others go on: the service and the simulator
reconnect to the restarted runtime by themselves (their zenoh clients wait for the hub).

Once the three are up the demo prints the URL, the login and the command that adds an account
to the demo's own database, last, and again each time Enter is pressed.
"""

from __future__ import annotations

import contextlib
import os
import selectors
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import IO, cast

import yaml
from sqlmodel import Session, col, select

from policy_runtime.protocol.ros_keys import DEFAULT_WIRE, WireName
from policy_runtime.protocol.zenoh_access import Robot, write_demo_configs
from service.db.engine import make_engine, upgrade
from service.db.models import Study, User
from service.ports import free_port
from service.studies import create_study
from service.study_protocol import load_protocol
from service.templates_catalog import PROTOCOLS_DIR
from service.users import create_user

DEMO_USER = "demo"
DEMO_PASSWORD = "navstudy-demo"
ROBOT_ID = "jackal1"
CHECKPOINTS = PROTOCOLS_DIR.parent / "checkpoints"


def prepare_database(database_url: str) -> str:
    """Migrate, and create the demo login and the paper's study when they are missing."""
    engine = make_engine(database_url)
    try:
        upgrade(engine)
        with Session(engine) as db:
            if db.exec(select(User)).first() is None:
                create_user(db, DEMO_USER, DEMO_PASSWORD, "admin", actor="demo")
            protocol = load_protocol(PROTOCOLS_DIR / "frontal-approach.yaml")
            if db.exec(select(Study).where(col(Study.slug) == protocol.slug)).first() is None:
                create_study(db, protocol, actor="demo")
            db.commit()
    finally:
        engine.dispose()
    return protocol.slug


def runtime_config(data_dir: Path) -> tuple[Path, list[str]]:
    """The demo runtime's planners, and the learned ones that run untrained (no checkpoint).

    ``move_base`` is the paper's classical baseline; the simulator has no move_base, so the
    runtime's built-in dynamic-window planner stands in under that name.
    """
    planners: dict[str, dict[str, str]] = {}
    untrained = []
    for modality in ("multimodal", "lidar", "rgb"):
        checkpoint = CHECKPOINTS / f"{modality}.pt"
        planners[modality] = {"kind": "learned", "modality": modality}
        if checkpoint.exists():
            planners[modality]["checkpoint"] = str(checkpoint)
        else:
            untrained.append(modality)
    planners["move_base"] = {"kind": "classical"}
    planners["idle"] = {"kind": "idle"}
    path = data_dir / "demo-runtime.yaml"
    path.write_text(yaml.safe_dump({"planners": planners}, sort_keys=False))
    return path, untrained


class Child:
    """One of the demo's processes: how it starts, the running one, and when it last exited."""

    def __init__(self, name: str, command: list[str], env: dict[str, str], ready: bytes) -> None:
        self.name, self.command, self.env, self.ready_marker = name, command, env, ready
        self.process: subprocess.Popen[bytes] | None = None
        self.pidfd = -1  # open while the process runs or its exit is not yet handled
        self.ready = False
        self.crashes: list[float] = []  # when it exited by itself (monotonic)
        self._seen = b""  # its output so far, until it said it was ready

    def start(self) -> None:
        # its own process group, so that Ctrl-C reaches the demo alone, which stops it in order;
        # its stderr too comes through the demo, so the demo's own lines are the last ones
        self.process = subprocess.Popen(
            self.command,
            env=self.env,
            start_new_session=True,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
        )
        assert self.process.stdout is not None
        os.set_blocking(self.process.stdout.fileno(), False)
        self.pidfd = os.pidfd_open(self.process.pid)  # readable once the process has exited
        self.ready, self._seen = False, b""
        print(f"demo: {self.name} started (pid {self.process.pid})", flush=True)

    @property
    def running(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def relay(self, stream: IO[bytes]) -> bool | None:
        """Copy what the child wrote to ``stream`` to our output: True if there was something,
        None if there is nothing now, False at the end of its output."""
        try:
            data = os.read(stream.fileno(), 65536)
        except BlockingIOError:
            return None
        if not data:
            return False
        sys.stdout.buffer.write(data)
        sys.stdout.flush()
        if not self.ready:
            self._seen += data
            self.ready = self.ready_marker in self._seen
        return True

    def signal(self, signum: int) -> None:
        if self.running:
            assert self.process is not None
            self.process.send_signal(signum)


def shown_path(path: Path) -> str:
    """``path`` as the user would type it here: relative to the working directory if inside."""
    return str(path.relative_to(Path.cwd()) if path.is_relative_to(Path.cwd()) else path)


def banner(url: str, slug: str, untrained: list[str], data_dir: Path, ros: WireName) -> str:
    """What a user needs once the demo is up: printed last, and again on Enter."""
    untrained_note = f"untrained (no checkpoint): {', '.join(untrained)}\n" if untrained else ""
    return (
        f"\nnavstudy demo is up: {url}/  (study '{slug}', robot '{ROBOT_ID}' simulated on "
        f"{ros})\n"
        f"log in as {DEMO_USER} / {DEMO_PASSWORD}\n"
        f"{untrained_note}"
        f"another account: navstudy user add NAME --role analyst --data-dir "
        f"{shown_path(data_dir)}\n"
        "press Enter to show this again, Ctrl-C to stop (twice: at once)\n"
    )


class Supervisor:
    """Runs the children from one loop on this thread: relays their output, restarts one that
    exits by itself (:data:`RESTARTS` times within :data:`RESTART_WINDOW_S`, then the demo
    stops, naming it), repeats the banner on Enter, and stops them all on a signal.

    The loop waits on file descriptors only (each child's output and its pidfd, the terminal,
    and the signal wake-up pipe), so it reacts at once and never polls."""

    def __init__(self, children: list[Child], stop_timeout_s: float = 15.0) -> None:
        self.children = children
        self.stop_timeout_s = stop_timeout_s
        self.selector = selectors.DefaultSelector()
        self.signals = 0
        self.stopping = False
        self.forced = False  # a second signal came while stopping
        self._wake_read, self._wake_write = os.pipe()
        for fd in (self._wake_read, self._wake_write):
            os.set_blocking(fd, False)
        self.selector.register(self._wake_read, selectors.EVENT_READ, ("wake", None))
        if _reads_terminal_safely():
            # a file or /dev/null cannot be waited on (epoll refuses it), nor typed into
            with contextlib.suppress(PermissionError):
                self.selector.register(sys.stdin.fileno(), selectors.EVENT_READ, ("stdin", None))
        self.entered = False  # Enter was pressed since the caller last looked

    # --- signals -------------------------------------------------------------------------------

    def __enter__(self) -> Supervisor:
        self._previous = {s: signal.signal(s, self._on_signal) for s in STOP_SIGNALS}
        self._previous_wakeup = signal.set_wakeup_fd(self._wake_write, warn_on_full_buffer=False)
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stop()
        signal.set_wakeup_fd(self._previous_wakeup)
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self.selector.close()
        for fd in (self._wake_read, self._wake_write):
            os.close(fd)

    def _on_signal(self, _signum: int, _frame: object) -> None:
        self.signals += 1
        if self.stopping and not self.forced:  # a second Ctrl-C while stopping: no more waiting
            self.forced = True
            os.write(sys.stdout.fileno(), b"demo: a second signal: killing them now\n")
            for child in self.children:
                child.signal(signal.SIGKILL)

    # --- the loop ------------------------------------------------------------------------------

    def start(self, child: Child) -> None:
        child.start()
        assert child.process is not None and child.process.stdout is not None
        self.selector.register(child.process.stdout, selectors.EVENT_READ, ("out", child))
        self.selector.register(child.pidfd, selectors.EVENT_READ, ("exit", child))

    def step(self, timeout: float | None) -> None:
        """Handle what happened within ``timeout`` seconds (None: until something does)."""
        for key, _ in self.selector.select(timeout):
            kind, child = key.data
            if kind == "wake":
                with contextlib.suppress(BlockingIOError):
                    os.read(self._wake_read, 512)
            elif kind == "stdin":
                if os.read(key.fd, 1024):
                    self.entered = True
                else:  # end of input: nothing more to read
                    self.selector.unregister(key.fd)
            elif kind == "out":
                stream = cast(IO[bytes], key.fileobj)  # registered by start: a child's stdout
                if not stream.closed and child.relay(stream) is False:
                    self._close_output(stream)
            elif kind == "exit":
                self._exited(child)

    def _close_output(self, stream: IO[bytes]) -> None:
        self.selector.unregister(stream)
        stream.close()

    def _exited(self, child: Child) -> None:
        assert child.process is not None
        self.selector.unregister(child.pidfd)
        os.close(child.pidfd)
        child.pidfd = -1
        code = child.process.wait()
        stream = child.process.stdout
        if stream is not None and not stream.closed:
            while child.relay(stream):  # what it wrote last
                pass
            self._close_output(stream)
        if self.stopping:
            return
        now = time.monotonic()
        child.crashes = [t for t in child.crashes if now - t < RESTART_WINDOW_S] + [now]
        if len(child.crashes) > RESTARTS:
            raise DemoFailed(
                f"the {child.name} exited ({code}) {len(child.crashes)} times within "
                f"{RESTART_WINDOW_S:.0f} s; stopping the demo"
            )
        print(f"demo: the {child.name} exited ({code}); restarting it", flush=True)
        self.start(child)

    def wait_ready(self, children: list[Child], timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not all(child.ready for child in children):
            left = deadline - time.monotonic()
            if self.signals:
                raise DemoStopped
            if left <= 0:
                late = ", ".join(c.name for c in children if not c.ready)
                raise DemoFailed(f"not ready within {timeout:.0f} s: {late}")
            self.step(left)

    def run_until_signal(self, shown: str) -> None:
        """Serve Enter (the banner again) until a signal comes."""
        while not self.signals:
            self.step(None)
            if self.entered:
                self.entered = False
                print(shown, flush=True)

    def stop(self) -> None:
        """SIGINT every child (they shut down cleanly on it) and wait; kill what hangs."""
        self.stopping = True
        for child in reversed(self.children):
            child.signal(signal.SIGINT)
        deadline = time.monotonic() + self.stop_timeout_s
        while any(child.pidfd >= 0 for child in self.children):  # until each exit is handled
            left = deadline - time.monotonic()
            if left <= 0:
                for child in self.children:
                    if child.running:
                        print(f"demo: the {child.name} did not stop in time; killing it")
                        child.signal(signal.SIGKILL)
                deadline = float("inf")
            self.step(None if left <= 0 else left)
        for child in reversed(self.children):
            if child.process is not None:
                code = child.process.wait()
                print(f"demo: {child.name} stopped (exit {code})", flush=True)
        self.children = []


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
RESTARTS = 3
RESTART_WINDOW_S = 60.0
"""A child that exits by itself is restarted, up to RESTARTS times within RESTART_WINDOW_S (a
crash loop, from a broken config say, stops the demo instead)."""


class DemoFailed(Exception):
    """The demo cannot go on; the message says why."""


class DemoStopped(Exception):
    """A signal came before the demo was up."""


def _reads_terminal_safely() -> bool:
    """Whether reading our input cannot stop us: a pipe or file, or the terminal we are in the
    foreground of (a background process that reads its terminal is stopped by SIGTTIN)."""
    try:
        fd = sys.stdin.fileno()
    except (AttributeError, ValueError, OSError):
        return False
    if not os.isatty(fd):
        return True
    try:
        return os.tcgetpgrp(fd) == os.getpgrp()
    except OSError:
        return False


def robot_commands(
    robot: Robot, zenoh: dict[str, Path], config: Path, untrained: list[str]
) -> tuple[list[str], list[str]]:
    """The runtime's and the simulator's command lines: each with its login and both on the
    robot's wire, the one the access list of ``zenoh`` grants (a process on another wire would
    hear nothing)."""
    wire = ["--ros", robot.ros, "--ros-domain", str(robot.ros_domain)]
    python = [sys.executable, "-m", "policy_runtime"]
    runtime = [*python, "runtime", "--robot", robot.robot_id, *wire]
    runtime += ["--zenoh-config", str(zenoh["runtime"]), "--config", str(config)]
    runtime += ["--log-level", "WARNING"]
    if untrained:
        runtime.append("--allow-untrained")
    sim = [*python, "sim", "--robot", robot.robot_id, *wire, "--zenoh-config", str(zenoh["sim"])]
    return runtime, sim


def run_demo(
    port: int,
    data_dir: Path,
    host: str = "127.0.0.1",
    ros: WireName = DEFAULT_WIRE,
    ros_domain: int = 0,
) -> int:
    """Run the demo until a signal, its robot on wire ``ros`` (``ros_domain``: rmw_zenoh's
    domain id); the exit status (1: it could not go on, 130: forced)."""
    from service.cli import FORCED_EXIT

    data_dir = data_dir.resolve()
    data_dir.mkdir(parents=True, exist_ok=True)
    database_url = f"sqlite:///{data_dir / 'navstudy.db'}"
    slug = prepare_database(database_url)
    config, untrained = runtime_config(data_dir)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    robot = Robot(ROBOT_ID, ros=ros, ros_domain=ros_domain)
    zenoh = write_demo_configs(data_dir / "zenoh", robot, endpoint)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    runtime_cmd, sim_cmd = robot_commands(robot, zenoh, config, untrained)
    service_cmd = [sys.executable, "-m", "service.cli", "serve"]
    service_cmd += ["--host", host, "--port", str(port)]
    service_env = {
        **env,
        "NAVSTUDY_DATABASE_URL": database_url,
        "NAVSTUDY_DATA_DIR": str(data_dir),
        "NAVSTUDY_ROBOT_ID": ROBOT_ID,
        "NAVSTUDY_ZENOH_CONFIG": str(zenoh["service"]),
    }
    # Three processes share this machine's cores: torch must not spin waiting for them.
    runtime = Child("runtime", runtime_cmd, {"OMP_WAIT_POLICY": "PASSIVE", **env}, b" ready")
    others = [
        Child("simulator", sim_cmd, env, b" ready"),
        Child("service", service_cmd, service_env, b"Uvicorn running on"),
    ]
    url = f"http://{host}:{port}"
    shown = banner(url, slug, untrained, data_dir, ros)
    with Supervisor([runtime, *others]) as supervisor:
        code = 0
        try:
            supervisor.start(runtime)  # the zenoh hub: the others connect to it
            supervisor.wait_ready([runtime], timeout=120)
            for child in others:
                supervisor.start(child)
            supervisor.wait_ready(others, timeout=120)
            print(shown, flush=True)
            supervisor.run_until_signal(shown)
        except DemoStopped:
            pass
        except DemoFailed as exc:
            print(f"demo: {exc}", file=sys.stderr, flush=True)
            code = 1
        supervisor.stop()
    return FORCED_EXIT if supervisor.forced else code
