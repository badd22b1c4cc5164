"""The split file of ``navstudy reproduce``: which bags train, which test, with their scenarios.

A YAML file, read whole and checked before any work starts, so that a typo does not surface an
hour into training::

    profile: scand-spot                  # optional, a `dataset build` profile
    extrinsics: [0, 0, 0.35, 0, 0, 0]    # optional: LiDAR in the base frame, X Y Z (m) R P Y (rad)
    scenarios: [elevator]                # optional: tags besides the paper's six
    train: [a.bag, b.bag]                # names in the --bags folder (".bag" may be left out)
    test:
      - {bag: c.bag, tags: [with traffic, sidewalk]}

Why the tags are checked against a vocabulary: the table groups the test bags by tag, and a
misspelt tag ("with trafic") would silently become a group of its own. The paper's six are
known; a split adds others under ``scenarios``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from policy_runtime.training.profiles import PROFILES
from policy_runtime.transforms import pose_matrix

PAPER_SCENARIOS: tuple[str, ...] = (
    "with traffic",
    "against traffic",
    "sidewalk",
    "street crossing",
    "large group/crowd",
    "narrow hallway",
)
"""The social scenarios the paper's per-bag figure names above its test bags."""

MAX_BYTES = 256 * 1024
MAX_BAGS = 1000  # per list; SCAND has 138 trials
MAX_TAGS = 10  # per test bag
MAX_TEXT = 200  # characters of a bag name or tag
_KEYS = frozenset({"profile", "extrinsics", "scenarios", "train", "test"})
_TEST_KEYS = frozenset({"bag", "tags"})


class SplitError(ValueError):
    """A split file that cannot be used; the message names the file, the entry and the rule."""


@dataclass(frozen=True)
class TestBag:
    """A held-out bag: its path in the bags folder and its scenario tags, in the file's order."""

    path: Path
    tags: tuple[str, ...]


@dataclass(frozen=True)
class StudySplit:
    """A checked split file: every path exists, no bag is listed twice."""

    train: tuple[Path, ...]
    test: tuple[TestBag, ...]
    profile: str
    extrinsics: tuple[float, ...] | None
    """X Y Z (m) ROLL PITCH YAW (rad) of the LiDAR in the robot's base frame."""

    def extrinsics_matrix(self) -> tuple[tuple[float, ...], ...] | None:
        """The 4x4 LiDAR-to-base transform, as :class:`ExtractionSpec` takes it (the runtime's
        LiDAR mount's convention, so that training and driving agree)."""
        if self.extrinsics is None:
            return None
        matrix = pose_matrix(self.extrinsics[:3], self.extrinsics[3:])
        return tuple(tuple(float(v) for v in row) for row in matrix)


def shipped_split(name: str = "scand") -> Path:
    """A split file packaged with navstudy (``splits/<name>.yaml``)."""
    return Path(str(resources.files("policy_runtime.training.splits") / f"{name}.yaml"))


def load_split(path: Path, bags_dir: Path) -> StudySplit:
    """Read and check ``path`` against the bags in ``bags_dir``; raises :class:`SplitError`."""
    data = _read_yaml(path)
    where = str(path)
    unknown = sorted(set(data) - _KEYS)
    if unknown:
        raise SplitError(f"{where}: unknown key(s) {', '.join(unknown)} (known: {_known(_KEYS)})")
    profile = data.get("profile", "scand-spot")
    if profile not in PROFILES:
        raise SplitError(f"{where}: profile {profile!r} is not one of {', '.join(PROFILES)}")
    scenarios = set(PAPER_SCENARIOS) | set(
        _strings(data.get("scenarios", []), f"{where}: scenarios")
    )
    train = _strings(_required_list(data, "train", where), f"{where}: train")
    test_entries = _required_list(data, "test", where)
    test = [
        _test_entry(entry, f"{where}: test[{i}]", scenarios) for i, entry in enumerate(test_entries)
    ]
    resolved_train = [_bag_path(bags_dir, name, f"{where}: train {name!r}") for name in train]
    resolved_test = [
        TestBag(_bag_path(bags_dir, name, f"{where}: test {name!r}"), tags) for name, tags in test
    ]
    _no_bag_twice(resolved_train, [t.path for t in resolved_test], where)
    return StudySplit(
        tuple(resolved_train),
        tuple(resolved_test),
        profile,
        _extrinsics(data.get("extrinsics"), where),
    )


