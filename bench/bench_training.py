"""Training throughput: samples a second for loading and for a training step, per modality, with
0 and 2 loader workers.

The data are simulator drives written as SCAND-style bags (a VLP-16 scan and a camera frame at
10 Hz, odometry at 50 Hz, the joystick at 20 Hz) and built into a dataset as ``navstudy dataset
build`` does. Loading is the loader alone (decode the voxel indices and the JPEG, stack a batch);
a training step is forward, backward and the optimizer on the device, timed over whole epochs of
``Trainer.run`` (the checkpoint writes of each epoch included, a small share).

    python bench/bench_training.py [--arch default|compact] [--device cpu|cuda] [--seconds 12]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import torch

from policy_runtime.model import FusionPolicy
from policy_runtime.protocol import MODALITIES
from policy_runtime.sim.camera import encode_jpeg
from policy_runtime.sim.simulation import DT_S, Simulation
from policy_runtime.training.bag_writer import DemonstrationBagWriter
from policy_runtime.training.batches import DemonstrationSamples, loader
from policy_runtime.training.dataset_build import build_dataset
from policy_runtime.training.dataset_command import translation
from policy_runtime.training.demonstrations import ExtractionSpec
from policy_runtime.training.profiles import SCAND_SPOT
from policy_runtime.training.shards import Dataset
from policy_runtime.training.trainer import ARCHITECTURES, Trainer, TrainSettings

START = 1000.0  # bag clock, seconds
LIDAR_HEIGHT_M = 0.35


def write_drive(path: Path, seconds: float, seed: int) -> None:
    """A simulated Jackal driving a gentle arc past the scenario's people, as a ROS 1 bag."""
    sim = Simulation()
    sim.load("two_person", "direct", seed=seed)
    v, omega = 0.8, 0.05
    with DemonstrationBagWriter(path, "ros1") as bag:
        for step in range(round(seconds / DT_S)):
            t = START + step * DT_S
            r = sim.robot
            bag.write_odom(t, r.x, r.y, r.yaw, r.v, r.omega)
            if step % 2 == 0:
                bag.write_joystick(t, v, omega)
            if step % 5 == 0:
                bag.write_scan(t, sim.lidar_points())
                bag.write_frame(t + 0.01, encode_jpeg(sim.camera_image()))
            sim.step(v, omega)


def make_dataset(folder: Path, bags: int, seconds: float) -> Dataset:
    paths = [folder / f"drive{i}.bag" for i in range(bags)]
    for seed, path in enumerate(paths):
        write_drive(path, seconds, seed)
    spec = ExtractionSpec(extrinsics=translation([0.0, 0.0, LIDAR_HEIGHT_M]), every=1)
    build_dataset(paths, folder / "dataset", SCAND_SPOT, spec, progress=False)
    return Dataset(folder / "dataset")


def training_samples(dataset: Dataset, modality: str) -> DemonstrationSamples:
    """Every sample of the dataset as the modality's policy reads it (its own specs)."""
    policy = FusionPolicy(modality)
    return DemonstrationSamples(
        list(dataset.shards.values()),
        lidar=policy.uses_lidar,
        image=policy.uses_image,
        history=1,
        voxel_spec=policy.voxel_spec,
        image_spec=policy.image_spec,
    )


def loading_rate(samples: DemonstrationSamples, workers: int, batch_size: int) -> float:
    """Samples a second through the loader alone, over every sample once after one warm-up
    batch (which also starts the workers)."""
    batches = iter(loader(samples, batch_size, shuffle_seed=0, workers=workers))
    next(batches)
    start, count = time.perf_counter(), 0
    for batch in batches:
        count += len(batch)
    if count == 0:
        raise SystemExit("too few samples for a rate: give --seconds or --bags more")
    return count / (time.perf_counter() - start)


def training_rate(
    dataset: Dataset, folder: Path, modality: str, workers: int, args: argparse.Namespace
) -> float:
    """Samples a second of whole training epochs (forward, backward, step, checkpoint writes)."""
    settings = TrainSettings(
        dataset=dataset.folder,
        out=folder / f"run-{modality}-{workers}",
        modality=modality,
        epochs=args.epochs,
        batch_size=args.batch_size,
        val_fraction=0.0,
        architecture=args.arch,
        device=args.device,
        progress=False,
        workers=workers,
    )
    trainer = Trainer(settings, log=lambda _m: None)
    start = time.perf_counter()
    trainer.run()
    return len(trainer.train_samples) * args.epochs / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arch", choices=sorted(ARCHITECTURES), default="default")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--bags", type=int, default=2)
    parser.add_argument("--seconds", type=float, default=12.0, help="of driving per bag")
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--epochs", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(2)
    with tempfile.TemporaryDirectory(prefix="bench-training-") as name:
        folder = Path(name)
        dataset = make_dataset(folder, args.bags, args.seconds)
        samples = dataset.manifest["totals"]["samples"]
        print(
            f"dataset: {samples} samples from {args.bags} simulated bags; architecture "
            f"{args.arch}, batch {args.batch_size}, device {args.device}, torch "
            f"{torch.__version__}, {torch.get_num_threads()} threads"
        )
        print(
            f"{'modality':<11} {'workers':>7} {'loading samples/s':>18} {'training samples/s':>19}"
        )
        for modality in MODALITIES:
            samples = training_samples(dataset, modality)
            for workers in (0, 2):
                load = loading_rate(samples, workers, args.batch_size)
                train = training_rate(dataset, folder, modality, workers, args)
                print(f"{modality:<11} {workers:>7} {load:>18.1f} {train:>19.1f}")


if __name__ == "__main__":
    main()
