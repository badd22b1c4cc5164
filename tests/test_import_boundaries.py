"""The design's import rules (design.md, "Parts and the imports allowed between them").

Two kinds of check. What an import loads at run time is measured in a fresh interpreter
(``sys.modules`` after ``import X``): the service never loads torch, training never loads zenoh,
the torch-free parts of the runtime stay torch-free. What the code says it imports is read from
the source (``ast``, nothing executed): no module-level import cycles among our packages, and
each part imports only the parts the design allows.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from policy_runtime.protocol.commands import COMMANDS, GROUPS
from policy_runtime.protocol.ros_keys import WIRE_NAMES

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("service", "policy_runtime", "analysis", "questionnaires")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {
    _module_name(path): path for package in PACKAGES for path in (ROOT / package).rglob("*.py")
}


TRAINING_COMMANDS = sorted(
    module
    for module, _help in [
        *COMMANDS.values(),
        *(c for _, group in GROUPS.values() for c in group.values()),
    ]
    if module.startswith("policy_runtime.training.")
)
"""Every ``navstudy`` command module of training, read from the one command table."""

RUNTIME_RULES: list[tuple[str, list[str]]] = [
    ("service.app", ["torch", "policy_runtime.model", "policy_runtime.node"]),
    ("service.cli", ["torch", "zenoh"]),
    ("analysis", ["fastapi", "torch", "sqlmodel", "service"]),
    ("questionnaires", ["service", "analysis", "policy_runtime", "torch"]),
    ("policy_runtime.protocol", ["torch", "service"]),
    ("policy_runtime.protocol.commands", ["torch", "zenoh"]),
    # the key layouts the service's access list is built from: strings only, no ROS types
    ("policy_runtime.protocol.ros_keys", ["torch", "zenoh", "rosbags", "policy_runtime.wires"]),
    ("policy_runtime.cli", ["torch", "zenoh"]),
    ("policy_runtime.training", ["torch", "zenoh"]),
    *((module, ["torch", "zenoh"]) for module in TRAINING_COMMANDS),
    ("policy_runtime.perception", ["torch"]),
    ("policy_runtime.perception.pointcloud", ["torch", "zenoh"]),
    ("policy_runtime.rosmsg", ["torch", "zenoh"]),
    # training reads the runtime config, which names a wire: neither may load zenoh, and a wire's
    # module (the ROS 1 typestore, rmw_zenoh's zenoh) loads only when that wire is asked for
    ("policy_runtime.node.config", ["torch", "zenoh"]),
    (
        "policy_runtime.wires",
        ["torch", "zenoh", *(f"policy_runtime.wires.{w}" for w in WIRE_NAMES)],
    ),
    ("policy_runtime.wires.ros2dds", ["torch", "zenoh"]),
    ("policy_runtime.wires.ros1", ["torch", "zenoh"]),
    ("policy_runtime.wires.rmw_zenoh", ["torch"]),
    ("policy_runtime.node.obstacles", ["torch", "zenoh"]),
    ("policy_runtime.node.sensors", ["torch"]),
    ("policy_runtime.node.encoders", ["torch"]),
]
"""``(module, what importing it must not load)``."""


def first_to_load(modules: list[str], forbidden: list[str]) -> str:
    """Import ``modules`` in order in a fresh interpreter: ``""``, or which of them first loaded
    which of ``forbidden``."""
    code = (
        "import importlib, sys\n"
        f"for module in {modules!r}:\n"
        "    importlib.import_module(module)\n"
        f"    bad = [m for m in {forbidden!r} if m in sys.modules]\n"
        "    if bad:\n"
        "        print(module, 'loaded', ', '.join(bad))\n"
        "        break\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60
    )
    return result.stdout.strip()


@pytest.mark.parametrize(("module", "forbidden"), RUNTIME_RULES)
def test_import_does_not_pull_in(module: str, forbidden: list[str]) -> None:
    assert first_to_load([module], forbidden) == ""


TRAINING = sorted(m for m in MODULES if m.startswith("policy_runtime.training."))


def test_no_training_module_loads_zenoh() -> None:
    """All of them in one interpreter (one import each would cost a second each): none loads
    zenoh, so that training runs where zenoh is not installed; the simulator trials run the
    runtime's planners, whose package imports zenoh's ``SensorHub`` for annotations only."""
    assert first_to_load(TRAINING, ["zenoh"]) == ""


@dataclass(frozen=True)
class Import:
    """One import statement's target module, and whether it runs when its module is imported."""

    target: str
    module_level: bool


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _statements(
    body: list[ast.stmt], module_level: bool
) -> Iterator[tuple[ast.Import | ast.ImportFrom, bool]]:
    """Every import statement under ``body``, with whether it is module level.

    ``if TYPE_CHECKING:`` blocks count as module level: a cycle through annotations is still
    two modules that each need the other. Function bodies do not (a lazy import is how the
    runtime keeps torch out of ``--help``).
    """
    for node in body:
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node, module_level
        elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            yield from _statements(node.body, False)
        elif isinstance(node, ast.ClassDef | ast.With):
            yield from _statements(node.body, module_level)
        elif isinstance(node, ast.If):
            yield from _statements(node.body, module_level)
            yield from _statements(node.orelse, module_level)
        elif isinstance(node, ast.Try):
            for block in (node.body, node.orelse, node.finalbody, *(h.body for h in node.handlers)):
                yield from _statements(block, module_level)


