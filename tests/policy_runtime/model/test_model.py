"""The fusion policy: shapes, history, batch independence, loss, overfitting, checkpoints."""

from __future__ import annotations

import datetime
import math
from pathlib import Path
from typing import Any

import pytest
import torch

from policy_runtime.model import (
    CheckpointError,
    FusionPolicy,
    Modality,
    PolicyConfig,
    ResNet18,
    bc_loss,
    checkpoint_sha256,
    load_checkpoint,
    save_checkpoint,
    select_device,
)
from policy_runtime.perception import ImageSpec, VoxelSpec
from tests.policy_runtime.torchvision_resnet18 import PARAMETERS, SHAPES, torchvision_resnet18_state

torch.set_num_threads(1)  # no OpenMP spin-waiting on a shared 2-core CPU

# Small enough to train in seconds on a CPU; every other test uses the production defaults.
TINY = PolicyConfig(
    lidar_channels=(8, 16, 16),
    lidar_reduced_channels=8,
    lidar_features=32,
    image_features=32,
    goal_features=16,
    rnn_hidden=32,
    fusion_hidden=64,
    plan_features=32,
    transformer_width=32,
    transformer_heads=2,
    transformer_layers=1,
    action_hidden=32,
    dropout=0.0,
)
TINY_IMAGE = ImageSpec(size=32)


