"""Finding the artists of an analysis figure by the ids the plotting code gives them.

The ids (``interval-<planner>``, ``clipped-high-<planner>``, ``mean-<planner>`` ...) are what the
SVG export carries too, so a test that reads them checks what an analyst's figure holds, not
pixels.
"""

from __future__ import annotations

from matplotlib.artist import Artist
from matplotlib.axes import Axes


def artists(ax: Axes, gid: str) -> list[Artist]:
    """Every artist of ``ax`` with this id (a slot without data has none)."""
    return [child for child in ax.get_children() if child.get_gid() == gid]


def artist(ax: Axes, gid: str) -> Artist:
    """The one artist of ``ax`` with this id."""
    found = artists(ax, gid)
    assert len(found) == 1, f"{len(found)} artists with id {gid!r}"
    return found[0]
