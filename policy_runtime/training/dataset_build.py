"""Many bags to one dataset folder: a shard per usable bag and a manifest describing all of them.

A bag that cannot be used (unreadable, truncated, missing a topic, no LiDAR-to-base extrinsics) is
reported in the manifest with the reason and skipped; the build goes on with the next bag and never
leaves a half-written shard. Each bag's entry records the extrinsics it was built with (see
:mod:`policy_runtime.training.extrinsics`).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import asdict
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from tqdm import tqdm

from policy_runtime.training.demonstrations import (
    BagError,
    BagSummary,
    ExtractionSpec,
    message_count,
    read_demonstrations,
    voxel_spec,
)
from policy_runtime.training.profiles import TopicProfile
from policy_runtime.training.shards import (
    FORMAT,
    MANIFEST,
    ShardWriter,
    unique_name,
    write_manifest,
)


def build_dataset(
    bags: Sequence[Path],
    out: Path,
    profile: TopicProfile,
    spec: ExtractionSpec,
    *,
    command_line: Sequence[str] = (),
    progress: bool = True,
) -> dict[str, Any]:
    """Extract every bag into ``out`` and write ``manifest.json``; return the manifest.

    ``out`` must not already hold a dataset: rebuilding into it would mix two builds' shards.
    Raises ValueError for an extraction spec whose voxel grid is invalid.
    """
    voxels = voxel_spec(spec).to_dict()  # refuses a bad --ground-height before any bag is read
    if (out / MANIFEST).exists():
        raise FileExistsError(f"{out} already holds a dataset ({MANIFEST}); choose another --out")
    (out / "shards").mkdir(parents=True, exist_ok=True)
    entries = []
    names: set[str] = set()
    for bag in bags:
        name = _unique_name(bag, names)
        entries.append(_build_one(bag, out, name, profile, spec, progress))
    kept = [e for e in entries if e["status"] == "ok"]
    manifest = {
        "format": FORMAT,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "command_line": list(command_line),
        "profile": profile.to_json(),
        "plan": spec.plan.to_json(),
        "voxels": voxels,
        "extraction": {k: v for k, v in asdict(spec).items() if k != "plan"},
        "images": "compressed bytes as recorded (preprocessed at training time)",
        "bags": entries,
        "totals": {
            "bags": len(entries),
            "bags_used": len(kept),
            "bags_skipped": len(entries) - len(kept),
            "samples": sum(e["summary"]["kept"] for e in kept),
        },
    }
    manifest["sha256"] = write_manifest(out, manifest)
    return manifest


def _unique_name(bag: Path, taken: set[str]) -> str:
    """The bag's file (ROS 1) or folder (ROS 2) name without suffix, made unique in the set."""
    stem = bag.name[: -len(bag.suffix)] if bag.suffix == ".bag" else bag.name
    return unique_name(stem, taken)


def _build_one(
    bag: Path, out: Path, name: str, profile: TopicProfile, spec: ExtractionSpec, progress: bool
) -> dict[str, Any]:
    entry: dict[str, Any] = {"name": name, "source": str(bag), "shard": f"shards/{name}"}
    summary = BagSummary()
    writer = ShardWriter(out / entry["shard"], spec.plan.waypoint_count)
    with tqdm(
        total=message_count(bag, profile),
        desc=name,
        unit="msg",
        disable=not progress,
        file=sys.stderr,
    ) as bar:
        try:
            for sample in read_demonstrations(bag, profile, spec, summary, bar.update):
                writer.append(sample)
                bar.set_postfix(kept=summary.kept, refresh=False)
        except BagError as exc:
            writer.abort()
            entry.update(
                status="skipped",
                error=str(exc),
                summary=summary.to_json(),
                extrinsics=summary.extrinsics,
            )
            tqdm.write(f"skipped {bag}: {exc}", file=sys.stderr)
            return entry
    entry.update(
        status="ok",
        summary=summary.to_json(),
        sha256=writer.commit(),
        extrinsics=summary.extrinsics,
    )
    _warn_if_overridden(bag, summary.extrinsics)
    return entry


def _warn_if_overridden(bag: Path, extrinsics: dict[str, Any] | None) -> None:
    """Say so when an option replaced a different ``/tf_static`` transform: the options win, but
    one of the two is wrong, and only the person building the dataset knows which."""
    for sensor in ("lidar", "camera"):
        if extrinsics is not None and extrinsics[sensor]["differs_from_tf_static"]:
            tqdm.write(
                f"{bag}: the {sensor} extrinsics given by option differ from the bag's /tf_static; "
                "the option's are used (the manifest records both)",
                file=sys.stderr,
            )
