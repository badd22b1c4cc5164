"""Behaviour cloning of a fusion policy on a demonstration dataset, resumable and deterministic.

Why it is built this way:

- The split is by bag, never by frame: consecutive frames of one bag are nearly the same input,
  so a frame split would measure memory, not generalization. Training batches are shuffled across
  all training bags.
- Determinism: the model is initialized under ``seed``; each epoch reseeds torch's global RNG
  (dropout) and the shuffling generator from (seed, epoch) alone. So epoch k does the same thing
  whether the run got there uninterrupted or resumed from epoch k - 1's checkpoint.
- Resuming: after every epoch ``last.pt`` (a normal policy checkpoint) and ``training_state.pt``
  (optimizer state, losses so far, the sha256 of ``last.pt`` it belongs to) are written, each
  atomically. ``best.pt`` is the epoch with the lowest validation loss: the file to ship.
- Every checkpoint's metadata holds the dataset manifest's sha256, the split and the command line,
  so a checkpoint says what it was trained on and how.
- The test bags (``test_bags``) are scored every epoch with every metric of
  :mod:`~policy_runtime.training.metrics`, as the paper's test-loss-per-epoch figures need; they
  never choose ``best.pt`` or stop a run (validation does), so they stay unseen by training.
- The network's plan length and its voxel grid come from the dataset's manifest (its plan and
  voxel specs), so that a model predicts the labels and sees the voxels the dataset holds.
"""

from __future__ import annotations

import csv
import hashlib
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from policy_runtime.model import (
    FusionPolicy,
    PolicyConfig,
    atomic_torch_save,
    bc_loss,
    checkpoint_sha256,
    load_checkpoint,
    save_checkpoint,
    select_device,
)
from policy_runtime.perception import ImageSpec, VoxelSpec
from policy_runtime.protocol import Modality
from policy_runtime.training.augment import Augmentation
from policy_runtime.training.batches import Batch, DemonstrationSamples, loader
from policy_runtime.training.extrinsics import trained_extrinsics
from policy_runtime.training.labels import PlanSpec
from policy_runtime.training.metrics import (
    LOSS_NAMES,
    METRIC_NAMES,
    MetricTotals,
    pooled,
    sample_metrics,
    waypoint_names,
)
from policy_runtime.training.optimization import StepOptions, Stepper, should_stop
from policy_runtime.training.shards import Dataset
from policy_runtime.training.step_choices import Precision, Schedule

LAST, BEST, STATE, HISTORY = "last.pt", "best.pt", "training_state.pt", "history.csv"

# A smaller network than the production default, for training on a CPU in minutes (the shipped
# simulator checkpoints and the tests); same architecture, narrower layers.
COMPACT = PolicyConfig(
    lidar_channels=(8, 16, 32),
    lidar_reduced_channels=8,
    lidar_features=64,
    image_features=64,
    goal_features=32,
    rnn_hidden=64,
    fusion_hidden=128,
    plan_features=64,
    transformer_width=64,
    transformer_heads=4,
    transformer_layers=1,
    action_hidden=32,
    dropout=0.0,
)
ARCHITECTURES = {"default": PolicyConfig(), "compact": COMPACT}