def inputs(
    batch: int, history: int = 1, size: int = 224, seed: int = 0
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    generator = torch.Generator().manual_seed(seed)
    voxels = torch.rand(batch, history, 160, 120, 50, generator=generator) < 0.01
    image = torch.randn(batch, history, 3, size, size, generator=generator)
    goal = torch.rand(batch, 2, generator=generator) * 2.5
    return voxels, image, goal


@pytest.fixture(scope="module")
def multimodal() -> FusionPolicy:
    torch.manual_seed(0)
    return FusionPolicy("multimodal").eval()


@pytest.mark.parametrize("modality", ["multimodal", "lidar", "rgb"])
def test_shapes_and_flags_of_each_modality(modality: Modality) -> None:
    policy = FusionPolicy(modality).eval()
    voxels, image, goal = inputs(2)
    with torch.inference_mode():
        waypoints, action = policy(
            voxels if policy.uses_lidar else None, image if policy.uses_image else None, goal
        )
    assert waypoints.shape == (2, 5, 2) and action.shape == (2, 2)
    assert torch.isfinite(waypoints).all() and torch.isfinite(action).all()
    assert policy.modality == modality and policy.history == 1
    assert (policy.uses_lidar, policy.uses_image) == {
        "multimodal": (True, True),
        "lidar": (True, False),
        "rgb": (False, True),
    }[modality]
    assert policy.parameter_count() < 20_000_000


def test_a_unimodal_policy_refuses_the_wrong_inputs() -> None:
    policy = FusionPolicy("lidar", TINY).eval()
    voxels, image, goal = inputs(1, size=224)
    with pytest.raises(ValueError, match="takes None for image input"):
        policy(voxels, image, goal)
    with pytest.raises(ValueError, match="needs lidar input"):
        policy(None, None, goal)
    with pytest.raises(ValueError, match="no image encoder"):
        policy.encode_image(image[:, 0])
    with pytest.raises(ValueError, match=r"goal must have shape \(1, 2\)"):
        policy(voxels, None, goal.view(2, 1))
    with pytest.raises(ValueError, match=r"voxels must have shape \(B, 160, 120, 50\)"):
        policy.encode_lidar(voxels[:, 0, :80])


def test_stages_compose_to_forward(multimodal: FusionPolicy) -> None:
    voxels, image, goal = inputs(2, seed=1)
    with torch.inference_mode():
        whole = multimodal(voxels, image, goal)
        lidar = multimodal.encode_lidar(voxels[:, 0]).unsqueeze(1)
        camera = multimodal.encode_image(image[:, 0]).unsqueeze(1)
        staged = multimodal.decide(lidar, camera, goal)
    assert lidar.shape == (2, 1, 256) and camera.shape == (2, 1, 256)
    with torch.inference_mode():  # bool and float occupancy are the same input
        assert torch.equal(multimodal.encode_lidar(voxels[:, 0].float()), lidar[:, 0])
    for a, b in zip(whole, staged, strict=True):
        assert torch.allclose(a, b, atol=1e-6)


def test_batch_of_three_equals_three_single_calls(multimodal: FusionPolicy) -> None:
    voxels, image, goal = inputs(3, seed=2)
    with torch.inference_mode():
        waypoints, action = multimodal(voxels, image, goal)
        for i in range(3):
            one_w, one_a = multimodal(voxels[i : i + 1], image[i : i + 1], goal[i : i + 1])
            assert torch.allclose(one_w, waypoints[i : i + 1], atol=1e-5)
            assert torch.allclose(one_a, action[i : i + 1], atol=1e-5)
    assert not torch.allclose(waypoints[0], waypoints[1])  # the samples do differ


def test_history_is_a_real_time_axis() -> None:
    torch.manual_seed(1)
    policy = FusionPolicy("multimodal", PolicyConfig(history=3)).eval()
    voxels, image, goal = inputs(1, history=3, seed=3)
    with torch.inference_mode():
        base = policy(voxels, image, goal)
        older = voxels.clone()
        older[0, 0] = torch.rand(160, 120, 50) < 0.05  # only the oldest LiDAR frame changes
        changed = policy(older, image, goal)
        lidar = policy.encode_lidar(voxels.flatten(0, 1)).view(1, 3, -1)
        camera = policy.encode_image(image.flatten(0, 1)).view(1, 3, -1)
        reversed_order = policy.decide(lidar.flip(1), camera.flip(1), goal)
        with pytest.raises(ValueError, match="N=3"):
            policy.decide(lidar[:, :2], camera[:, :2], goal)
    assert not torch.allclose(base[0], changed[0]) and not torch.allclose(base[1], changed[1])
    assert not torch.allclose(base[1], reversed_order[1])  # order matters: not a bag of frames


def test_bc_loss_by_hand() -> None:
    waypoints = torch.zeros(1, 5, 2)
    target_waypoints = torch.zeros(1, 5, 2)
    target_waypoints[0, 4] = torch.tensor([1.0, 2.0])  # squared errors 1 + 4 over 10 values
    action = torch.tensor([[0.5, -0.2]])
    target_action = torch.tensor([[1.0, 0.2]])  # absolute errors 0.5 + 0.4 over 2 values
    loss = bc_loss((waypoints, action), (target_waypoints, target_action), lam=2.0)
    assert loss.plan.item() == pytest.approx(0.5)
    assert loss.action.item() == pytest.approx(0.45)
    assert loss.total.item() == pytest.approx(0.5 + 2.0 * 0.45)
    with pytest.raises(ValueError, match="differ from target shapes"):
        bc_loss((waypoints, action), (target_waypoints[:, :4], target_action))
    # Leaving the last waypoint out of the plan term leaves out its error and its share of the mean
    assert bc_loss((waypoints, action), (target_waypoints, target_action), predicted=4).plan == 0


def test_the_goal_waypoint_is_the_goal_input_exactly() -> None:
    policy = FusionPolicy("lidar", TINY).eval()
    voxels, _image, goal = inputs(3, seed=5)
    with torch.no_grad():
        waypoints, _action = policy(voxels, None, goal)
    assert TINY.goal_waypoints == 1 and waypoints.shape == (3, 5, 2)
    assert torch.equal(waypoints[:, 4], goal)  # appended, not predicted: no copy task to learn
    assert policy.plan_mlp[-1].out_features == 2 * 4


def test_configs_from_before_the_goal_waypoint_predict_every_waypoint() -> None:
    older = {k: v for k, v in TINY.to_dict().items() if k != "goal_waypoints"}
    config = PolicyConfig.from_dict(older)
    assert config.goal_waypoints == 0 and config.predicted_waypoints == 5
    assert FusionPolicy("lidar", config).plan_mlp[-1].out_features == 2 * 5
    with pytest.raises(ValueError, match="goal_waypoints must lie in"):
        PolicyConfig(goal_waypoints=5)


def test_the_model_overfits_a_tiny_batch() -> None:
    torch.manual_seed(0)
    policy = FusionPolicy("multimodal", TINY, image_spec=TINY_IMAGE).train()
    voxels, image, goal = inputs(4, size=32, seed=4)
    plan = torch.cumsum(torch.rand(4, 5, 2) * 0.5, dim=1)
    plan[:, 4] = goal  # the plan's last waypoint is its goal, as in every dataset
    target = (plan, torch.rand(4, 2))
    optimizer = torch.optim.Adam(policy.parameters(), lr=3e-3)
    losses = []
    for _ in range(25):
        loss = bc_loss(policy(voxels, image, goal), target)
        optimizer.zero_grad()
        loss.total.backward()
        optimizer.step()
        losses.append(loss.total.item())
    assert min(losses[-5:]) < losses[0] / 10, losses


def test_imagenet_weights_load_into_the_trunk(tmp_path: Path) -> None:
    buffers = ("running_mean", "running_var", "num_batches_tracked")
    weights = [s for k, s in SHAPES.items() if k.rsplit(".", 1)[1] not in buffers]
    assert sum(math.prod(shape) for shape in weights) == PARAMETERS  # the layout is torchvision's
    state = torchvision_resnet18_state()
    own = ResNet18(1000).state_dict()
    assert {k: tuple(v.shape) for k, v in own.items()} == SHAPES  # and ours matches it
    state = {k: v for k, v in state.items() if not k.endswith("num_batches_tracked")}
    torch.save(state, tmp_path / "resnet18.pth")
    policy = FusionPolicy("rgb", TINY)
    assert policy.image_encoder is not None
    fc_before = policy.image_encoder.fc.weight.clone()
    policy.load_imagenet_weights(tmp_path / "resnet18.pth")
    trunk = policy.image_encoder.state_dict()
    assert torch.equal(trunk["layer3.1.conv2.weight"], state["layer3.1.conv2.weight"])
    assert torch.equal(policy.image_encoder.fc.weight, fc_before)
    del state["layer4.1.conv2.weight"]
    torch.save(state, tmp_path / "partial.pth")
    with pytest.raises(ValueError, match="missing keys"):
        policy.load_imagenet_weights(tmp_path / "partial.pth")
    with pytest.raises(ValueError, match="no image encoder"):
        FusionPolicy("lidar", TINY).load_imagenet_weights(tmp_path / "resnet18.pth")


# ---- checkpoints -------------------------------------------------------------------------


@pytest.fixture
def saved(tmp_path: Path) -> tuple[Path, FusionPolicy, str]:
    torch.manual_seed(2)
    policy = FusionPolicy("multimodal", TINY, image_spec=TINY_IMAGE).eval()
    path = tmp_path / "policy.pt"
    sha = save_checkpoint(path, policy, {"epochs": 3, "dataset": "scand-mini", "lr": 1e-4})
    return path, policy, sha


def test_checkpoint_round_trip(saved: tuple[Path, FusionPolicy, str], tmp_path: Path) -> None:
    path, policy, sha = saved
    loaded, info = load_checkpoint(path, expect_modality="multimodal")
    assert sha == checkpoint_sha256(path) == info.sha256 and len(sha) == 64
    assert info.modality == "multimodal" and info.config == TINY and info.format_version == 1
    assert info.image_spec == TINY_IMAGE and info.voxel_spec == VoxelSpec()
    assert info.metadata == {"epochs": 3, "dataset": "scand-mini", "lr": 1e-4}
    assert not loaded.training
    voxels, image, goal = inputs(2, size=32, seed=5)
    with torch.inference_mode():
        for a, b in zip(policy(voxels, image, goal), loaded(voxels, image, goal), strict=True):
            assert torch.equal(a, b)
    again = save_checkpoint(tmp_path / "again.pt", loaded, info.metadata)
    assert again == sha  # same weights and metadata: same identity


def test_checkpoint_refuses_another_modality(saved: tuple[Path, FusionPolicy, str]) -> None:
    with pytest.raises(CheckpointError, match="is a 'multimodal' policy, expected 'lidar'") as err:
        load_checkpoint(saved[0], expect_modality="lidar")
    assert err.value.reason == "modality"


def test_checkpoint_refuses_truncated_and_foreign_files(
    saved: tuple[Path, FusionPolicy, str], tmp_path: Path
) -> None:
    data = saved[0].read_bytes()
    cases = {
        "truncated": data[: len(data) // 2],
        "foreign": bytes(range(256)) * 64,
    }
    for reason, content in cases.items():
        (tmp_path / reason).write_bytes(content)
        with pytest.raises(CheckpointError) as err:
            load_checkpoint(tmp_path / reason)
        assert err.value.reason == reason
    torch.save(saved[1], tmp_path / "module.pt")  # a whole pickled module: never unpickled
    with pytest.raises(CheckpointError, match="beyond plain data") as err:
        load_checkpoint(tmp_path / "module.pt")
    assert err.value.reason == "foreign"
    torch.save(saved[1].state_dict(), tmp_path / "bare.pt")
    with pytest.raises(CheckpointError, match="bare state dict") as err:
        load_checkpoint(tmp_path / "bare.pt")
    assert err.value.reason == "foreign"
    with pytest.raises(CheckpointError) as err:
        load_checkpoint(tmp_path / "absent.pt")
    assert err.value.reason == "missing"


def rewritten(path: Path, target: Path, change: dict) -> Path:
    content = torch.load(path, weights_only=True)
    for key, value in change.items():
        section, _, field = key.partition(".")
        if field:
            content[section][field] = value
        else:
            content[section] = value
    torch.save(content, target)
    return target


def test_checkpoint_refuses_config_and_spec_mismatches(
    saved: tuple[Path, FusionPolicy, str], tmp_path: Path
) -> None:
    path = saved[0]
    cases: list[tuple[dict[str, Any], str, str]] = [
        ({"config.rnn_hidden": 48}, "config", "weights do not match"),
        ({"config.attention": 3}, "config", "unknown keys"),
        ({"modality": "sonar"}, "config", "unknown modality"),
        ({"voxel_spec.cell": -1.0}, "spec", "unreadable"),
        ({"voxel_spec.upper": [4.0, 3.0, 2.5]}, "config", "weights do not match"),
        ({"format_version": 99}, "version", "reads up to 1"),
    ]
    for change, reason, message in cases:
        with pytest.raises(CheckpointError, match=message) as err:
            load_checkpoint(rewritten(path, tmp_path / "changed.pt", change))
        assert err.value.reason == reason, change
    with pytest.raises(CheckpointError, match="image spec") as err:
        load_checkpoint(path, expect_image_spec=ImageSpec())
    assert err.value.reason == "spec"
    with pytest.raises(CheckpointError, match="voxel spec") as err:
        load_checkpoint(path, expect_voxel_spec=VoxelSpec(upper=(6.0, 3.0, 2.5)))
    assert err.value.reason == "spec"


def test_checkpoint_metadata_must_be_plain(tmp_path: Path) -> None:
    policy = FusionPolicy("lidar", TINY)
    with pytest.raises(ValueError, match=r"metadata\['when'\]: datetime"):
        save_checkpoint(tmp_path / "x.pt", policy, {"when": datetime.datetime.now()})
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_device_is_chosen_at_run_time() -> None:
    expected = "cuda" if torch.cuda.is_available() else "cpu"
    assert select_device().type == expected
    assert select_device("cpu") == torch.device("cpu")
    with pytest.raises(ValueError, match="is not 'auto'"):
        select_device("tpu")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="CUDA is not available"):
            select_device("cuda")
