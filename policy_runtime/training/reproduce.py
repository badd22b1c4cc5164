"""The paper's SCAND study as one resumable job: build, train 3 modalities x runs, score, report.

Everything lands in one folder, and every step picks up what an earlier, interrupted or finished
invocation left there, so that rerunning the same command resumes:

- ``dataset/`` is built once; ``dataset_build.json`` records which bags, profile and extrinsics
  built it and the manifest's sha256. A later invocation reuses it when the split's bags are
  exactly the dataset's usable bags and the profile and extrinsics are the same; a dataset built
  otherwise is refused, never silently mixed or overwritten. (A bag the build had to skip can be
  dropped from the split and the dataset is still reused.)
- ``runs/<modality>/run<k>/`` is a ``navstudy train`` folder trained with seed ``k``, the test bags
  held out and scored every epoch. A run with a ``training_state.pt`` is resumed through the
  trainer's own ``--resume`` (which checks the dataset and settings), and one with every epoch
  done returns its recorded curve without training.
- ``classical.json`` caches the classical planner's score, keyed by the dataset's sha256.
- the figures and tables (:mod:`.reproduce_report`) are rewritten every time: they are cheap.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from tqdm import tqdm

from policy_runtime.protocol import MODALITIES
from policy_runtime.training.dataset_build import build_dataset
from policy_runtime.training.demonstrations import ExtractionSpec
from policy_runtime.training.profiles import PROFILES
from policy_runtime.training.reproduce_report import BagMetrics, Curves, write_report
from policy_runtime.training.reproduce_split import StudySplit
from policy_runtime.training.shards import MANIFEST, Dataset
from policy_runtime.training.trainer import (
    STATE,
    EpochLosses,
    Trainer,
    TrainingError,
    TrainSettings,
)

DATASET, BUILD_RECORD, CLASSICAL_CACHE, REPORT = (
    "dataset",
    "dataset_build.json",
    "classical.json",
    "report",
)
Log = Callable[[str], None]


class StudyError(ValueError):
    """The study cannot go on: a dataset of other bags in the folder, a bag the build skipped,
    a run without per-epoch test metrics. The message says which and what to do."""


@dataclass(frozen=True)
class Study:
    """One invocation: the checked split, the output folder, and the training settings every run
    starts from (``modality``, ``seed``, ``out``, ``dataset`` and ``test_bags`` are set per run)."""

    split: StudySplit
    out: Path
    runs: int
    training: TrainSettings
    progress: bool = True
    command_line: tuple[str, ...] = ()


def run_study(study: Study, log: Log = print) -> list[Path]:
    """The whole study; the report's files. Raises :class:`StudyError` (and the trainer's
    ``ValueError`` subclasses) for what cannot go on."""
    dataset = prepare_dataset(study, log)
    tags = test_tags(dataset, study.split)
    curves = train_all(study, dataset, tuple(tags), log)
    classical = classical_scores(dataset, list(tags), study.out, log)
    return write_report(curves, classical, tags, study.out / REPORT)


def _build_record(split: StudySplit) -> dict[str, Any]:
    """What decides a dataset here: the bags (resolved paths), the profile, the extrinsics."""
    return {
        "bags": sorted(str(p) for p in (*split.train, *(t.path for t in split.test))),
        "profile": split.profile,
        "extrinsics": None if split.extrinsics is None else list(split.extrinsics),
    }


def prepare_dataset(study: Study, log: Log) -> Dataset:
    """The study's dataset: reused when it was built from the same bags and settings, else built."""
    folder, record_path = study.out / DATASET, study.out / BUILD_RECORD
    wanted = _build_record(study.split)
    if (folder / MANIFEST).exists():
        dataset = Dataset(folder)
        _check_reusable(dataset, record_path, wanted)
        log(f"reusing the dataset in {folder}: built from the same bags, profile and extrinsics")
    else:
        spec = ExtractionSpec(extrinsics=study.split.extrinsics_matrix())
        bags = [*study.split.train, *(t.path for t in study.split.test)]
        build_dataset(
            bags,
            folder,
            PROFILES[study.split.profile],
            spec,
            command_line=study.command_line,
            progress=study.progress,
        )
        dataset = Dataset(folder)
        record = {**wanted, "manifest_sha256": dataset.sha256}
        record_path.write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    _check_all_used(dataset, wanted["bags"])
    return dataset