def _read_yaml(path: Path) -> dict[str, Any]:
    try:
        size = path.stat().st_size
        if size > MAX_BYTES:
            raise SplitError(f"{path}: {size} bytes; a split file may hold at most {MAX_BYTES}")
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise SplitError(f"{path}: cannot read the split file ({exc.strerror})") from exc
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise SplitError(f"{path}: not valid YAML ({exc})") from exc
    if not isinstance(data, dict):
        raise SplitError(f"{path}: must be a mapping with the keys train and test")
    return data


def _known(keys: frozenset[str]) -> str:
    return ", ".join(sorted(keys))


def _required_list(data: dict[str, Any], key: str, where: str) -> list[Any]:
    value = data.get(key)
    if not isinstance(value, list) or not value:
        raise SplitError(f"{where}: {key} must be a non-empty list of bags")
    if len(value) > MAX_BAGS:
        raise SplitError(f"{where}: {key} lists {len(value)} bags; at most {MAX_BAGS}")
    return value


def _strings(values: Any, where: str) -> list[str]:
    """A list of non-empty, bounded strings (a YAML date or number must be quoted)."""
    if not isinstance(values, list) or len(values) > MAX_BAGS:
        raise SplitError(f"{where}: must be a list of at most {MAX_BAGS} strings")
    for i, value in enumerate(values):
        if not isinstance(value, str) or not value.strip() or len(value) > MAX_TEXT:
            raise SplitError(
                f"{where}[{i}] {value!r}: must be a non-empty string of at most {MAX_TEXT} "
                "characters (quote names YAML reads as numbers, dates or booleans)"
            )
    return [value.strip() for value in values]


def _test_entry(entry: Any, where: str, scenarios: set[str]) -> tuple[str, tuple[str, ...]]:
    if not isinstance(entry, dict) or "bag" not in entry:
        raise SplitError(f"{where}: must be a mapping with a bag and its tags")
    unknown = sorted(set(entry) - _TEST_KEYS)
    if unknown:
        raise SplitError(f"{where}: unknown key(s) {', '.join(unknown)} (known: bag, tags)")
    (name,) = _strings([entry["bag"]], f"{where}.bag")
    tags = _strings(entry.get("tags", []), f"{where} {name!r} tags")
    if not tags or len(tags) > MAX_TAGS:
        raise SplitError(f"{where} {name!r}: needs 1 to {MAX_TAGS} scenario tags")
    unknown_tags = [t for t in tags if t not in scenarios]
    if unknown_tags:
        raise SplitError(
            f"{where} {name!r}: unknown scenario tag(s) {', '.join(map(repr, unknown_tags))}; "
            f"known: {', '.join(sorted(scenarios))} (add others under scenarios)"
        )
    if len(set(tags)) != len(tags):
        raise SplitError(f"{where} {name!r}: a tag is listed twice")
    return name, tuple(tags)


def _bag_path(bags_dir: Path, name: str, where: str) -> Path:
    """The bag ``name`` in ``bags_dir``: a ROS 1 file or ROS 2 folder, ``.bag`` optional."""
    if Path(name).name != name or name in (".", ".."):
        raise SplitError(f"{where}: must be a name in {bags_dir}, not a path")
    for candidate in (bags_dir / name, bags_dir / f"{name}.bag"):
        if candidate.exists():
            return candidate.resolve()
    raise SplitError(f"{where}: no such bag in {bags_dir} (as {name} or {name}.bag)")


def _no_bag_twice(train: Sequence[Path], test: Sequence[Path], where: str) -> None:
    both = sorted(p.name for p in set(train) & set(test))
    if both:
        raise SplitError(
            f"{where}: {', '.join(both)} listed in both train and test; a test bag must be "
            "held out of training"
        )
    for part, paths in (("train", train), ("test", test)):
        seen: set[Path] = set()
        for path in paths:
            if path in seen:
                raise SplitError(f"{where}: {part} lists {path.name} twice")
            seen.add(path)


def _extrinsics(value: Any, where: str) -> tuple[float, ...] | None:
    if value is None:
        return None
    if (
        not isinstance(value, list)
        or len(value) != 6
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        or not all(math.isfinite(v) for v in value)
    ):
        raise SplitError(
            f"{where}: extrinsics must be 6 finite numbers, X Y Z (m) ROLL PITCH YAW (rad), "
            f"got {value!r}"
        )
    return tuple(float(v) for v in value)
