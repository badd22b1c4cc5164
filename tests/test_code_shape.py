"""Rules of the code's shape that a reviewer would otherwise check by eye, over every package.

A function longer than a screen is split into steps unless its docstring says why it is long
("long because ..."); a ``type: ignore`` names the error it silences and why, since mypy cannot
tell a stale one from a needed one by itself.
"""

from __future__ import annotations

import ast
import re
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("service", "policy_runtime", "analysis", "questionnaires", "testkit")
MAX_LINES = 60
IGNORE = re.compile(r"#\s*type:\s*ignore(?P<code>\[[^\]]+\])?(?P<rest>.*)$")


def _sources() -> Iterator[Path]:
    for package in PACKAGES:
        yield from sorted((ROOT / package).rglob("*.py"))


def _functions(path: Path) -> Iterator[ast.FunctionDef | ast.AsyncFunctionDef]:
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            yield node


def test_no_function_is_over_a_screen_without_saying_why() -> None:
    long = []
    for path in _sources():
        for function in _functions(path):
            assert function.end_lineno is not None
            lines = function.end_lineno - function.lineno + 1
            reason = "long because" in (ast.get_docstring(function) or "")
            if lines > MAX_LINES and not reason:
                long.append(f"{path.relative_to(ROOT)}:{function.lineno} {function.name} ({lines})")
    assert not long, "split these, or say in the docstring why each is long:\n" + "\n".join(long)


@pytest.mark.parametrize("package", PACKAGES)
def test_every_type_ignore_names_its_error_and_reason(package: str) -> None:
    bare = []
    for path in sorted((ROOT / package).rglob("*.py")):
        for number, line in enumerate(path.read_text().splitlines(), start=1):
            found = IGNORE.search(line)
            if found and not (found["code"] and "#" in found["rest"]):
                bare.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()}")
    assert not bare, "write `# type: ignore[code]  # why`:\n" + "\n".join(bare)
