"""Latency and jitter of the policy runtime on loopback, against the targets its README sets.

The runtime runs as its own process (``python -m policy_runtime runtime``, listening on a unix
socket); this process is the robot: a scripted peer (testkit/robot_peer.py) with real CDR streams,
a VLP-16-sized cloud (28,800 points) at 10 Hz, a 640x480 JPEG camera at 10 Hz, odometry at
50 Hz. Figures, each as median and p99:

1. planner switch as a raw zenoh query (target p99 < 5 ms);
2. e-stop request sent -> first zero Twist received on cmd_vel (target p99 < 20 ms);
3. last LiDAR frame -> first zero Twist (watchdog 0.3 s; target: 0.3 s + at most one tick);
4. control tick jitter at 10 Hz during a trial with the idle planner (the machine's baseline),
   the classical planner, and the untrained multimodal model, which encodes every LiDAR and
   camera frame in the runtime's encoder process (target p99 < 5 ms). Jitter is each cmd_vel
   arrival's distance from the ideal 100 ms grid (through the median arrival), so it includes
   the tick's lateness, the planner head's run time and zenoh's delivery; arrivals are taken in
   a process that only listens (bench/cmd_vel_listener.py), not in the busy robot peer. Each
   line also gives the frames encoded per second and the runtime's own command lateness p99
   (cmd_vel published vs the tick's deadline), both from its status;
5. the classical planner's tick on obstacles from the 28,800-point cloud (in this process);
6. the robot wire's decode cost per message (in this process): the VLP-16 cloud, the camera
   frame, odometry and a Twist as the runtime's sensor threads read them, and the cmd_vel Twist
   as the control tick writes it.

``--ros`` picks the robot wire the runtime, the peers and the listener speak (ros2dds, the
default; rmw_zenoh; ros1): run it once per wire to compare them.

Figures 1, 2 and 4 are measured twice in one run: with the logins and access-control list of
``navstudy demo`` (the runtime is the hub; this process is the service and the robot's bridge,
two logins, and the listener logs in as the observer), and local-only without authentication,
for the overhead; ``--mode`` measures one of them only.

``--load N`` runs N busy-looping processes during the jitter phases, the way other jobs on a
robot's computer (a ROS driver, a bridge) take CPU from the runtime.

Usage: ``python bench/bench_runtime.py [--quick] [--load N] [--mode logins|local|both]
[--ros ros2dds|rmw_zenoh|ros1]``
(``--quick``: fewer repetitions).
"""

from __future__ import annotations

import argparse
import io
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from policy_runtime import rosmsg
from policy_runtime.node.clearance import clearance_field
from policy_runtime.node.config import ClassicalPlannerConfig, RuntimeConfig
from policy_runtime.node.obstacles import obstacle_points
from policy_runtime.node.planners.base import Observation
from policy_runtime.node.planners.classical import DynamicWindowPlanner
from policy_runtime.node.sensors import decode_camera_frame
from policy_runtime.perception.pointcloud import points_from_pointcloud2
from policy_runtime.wires import DEFAULT_WIRE, WIRE_NAMES, WireName, wire
from testkit.processes import Network, spawn_runtime
from testkit.robot_peer import LIDAR_HEIGHT_M, RobotPeer, person_points

ROOT = Path(__file__).resolve().parents[1]

RATE_HZ = 10.0
CONFIG = """
control_rate_hz: 10
safety: {max_accel_mps2: 10.0, max_angular_accel_radps2: 30.0, event_interval_s: 0.0}
planners:
  multimodal: {kind: learned}
  classical: {kind: classical}
  external: {kind: external}
  idle: {kind: idle}
"""


def vlp16_cloud(person: tuple[float, float] = (4.0, 0.5)) -> np.ndarray:
    """28,800 points (16 rings x 1800) of a 6 m wide walkway and its floor, plus a person,
    in the base frame."""
    elevation = np.radians(np.linspace(-15.0, 15.0, 16))[:, None]
    azimuth = np.linspace(-math.pi, math.pi, 1800, endpoint=False)[None, :]
    with np.errstate(divide="ignore"):
        wall = np.where(np.abs(np.sin(azimuth)) > 1e-6, 3.0 / np.abs(np.sin(azimuth)), np.inf)
        floor = np.where(elevation < 0, LIDAR_HEIGHT_M / np.tan(-elevation), np.inf)
    horizontal = np.minimum(np.minimum(wall, floor), 30.0)
    points = np.stack(
        (
            horizontal * np.cos(azimuth),
            horizontal * np.sin(azimuth),
            LIDAR_HEIGHT_M + horizontal * np.tan(elevation),
        ),
        axis=2,
    ).reshape(-1, 3)
    body = person_points(*person)
    points[: len(body)] = body
    return points


