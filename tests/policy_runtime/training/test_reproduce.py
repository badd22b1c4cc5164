"""`navstudy reproduce` end to end on small generated bags, and its split file's checks.

Four training and two test bags of closed-form drives, two runs of two epochs per modality with
the compact network and 32 px images: enough to check that the figures have a subplot per test
bag, that the table has every planner x metric x group with finite numbers (and that a scenario
group pools its bags), that a rerun trains nothing, and that a bad split is refused up front.
"""

from __future__ import annotations

import argparse
import csv
import math
import re
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from policy_runtime.training import reproduce_command
from policy_runtime.training.reproduce_report import TABLE_METRICS
from policy_runtime.training.reproduce_split import (
    PAPER_SCENARIOS,
    SplitError,
    load_split,
    shipped_split,
)
from tests.policy_runtime.training.drive_bags import write_drive_bag

torch.set_num_threads(2)

DRIVES = {
    "train_left": (1.0, 0.3),
    "train_right": (0.8, -0.3),
    "train_straight": (1.2, 0.0),
    "train_slow": (0.6, 0.1),
    "test_a": (1.0, -0.2),
    "test_b": (0.9, 0.25),
}
SPLIT = {
    "extrinsics": [0.0, 0.0, 0.35, 0.0, 0.0, 0.0],
    "train": ["train_left", "train_right.bag", "train_straight", "train_slow"],
    "test": [
        {"bag": "test_a", "tags": ["with traffic", "sidewalk"]},
        {"bag": "test_b.bag", "tags": ["sidewalk"]},
    ],
}
PLANNERS = ("multimodal", "lidar", "rgb", "classical")


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("scand")
    for name, (v, omega) in DRIVES.items():
        write_drive_bag(root / f"{name}.bag", v=v, omega=omega, duration=2.5 / v + 0.7)
    return root


def write_split(path: Path, content: object) -> Path:
    path.write_text(yaml.safe_dump(content), encoding="utf-8")
    return path


def reproduce(*argv: str) -> int:
    parser = argparse.ArgumentParser()
    reproduce_command.configure(parser)
    return reproduce_command.run(parser.parse_args(list(argv)))


def study_argv(bags: Path, split: Path, out: Path) -> list[str]:
    return [
        "--bags",
        str(bags),
        "--split",
        str(split),
        "--out",
        str(out),
        "--runs",
        "2",
        "--epochs",
        "2",
        "--arch",
        "compact",
        "--image-size",
        "32",
        "--batch-size",
        "8",
        "--device",
        "cpu",
        "--no-progress",
    ]


def axes_in_svg(path: Path) -> int:
    """How many axes matplotlib drew: each is a ``<g id="axes_N">`` group in its SVG."""
    return len(re.findall(r'<g id="axes_\d+"', path.read_text(encoding="utf-8")))