@dataclass(frozen=True)
class TrainSettings:
    """One training run; ``command_line`` is stored in the checkpoints as given."""

    dataset: Path
    out: Path
    modality: Modality = "multimodal"
    epochs: int = 20
    batch_size: int = 16
    lr: float = 3e-4
    lam: float = 1.0
    seed: int = 0
    val_bags: tuple[str, ...] = ()
    val_fraction: float = 0.2
    test_bags: tuple[str, ...] = ()
    architecture: str = "compact"
    history: int = 1
    image_size: int = 224
    device: str = "auto"
    resume: bool = False
    progress: bool = True
    command_line: tuple[str, ...] = ()
    image_weights: Path | None = None
    """torchvision's ResNet-18 ImageNet file, to start the image encoder's trunk from."""
    workers: int = 0
    """Loader processes; 0 decodes in the training process (the samples do not change)."""
    weight_decay: float = 0.0
    clip_grad_norm: float | None = None
    schedule: Schedule = "constant"
    precision: Precision = "fp32"
    patience: int | None = None
    """Stop after this many epochs without a new lowest validation loss (None: never)."""
    compile_backend: str | None = None
    """``torch.compile`` the training forward pass with this backend (None: not compiled)."""
    mirror: float = 0.0
    color_jitter: float = 0.0
    point_dropout: float = 0.0
    extrinsic_noise_m: float = 0.0
    extrinsic_noise_rad: float = 0.0

    @property
    def augmentation(self) -> Augmentation:
        """The training samples' augmentation, seeded by the run's seed."""
        return Augmentation(
            self.mirror,
            self.color_jitter,
            self.point_dropout,
            seed=self.seed,
            extrinsic_noise_m=self.extrinsic_noise_m,
            extrinsic_noise_rad=self.extrinsic_noise_rad,
        )

    @property
    def step_options(self) -> StepOptions:
        return StepOptions(self.weight_decay, self.clip_grad_norm, self.schedule, self.precision)

    def checks(self) -> None:
        if self.epochs < 1 or self.batch_size < 1:
            raise ValueError("epochs and batch_size must be at least 1")
        if not (self.lr > 0 and math.isfinite(self.lr)) or not self.lam >= 0:
            raise ValueError("lr must be positive and lam non-negative")
        if not 0.0 <= self.val_fraction < 1.0:
            raise ValueError(f"val_fraction must be in [0, 1), got {self.val_fraction}")
        if self.architecture not in ARCHITECTURES:
            raise ValueError(f"architecture must be one of {', '.join(ARCHITECTURES)}")
        if self.workers < 0 or (self.patience is not None and self.patience < 1):
            raise ValueError("workers must be >= 0 and patience >= 1")
        if self.image_weights is not None and self.modality == "lidar":
            raise ValueError("--image-weights: the lidar modality has no image encoder to load")


@dataclass(frozen=True)
class Split:
    """Which bags train, validate, and are held out for testing."""

    train: tuple[str, ...]
    val: tuple[str, ...]
    test: tuple[str, ...]


@dataclass
class EpochLosses:
    """One epoch's training losses, and every metric on the validation and the test bags (per
    bag, and pooled over them)."""

    epoch: int
    train: dict[str, float]
    val: dict[str, float] | None
    val_per_bag: dict[str, dict[str, float]] = field(default_factory=dict)
    test: dict[str, float] | None = None
    test_per_bag: dict[str, dict[str, float]] = field(default_factory=dict)


class TrainingError(ValueError):
    """Settings that cannot train: unknown bags, an empty split, a resume that does not fit."""


def split_bags(names: Sequence[str], settings: TrainSettings) -> Split:
    """Validation bags as named, else a seeded ``val_fraction`` of the rest (at least one when
    there are two or more bags); named test bags are held out of both."""
    unknown = sorted(set(settings.val_bags + settings.test_bags) - set(names))
    if unknown:
        raise TrainingError(
            f"bags not in the dataset: {', '.join(unknown)} (it has {', '.join(names)})"
        )
    rest = [n for n in names if n not in settings.test_bags]
    if settings.val_bags:
        val = [n for n in rest if n in settings.val_bags]
    else:
        count = round(settings.val_fraction * len(rest))
        if settings.val_fraction > 0 and len(rest) >= 2:
            count = min(max(count, 1), len(rest) - 1)
        order = np.random.default_rng(settings.seed).permutation(len(rest))
        val = sorted((rest[i] for i in order[:count]), key=rest.index)
    train = [n for n in rest if n not in val]
    if not train:
        raise TrainingError("no bag left to train on after the validation and test split")
    return Split(tuple(train), tuple(val), tuple(n for n in names if n in settings.test_bags))


def _epoch_seed(seed: int, epoch: int) -> int:
    return seed * 1_000_003 + epoch


def _mean(totals: dict[str, float], count: int) -> dict[str, float]:
    return {key: value / max(count, 1) for key, value in totals.items()}


def _step_losses(policy: Callable[..., Any], batch: Batch, lam: float, predicted: int) -> Any:
    pred = policy(batch.voxels, batch.image, batch.goal)
    return bc_loss(pred, (batch.waypoints, batch.action), lam, predicted)