def camera_jpeg() -> bytes:
    rng = np.random.default_rng(0)
    pixels = rng.integers(0, 255, (480, 640, 3), dtype=np.uint8)
    buffer = io.BytesIO()
    Image.fromarray(pixels).save(buffer, "JPEG", quality=80)
    return buffer.getvalue()


def summary(name: str, samples_s: list[float], target: str) -> None:
    ms = np.asarray(samples_s) * 1e3
    median, p99 = np.median(ms), np.percentile(ms, 99)
    print(
        f"{name:<52} n={len(ms):<4} median {median:8.2f} ms   p99 {p99:8.2f} ms"
        f"   max {ms.max():8.2f} ms   {target}"
    )


@dataclass(frozen=True)
class Peers:
    """Who talks to the runtime: ``control`` plays the service (switches, trials, e-stops, and
    hears status), ``robot`` the robot's bridge (sensors in, cmd_vel and plans out). Without
    logins both are one unauthenticated peer."""

    control: RobotPeer
    robot: RobotPeer
    network: Network


@contextmanager
def peers(network: Network) -> Iterator[Peers]:
    if network.folder is None:
        with RobotPeer(network.endpoint, ros=network.ros) as both:
            yield Peers(both, both, network)
        return
    with (
        RobotPeer(
            network.endpoint, zenoh_config=network.config("service"), ros=network.ros
        ) as control,
        RobotPeer(
            network.endpoint,
            zenoh_config=network.config("robot-jackal1"),
            service=False,
            ros=network.ros,
        ) as robot,
    ):
        yield Peers(control, robot, network)


def bench_switch(peers: Peers, repetitions: int, label: str) -> list[float]:
    names = ["classical", "external", "idle"]
    samples = []
    for i in range(repetitions):
        start = time.perf_counter()
        reply = peers.control.switch(names[i % 3])
        samples.append(time.perf_counter() - start)
        assert reply["ok"], reply
    summary(f"planner switch, raw zenoh query{label}", samples, "target p99 < 5 ms")
    return samples


def relaying(robot: RobotPeer, since: float) -> None:
    robot.wait_command(lambda c: c.v > 0.0, since=since, timeout=5.0)


def bench_estop(peers: Peers, repetitions: int, label: str) -> list[float]:
    control, robot = peers.control, peers.robot
    assert control.switch("external")["ok"]
    replies, first_zero = [], []
    for _ in range(repetitions):
        relaying(robot, time.monotonic())
        sent = time.monotonic()
        reply = control.estop(True)
        replied = time.monotonic()
        zero = robot.wait_command(lambda c: c.v == 0.0, since=sent, timeout=5.0)
        assert reply["engaged"]
        replies.append(replied - sent)
        first_zero.append(zero.at - sent)
        control.estop(False)
    summary(f"e-stop request -> reply{label}", replies, "")
    summary(f"e-stop request -> first zero Twist{label}", first_zero, "target p99 < 20 ms")
    return first_zero


def bench_watchdog(robot: RobotPeer, cloud: np.ndarray, repetitions: int) -> None:
    latencies = []
    for _ in range(repetitions):
        lidar = robot.stream_lidar(rate_hz=10.0, points=cloud)
        relaying(robot, time.monotonic())
        lidar.stop()
        last_frame = lidar.last_at
        zero = robot.wait_command(lambda c: c.v == 0.0, since=last_frame, timeout=5.0)
        latencies.append(zero.at - last_frame)
    summary(
        "last LiDAR frame -> first zero Twist", latencies, "target 300 ms + at most one 100 ms tick"
    )


def grid_deviation(arrivals: list[float], period: float) -> np.ndarray:
    """How far each arrival is from the ideal grid ``t0 + k * period``, in absolute value, with
    ``t0`` the median offset (so one odd sample does not shift the grid)."""
    times = np.asarray(arrivals)
    offsets = times - np.round((times - times[0]) / period) * period
    return np.abs(offsets - np.median(offsets))


