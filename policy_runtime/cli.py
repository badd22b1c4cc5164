"""Command line of the runtime side (``navstudy runtime``, ``navstudy sim``, ...).

Each command lives in its own module with ``configure(parser)`` and ``run(args) -> int``; a module
is imported only when its command is used or help is asked for, and keeps torch imports inside
``run`` so that ``--help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import Any

COMMANDS: dict[str, tuple[str, str]] = {
    "runtime": ("policy_runtime.node.command", "run the policy runtime node that drives a robot"),
    "sim": ("policy_runtime.sim.command", "run the simulated robot, people and sensors"),
    "dataset": ("policy_runtime.training.dataset_command", "build demonstrations from ROS bags"),
    "train": ("policy_runtime.training.train_command", "train a policy by behaviour cloning"),
    "evaluate": (
        "policy_runtime.training.evaluate_command",
        "test loss per bag of checkpoints and of the classical planner",
    ),
    "sim-record": (
        "policy_runtime.training.record_command",
        "record simulator demonstrations as SCAND-style ROS 1 bags",
    ),
    "sim-evaluate": (
        "policy_runtime.training.sim_evaluate_command",
        "closed-loop simulator trials of planners",
    ),
}
GROUPS: dict[str, tuple[str, dict[str, tuple[str, str]]]] = {
    "policy": (
        "trained policies' checkpoints",
        {"export": ("policy_runtime.training.export_command", "copy a checkpoint for shipping")},
    ),
}
"""Commands under a common first word (``navstudy policy export``), as ``COMMANDS``."""


def build_parser(prog: str = "navstudy") -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=prog, description="navstudy runtime-side commands")
    sub = parser.add_subparsers(dest="command", required=True)
    _add_commands(sub, COMMANDS)
    for group, (help_text, commands) in GROUPS.items():
        inner = sub.add_parser(group, help=help_text).add_subparsers(dest=group, required=True)
        _add_commands(inner, commands)
    return parser


def _add_commands(sub: Any, commands: dict[str, tuple[str, str]]) -> None:
    for name, (module_name, help_text) in commands.items():
        module = importlib.import_module(module_name)
        command = sub.add_parser(name, help=help_text, description=module.__doc__)
        module.configure(command)
        command.set_defaults(_run=module.run)


def main(argv: Sequence[str] | None = None, prog: str = "navstudy") -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(prog)
    args = parser.parse_args(args_list)
    return int(args._run(args) or 0)