def _targets(node: ast.Import | ast.ImportFrom, module: str, is_package: bool) -> list[str]:
    """The modules of ours one import statement loads (``from a import b``: ``a.b`` when that
    is a module, else ``a``)."""
    if isinstance(node, ast.Import):
        names = [alias.name for alias in node.names]
    else:
        base = node.module or ""
        if node.level:
            package = module if is_package else module.rpartition(".")[0]
            anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
            base = ".".join([*anchor, base] if base else anchor)
        names = [
            f"{base}.{alias.name}" if f"{base}.{alias.name}" in MODULES else base
            for alias in node.names
        ]
    return [name for name in names if name.split(".")[0] in PACKAGES]


def imports_of(module: str) -> list[Import]:
    path = MODULES[module]
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found = []
    for node, module_level in _statements(tree.body, True):
        for target in _targets(node, module, path.name == "__init__.py"):
            found.append(Import(target, module_level))
    return found


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for successor in sorted(graph[node]):
            if successor not in index:
                visit(successor)
                low[node] = min(low[node], low[successor])
            elif successor in on_stack:
                low[node] = min(low[node], index[successor])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return cycles


def test_no_import_cycles_among_our_modules() -> None:
    graph = {
        module: {i.target for i in imports_of(module) if i.module_level and i.target != module}
        for module in MODULES
    }
    assert {m for edges in graph.values() for m in edges} <= set(graph)
    cycles = import_cycles(graph)
    assert cycles == [], f"module-level import cycles: {cycles}"


def test_the_cycle_check_finds_a_cycle() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert import_cycles(graph) == [["a", "b", "c"]]


ALLOWED = {
    "questionnaires": ("questionnaires",),
    "analysis": ("analysis", "questionnaires"),
    "policy_runtime": ("policy_runtime",),
    "service": ("service", "questionnaires", "analysis", "policy_runtime.protocol"),
}
"""design.md's "may import" column: each part's own modules and the parts it may use."""


def _allowed(target: str, prefixes: tuple[str, ...]) -> bool:
    # ``from policy_runtime import protocol`` reaches policy_runtime/__init__ on the way.
    parents = {".".join(p.split(".")[:i]) for p in prefixes for i in range(1, p.count(".") + 1)}
    return target in parents or any(target == p or target.startswith(f"{p}.") for p in prefixes)


@pytest.mark.parametrize("part", sorted(ALLOWED))
def test_each_part_imports_only_what_the_design_allows(part: str) -> None:
    """Every import counts here, also those inside functions: a lazy import is still a
    dependency."""
    wrong = sorted(
        f"{module} imports {i.target}"
        for module in MODULES
        if module.split(".")[0] == part
        for i in imports_of(module)
        if not _allowed(i.target, ALLOWED[part])
    )
    assert wrong == []


LAYERS = {
    "policy_runtime.protocol": ("policy_runtime.protocol",),
    "policy_runtime.wires": (
        "policy_runtime.wires",
        "policy_runtime.protocol",
        "policy_runtime.rosmsg",
    ),
}
"""Inside ``policy_runtime``: the protocol, which the service may import, imports nothing else of
the runtime (its key layouts, ``ros_keys``, included: the access list must not pull in a wire);
the wires stand on the protocol's key layouts and the ROS codec, under the node and the
simulator that use them, and never the other way round."""


@pytest.mark.parametrize("layer", sorted(LAYERS))
def test_runtime_layers_import_only_the_layers_below(layer: str) -> None:
    wrong = sorted(
        f"{module} imports {i.target}"
        for module in MODULES
        if module == layer or module.startswith(f"{layer}.")
        for i in imports_of(module)
        if not _allowed(i.target, LAYERS[layer])
    )
    assert wrong == []


def test_the_rules_refuse_what_the_design_forbids() -> None:
    assert _allowed("policy_runtime.protocol.commands", ALLOWED["service"])
    assert _allowed("policy_runtime", ALLOWED["service"])
    assert not _allowed("policy_runtime.model", ALLOWED["service"])
    assert not _allowed("policy_runtime.protocolx", ALLOWED["service"])
    assert not _allowed("service", ALLOWED["analysis"])
    assert not _allowed("questionnaires", ALLOWED["policy_runtime"])
    assert _allowed("policy_runtime.protocol.ros_keys", ALLOWED["service"])
    assert not _allowed("policy_runtime.wires", ALLOWED["service"])
    assert not _allowed("policy_runtime.wires", LAYERS["policy_runtime.protocol"])
    assert not _allowed("policy_runtime.node.config", LAYERS["policy_runtime.wires"])