def listen_cmd_vel(network: Network, count: int) -> subprocess.Popen[str]:
    """Start bench/cmd_vel_listener.py for ``count`` samples, logged in as the observer; return
    once it is subscribed."""
    # the default topics, as CONFIG keeps them, on the network's wire
    key = wire(network.ros).key(RuntimeConfig().topics.cmd_vel, rosmsg.TWIST)
    config = str(network.client_file("observer"))
    listener = subprocess.Popen(
        [sys.executable, str(ROOT / "bench" / "cmd_vel_listener.py"), config, key, str(count)],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert listener.stdout is not None and listener.stdout.readline().strip() == "ready"
    return listener


def bench_jitter(peers: Peers, seconds: float, planner: str, label: str) -> list[float]:
    control, robot = peers.control, peers.robot
    assert control.switch(planner)["ok"], planner
    trial = control.start_trial(f"bench-{planner}", goal_distance_m=20.0, timeout_s=600.0)
    assert trial["ok"], trial
    warm_up = int(RATE_HZ)  # the first second: let the encoders warm up
    count = int(seconds * RATE_HZ)
    listener = listen_cmd_vel(peers.network, warm_up + count)
    plans_before = len(robot.plans())
    output, _ = listener.communicate(timeout=seconds + 60.0)
    plans = len(robot.plans()) - plans_before
    status = control.wait_status(lambda s: True, since=time.monotonic())
    assert control.stop_trial(f"bench-{planner}")["ok"]
    jitter = list(grid_deviation(json.loads(output)[warm_up:], 1.0 / RATE_HZ))
    summary(f"tick jitter at 10 Hz, {label}", jitter, "target p99 < 5 ms")
    rates = ", ".join(f"{k} {v:.1f}/s" for k, v in status["encoded_hz"].items()) or "none"
    print(
        f"  {plans} plans; frames encoded: {rates}; the runtime's own command lateness p99 over "
        f"its last 100 ticks: {status['tick_late_p99_ms']:.2f} ms"
    )
    return jitter


def busy_loops(count: int) -> list[subprocess.Popen[bytes]]:
    """``count`` processes that keep one CPU each busy until killed."""
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(count)]


def bench_classical(cloud: np.ndarray, repetitions: int) -> None:
    config = RuntimeConfig()
    planner = DynamicWindowPlanner(ClassicalPlannerConfig(kind="classical"), config.safety)
    sensor = (cloud - (0.0, 0.0, LIDAR_HEIGHT_M)).astype(np.float32)
    extract, plan = [], []
    for _ in range(repetitions):
        start = time.perf_counter()
        obstacles = obstacle_points(sensor, config.lidar.matrix(), config.safety)
        field = clearance_field(obstacles)
        middle = time.perf_counter()
        planner.plan(Observation(0.0, (6.0, 0.0), obstacles, field, (0.5, 0.0)))
        extract.append(middle - start)
        plan.append(time.perf_counter() - middle)
    print(f"classical planner: {len(cloud)} points -> {len(obstacles)} obstacle cells")
    summary("  obstacles + clearance field (sensor thread)", extract, "per LiDAR frame")
    summary("  dynamic-window plan (control tick)", plan, "target < 5 ms")


def bench_decode(ros: WireName, cloud: np.ndarray, repetitions: int) -> None:
    """What a message costs the runtime on wire ``ros``: each sensor sample decoded as its
    sensor thread does (the cloud to its x, y, z; the camera frame to a checked JPEG), and the
    cmd_vel Twist encoded as the tick does."""
    codec = wire(ros).codec
    sensor = (cloud - (0.0, 0.0, LIDAR_HEIGHT_M)).astype(np.float32)
    samples = {
        f"PointCloud2 ({len(cloud)} points) -> xyz": (
            codec.encode_pointcloud2(sensor, 1.0),
            lambda raw: points_from_pointcloud2(codec.decode_pointcloud2(raw)),
        ),
        "CompressedImage (640x480 JPEG)": (
            codec.encode_compressed_image(camera_jpeg(), 1.0),
            lambda raw: decode_camera_frame(raw, codec),
        ),
        "Odometry": (codec.encode_odometry(1.0, 1.0, 2.0, 0.3, 0.5, 0.1), codec.decode_odometry),
        "Twist": (codec.encode_twist(0.5, 0.1), codec.decode_twist),
    }
    print(f"{ros} wire, per message:")
    for name, (raw, decode) in samples.items():
        times = []
        for _ in range(repetitions):
            start = time.perf_counter()
            decode(raw)
            times.append(time.perf_counter() - start)
        summary(f"  decode {name}, {len(raw)} bytes", times, "")
    encodes = []
    for _ in range(repetitions):
        start = time.perf_counter()
        codec.encode_twist(0.5, 0.1)
        encodes.append(time.perf_counter() - start)
    summary("  encode the cmd_vel Twist", encodes, "")


