"""The runtime-side commands of ``navstudy``: one table that both command lines read.

``navstudy runtime``, ``navstudy sim``, ... run in ``python -m policy_runtime`` (torch, zenoh).
The service's ``navstudy`` hands any of these first words over to that process unparsed; the
runtime's command line (:mod:`policy_runtime.cli`) imports each command's module when it is used.
The table is plain strings, so that the service reads it without loading the runtime.
"""

from __future__ import annotations

CommandTable = dict[str, tuple[str, str]]
"""Command name -> (module with ``configure(parser)`` and ``run(args) -> int``, help text)."""

COMMANDS: CommandTable = {
    "runtime": ("policy_runtime.node.command", "run the policy runtime node that drives a robot"),
    "sim": ("policy_runtime.sim.command", "run the simulated robot, people and sensors"),
    "dataset": ("policy_runtime.training.dataset_command", "build demonstrations from ROS bags"),
    "train": ("policy_runtime.training.train_command", "train a policy by behaviour cloning"),
    "evaluate": (
        "policy_runtime.training.evaluate_command",
        "test loss per bag of checkpoints and of the classical planner",
    ),
    "reproduce": (
        "policy_runtime.training.reproduce_command",
        "re-run the paper's SCAND study: build, train 3 modalities x runs, score, plot",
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
GROUPS: dict[str, tuple[str, CommandTable]] = {
    "policy": (
        "trained policies' checkpoints",
        {"export": ("policy_runtime.training.export_command", "copy a checkpoint for shipping")},
    ),
}
"""Commands under a common first word (``navstudy policy export``), as ``COMMANDS``."""

ROBOT_COMMANDS: tuple[str, ...] = (*COMMANDS, *GROUPS)
"""Every first word of a runtime-side command line: the commands and the groups."""
