"""``navstudy demo``: the service, the runtime and the simulator on one machine, on SQLite.

The three run as separate processes, exactly as in a lab (the runtime would run on the robot):
the runtime listens on a loopback zenoh endpoint, the simulator and the service connect to it,
each logging in with its own identity (passwords made on the first start, kept in
``<data-dir>/zenoh/users.txt``, 0600), and the runtime enforces the access-control list.
Children get their own process groups, so Ctrl-C reaches only this process, which stops them in
order and waits for each; a child that dies early takes the demo down with a clear message.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from dataclasses import dataclass
from pathlib import Path

import yaml
from sqlmodel import Session, select

from policy_runtime.protocol.zenoh_access import Robot, write_demo_configs
from service.db.engine import make_engine, upgrade
from service.db.models import Study, User
from service.studies import create_study
from service.study_protocol import load_protocol
from service.templates_catalog import PROTOCOLS_DIR
from service.users import create_user

DEMO_USER = "demo"
DEMO_PASSWORD = "navstudy-demo"
ROBOT_ID = "jackal1"
CHECKPOINTS = PROTOCOLS_DIR.parent / "checkpoints"


@dataclass
class Child:
    name: str
    process: subprocess.Popen[bytes]


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def prepare_database(database_url: str) -> str:
    """Migrate, and create the demo login and the paper's study when they are missing."""
    engine = make_engine(database_url)
    try:
        upgrade(engine)
        with Session(engine) as db:
            if db.exec(select(User)).first() is None:
                create_user(db, DEMO_USER, DEMO_PASSWORD, "admin", actor="demo")
            protocol = load_protocol(PROTOCOLS_DIR / "frontal-approach.yaml")
            if db.exec(select(Study).where(Study.slug == protocol.slug)).first() is None:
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


def relay_output(child: Child, ready: threading.Event) -> None:
    """Copy a child's output to ours, and note when it says it is ready."""
    assert child.process.stdout is not None
    for line in child.process.stdout:
        sys.stdout.buffer.write(line)
        sys.stdout.flush()
        if b" ready" in line:
            ready.set()


def wait_until_ready(child: Child, ready: threading.Event, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not ready.wait(0.2):
        if child.process.poll() is not None:
            raise RuntimeError(f"the {child.name} exited early ({child.process.returncode})")
        if time.monotonic() > deadline:
            raise RuntimeError(f"the {child.name} was not ready within {timeout:.0f} s")


def wait_for_http(url: str, children: list[Child], timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for child in children:
            if child.process.poll() is not None:
                raise RuntimeError(f"the {child.name} exited early ({child.process.returncode})")
        try:
            with urllib.request.urlopen(url, timeout=1) as reply:
                if reply.status == 200:
                    return
        except (urllib.error.URLError, ConnectionError, TimeoutError):
            time.sleep(0.2)
    raise RuntimeError(f"{url} did not answer within {timeout:.0f} s")


def stop_all(children: list[Child], timeout: float = 15.0) -> None:
    """SIGINT each child (they shut down cleanly on it), then wait; kill what hangs."""
    for child in reversed(children):
        if child.process.poll() is None:
            child.process.send_signal(signal.SIGINT)
    for child in reversed(children):
        try:
            child.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            print(f"demo: the {child.name} did not stop in {timeout:.0f} s; killing it")
            child.process.kill()
            child.process.wait()
        print(f"demo: {child.name} stopped (exit {child.process.returncode})", flush=True)


def run_demo(port: int, data_dir: Path, host: str = "127.0.0.1") -> int:
    data_dir = data_dir.resolve()
    data_dir.mkdir(parents=True, exist_ok=True)
    database_url = f"sqlite:///{data_dir / 'navstudy.db'}"
    slug = prepare_database(database_url)
    config, untrained = runtime_config(data_dir)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    zenoh = write_demo_configs(data_dir / "zenoh", Robot(ROBOT_ID), endpoint)
    python = [sys.executable, "-m"]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    runtime_cmd = [*python, "policy_runtime", "runtime", "--robot", ROBOT_ID]
    runtime_cmd += ["--zenoh-config", str(zenoh["runtime"]), "--config", str(config)]
    runtime_cmd += ["--log-level", "WARNING"]
    sim_cmd = [*python, "policy_runtime", "sim", "--robot", ROBOT_ID]
    sim_cmd += ["--zenoh-config", str(zenoh["sim"])]
    if untrained:
        runtime_cmd.append("--allow-untrained")
    plans = [
        # Three processes share this machine's cores: torch must not spin waiting for them.
        ("runtime", runtime_cmd, {"OMP_WAIT_POLICY": "PASSIVE", **env}),
        ("simulator", sim_cmd, env),
        (
            "service",
            [*python, "service.cli", "serve", "--host", host, "--port", str(port)],
            {
                **env,
                "NAVSTUDY_DATABASE_URL": database_url,
                "NAVSTUDY_DATA_DIR": str(data_dir),
                "NAVSTUDY_ROBOT_ID": ROBOT_ID,
                "NAVSTUDY_ZENOH_CONFIG": str(zenoh["service"]),
            },
        ),
    ]
    children: list[Child] = []
    stop = {"signal": None}

    def on_signal(signum: int, _frame: object) -> None:
        stop["signal"] = signum

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        for name, command, child_env in plans:
            process = subprocess.Popen(
                command, env=child_env, start_new_session=True, stdout=subprocess.PIPE
            )
            child = Child(name, process)
            children.append(child)
            print(f"demo: {name} started (pid {process.pid})", flush=True)
            ready = threading.Event()
            threading.Thread(target=relay_output, args=(child, ready), daemon=True).start()
            if name == "runtime":
                # The runtime is the zenoh hub: the others connect once it listens.
                wait_until_ready(child, ready, timeout=120)
        url = f"http://{host}:{port}"
        wait_for_http(f"{url}/api/health", children, timeout=120)
        print(
            f"\nnavstudy demo is up: {url}/  (study '{slug}', robot '{ROBOT_ID}' simulated)\n"
            f"log in as {DEMO_USER} / {DEMO_PASSWORD}; "
            + (f"untrained (no checkpoint): {', '.join(untrained)}; " if untrained else "")
            + "press Ctrl-C to stop.\n",
            flush=True,
        )
        while stop["signal"] is None:
            exited = [c for c in children if c.process.poll() is not None]
            if exited:
                print(f"demo: the {exited[0].name} exited ({exited[0].process.returncode})")
                return 1
            time.sleep(0.2)
        return 0
    except RuntimeError as exc:
        print(f"demo: {exc}", file=sys.stderr)
        return 1
    finally:
        stop_all(children)
        for signum, handler in previous.items():
            signal.signal(signum, handler)