def run_mode(network: Network, folder: Path, cloud: np.ndarray, args: argparse.Namespace) -> dict:
    """One runtime process and its peers on ``network``; the figures of this mode by name."""
    reps = 0.3 if args.quick else 1.0
    label = " (logins + ACL)" if network.folder is not None else " (local, no auth)"
    config_path = folder / "runtime.yaml"
    config_path.write_text(CONFIG)
    extra = ("--config", str(config_path), "--allow-untrained", "--device", "cpu")
    process = spawn_runtime(network, folder / f"runtime-{label.strip(' ()')[:5]}.log", *extra)
    figures: dict[str, list[float]] = {}
    try:
        with peers(network) as both:
            control, robot = both.control, both.robot
            control.wait_until(control.runtime_alive, 10.0, "runtime liveliness")
            robot.stream_odom(rate_hz=50.0)
            robot.stream_move_base(0.3, 0.0, rate_hz=20.0)
            lidar = robot.stream_lidar(rate_hz=10.0, points=cloud)
            control.wait_status(lambda s: s["sensor_age_s"]["lidar"] is not None, timeout=10.0)
            figures["switch"] = bench_switch(both, int(1000 * reps), label)
            figures["estop"] = bench_estop(both, int(60 * reps), label)
            lidar.stop()
            if network.folder is None:  # the same with logins: the watchdog is the runtime's own
                bench_watchdog(robot, cloud, int(15 * reps))
            robot.stream_lidar(rate_hz=10.0, points=cloud)
            robot.stream_image(rate_hz=10.0, jpeg=camera_jpeg())
            hogs = busy_loops(args.load)
            if hogs:
                print(f"jitter runs with {len(hogs)} busy-looping process(es) beside the runtime")
            try:
                for planner, name in (
                    ("idle", "idle planner (baseline)"),
                    ("classical", "classical planner"),
                    ("multimodal", "multimodal model encoding"),
                ):
                    figures[planner] = bench_jitter(both, 30.0 * reps, planner, name + label)
            finally:
                for hog in hogs:
                    hog.kill()
                    hog.wait()
    finally:
        process.terminate()
        process.wait(timeout=30.0)
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")
    parser.add_argument(
        "--load", type=int, default=0, metavar="N", help="busy processes during the jitter runs"
    )
    parser.add_argument("--mode", choices=["both", "logins", "local"], default="both")
    parser.add_argument("--ros", choices=WIRE_NAMES, default=DEFAULT_WIRE, help="the robot wire")
    args = parser.parse_args()
    cloud = vlp16_cloud()
    load = ", ".join(f"{value:.1f}" for value in os.getloadavg())
    print(
        f"policy runtime benchmark (loopback, {args.ros} wire, {len(cloud)}-point cloud; "
        f"{os.cpu_count()} CPUs, load average {load})"
    )
    bench_classical(cloud, int(200 * (0.3 if args.quick else 1.0)))
    bench_decode(args.ros, cloud, int(300 * (0.3 if args.quick else 1.0)))
    folder = Path(tempfile.mkdtemp(prefix="nzb-", dir="/tmp"))
    results = {}
    try:
        for mode in ("local", "logins") if args.mode == "both" else (args.mode,):
            endpoint = f"unixsock-stream/{folder / f'{mode}.sock'}"
            network = (
                Network.with_logins(folder / "zenoh", endpoint, ros=args.ros)
                if mode == "logins"
                else Network(endpoint, ros=args.ros)
            )
            results[mode] = run_mode(network, folder, cloud, args)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    if len(results) == 2:
        print("overhead of logins + ACL (ratio of medians, and of p99s, logins / local):")
        for name in results["local"]:
            local, logins = np.asarray(results["local"][name]), np.asarray(results["logins"][name])
            print(
                f"  {name:<10} median {np.median(logins) / np.median(local):5.2f}x   "
                f"p99 {np.percentile(logins, 99) / np.percentile(local, 99):5.2f}x"
            )


if __name__ == "__main__":
    main()