def test_reproduce_end_to_end_and_rerun(
    bags: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    split, out = write_split(tmp_path / "split.yaml", SPLIT), tmp_path / "study"
    assert reproduce(*study_argv(bags, split, out)) == 0
    first = capsys.readouterr().out
    assert len(re.findall(r"^\w+ run[01]: trained epochs 1-2;", first, re.MULTILINE)) == 6

    report = out / "report"
    for name in ("test_loss_per_bag", "average_test_loss"):
        assert (report / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert axes_in_svg(report / "test_loss_per_bag.svg") == 2  # one per test bag
    assert axes_in_svg(report / "average_test_loss.svg") == 1
    titles = (report / "test_loss_per_bag.svg").read_text(encoding="utf-8")
    assert "with traffic, sidewalk" in titles and "classical" in titles

    with open(report / "results.csv", newline="") as handle:
        rows = {(r["level"], r["group"], r["planner"]): r for r in csv.DictReader(handle)}
    groups = [
        ("bag", "test_a"),
        ("bag", "test_b"),
        ("scenario", "with traffic"),
        ("scenario", "sidewalk"),
        ("overall", "all test bags"),
    ]
    assert set(rows) == {(*g, p) for g in groups for p in PLANNERS}
    for (_level, _group, planner), row in rows.items():
        assert row["runs"] == ("1" if planner == "classical" else "2")
        for key, _heading in TABLE_METRICS:
            assert math.isfinite(float(row[f"{key}_mean"])) and float(row[f"{key}_std"]) >= 0
        if planner == "classical":
            assert all(float(row[f"{key}_std"]) == 0 for key, _heading in TABLE_METRICS)
    for planner in PLANNERS:  # a scenario pools exactly its bags
        assert rows["scenario", "sidewalk", planner] == {
            **rows["overall", "all test bags", planner],
            "level": "scenario",
            "group": "sidewalk",
        }
        with_traffic = rows["scenario", "with traffic", planner]
        assert with_traffic["plan_l1_mean"] == rows["bag", "test_a", planner]["plan_l1_mean"]
    markdown = (report / "results.md").read_text(encoding="utf-8")
    assert "±" in markdown and markdown.count("| classical |") == len(groups)

    with open(report / "metrics_long.csv", newline="") as handle:
        long_rows = list(csv.DictReader(handle))
    learned = [r for r in long_rows if r["planner"] != "classical"]
    assert {(r["planner"], r["run"], r["epoch"], r["bag"]) for r in learned} == {
        (p, str(k), str(e), b)
        for p in PLANNERS[:3]
        for k in (0, 1)
        for e in (1, 2)
        for b in ("test_a", "test_b")
    }
    assert np.isfinite([float(r["value"]) for r in long_rows]).all()
    assert {r["metric"] for r in long_rows} >= {"plan_l1", "ade", "fde", "action", "wp1"}

    last = out / "runs" / "rgb" / "run1" / "last.pt"
    stamp, table = last.stat().st_mtime_ns, (report / "results.csv").read_bytes()
    assert reproduce(*study_argv(bags, split, out)) == 0
    again = capsys.readouterr().out
    assert "reusing the dataset" in again and "classical planner: reusing" in again
    assert again.count("already complete, not retrained") == 6 and "trained epochs" not in again
    assert last.stat().st_mtime_ns == stamp
    assert (report / "results.csv").read_bytes() == table

    assert reproduce(*study_argv(bags, split, out), "--lr", "0.01") == 2
    refusal = capsys.readouterr().err
    assert str(out / "runs" / "multimodal" / "run0") in refusal and "settings differ" in refusal


def bad_splits() -> list[tuple[object, str]]:
    """(split file content, what the refusal must say)."""
    both = {**SPLIT, "train": [*SPLIT["train"], "test_b"]}  # type: ignore[list-item]
    return [
        (both, "test_b.bag listed in both train and test"),
        ({**SPLIT, "train": ["train_left", "nowhere"]}, "train 'nowhere': no such bag"),
        ({**SPLIT, "validation": ["x"]}, "unknown key(s) validation"),
        ({**SPLIT, "train": ["train_left", "train_left.bag"]}, "train lists train_left.bag twice"),
        (
            {**SPLIT, "test": [{"bag": "test_a", "tags": ["with trafic"]}]},
            "test[0] 'test_a': unknown scenario tag(s) 'with trafic'",
        ),
        ({**SPLIT, "extrinsics": [0, 0, 0.35]}, "extrinsics must be 6 finite numbers"),
        ({**SPLIT, "train": [20240101]}, "train[0] 20240101: must be a non-empty string"),
        ({**SPLIT, "profile": "scand-robot"}, "profile 'scand-robot' is not one of"),
    ]


@pytest.mark.parametrize(("content", "message"), bad_splits())
def test_bad_split_is_refused_before_any_work(
    bags: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    content: object,
    message: str,
) -> None:
    split, out = write_split(tmp_path / "split.yaml", content), tmp_path / "study"
    assert reproduce(*study_argv(bags, split, out)) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_oversized_split_file_is_refused(bags: Path, tmp_path: Path) -> None:
    split = tmp_path / "split.yaml"
    split.write_text("train: [" + "a, " * 100_000 + "]\n", encoding="utf-8")
    with pytest.raises(SplitError, match="at most 262144"):
        load_split(split, bags)


def test_shipped_scand_split_is_a_valid_template(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = yaml.safe_load(shipped_split().read_text(encoding="utf-8"))
    names = [*data["train"], *(t["bag"] for t in data["test"])]
    for name in names:  # the placeholders stand for bags: with files of those names it loads
        (tmp_path / name).touch()
    split = load_split(shipped_split(), tmp_path)
    assert (len(split.train), len(split.test)) == (18, 8)
    assert {tag for t in split.test for tag in t.tags} == set(PAPER_SCENARIOS)
    assert all(name.startswith("REPLACE_") for name in names)
    assert reproduce("--split-template") == 0
    assert capsys.readouterr().out == shipped_split().read_text(encoding="utf-8")


def test_extrinsics_are_roll_pitch_yaw_of_the_runtime_mount(tmp_path: Path) -> None:
    for name in ("a.bag", "b.bag"):
        (tmp_path / name).touch()
    content = {"extrinsics": [1.0, 2.0, 0.5, 0.0, 0.0, math.pi / 2], "train": ["a"]}
    content["test"] = [{"bag": "b", "tags": ["sidewalk"]}]
    matrix = np.asarray(
        load_split(write_split(tmp_path / "s.yaml", content), tmp_path).extrinsics_matrix()
    )
    # the LiDAR's x axis points along the base's y axis, its origin at (1, 2, 0.5)
    np.testing.assert_allclose(matrix @ [1.0, 0.0, 0.0, 1.0], [1.0, 3.0, 0.5, 1.0], atol=1e-12)
