"""Cost of the fusion policy's perception and inference, batch 1, as the runtime runs them.

Prints median and p99 (ms) of: voxelizing a 28,800-point VLP-16-like cloud and a 131,072-point
64-beam cloud (with the LiDAR-to-base extrinsics, as the runtime does); decoding a 1280x720 JPEG
to the normalized 3x224x224 tensor; each encoder and the decision head; and whole control steps
from the raw CDR messages (PointCloud2 and CompressedImage bytes) to (waypoints, v, omega) for
the multimodal, LiDAR-only and RGB-only policies; plus each model's parameter count.

Targets on a 2-core CPU: voxelize 28,800 points < 2 ms and 131,072 < 6 ms (median);
multimodal step < 60 ms median and < 100 ms p99; LiDAR-only step < 35 ms median;
multimodal model < 20 M parameters.

    python bench/bench_policy.py [--device cpu|cuda|auto] [--threads 2] [--repeats 200]

On a CPU that other processes keep busy, OpenMP's spinning threads wait for a descheduled peer
and steps take up to 10x longer; ``OMP_WAIT_POLICY=PASSIVE`` (set before the run) makes idle
threads sleep, which helps there but costs wake-up latency on an idle machine (about 1.5x).
The policy in effect and the load average are printed with the figures.
"""

from __future__ import annotations

import argparse
import io
import math
import os
import time
from collections.abc import Callable

import numpy as np
import torch
from PIL import Image

from policy_runtime import rosmsg
from policy_runtime.model import FusionPolicy, select_device
from policy_runtime.perception import (
    points_from_pointcloud2,
    preprocess_image,
    voxelize,
)

LIDAR_TO_BASE = np.array(  # a VLP-16 0.45 m above base_link, 0.1 m ahead (as on a Jackal)
    [[1.0, 0.0, 0.0, 0.1], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.45], [0.0, 0.0, 0.0, 1.0]]
)


def spinning_lidar(beams: int, columns: int, fov_deg: tuple[float, float], seed: int) -> np.ndarray:
    """(beams * columns, 4) x, y, z, intensity of a spinning LiDAR in a cluttered scene.

    Ground 0.45 m below the sensor, walls 2 to 15 m away, and about 1 ray in 5 hitting a nearby
    person or object: a realistic share of points inside the 8 x 6 m crop.
    """
    rng = np.random.default_rng(seed)
    elevation = np.deg2rad(np.linspace(*fov_deg, beams))[:, None]
    azimuth = np.linspace(-math.pi, math.pi, columns, endpoint=False)[None, :]
    wall = rng.uniform(2.0, 15.0, size=(1, columns)) + rng.normal(0, 0.02, size=(beams, columns))
    ground = np.where(elevation < 0, 0.45 / np.sin(-np.minimum(elevation, -1e-3)), np.inf)
    ranges = np.minimum(wall / np.cos(elevation), ground)
    near = rng.random((beams, columns)) < 0.2
    ranges = np.where(near, rng.uniform(0.5, 6.0, size=ranges.shape), ranges)
    ranges[rng.random(ranges.shape) < 0.02] = np.nan  # no return
    x = ranges * np.cos(elevation) * np.cos(azimuth)
    y = ranges * np.cos(elevation) * np.sin(azimuth)
    z = ranges * np.sin(elevation)
    intensity = rng.uniform(0, 255, size=ranges.shape)
    return np.stack([x, y, z, intensity], axis=-1).reshape(-1, 4).astype(np.float32)


