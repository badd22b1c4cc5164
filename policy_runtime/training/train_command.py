"""Train a fusion policy by behaviour cloning (``navstudy train DATASET --modality ...``).

The paper's loss (L2 on the 5 waypoints plus lam * L1 on (v, omega)), a split by bag, batches
shuffled across the training bags, validation each epoch, CUDA when present. Writes
``last.pt``, ``best.pt`` (lowest validation loss), ``training_state.pt`` and ``history.csv`` into
``--out``; ``--resume`` continues from ``last.pt`` with its optimizer state. Deterministic under
``--seed`` on one device.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from policy_runtime.protocol import MODALITIES
from policy_runtime.training.step_choices import PRECISIONS, SCHEDULES


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", type=Path, help="folder made by `navstudy dataset build`")
    parser.add_argument("--modality", choices=MODALITIES, required=True)
    parser.add_argument("--out", required=True, type=Path, help="checkpoint folder")
    parser.add_argument("--seed", type=int, default=0)
    split = parser.add_mutually_exclusive_group()
    split.add_argument("--val-bags", nargs="+", default=(), metavar="BAG", help="bag names")
    split.add_argument("--val-fraction", type=float, default=0.2, help="of the bags, seeded")
    parser.add_argument(
        "--test-bags", nargs="+", default=(), metavar="BAG", help="held out of train and val"
    )
    parser.add_argument(
        "--arch",
        choices=("compact", "default"),
        default="compact",
        help="network widths: compact trains on a CPU in minutes; default is the production size",
    )
    parser.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")
    training_options(parser)


def training_options(parser: argparse.ArgumentParser) -> None:
    """The options ``navstudy train`` shares with ``navstudy reproduce``, spelt and checked alike;
    :func:`training_settings` turns them into :class:`TrainSettings` fields."""
    parser.add_argument("--epochs", type=int, default=20)
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--lr", type=float, default=3e-4, help="Adam learning rate")
    parser.add_argument("--lam", type=float, default=1.0, help="weight of the (v, omega) L1 term")
    parser.add_argument("--history", type=int, default=1, help="frames per sample (N)")
    parser.add_argument("--image-size", type=int, default=224, help="square input size, pixels")
    parser.add_argument(
        "--image-weights",
        type=Path,
        metavar="FILE",
        help="torchvision's ResNet-18 ImageNet state dict (resnet18-*.pth): the image encoder "
        "starts from it instead of from random weights",
    )
    parser.add_argument("--device", default="auto", help="auto (CUDA when present), cpu, cuda[:K]")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    _speed_options(parser)
    _augmentation_options(parser)


def training_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The :class:`TrainSettings` fields of :func:`training_options`, by name."""
    return {
        "epochs": args.epochs,
        "batch_size": args.batch_size,
        "lr": args.lr,
        "lam": args.lam,
        "architecture": args.arch,
        "history": args.history,
        "image_size": args.image_size,
        "device": args.device,
        "progress": not args.no_progress,
        "command_line": tuple(sys.argv),
        "image_weights": args.image_weights,
        "workers": args.workers,
        "weight_decay": args.weight_decay,
        "clip_grad_norm": args.clip_grad_norm,
        "schedule": args.schedule,
        "precision": args.precision,
        "patience": args.patience,
        "compile_backend": args.compile,
        "mirror": args.mirror,
        "color_jitter": args.color_jitter,
        "point_dropout": args.point_dropout,
        "extrinsic_noise_m": args.extrinsic_noise[0],
        "extrinsic_noise_rad": args.extrinsic_noise[1],
    }


def _speed_options(parser: argparse.ArgumentParser) -> None:
    fast = parser.add_argument_group(
        "speed and optimization (all off by default: off is the run of before, bit for bit)"
    )
    fast.add_argument("--workers", type=int, default=0, help="loader processes (0: in this one)")
    fast.add_argument("--precision", choices=PRECISIONS, default="fp32", help="fp16: CUDA only")
    fast.add_argument(
        "--compile",
        nargs="?",
        const="inductor",
        default=None,
        metavar="BACKEND",
        help="torch.compile the training forward pass (default backend: inductor)",
    )
    fast.add_argument("--schedule", choices=SCHEDULES, default="constant", help="of the lr")
    fast.add_argument("--weight-decay", type=float, default=0.0, help="> 0: AdamW")
    fast.add_argument("--clip-grad-norm", type=float, default=None, metavar="NORM")
    fast.add_argument(
        "--patience", type=int, default=None, help="stop after N epochs without a lower loss"
    )


def _augmentation_options(parser: argparse.ArgumentParser) -> None:
    augment = parser.add_argument_group("augmentation of the training samples (seeded; off: 0)")
    augment.add_argument(
        "--mirror", type=float, default=0.0, metavar="P", help="left-right mirror, probability"
    )
    augment.add_argument(
        "--color-jitter", type=float, default=0.0, metavar="J", help="contrast/brightness, +-J"
    )
    augment.add_argument(
        "--point-dropout", type=float, default=0.0, metavar="P", help="share of voxels dropped"
    )
    augment.add_argument(
        "--extrinsic-noise",
        type=float,
        nargs=2,
        default=(0.0, 0.0),
        metavar=("M", "RAD"),
        help="LiDAR mount error: standard deviations of its translation (m) and rotation (rad)",
    )


def run(args: argparse.Namespace) -> int:
    from policy_runtime.training.trainer import Trainer, TrainSettings

    settings = TrainSettings(
        dataset=args.dataset,
        out=args.out,
        modality=args.modality,
        seed=args.seed,
        val_bags=tuple(args.val_bags),
        val_fraction=args.val_fraction,
        test_bags=tuple(args.test_bags),
        resume=args.resume,
        **training_settings(args),
    )
    try:
        trainer = Trainer(settings)
        split = trainer.split
        print(
            f"training {args.modality} on {len(trainer.train_samples)} samples of "
            f"{len(split.train)} bag(s); validating on {', '.join(split.val) or 'none'}; "
            f"device {trainer.device}"
        )
        trainer.run()
    except ValueError as exc:  # TrainingError, DatasetError, CheckpointError, bad settings
        print(f"navstudy train: {exc}", file=sys.stderr)
        return 2
    print(f"best checkpoint: {args.out / 'best.pt'} (loss {trainer.best:.4f})")
    return 0
