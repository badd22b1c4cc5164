"""The design's import rules: the service never loads torch, the analysis never fastapi."""

from __future__ import annotations

import subprocess
import sys

import pytest


@pytest.mark.parametrize(
    ("module", "forbidden"),
    [
        ("service.app", ["torch", "policy_runtime.model", "policy_runtime.node"]),
        ("service.cli", ["torch"]),
        ("analysis", ["fastapi", "torch", "sqlmodel", "service"]),
        ("questionnaires", ["service", "analysis", "policy_runtime", "torch"]),
        ("policy_runtime.protocol", ["torch", "service"]),
    ],
)
def test_import_does_not_pull_in(module: str, forbidden: list[str]) -> None:
    code = (
        f"import sys, {module}; "
        f"bad = [m for m in {forbidden!r} if m in sys.modules]; "
        "print(','.join(bad))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60
    )
    assert result.stdout.strip() == "", f"import {module} loaded {result.stdout.strip()}"
