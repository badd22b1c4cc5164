"""Three floats read back from a checkpoint's JSON-like spec dicts (box corners, channel stats)."""

from __future__ import annotations

from collections.abc import Iterable


def float_triple(values: Iterable[float], what: str) -> tuple[float, float, float]:
    """``values`` as a typed ``(a, b, c)`` of floats; ValueError naming ``what`` unless three."""
    floats = [float(v) for v in values]
    if len(floats) != 3:
        raise ValueError(f"{what} must have three values, got {len(floats)}")
    return floats[0], floats[1], floats[2]
