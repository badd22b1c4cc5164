"""The protocol templates shipped in ``protocols/`` (the paper's study among them)."""

from __future__ import annotations

from pathlib import Path

from service.errors import FieldError

PROTOCOLS_DIR = Path(__file__).resolve().parent.parent / "protocols"


def template_names(folder: Path = PROTOCOLS_DIR) -> list[str]:
    return sorted(p.stem for p in folder.glob("*.yaml"))


def template_text(name: str, folder: Path = PROTOCOLS_DIR) -> str:
    if name not in template_names(folder):
        raise FieldError(
            ["template"], f"{name!r} is not a template (known: {template_names(folder)})"
        )
    return (folder / f"{name}.yaml").read_text(encoding="utf-8")
