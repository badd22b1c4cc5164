"""The SCAND study's figures and tables, from the test metrics every run recorded each epoch.

Input: for each planner, runs x epochs x test bags of metric dicts (the trainer's
``EpochLosses.test_per_bag``), and one dict per bag for the classical planner (its score does not
depend on an epoch or a seed). Output, into one folder:

- ``test_loss_per_bag.png``/``.svg``: the paper's "Test Loss on Eight SCAND rosbags": a subplot per
  test bag titled with its scenario tags, the global plan's L1 loss over the epochs per modality
  (mean over runs, the band spans the runs' minimum to maximum), the classical planner dashed;
- ``average_test_loss.png``/``.svg``: the paper's "Average Test Loss on All SCAND rosbags": the
  local plan's loss ((v, omega) L1) averaged over the test bags, same mean and band;
- ``results.csv`` and ``results.md``: the last epoch's plan L1, ADE, FDE, v and omega MAE, mean and
  sample standard deviation over runs, per bag, per scenario tag and overall (groups pooled
  sample-weighted, as the trainer pools validation bags);
- ``metrics_long.csv``: every metric of every planner, run, epoch and bag, one value a row.

Why min-max bands and not +-std: the paper has three runs, and with three a standard deviation
says little more than the range, which the eye reads directly.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from policy_runtime.training.evaluation import CLASSICAL
from policy_runtime.training.metrics import pooled

BagMetrics = dict[str, dict[str, float]]
"""Test bag -> metric name -> value (``samples`` among them), for one epoch of one run."""
Curves = dict[str, list[list[BagMetrics]]]
"""Planner (modality) -> runs -> epochs (1 first) -> :data:`BagMetrics`."""

TABLE_METRICS: tuple[tuple[str, str], ...] = (
    ("plan_l1", "plan L1 (m)"),
    ("ade", "ADE (m)"),
    ("fde", "FDE (m)"),
    ("v_mae", "v MAE (m/s)"),
    ("omega_mae", "ω MAE (rad/s)"),
)
"""The table's metrics: key in :data:`BagMetrics`, column heading."""

COLOURS = {"multimodal": "tab:green", "lidar": "tab:blue", "rgb": "tab:orange"}
"""The paper's colours: green multimodal, blue point cloud, yellow RGB."""


@dataclass(frozen=True)
class TableRow:
    """One planner on one group of test bags at the last epoch: ``metric -> (mean, std)``."""

    level: str  # "bag", "scenario" or "overall"
    group: str
    planner: str
    runs: int
    values: dict[str, tuple[float, float]]


def write_report(
    curves: Curves, classical: BagMetrics, tags: dict[str, tuple[str, ...]], out: Path
) -> list[Path]:
    """Every figure and table into ``out``; the files written. ``tags`` orders the test bags."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, figure in (
        ("test_loss_per_bag", per_bag_figure(curves, classical, tags)),
        ("average_test_loss", average_figure(curves, classical, list(tags))),
    ):
        # SVG text kept as text: smaller, editable, and its titles can be searched
        with matplotlib.rc_context({"svg.fonttype": "none"}):
            for suffix in ("png", "svg"):
                written.append(out / f"{name}.{suffix}")
                figure.savefig(written[-1], dpi=120)
        plt.close(figure)
    rows = last_epoch_table(curves, classical, tags)
    written += [out / "results.csv", out / "results.md", out / "metrics_long.csv"]
    write_table_csv(written[-3], rows)
    written[-2].write_text(table_markdown(rows), encoding="utf-8")
    write_long_csv(written[-1], curves, classical)
    return written


def _series(runs: list[list[BagMetrics]], value: Any) -> tuple[np.ndarray, ...]:
    """Epochs, and the mean, minimum and maximum over runs of ``value(epoch_metrics)``."""
    table = np.array([[value(epoch) for epoch in run] for run in runs], dtype=float)
    epochs = np.arange(1, table.shape[1] + 1)
    return epochs, table.mean(axis=0), table.min(axis=0), table.max(axis=0)


def _draw(ax: Any, curves: Curves, value: Any, classical: float | None) -> None:
    """One axes: a mean line and min-max band per planner, the classical planner dashed."""
    from matplotlib.ticker import MaxNLocator

    for k, (planner, runs) in enumerate(curves.items()):
        epochs, mean, low, high = _series(runs, value)
        colour = COLOURS.get(planner, f"C{k + 3}")
        ax.plot(epochs, mean, color=colour, label=planner)
        ax.fill_between(epochs, low, high, color=colour, alpha=0.25, linewidth=0)
    if classical is not None:
        ax.axhline(classical, color="black", linestyle="--", label=CLASSICAL)
    ax.set_xlabel("epoch")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))


def per_bag_figure(curves: Curves, classical: BagMetrics, tags: dict[str, tuple[str, ...]]) -> Any:
    """A subplot per test bag: global-plan L1 test loss over the epochs."""
    import matplotlib.pyplot as plt

    columns = min(4, len(tags))
    rows = math.ceil(len(tags) / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(4 * columns, 3.4 * rows), squeeze=False)
    cells = list(axes.flat)
    for ax, (bag, bag_tags) in zip(cells, tags.items(), strict=False):
        plan = classical[bag]["plan_l1"] if bag in classical else None
        _draw(ax, curves, lambda epoch, bag=bag: epoch[bag]["plan_l1"], plan)
        ax.set_title(f"{bag}\n{', '.join(bag_tags)}", fontsize=9)
        ax.set_ylabel("global plan L1 test loss (m)")
    for ax in cells[len(tags) :]:
        fig.delaxes(ax)
    cells[0].legend(fontsize=8)
    fig.suptitle(
        f"Test loss per test bag (mean over runs, band: min-max over {_runs(curves)} runs)"
    )
    fig.tight_layout()
    return fig


def average_figure(curves: Curves, classical: BagMetrics, bags: Sequence[str]) -> Any:
    """Local-plan ((v, omega) L1) test loss over the epochs, averaged over the test bags."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    line = float(np.mean([classical[b]["action"] for b in bags])) if classical else None
    _draw(ax, curves, lambda epoch: np.mean([epoch[b]["action"] for b in bags]), line)
    ax.set_ylabel("local plan (v, ω) L1 test loss, mean over bags")
    ax.legend(fontsize=8)
    ax.set_title(
        f"Average test loss on {len(bags)} test bags\n(mean over runs, band: min-max over "
        f"{_runs(curves)} runs)",
        fontsize=10,
    )
    fig.tight_layout()
    return fig