def evaluate_per_bag(
    policy: FusionPolicy,
    samples: DemonstrationSamples,
    batch_size: int,
    lam: float,
    device: torch.device,
    scored: int,
) -> dict[str, dict[str, float]]:
    """Every metric of :func:`~policy_runtime.training.metrics.sample_metrics` per bag, over its
    ``scored`` leading waypoints, in eval mode."""
    policy.eval()
    results = {}
    with torch.no_grad():
        for name, items in samples.bag_subsets():
            totals = MetricTotals()
            for batch in loader(samples, batch_size, items=items):
                batch = batch.to(device)
                pred = policy(batch.voxels, batch.image, batch.goal)
                totals.add(sample_metrics(pred, (batch.waypoints, batch.action), scored, lam))
            results[name] = totals.means()
    return results


class Trainer:
    """Builds the policy, data and optimizer for :class:`TrainSettings`; :meth:`run` trains."""

    def __init__(self, settings: TrainSettings, log: Callable[[str], None] = print) -> None:
        settings.checks()
        self.settings, self.log = settings, log
        self.dataset = Dataset(settings.dataset)
        self.split = split_bags(list(self.dataset.shards), settings)
        self.device = select_device(settings.device)
        torch.manual_seed(settings.seed)
        self.plan_spec = PlanSpec(**self.dataset.manifest["plan"])
        self.scored = self.plan_spec.scored_waypoints
        config = PolicyConfig.from_dict(
            {
                **ARCHITECTURES[settings.architecture].to_dict(),
                "history": settings.history,
                "waypoints": self.plan_spec.waypoint_count,
                "goal_waypoints": self.plan_spec.waypoint_count - self.scored,
            }
        )
        self.policy = FusionPolicy(
            settings.modality,
            config,
            voxel_spec=VoxelSpec.from_dict(self.dataset.manifest["voxels"]),
            image_spec=ImageSpec(size=settings.image_size),
        )
        self.image_weights_sha256 = self._start_from_imagenet(settings)
        self.policy.to(self.device)
        self.stepper = Stepper(
            self.policy.parameters(),
            settings.lr,
            settings.epochs,
            settings.step_options,
            self.device,
        )
        if self.device.type == "cuda":
            torch.backends.cudnn.benchmark = True  # fixed input sizes: pick the fastest kernels
        self.forward: Callable[..., Any] = self.policy  # the training forward pass
        if settings.compile_backend is not None:
            self.forward = torch.compile(self.policy, backend=settings.compile_backend)
        self.curve: list[EpochLosses] = []
        self.start_epoch = 1
        self.best = math.inf
        self.train_samples = self._samples(self.split.train, settings.augmentation)
        self.val_samples = self._samples(self.split.val) if self.split.val else None
        self.test_samples = self._samples(self.split.test) if self.split.test else None
        if len(self.train_samples) == 0:
            raise TrainingError(f"the training bags {self.split.train} hold no sample")
        settings.out.mkdir(parents=True, exist_ok=True)
        if settings.resume:
            self._resume()

    def _start_from_imagenet(self, settings: TrainSettings) -> str | None:
        """Load the ImageNet trunk into a fresh policy; the file's sha256, for the checkpoints.
        A resumed run takes its weights from its own checkpoint (and the hash from its state),
        so there the file is only compared."""
        if settings.image_weights is None:
            return None
        if not settings.image_weights.is_file():
            raise TrainingError(f"--image-weights: {settings.image_weights} is not a file")
        with settings.image_weights.open("rb") as file:
            sha256 = hashlib.file_digest(file, "sha256").hexdigest()
        if not settings.resume:
            self.policy.load_imagenet_weights(settings.image_weights)
            self.log(f"image encoder starts from {settings.image_weights} (sha256 {sha256[:12]})")
        return sha256

    def _samples(
        self, bags: Sequence[str], augmentation: Augmentation | None = None
    ) -> DemonstrationSamples:
        return DemonstrationSamples(
            [self.dataset.shards[name] for name in bags],
            lidar=self.policy.uses_lidar,
            image=self.policy.uses_image,
            history=self.policy.history,
            voxel_spec=self.policy.voxel_spec,
            image_spec=self.policy.image_spec,
            augmentation=augmentation,
        )

    def run(self) -> list[EpochLosses]:
        s = self.settings
        for epoch in range(self.start_epoch, s.epochs + 1):
            losses = self._train_epoch(epoch)
            self.stepper.end_epoch()
            self.curve.append(losses)
            self._save(epoch, losses)
            val = losses.val
            self.log(
                f"epoch {epoch}/{s.epochs}: train {losses.train['total']:.4f} "
                f"(plan {losses.train['plan']:.4f}, action {losses.train['action']:.4f})"
                + (
                    ""
                    if val is None
                    else f"; val {val['total']:.4f} (plan {val['plan']:.4f}, "
                    f"action {val['action']:.4f})"
                )
            )
            if should_stop([(c.val or c.train)["total"] for c in self.curve], s.patience):
                self.log(f"stopping early: {s.patience} epoch(s) without a lower loss")
                break
        return self.curve

    def _train_epoch(self, epoch: int) -> EpochLosses:
        s = self.settings
        seed = _epoch_seed(s.seed, epoch)
        torch.manual_seed(seed)  # dropout and any other draw of this epoch
        self.policy.train()
        totals = dict.fromkeys(LOSS_NAMES, 0.0)
        count = 0
        self.train_samples.set_epoch(epoch)
        batches = loader(
            self.train_samples,
            s.batch_size,
            shuffle_seed=seed,
            workers=s.workers,
            pin_memory=self.device.type == "cuda",
        )
        with tqdm(
            batches,
            desc=f"epoch {epoch}/{s.epochs}",
            unit="batch",
            disable=not s.progress,
            file=sys.stderr,
            leave=False,
        ) as bar:
            for batch in bar:
                with self.stepper.autocast():
                    losses = _step_losses(self.forward, batch.to(self.device), s.lam, self.scored)
                self.stepper.step(losses.total)
                for key in totals:
                    totals[key] += getattr(losses, key).item() * len(batch)
                count += len(batch)
                bar.set_postfix(
                    loss=f"{losses.total.item():.4f}",
                    plan=f"{losses.plan.item():.4f}",
                    action=f"{losses.action.item():.4f}",
                )
        result = EpochLosses(epoch, _mean(totals, count), None)
        names = (*METRIC_NAMES, *waypoint_names(self.plan_spec.waypoint_count))
        if self.val_samples is not None and len(self.val_samples):
            result.val_per_bag = self._evaluate(self.val_samples)
            result.val = pooled(result.val_per_bag, names)
        if self.test_samples is not None and len(self.test_samples):
            result.test_per_bag = self._evaluate(self.test_samples)
            result.test = pooled(result.test_per_bag, names)
        return result

    def _evaluate(self, samples: DemonstrationSamples) -> dict[str, dict[str, float]]:
        s = self.settings
        return evaluate_per_bag(self.policy, samples, s.batch_size, s.lam, self.device, self.scored)

    def _metadata(self, epoch: int, losses: EpochLosses) -> dict[str, Any]:
        s = self.settings
        return {
            "trained_by": "navstudy train",
            "created": datetime.now(UTC).isoformat(timespec="seconds"),
            "command_line": list(s.command_line),
            "dataset": str(s.dataset),
            "dataset_manifest_sha256": self.dataset.sha256,
            "dataset_profile": self.dataset.manifest["profile"]["name"],
            "split": {part: list(bags) for part, bags in asdict(self.split).items()},
            "extrinsics": trained_extrinsics(self.dataset.manifest, self.split.train),
            "epoch": epoch,
            "epochs": s.epochs,
            "seed": s.seed,
            "batch_size": s.batch_size,
            "lr": s.lr,
            "lam": s.lam,
            "architecture": s.architecture,
            "image_weights_sha256": self.image_weights_sha256,
            "weight_decay": s.weight_decay,
            "clip_grad_norm": s.clip_grad_norm,
            "schedule": s.schedule,
            "precision": s.precision,
            "augmentation": asdict(s.augmentation),
            "plan": self.plan_spec.to_json(),
            "scored_waypoints": self.scored,
            "device": str(self.device),
            "torch": str(torch.__version__),  # a TorchVersion would not load weights_only
            "train_loss": losses.train,
            "val_loss": losses.val,
            "test_loss": losses.test,
        }

    def _save(self, epoch: int, losses: EpochLosses) -> None:
        out = self.settings.out
        metadata = self._metadata(epoch, losses)
        score = (losses.val or losses.train)["total"]
        if score < self.best:
            self.best = score
            save_checkpoint(out / BEST, self.policy, metadata)
        sha256 = save_checkpoint(out / LAST, self.policy, metadata)
        state = {
            "last_sha256": sha256,
            "epoch": epoch,
            "best": self.best,
            **self.stepper.state_dict(),
            "history": [asdict(h) for h in self.curve],
            "settings": _settings_key(self.settings),
            "dataset_manifest_sha256": self.dataset.sha256,
            "image_weights_sha256": self.image_weights_sha256,
            "planned_epochs": self.settings.epochs,
        }
        atomic_torch_save(state, out / STATE)
        _write_history(out / HISTORY, self.curve, self.plan_spec.waypoint_count)

    def _resume(self) -> None:
        out = self.settings.out
        if not (out / STATE).exists():
            raise TrainingError(f"--resume: {out / STATE} does not exist; nothing to resume")
        state = torch.load(out / STATE, map_location="cpu", weights_only=True)
        if state["last_sha256"] != checkpoint_sha256(out / LAST):
            raise TrainingError(f"--resume: {out / LAST} is not the checkpoint {STATE} belongs to")
        if state["dataset_manifest_sha256"] != self.dataset.sha256:
            raise TrainingError("--resume: the dataset differs from the one this run started on")
        if state["settings"] != _settings_key(self.settings):
            raise TrainingError(
                f"--resume: settings differ from the interrupted run's {state['settings']}"
            )
        planned = state.get("planned_epochs")
        if self.settings.schedule == "cosine" and planned != self.settings.epochs:
            raise TrainingError(
                f"--resume: the cosine schedule spans the run's {planned} epochs; "
                f"resume with --epochs {planned}"
            )
        started_from = state.get("image_weights_sha256")
        if self.image_weights_sha256 not in (None, started_from):
            raise TrainingError("--resume: --image-weights names another file than the run's")
        self.image_weights_sha256 = started_from
        trained, _info = load_checkpoint(out / LAST, expect_modality=self.settings.modality)
        self.policy.load_state_dict(trained.state_dict())
        self.stepper.load_state_dict(state)
        self.curve = [EpochLosses(**h) for h in state["history"]]
        self.best = float(state["best"])
        self.start_epoch = int(state["epoch"]) + 1
        self.log(f"resuming after epoch {state['epoch']} from {out / LAST}")


