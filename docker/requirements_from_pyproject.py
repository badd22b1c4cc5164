"""Print the runtime dependencies of pyproject.toml as requirement lines, for the Docker images.

The images install dependencies in a layer built from pyproject.toml alone (so a code change
does not reinstall them) and install torch apart: the runtime image takes it from the PyTorch
wheel index of the chosen CPU/CUDA variant, and the service image leaves it out, because the
service never imports torch. pyproject.toml stays the one list of dependencies and the torch pin.

    python requirements_from_pyproject.py [--pyproject FILE] [--only NAME ...] [--without NAME ...]
"""

from __future__ import annotations

import argparse
import re
import sys
import tomllib
from collections.abc import Sequence
from pathlib import Path

_NAME = re.compile(r"^\s*([A-Za-z0-9][A-Za-z0-9._-]*)")


def requirement_name(requirement: str) -> str:
    """The normalized distribution name of a requirement line (PEP 503: lower case, ``-``)."""
    match = _NAME.match(requirement)
    if match is None:
        raise ValueError(f"{requirement!r} is not a requirement: it must start with a name")
    return re.sub(r"[-_.]+", "-", match.group(1)).lower()


def select_requirements(
    dependencies: Sequence[str], *, only: Sequence[str] = (), without: Sequence[str] = ()
) -> list[str]:
    """The dependencies named in ``only`` (all when empty), less those named in ``without``."""
    wanted = {requirement_name(name) for name in only}
    unwanted = {requirement_name(name) for name in without}
    selected = [
        dep
        for dep in dependencies
        if (not wanted or requirement_name(dep) in wanted) and requirement_name(dep) not in unwanted
    ]
    missing = wanted - {requirement_name(dep) for dep in selected}
    if missing:
        raise ValueError(f"--only: {', '.join(sorted(missing))} not in project.dependencies")
    return selected


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pyproject", type=Path, default=Path("pyproject.toml"))
    parser.add_argument("--only", nargs="+", default=[], metavar="NAME")
    parser.add_argument("--without", nargs="+", default=[], metavar="NAME")
    args = parser.parse_args(argv)
    with args.pyproject.open("rb") as file:
        dependencies = tomllib.load(file)["project"]["dependencies"]
    try:
        lines = select_requirements(dependencies, only=args.only, without=args.without)
    except ValueError as exc:
        parser.error(str(exc))
    sys.stdout.write("".join(f"{line}\n" for line in lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