def _runs(curves: Curves) -> int:
    return max((len(runs) for runs in curves.values()), default=0)


def _groups(tags: dict[str, tuple[str, ...]]) -> list[tuple[str, str, list[str]]]:
    """(level, group, bags): each bag, each scenario tag (first-seen order), all of them."""
    scenarios = list(dict.fromkeys(t for bag_tags in tags.values() for t in bag_tags))
    return [
        *(("bag", bag, [bag]) for bag in tags),
        *(("scenario", s, [b for b, t in tags.items() if s in t]) for s in scenarios),
        ("overall", "all test bags", list(tags)),
    ]


def last_epoch_table(
    curves: Curves, classical: BagMetrics, tags: dict[str, tuple[str, ...]]
) -> list[TableRow]:
    """The last epoch's metrics, mean and sample std over runs; classical as one run."""
    planners = {planner: [run[-1] for run in runs] for planner, runs in curves.items()}
    if classical:
        planners[CLASSICAL] = [classical]
    keys = [key for key, _heading in TABLE_METRICS]
    rows = []
    for level, name, bags in _groups(tags):
        for planner, finals in planners.items():
            group = [pooled({b: final[b] for b in bags}, keys) for final in finals]
            values = {key: _mean_std([g[key] for g in group]) for key in keys}
            rows.append(TableRow(level, name, planner, len(finals), values))
    return rows


def _mean_std(values: Sequence[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (0 for a single value)."""
    array = np.asarray(values, dtype=float)
    return float(array.mean()), float(array.std(ddof=1)) if len(array) > 1 else 0.0


def write_table_csv(path: Path, rows: Sequence[TableRow]) -> None:
    """One row per (level, group, planner); ``<metric>_mean`` and ``<metric>_std`` columns."""
    metrics = [key for key, _heading in TABLE_METRICS]
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(
            ["level", "group", "planner", "runs"]
            + [f"{key}_{part}" for key in metrics for part in ("mean", "std")]
        )
        for row in rows:
            writer.writerow(
                [row.level, row.group, row.planner, row.runs]
                + [v for key in metrics for v in row.values[key]]
            )


def table_markdown(rows: Sequence[TableRow]) -> str:
    """The table as Markdown: mean ± sample std over runs (the classical planner: one score)."""
    headings = ["level", "group", "planner", *(heading for _key, heading in TABLE_METRICS)]
    lines = [
        "# SCAND study: test metrics at the last epoch",
        "",
        "Mean ± sample standard deviation over training runs; scenario and overall groups pool "
        "their bags' samples. The classical planner is deterministic: one score.",
        "",
        "| " + " | ".join(headings) + " |",
        "|" + "---|" * len(headings),
    ]
    for row in rows:
        cells = [
            f"{mean:.4f}" if row.runs == 1 else f"{mean:.4f} ± {std:.4f}"
            for mean, std in (row.values[key] for key, _heading in TABLE_METRICS)
        ]
        lines.append("| " + " | ".join([row.level, row.group, row.planner, *cells]) + " |")
    return "\n".join(lines) + "\n"


def write_long_csv(path: Path, curves: Curves, classical: BagMetrics) -> None:
    """Every recorded value: planner, run, epoch, bag, metric, value (classical: no run, epoch)."""
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["planner", "run", "epoch", "bag", "metric", "value"])
        for planner, runs in curves.items():
            for run, epochs in enumerate(runs):
                for epoch, per_bag in enumerate(epochs, start=1):
                    for bag, metrics in per_bag.items():
                        writer.writerows(
                            [planner, run, epoch, bag, k, v] for k, v in metrics.items()
                        )
        for bag, metrics in classical.items():
            writer.writerows([CLASSICAL, "", "", bag, k, v] for k, v in metrics.items())
