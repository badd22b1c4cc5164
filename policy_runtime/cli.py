"""Command line of the runtime side (``navstudy runtime``, ``navstudy sim``, ...).

The commands are listed in :mod:`policy_runtime.protocol.commands` (which the service's
``navstudy`` reads too). Each lives in its own module with ``configure(parser)`` and
``run(args) -> int``; a module is imported only when its command is used or help is asked for,
and keeps torch imports inside ``run`` so that ``--help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from policy_runtime.protocol.commands import COMMANDS, GROUPS, CommandTable


def build_parser(prog: str = "navstudy") -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=prog, description="navstudy runtime-side commands")
    sub = parser.add_subparsers(dest="command", required=True)
    _add_commands(sub, COMMANDS)
    for group, (help_text, commands) in GROUPS.items():
        inner = sub.add_parser(group, help=help_text).add_subparsers(dest=group, required=True)
        _add_commands(inner, commands)
    return parser


def _add_commands(
    sub: argparse._SubParsersAction[argparse.ArgumentParser], commands: CommandTable
) -> None:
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