def _settings_key(settings: TrainSettings) -> dict[str, Any]:
    """What must match for a resumed run to continue the same run (not epochs: it may extend)."""
    keep = (
        "modality",
        "batch_size",
        "lr",
        "lam",
        "seed",
        "val_bags",
        "val_fraction",
        "test_bags",
        "architecture",
        "history",
        "image_size",
        "weight_decay",
        "clip_grad_norm",
        "schedule",
        "precision",
        "mirror",
        "color_jitter",
        "point_dropout",
        "extrinsic_noise_m",
        "extrinsic_noise_rad",
    )
    return {key: list(v) if isinstance(v := getattr(settings, key), tuple) else v for key in keep}


def _write_history(path: Path, history: list[EpochLosses], waypoints: int) -> None:
    """Learning curves, one row per epoch, split and bag (the paper plots them per test bag):
    the training losses, and every metric on the validation and the test bags."""
    columns = [*METRIC_NAMES, *waypoint_names(waypoints), "samples"]
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, ["epoch", "split", "bag", *columns], restval="")
        writer.writeheader()
        for h in history:
            writer.writerow({"epoch": h.epoch, "split": "train", "bag": "", **h.train})
            for split, per_bag in (("val", h.val_per_bag), ("test", h.test_per_bag)):
                for bag, metrics in per_bag.items():
                    writer.writerow({"epoch": h.epoch, "split": split, "bag": bag, **metrics})
