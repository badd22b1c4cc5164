"""Speed of the analysis on a generated export of about 1,000,000 item responses.

Targets (issue 7): the CLI end to end (interpreter start, read CSV, validate, summary, tests,
reliability, mixed models, six figure files, report, codebook, Parquet) under 5 s, as it runs by
default (``--jobs 2`` where there is a second core: the figures drawn in a second process); the
same with ``--jobs 1`` (all in one process) is timed in the same rounds, alternating with it, for
the ratio. The summary alone
(participant means recomputed from the item responses, then the table) under 0.5 s. The mixed
models are fitted on the participant means (10,002 rows per item here, whatever the number of
repetitions), and timed again for a 40-participant study, a real study's size. Prints the median
and worst wall time of a few runs, and the median CPU time (user + sys, the subprocess's for the
CLI), which shows what a stage costs when other processes share the cores.

    python bench/bench_analysis.py [--runs 3] [--participants 1667] [--repetitions 10] [--strict]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import analysis
from analysis.figure_process import cores
from analysis.tidy import TidyData

CLI_TARGET_S = 5.0
SUMMARY_TARGET_S = 0.5
STUDY_PARTICIPANTS = 40


def _cpu_seconds() -> float:
    """CPU time of this process and of its finished children."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def timed(action: Callable[[], object], runs: int) -> tuple[float, float, float]:
    """Median and worst wall time, and median CPU time, of ``runs`` calls."""
    walls, cpus = [], []
    for _ in range(runs):
        cpu, start = _cpu_seconds(), time.perf_counter()
        action()
        walls.append(time.perf_counter() - start)
        cpus.append(_cpu_seconds() - cpu)
    return statistics.median(walls), max(walls), statistics.median(cpus)


def forget_means(data: TidyData) -> None:
    """Drop the cached participant means so that a timing includes the averaging."""
    for name in ("item_means", "means"):
        data.__dict__.pop(name, None)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--participants", type=int, default=1667)
    parser.add_argument("--repetitions", type=int, default=10)
    parser.add_argument(
        "--strict", action="store_true", help="exit 1 when a target is missed (wall medians)"
    )
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-analysis-") as folder:
        tmp = Path(folder)
        export = analysis.synthetic_export(args.participants, args.repetitions)
        source = tmp / "export.csv"
        export.to_csv(source, index=False)
        print(
            f"export: {len(export):,} item responses, {args.participants} participants, "
            f"2 scenarios, 3 planners, 5 items, {args.repetitions} repetitions "
            f"({source.stat().st_size / 1e6:.0f} MB CSV)"
        )
        command = [sys.executable, "-m", "analysis", str(source), "--out", str(tmp / "cli")]
        jobs = min(2, cores())
        walls: dict[int, list[float]] = {jobs: [], 1: []}
        cpus: dict[int, list[float]] = {jobs: [], 1: []}
        for _ in range(args.runs):
            for count in walls:
                cpu, start = _cpu_seconds(), time.perf_counter()
                subprocess.run(
                    [*command, "--quiet", "--jobs", str(count)],
                    check=True,
                    stdout=subprocess.DEVNULL,
                )
                walls[count].append(time.perf_counter() - start)
                cpus[count].append(_cpu_seconds() - cpu)
        rows = [
            (
                f"CLI end to end, --jobs {count}",
                statistics.median(walls[count]),
                max(walls[count]),
                statistics.median(cpus[count]),
                CLI_TARGET_S if count == jobs else None,
            )
            for count in walls
        ]
        ratio = statistics.median(walls[jobs]) / statistics.median(walls[1])
        data = analysis.load(source)
        rows.append(("read + validate CSV", *timed(lambda: analysis.load(source), args.runs), None))

        def summary_fresh() -> None:
            forget_means(data)
            analysis.summarize(data)

        rows.append(
            ("summary (incl. averaging)", *timed(summary_fresh, args.runs), SUMMARY_TARGET_S)
        )
        rows.append(("tests", *timed(lambda: analysis.compare(data), args.runs), None))
        rows.append(("reliability", *timed(lambda: analysis.reliability(data), args.runs), None))
        rows.append(("mixed models", *timed(lambda: analysis.fit_models(data), args.runs), None))
        study = analysis.load(analysis.synthetic_export(STUDY_PARTICIPANTS, 2))
        rows.append(
            (
                f"mixed models, {STUDY_PARTICIPANTS} participants",
                *timed(lambda: analysis.fit_models(study), args.runs),
                None,
            )
        )
        plots = tmp / "plots"
        rows.append(
            ("plots (6 files)", *timed(lambda: analysis.plot(data, plots), args.runs), None)
        )
    print(f"{'stage':32} {'median s':>9} {'max s':>8} {'cpu s':>7}  target (median wall)")
    failed = False
    for name, median, worst, cpu, target in rows:
        verdict = ""
        if target is not None:
            ok = median < target
            failed |= not ok
            verdict = f"< {target:g} s {'ok' if ok else 'MISSED'}"
        print(f"{name:32} {median:9.3f} {worst:8.3f} {cpu:7.3f}  {verdict}")
    print(f"CLI --jobs {jobs} / --jobs 1 (median wall): {ratio:.2f}")
    print(f"load average during the run: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    return 1 if failed and args.strict else 0


if __name__ == "__main__":
    raise SystemExit(main())