def _check_reusable(dataset: Dataset, record_path: Path, wanted: dict[str, Any]) -> None:
    where = dataset.folder
    try:
        record = json.loads(record_path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise StudyError(
            f"{where} holds a dataset without a readable {record_path.name} saying what built it "
            f"({exc}); choose another --out"
        ) from exc
    if record.get("manifest_sha256") != dataset.sha256:
        raise StudyError(f"{where}: its manifest is not the one {record_path} recorded")
    for key in ("profile", "extrinsics"):
        if record.get(key) != wanted[key]:
            raise StudyError(
                f"{where} was built with {key} {record.get(key)!r}, the split asks for "
                f"{wanted[key]!r}; choose another --out"
            )


def _check_all_used(dataset: Dataset, bags: list[str]) -> None:
    """Every split bag is a usable shard, and no other bag is (the trainer trains on the rest)."""
    entries = {e["source"]: e for e in dataset.manifest["bags"]}
    missing = [Path(b).name for b in bags if b not in entries]
    if missing:
        raise StudyError(
            f"{dataset.folder} was built without {', '.join(missing)}, which the split names; "
            "choose another --out"
        )
    skipped = [
        f"{Path(b).name}: {entries[b].get('error')}" for b in bags if entries[b]["status"] != "ok"
    ]
    if skipped:
        raise StudyError(
            "the dataset build skipped bag(s) of the split: " + "; ".join(skipped) + ". Remove "
            "them from the split file (the dataset is then reused) or repair them and use a new "
            "--out"
        )
    extra = sorted(e["name"] for s, e in entries.items() if s not in bags and e["status"] == "ok")
    if extra:
        raise StudyError(
            f"{dataset.folder} also holds bag(s) the split does not name ({', '.join(extra)}), "
            "which would be trained on; add them to the split or use a new --out"
        )


def test_tags(dataset: Dataset, split: StudySplit) -> dict[str, tuple[str, ...]]:
    """Test bag (its name in the dataset) -> scenario tags, in the split file's order."""
    names = {e["source"]: e["name"] for e in dataset.manifest["bags"]}
    return {names[str(t.path)]: t.tags for t in split.test}


def run_folder(out: Path, modality: str, run: int) -> Path:
    """Where run ``run`` (seed ``run``) of ``modality`` trains."""
    return out / "runs" / modality / f"run{run}"


def train_all(study: Study, dataset: Dataset, test_bags: tuple[str, ...], log: Log) -> Curves:
    """Every modality x run, skipping finished ones; each run's per-epoch test metrics."""
    curves: Curves = {}
    jobs = [(m, k) for m in MODALITIES for k in range(study.runs)]
    with tqdm(jobs, desc="study", unit="run", disable=not study.progress, file=sys.stderr) as bar:
        for modality, k in bar:
            bar.set_postfix(run=f"{modality} run{k}", refresh=True)
            settings = replace(
                study.training,
                dataset=dataset.folder,
                out=run_folder(study.out, modality, k),
                modality=modality,
                seed=k,
                test_bags=test_bags,
            )
            curve, line = _one_run(settings)
            curves.setdefault(modality, []).append(curve)
            log(line)
    return curves


def _one_run(settings: TrainSettings) -> tuple[list[BagMetrics], str]:
    """Train (or resume, or only read back) one run; its test metrics per epoch up to ``epochs``
    and a line saying what was done."""
    settings = replace(settings, resume=(settings.out / STATE).exists())
    name = f"{settings.modality} run{settings.seed}"
    try:
        trainer = Trainer(settings, log=lambda text: tqdm.write(f"  {name}: {text}", sys.stderr))
    except TrainingError as exc:  # most often: resumed with other options than it started with
        raise StudyError(
            f"{settings.out}: {exc}; rerun with the options this study started with, or use a "
            "new --out"
        ) from exc
    first = trainer.start_epoch
    curve = _test_curve(trainer.run()[: settings.epochs], settings)
    done = (
        "already complete, not retrained"
        if first > settings.epochs
        else f"trained epochs {first}-{settings.epochs}"
    )
    last = curve[-1]
    plan = sum(m["plan_l1"] for m in last.values()) / max(len(last), 1)
    action = sum(m["action"] for m in last.values()) / max(len(last), 1)
    return curve, (
        f"{name}: {done}; last epoch's test loss, mean over bags: plan L1 {plan:.4f}, "
        f"action {action:.4f} ({settings.out})"
    )


def _test_curve(curve: list[EpochLosses], settings: TrainSettings) -> list[BagMetrics]:
    """The run's per-epoch test metrics, checked complete: the figures need every bag each epoch."""
    if len(curve) < settings.epochs:
        raise StudyError(f"{settings.out}: {len(curve)} epochs recorded, {settings.epochs} asked")
    for losses in curve:
        missing = [b for b in settings.test_bags if b not in losses.test_per_bag]
        if missing:
            raise StudyError(
                f"{settings.out}: epoch {losses.epoch} has no test metrics for "
                f"{', '.join(missing)} (trained without these test bags?); use a new --out"
            )
    return [dict(losses.test_per_bag) for losses in curve]


def classical_scores(dataset: Dataset, bags: list[str], out: Path, log: Log) -> BagMetrics:
    """The classical planner on the test bags, cached in ``classical.json`` per dataset."""
    from policy_runtime.training.evaluation import classical_metrics

    cache = out / CLASSICAL_CACHE
    try:
        stored = json.loads(cache.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        stored = {}  # none yet, or a write cut short: score again
    if stored.get("dataset_sha256") == dataset.sha256 and set(bags) <= set(stored.get("bags", {})):
        log(f"classical planner: reusing its scores in {cache}")
        return {b: stored["bags"][b] for b in bags}
    scores = classical_metrics(dataset, bags)
    cache.write_text(
        json.dumps({"dataset_sha256": dataset.sha256, "bags": scores}, indent=2) + "\n",
        encoding="utf-8",
    )
    log(f"classical planner scored on {len(bags)} test bag(s)")
    return scores
