"""Reading an instrument's YAML file within bounds, before any of it is built into objects.

A file is an experimenter's draft or package data, but the analysis CLI reads whatever path it
is given, so size, nesting and aliases are bounded first: a 64 KiB file of ``[[[[...`` would
exhaust the recursion of YAML's constructor, and aliases (``*a``) can make a small file expand
into a huge structure for the validation that follows. Instrument files need neither.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from questionnaires.errors import InstrumentError

MAX_FILE_BYTES = 64 * 1024
"""An instrument file larger than this is refused before YAML parsing."""
MAX_DEPTH = 12
"""Deepest nesting of mappings and lists: an option's label in two languages is six deep."""


def _check_structure(raw: bytes) -> None:
    """Walk YAML's event stream (flat, no recursion) for nesting depth and aliases."""
    depth = 0
    for event in yaml.parse(raw, Loader=yaml.SafeLoader):
        if isinstance(event, yaml.AliasEvent):
            raise InstrumentError("(file)", "must not use YAML aliases (*name)")
        if isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > MAX_DEPTH:
                raise InstrumentError("(file)", f"nests deeper than {MAX_DEPTH} levels")
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1


def read_yaml_file(path: str | Path) -> Any:
    """The data of a YAML file of at most :data:`MAX_FILE_BYTES`, refused as ``(file)``
    when it is larger, nests too deeply, uses aliases or is not YAML."""
    with Path(path).open("rb") as file:
        raw = file.read(MAX_FILE_BYTES + 1)
    if len(raw) > MAX_FILE_BYTES:
        raise InstrumentError("(file)", f"is larger than {MAX_FILE_BYTES // 1024} KiB")
    try:
        _check_structure(raw)
        return yaml.safe_load(raw)
    except yaml.YAMLError as exc:
        raise InstrumentError("(file)", f"is not valid YAML: {exc}") from exc
