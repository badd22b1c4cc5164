"""Cost of the simulator's work per tick, to check it keeps up in real time on a shared CPU.

Prints the median and p99 (ms) of a physics step with two people, a LiDAR scan (ray cast, then
PointCloud2 encoding), a camera frame (render, then JPEG) and an odometry message, over states
taken along a two_person/direct run, and the share of one core that the node's schedule (50 Hz
steps and odometry, 10 Hz LiDAR and camera) needs. Targets: LiDAR and camera under 15 ms each.

    python bench/bench_sim.py [--repeats 60]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

from policy_runtime import rosmsg
from policy_runtime.sim.camera import encode_jpeg
from policy_runtime.sim.simulation import Simulation


def timed(work: Callable[[], object], repeats: int) -> np.ndarray:
    """Milliseconds per call, one sample per call."""
    samples = np.empty(repeats)
    for i in range(repeats):
        start = time.perf_counter()
        work()
        samples[i] = (time.perf_counter() - start) * 1e3
    return samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=60)
    args = parser.parse_args()

    sim = Simulation()
    sim.load("two_person", "direct", seed=1)
    for _ in range(150):  # 3 s in: people about 5 m ahead, the robot moving
        sim.step(0.8, 0.1)

    points = sim.lidar_points()
    image = sim.camera_image()
    r = sim.robot
    results = {
        "physics step (2 people)": timed(lambda: sim.step(0.8, 0.1), args.repeats),
        "lidar cast": timed(sim.lidar_points, args.repeats),
        "lidar PointCloud2 encode": timed(
            lambda: rosmsg.encode_pointcloud2(points, 0.0), args.repeats
        ),
        "camera render 320x240": timed(sim.camera_image, args.repeats),
        "camera JPEG encode": timed(lambda: encode_jpeg(image), args.repeats),
        "odometry encode": timed(
            lambda: rosmsg.encode_odometry(0.0, r.x, r.y, r.yaw, r.v, r.omega), args.repeats
        ),
    }
    lidar_total = timed(lambda: rosmsg.encode_pointcloud2(sim.lidar_points(), 0.0), args.repeats)
    camera_total = timed(
        lambda: rosmsg.encode_compressed_image(sim.camera_jpeg(), 0.0), args.repeats
    )
    results["lidar scan total (cast + encode)"] = lidar_total
    results["camera frame total (render + JPEG + encode)"] = camera_total

    print(f"points per scan: {len(points)} of 28800 rays; repeats: {args.repeats}")
    print(f"{'stage':46s} {'median ms':>10s} {'p99 ms':>8s}")
    for name, samples in results.items():
        print(f"{name:46s} {np.median(samples):10.2f} {np.percentile(samples, 99):8.2f}")
    per_second = (
        50 * np.median(results["physics step (2 people)"])
        + 50 * np.median(results["odometry encode"])
        + 10 * np.median(lidar_total)
        + 10 * np.median(camera_total)
    )
    print(f"share of one core at 50/10/10 Hz: {per_second / 10:.1f} %")
    for name, samples, target in (("lidar", lidar_total, 15.0), ("camera", camera_total, 15.0)):
        verdict = "ok" if np.median(samples) < target else "OVER"
        print(f"{name} target < {target:.0f} ms median: {verdict}")


if __name__ == "__main__":
    main()