def camera_jpeg(width: int = 1280, height: int = 720, seed: int = 0) -> bytes:
    """A textured 720p frame (smooth gradients, blobs, noise) as a ZED2 would send, JPEG q90."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    frame = np.stack(
        [
            128 + 100 * np.sin(xx / 70.0) * np.cos(yy / 50.0),
            128 + 90 * np.cos((xx + yy) / 90.0),
            128 + 80 * np.sin(yy / 30.0),
        ],
        axis=-1,
    )
    frame += rng.normal(0, 12, size=frame.shape)
    buffer = io.BytesIO()
    Image.fromarray(np.clip(frame, 0, 255).astype(np.uint8)).save(buffer, "JPEG", quality=90)
    return buffer.getvalue()


def timed(
    work: Callable[[], object], repeats: int, sync: Callable[[], None]
) -> tuple[np.ndarray, np.ndarray]:
    """Wall-clock and process-CPU milliseconds per call after a warm-up, one sample per call.

    The minimum and the CPU time are printed too because the machine is shared: the minimum is
    what the code costs when it has the cores, and when wall time is far above CPU time /
    threads, other processes took the cores, not this code.
    """
    for _ in range(max(5, repeats // 20)):
        work()
    sync()
    wall, cpu = np.empty(repeats), np.empty(repeats)
    for i in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        work()
        sync()
        wall[i] = (time.perf_counter() - start) * 1e3
        cpu[i] = (time.process_time() - start_cpu) * 1e3
    return wall, cpu


def report(name: str, samples: tuple[np.ndarray, np.ndarray], target: str = "") -> None:
    wall, cpu = samples
    print(
        f"{name:<44} median {np.median(wall):7.2f} ms  p99 {np.percentile(wall, 99):7.2f} ms"
        f"  min {wall.min():7.2f} ms  (cpu {np.median(cpu):7.2f} ms)  {target}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu", help="cpu, cuda, cuda:K or auto")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=200)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    try:
        device = select_device(args.device)
    except ValueError as exc:
        parser.error(str(exc))
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    name = torch.cuda.get_device_name(device) if device.type == "cuda" else "CPU"
    print(f"device {device} ({name}), torch {torch.__version__}, {args.threads} threads, batch 1")
    print(
        "load average at start: {:.1f} {:.1f} {:.1f} (other processes share the CPU)".format(
            *os.getloadavg()
        )
    )

    vlp16 = spinning_lidar(16, 1800, (-15.0, 15.0), seed=1)
    os64 = spinning_lidar(64, 2048, (-22.5, 22.5), seed=2)
    for cloud, label in ((vlp16, "voxelize VLP-16"), (os64, "voxelize 64-beam")):
        occupied = int(voxelize(cloud, extrinsics=LIDAR_TO_BASE).sum())
        target = "(< 2 ms)" if len(cloud) < 100_000 else "(< 6 ms)"
        report(
            f"{label} {len(cloud):,} pts ({occupied:,} cells)",
            timed(lambda c=cloud: voxelize(c, extrinsics=LIDAR_TO_BASE), args.repeats, sync),
            target,
        )
    cloud_cdr = rosmsg.encode_pointcloud2(vlp16, stamp=1.0)
    jpeg = camera_jpeg()
    image_cdr = rosmsg.encode_compressed_image(jpeg, stamp=1.0)
    report(
        "PointCloud2 CDR -> (N, 3) points",
        timed(lambda: points_from_pointcloud2(cloud_cdr), args.repeats, sync),
    )
    report(
        f"JPEG 1280x720 ({len(jpeg) // 1024} KiB) -> 3x224x224",
        timed(lambda: preprocess_image(jpeg), args.repeats, sync),
    )

    goal = torch.tensor([[2.5, 0.3]], device=device)

    def lidar_input() -> torch.Tensor:
        points = points_from_pointcloud2(cloud_cdr)
        grid = voxelize(points, extrinsics=LIDAR_TO_BASE, as_torch=True)
        return grid.unsqueeze(0).to(device, non_blocking=True)

    def image_input() -> torch.Tensor:
        frame = rosmsg.decode_compressed_image(image_cdr)
        return preprocess_image(frame.data).unsqueeze(0).to(device, non_blocking=True)

    targets = {"multimodal": "(< 60 ms median, < 100 ms p99)", "lidar": "(< 35 ms median)"}
    for modality in ("multimodal", "lidar", "rgb"):
        policy = FusionPolicy(modality).to(device).eval()
        count = policy.parameter_count()
        limit = "(< 20 M)" if modality == "multimodal" else ""
        print(f"{modality} parameters: {count:,} {limit}")

        def step(policy: FusionPolicy = policy) -> tuple[torch.Tensor, torch.Tensor]:
            lidar = policy.encode_lidar(lidar_input()).unsqueeze(1) if policy.uses_lidar else None
            image = policy.encode_image(image_input()).unsqueeze(1) if policy.uses_image else None
            waypoints, action = policy.decide(lidar, image, goal)
            return waypoints.cpu(), action.cpu()

        with torch.inference_mode():
            voxels, image = lidar_input(), image_input()
            lidar_features = torch.zeros(1, 1, policy.config.lidar_features, device=device)
            image_features = torch.zeros(1, 1, policy.config.image_features, device=device)
            stages: dict[str, Callable[[], object]] = {}
            if policy.uses_lidar:
                stages["LiDAR encoder"] = lambda p=policy, v=voxels: p.encode_lidar(v)
            if policy.uses_image:
                stages["image encoder"] = lambda p=policy, i=image: p.encode_image(i)
            stages["decision head"] = lambda p=policy, lf=lidar_features, imf=image_features: (
                p.decide(lf if p.uses_lidar else None, imf if p.uses_image else None, goal)
            )
            for stage, work in stages.items():
                report(f"  {modality}: {stage}", timed(work, args.repeats, sync))
            report(
                f"  {modality}: control step from CDR bytes",
                timed(step, args.repeats, sync),
                targets.get(modality, ""),
            )


if __name__ == "__main__":
    main()
    print("load average at end: {:.1f} {:.1f} {:.1f}".format(*os.getloadavg()))
