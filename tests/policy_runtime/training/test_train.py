"""`navstudy train` and `navstudy evaluate` on a tiny dataset the tests build from their own bags.

Few samples, the compact network and two epochs: enough to check the split by bag, the
checkpoint's metadata, that a resumed run ends bit-for-bit where an uninterrupted one does, and
that evaluation writes its CSV and plots for checkpoints and the classical planner.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import math
from dataclasses import replace
from pathlib import Path

import pytest
import torch

from policy_runtime.model import FusionPolicy, bc_loss, load_checkpoint
from policy_runtime.perception import ImageSpec, VoxelSpec
from policy_runtime.training import evaluate_command, export_command, train_command
from policy_runtime.training.augment import Augmentation, augmented, mirrored
from policy_runtime.training.batches import DemonstrationSamples, loader
from policy_runtime.training.optimization import epochs_without_improvement, should_stop
from policy_runtime.training.shards import Dataset
from policy_runtime.training.trainer import ARCHITECTURES, Trainer, TrainingError, TrainSettings
from tests.policy_runtime.torchvision_resnet18 import torchvision_resnet18_state
from tests.policy_runtime.training.drive_bags import build, write_drive_bag

torch.set_num_threads(2)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("train")
    for name, v, omega in (("left", 1.0, 0.3), ("right", 0.8, -0.3), ("straight", 1.2, 0.0)):
        # the 0.3 m of path ahead a sample needs is left for the scans at t <= 0.34 s: 4 samples
        # per bag (goals nearer than 2.5 m, plans padded at the goal)
        write_drive_bag(root / f"{name}.bag", v=v, omega=omega, duration=0.3 / v + 0.34)
    out = root / "dataset"
    assert build([root / f"{n}.bag" for n in ("left", "right", "straight")], out) == 0
    return out


def settings(dataset: Path, out: Path, **changes: object) -> TrainSettings:
    base = {
        "dataset": dataset,
        "out": out,
        "modality": "lidar",
        "epochs": 2,
        "batch_size": 8,
        "lr": 1e-3,
        "seed": 3,
        "val_bags": ("right",),
        "progress": False,
        "command_line": ("navstudy", "train", "test"),
    }
    return TrainSettings(**{**base, **changes})  # type: ignore[arg-type]


def run_command(module: object, argv: list[str]) -> int:
    parser = argparse.ArgumentParser()
    module.configure(parser)  # type: ignore[attr-defined]
    return module.run(parser.parse_args(argv))  # type: ignore[attr-defined]


def test_resumed_run_equals_uninterrupted_run(dataset: Path, tmp_path: Path) -> None:
    straight = Trainer(settings(dataset, tmp_path / "a"), log=lambda _m: None)
    assert straight.split.train == ("left", "straight") and straight.split.val == ("right",)
    curve = straight.run()
    assert [c.epoch for c in curve] == [1, 2]
    assert curve[-1].val_per_bag["right"]["samples"] == 4

    Trainer(settings(dataset, tmp_path / "b", epochs=1), log=lambda _m: None).run()
    resumed = Trainer(settings(dataset, tmp_path / "b", resume=True), log=lambda _m: None)
    assert resumed.start_epoch == 2
    resumed.run()

    first, _ = load_checkpoint(tmp_path / "a" / "last.pt")
    second, info = load_checkpoint(tmp_path / "b" / "last.pt")
    for (key, a), b in zip(first.state_dict().items(), second.state_dict().values(), strict=True):
        assert torch.equal(a, b), key
    assert info.metadata["epoch"] == 2
    assert info.metadata["dataset_manifest_sha256"] == Dataset(dataset).sha256
    assert info.metadata["command_line"] == ["navstudy", "train", "test"]
    assert info.metadata["split"]["val"] == ["right"]
    with open(tmp_path / "b" / "history.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert [(r["epoch"], r["split"], r["bag"]) for r in rows] == [
        ("1", "train", ""),
        ("1", "val", "right"),
        ("2", "train", ""),
        ("2", "val", "right"),
    ]


def test_test_bags_are_scored_every_epoch_and_never_pick_the_checkpoint(
    dataset: Path, tmp_path: Path
) -> None:
    run = settings(dataset, tmp_path / "run", test_bags=("straight",), val_bags=("right",))
    curve = Trainer(run, log=lambda _m: None).run()
    assert [sorted(c.test_per_bag) for c in curve] == [["straight"], ["straight"]]
    metrics = curve[-1].test_per_bag["straight"]
    assert metrics["samples"] == 4 and metrics["fde"] >= 0 and metrics["wp5"] < 1e-6
    assert curve[-1].test == {k: v for k, v in metrics.items() if k != "samples"}
    _policy, info = load_checkpoint(tmp_path / "run" / "last.pt")
    assert info.metadata["split"]["test"] == ["straight"]
    assert info.metadata["test_loss"]["ade"] == metrics["ade"]
    assert info.metadata["scored_waypoints"] == 4 and info.config.goal_waypoints == 1
    with open(tmp_path / "run" / "history.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert [(r["epoch"], r["split"], r["bag"]) for r in rows if r["split"] == "test"] == [
        ("1", "test", "straight"),
        ("2", "test", "straight"),
    ]
    assert all(float(r["ade"]) >= 0 for r in rows if r["split"] != "train")


def test_training_reduces_the_loss_and_resume_checks_settings(
    dataset: Path, tmp_path: Path
) -> None:
    out = tmp_path / "run"
    curve = Trainer(settings(dataset, out, epochs=6, lr=3e-3), log=lambda _m: None).run()
    assert curve[-1].train["total"] < 0.5 * curve[0].train["total"]
    with pytest.raises(TrainingError, match="settings differ"):
        Trainer(settings(dataset, out, epochs=5, lr=1e-2, resume=True))
    with pytest.raises(TrainingError, match="nothing to resume"):
        Trainer(settings(dataset, tmp_path / "empty", resume=True))
    with pytest.raises(TrainingError, match="not in the dataset: nowhere"):
        Trainer(settings(dataset, out, val_bags=("nowhere",)))


def test_train_and_evaluate_commands(dataset: Path, tmp_path: Path) -> None:
    common = ["--epochs", "1", "--batch-size", "8", "--val-bags", "right", "--no-progress"]
    assert (
        run_command(
            train_command,
            [
                str(dataset),
                "--modality",
                "multimodal",
                "--out",
                str(tmp_path / "mm"),
                "--image-size",
                "32",
                *common,
            ],
        )
        == 0
    )
    assert (
        run_command(
            train_command,
            [str(dataset), "--modality", "lidar", "--out", str(tmp_path / "lidar"), *common],
        )
        == 0
    )
    out = tmp_path / "eval"
    argv = [
        str(tmp_path / "mm" / "best.pt"),
        str(tmp_path / "lidar" / "best.pt"),
        "--dataset",
        str(dataset),
        "--out",
        str(out),
    ]
    assert run_command(evaluate_command, argv) == 0
    with open(out / "test_loss.csv") as handle:
        rows = list(csv.DictReader(handle))
    # The bags the checkpoints trained on are left out by default: only "right" is scored.
    assert [(r["planner"], r["bag"], r["samples"]) for r in rows] == [
        ("multimodal", "right", "4"),
        ("lidar", "right", "4"),
        ("classical", "right", "4"),
    ]
    for name in ("plan", "plan_l1", "ade", "fde", "wp1", "wp5", "action", "v_mae", "omega_mae"):
        assert all(math.isfinite(float(r[name])) and float(r[name]) >= 0 for r in rows), name
    # the appended goal waypoint of a trained model is exact; the classical planner's is not
    assert [float(r["wp5"]) < 1e-6 for r in rows] == [True, True, False]
    for figure in ("test_loss_per_bag.png", "average_test_loss.png", "learning_curves.png"):
        assert (out / figure).read_bytes().startswith(b"\x89PNG")
    assert (
        run_command(evaluate_command, [*argv[:2], "--dataset", str(tmp_path), "--out", str(out)])
        == 2
    )


def test_export_half_loads_as_float32_with_the_same_outputs(dataset: Path, tmp_path: Path) -> None:
    Trainer(settings(dataset, tmp_path / "run", epochs=1), log=lambda _m: None).run()
    source, target = tmp_path / "run" / "best.pt", tmp_path / "shipped.pt"
    assert run_command(export_command, [str(source), str(target), "--half"]) == 0
    assert target.stat().st_size < 0.6 * source.stat().st_size
    original, _ = load_checkpoint(source)
    shipped, info = load_checkpoint(target)
    assert next(shipped.parameters()).dtype == torch.float32
    assert info.metadata["storage_dtype"] == "float16"
    assert info.metadata["dataset_manifest_sha256"] == Dataset(dataset).sha256
    voxels = torch.zeros(2, 1, 160, 120, 50, dtype=torch.bool)
    voxels[:, :, 20:40, 50:60, 5:30] = True
    goal = torch.tensor([[2.5, 0.0], [2.0, 1.0]])
    with torch.no_grad():
        for a, b in zip(original(voxels, None, goal), shipped(voxels, None, goal), strict=True):
            torch.testing.assert_close(a, b, atol=5e-3, rtol=1e-2)


def test_image_weights_start_the_image_encoder_and_are_recorded(
    dataset: Path, tmp_path: Path
) -> None:
    imagenet = torchvision_resnet18_state(seed=5)
    torch.save(imagenet, tmp_path / "resnet18.pth")
    with open(tmp_path / "resnet18.pth", "rb") as file:
        sha256 = hashlib.file_digest(file, "sha256").hexdigest()
    rgb = settings(
        dataset, tmp_path / "rgb", modality="rgb", epochs=1, image_size=64,
        image_weights=tmp_path / "resnet18.pth",
    )  # fmt: skip
    trainer = Trainer(rgb, log=lambda _m: None)
    assert trainer.policy.image_encoder is not None
    started = trainer.policy.image_encoder.state_dict()
    assert torch.equal(started["layer4.1.conv2.weight"], imagenet["layer4.1.conv2.weight"])
    trainer.run()
    _, info = load_checkpoint(tmp_path / "rgb" / "last.pt")
    assert info.metadata["image_weights_sha256"] == sha256

    torch.save(torchvision_resnet18_state(seed=6), tmp_path / "other.pth")
    other = replace(rgb, epochs=2, resume=True, image_weights=tmp_path / "other.pth")
    with pytest.raises(TrainingError, match="another file"):
        Trainer(other, log=lambda _m: None)
    with pytest.raises(ValueError, match="no image encoder"):
        Trainer(replace(rgb, modality="lidar"), log=lambda _m: None)
    with pytest.raises(TrainingError, match="is not a file"):
        Trainer(replace(rgb, image_weights=tmp_path / "missing.pth"), log=lambda _m: None)
    del imagenet["layer3.0.downsample.0.weight"]
    torch.save(imagenet, tmp_path / "partial.pth")
    fresh = replace(rgb, out=tmp_path / "partial", image_weights=tmp_path / "partial.pth")
    with pytest.raises(ValueError, match="missing keys"):
        Trainer(fresh, log=lambda _m: None)


def test_train_command_passes_the_image_weights(
    dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    torch.save(torchvision_resnet18_state(), tmp_path / "resnet18.pth")
    common = [str(dataset), "--out", str(tmp_path / "out"), "--epochs", "1", "--no-progress"]
    weights = ["--image-weights", str(tmp_path / "resnet18.pth"), "--val-bags", "right"]
    assert run_command(train_command, [*common, "--modality", "lidar", *weights]) == 2
    assert "the lidar modality has no image encoder" in capsys.readouterr().err
    rgb = ["--modality", "rgb", "--image-size", "64", *weights]
    assert run_command(train_command, [*common, *rgb]) == 0
    _, info = load_checkpoint(tmp_path / "out" / "last.pt")
    assert info.metadata["image_weights_sha256"] is not None


def _weights(path: Path) -> dict[str, torch.Tensor]:
    policy, _ = load_checkpoint(path)
    return policy.state_dict()


def _same_weights(a: Path, b: Path) -> bool:
    first, second = _weights(a), _weights(b)
    return all(torch.equal(first[key], second[key]) for key in first)


def test_loader_workers_and_compiling_leave_the_run_unchanged(
    dataset: Path, tmp_path: Path
) -> None:
    quiet = {"log": lambda _m: None}
    Trainer(settings(dataset, tmp_path / "plain", epochs=1), **quiet).run()
    Trainer(settings(dataset, tmp_path / "workers", epochs=1, workers=2), **quiet).run()
    compiled = settings(dataset, tmp_path / "compiled", epochs=1, compile_backend="eager")
    Trainer(compiled, **quiet).run()
    assert _same_weights(tmp_path / "plain" / "last.pt", tmp_path / "workers" / "last.pt")
    assert _same_weights(tmp_path / "plain" / "last.pt", tmp_path / "compiled" / "last.pt")


def test_schedule_decay_and_precision_change_the_run_and_resume_exactly(
    dataset: Path, tmp_path: Path
) -> None:
    quiet = {"log": lambda _m: None}
    cosine = settings(dataset, tmp_path / "cosine", schedule="cosine", weight_decay=0.01)
    whole = Trainer(cosine, **quiet)
    assert isinstance(whole.stepper.optimizer, torch.optim.AdamW)
    assert whole.stepper.lr == pytest.approx(1e-3)
    whole.run()
    assert whole.stepper.lr == pytest.approx(0.0, abs=1e-12)  # cosine to 0 over the 2 epochs

    def interrupt(message: str) -> None:  # the run is killed once epoch 1 is saved
        if message.startswith("epoch 1/"):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        Trainer(replace(cosine, out=tmp_path / "halves"), log=interrupt).run()
    with pytest.raises(TrainingError, match="resume with --epochs 2"):
        Trainer(replace(cosine, out=tmp_path / "halves", epochs=3, resume=True), **quiet)
    resumed = Trainer(replace(cosine, out=tmp_path / "halves", resume=True), **quiet)
    assert resumed.stepper.lr == pytest.approx(5e-4)  # the schedule continues where it was
    resumed.run()
    assert _same_weights(tmp_path / "cosine" / "last.pt", tmp_path / "halves" / "last.pt")
    _, info = load_checkpoint(tmp_path / "cosine" / "last.pt")
    assert (info.metadata["schedule"], info.metadata["weight_decay"]) == ("cosine", 0.01)

    Trainer(settings(dataset, tmp_path / "adam"), **quiet).run()
    assert not _same_weights(tmp_path / "cosine" / "last.pt", tmp_path / "adam" / "last.pt")
    bf16 = Trainer(settings(dataset, tmp_path / "bf16", epochs=1, precision="bf16"), **quiet)
    (epoch,) = bf16.run()
    assert math.isfinite(epoch.train["total"])
    with pytest.raises(ValueError, match="fp16 needs a CUDA device"):
        Trainer(settings(dataset, tmp_path / "fp16", precision="fp16", device="cpu"), **quiet)


def test_clipping_bounds_the_gradient_norm_of_every_step(dataset: Path, tmp_path: Path) -> None:
    trainer = Trainer(
        settings(dataset, tmp_path / "clip", clip_grad_norm=1e-3), log=lambda _m: None
    )
    batch = next(iter(loader(trainer.train_samples, 8)))
    with trainer.stepper.autocast():
        loss = bc_loss(
            trainer.policy(batch.voxels, batch.image, batch.goal), (batch.waypoints, batch.action)
        )
    trainer.stepper.step(loss.total)
    grads = [p.grad for p in trainer.policy.parameters() if p.grad is not None]
    assert torch.linalg.vector_norm(torch.stack([g.norm() for g in grads])) <= 1e-3 * 1.0001


def test_early_stopping_waits_patience_epochs_for_a_lower_loss(
    dataset: Path, tmp_path: Path
) -> None:
    assert epochs_without_improvement([3.0, 2.0, 2.5, 2.0]) == 2  # a tie is no improvement
    assert not should_stop([3.0, 2.0, 2.5], None)
    assert should_stop([3.0, 2.0, 2.5, 2.4], 2) and not should_stop([3.0, 2.0, 1.0], 1)
    # The run loop stops on the validation losses it sees: scripted here, since real ones move
    # every epoch (batch norm's running statistics do, whatever the learning rate).
    scores = iter([3.0, 2.0, 2.5, 2.4, 1.0])

    class ScriptedValidation(Trainer):
        def _evaluate(self, samples: DemonstrationSamples) -> dict[str, dict[str, float]]:
            total = next(scores)
            return {"right": {"samples": 4.0, "total": total, "plan": total, "action": 0.0}}

    run = settings(dataset, tmp_path / "stopped", epochs=5, patience=2)
    logged: list[str] = []
    curve = ScriptedValidation(run, log=logged.append).run()
    assert [c.epoch for c in curve] == [1, 2, 3, 4]
    assert "stopping early: 2 epoch(s) without a lower loss" in logged
    _policy, info = load_checkpoint(tmp_path / "stopped" / "best.pt")
    assert info.metadata["epoch"] == 2  # the lowest validation loss, not the last epoch


def _samples(dataset: Path, augmentation: Augmentation | None = None) -> DemonstrationSamples:
    policy = FusionPolicy("multimodal", ARCHITECTURES["compact"], image_spec=ImageSpec(size=32))
    return DemonstrationSamples(
        list(Dataset(dataset).shards.values()),
        lidar=True,
        image=True,
        history=1,
        voxel_spec=policy.voxel_spec,
        image_spec=policy.image_spec,
        augmentation=augmentation,
    )


def test_a_mirrored_sample_has_mirrored_labels_and_mirroring_twice_is_the_identity(
    dataset: Path,
) -> None:
    plain = _samples(dataset)[0]
    flipped = mirrored(plain)
    assert torch.equal(flipped["goal"], plain["goal"] * torch.tensor([1.0, -1.0]))
    assert torch.equal(flipped["waypoints"][:, 0], plain["waypoints"][:, 0])
    assert torch.equal(flipped["waypoints"][:, 1], -plain["waypoints"][:, 1])
    (v, omega), (v_m, omega_m) = plain["action"].tolist(), flipped["action"].tolist()
    assert (v_m, omega_m) == (v, -omega) and omega != 0.0  # the bag turns: the sign is seen
    cells = plain["voxels"][0].nonzero()
    y_cells = plain["voxels"].shape[2]
    for x, y, z in cells[:50].tolist():
        assert flipped["voxels"][0, x, y_cells - 1 - y, z]
    assert torch.equal(flipped["image"][0, :, :, 0], plain["image"][0, :, :, -1])
    twice = mirrored(flipped)
    assert all(torch.equal(twice[key], plain[key]) for key in plain if key != "bag")


def test_augmentation_is_seeded_per_sample_and_bounded(dataset: Path, tmp_path: Path) -> None:
    strong = Augmentation(mirror=1.0, color_jitter=0.3, point_dropout=0.5, seed=4)
    samples = _samples(dataset, strong)
    samples.set_epoch(2)
    first, again = samples[3], samples[3]
    assert all(torch.equal(first[key], again[key]) for key in first if key != "bag")
    plain = _samples(dataset)[3]
    assert torch.equal(first["goal"], mirrored(plain)["goal"])  # mirror probability 1
    assert not (first["voxels"] & ~mirrored(plain)["voxels"]).any()  # dropout only removes
    full = {**plain, "voxels": torch.ones((1, 20, 20, 10), dtype=torch.bool)}
    dropped = augmented(full, Augmentation(point_dropout=0.5), torch.Generator().manual_seed(0))
    assert 0.45 < dropped["voxels"].float().mean() < 0.55
    samples.set_epoch(3)
    assert not torch.equal(samples[3]["voxels"], first["voxels"])  # another epoch, other draws
    with pytest.raises(ValueError, match="must lie in"):
        Augmentation(mirror=1.5)
    with pytest.raises(ValueError, match="symmetric in y"):
        Augmentation(mirror=0.5).checks(VoxelSpec(lower=(0.0, -2.0, 0.0), upper=(8.0, 3.0, 2.5)))
    # With augmentation on, the run still does not depend on the loader's workers.
    augmenting = {"mirror": 0.5, "point_dropout": 0.2, "epochs": 1}
    Trainer(settings(dataset, tmp_path / "w0", **augmenting), log=lambda _m: None).run()
    Trainer(settings(dataset, tmp_path / "w2", workers=2, **augmenting), log=lambda _m: None).run()
    assert _same_weights(tmp_path / "w0" / "last.pt", tmp_path / "w2" / "last.pt")
    _, info = load_checkpoint(tmp_path / "w0" / "last.pt")
    assert info.metadata["augmentation"]["mirror"] == 0.5


def test_checkpoints_record_the_mounts_and_extrinsic_noise_moves_the_training_voxels(
    dataset: Path, tmp_path: Path
) -> None:
    noisy = settings(dataset, tmp_path / "noisy", epochs=1, extrinsic_noise_m=0.1)
    trainer = Trainer(noisy, log=lambda _m: None)
    plain = Trainer(settings(dataset, tmp_path / "plain", epochs=1), log=lambda _m: None)
    trainer.train_samples.set_epoch(1)
    moved, still = trainer.train_samples[0], plain.train_samples[0]
    assert torch.equal(moved["goal"], still["goal"])  # the labels stay
    assert not torch.equal(moved["voxels"], still["voxels"])  # 10 cm is two cells
    trainer.run()
    _policy, info = load_checkpoint(tmp_path / "noisy" / "last.pt")
    assert info.metadata["augmentation"]["extrinsic_noise_m"] == 0.1
    (mount,) = info.metadata["extrinsics"]["mounts"]
    assert mount["bags"] == ["left", "straight"]  # the training bags, not the validation one
    manifest = Dataset(dataset).manifest
    recorded = next(b for b in manifest["bags"] if b["name"] == "left")["extrinsics"]
    assert mount["lidar_to_base"] == recorded["lidar"]["to_base"]
