"""Counterbalancing of planner order: the balanced Latin square (Williams design).

In a Williams design every condition appears once in every position, and every ordered pair of
conditions appears as neighbours equally often, so first-order carry-over effects (the robot that
came just before) balance out. For an even number of conditions n rows suffice; for an odd number
the square and its mirror image are both needed, 2n rows.
"""

from __future__ import annotations

import random


def williams_rows(n: int) -> list[list[int]]:
    """The rows of a Williams design over conditions ``0..n-1``.

    The first row interleaves from both ends (0, 1, n-1, 2, n-2, ...); row ``r`` adds ``r`` modulo
    ``n`` to every entry. Odd ``n`` appends every row reversed.
    """
    if n < 1:
        raise ValueError("a design needs at least one condition")
    first = [0]
    for step in range(1, n):
        first.append((step + 1) // 2 if step % 2 == 1 else n - step // 2)
    rows = [[(x + shift) % n for x in first] for shift in range(n)]
    if n % 2 == 1 and n > 1:
        rows += [list(reversed(row)) for row in rows]
    return rows


def seeded_order(items: list[str], seed: int, *salt: object) -> list[str]:
    """A permutation of ``items`` fixed by the study seed and ``salt`` (reproducible anywhere).

    String seeds make :class:`random.Random` independent of Python's hash randomization.
    """
    shuffled = list(items)
    random.Random(":".join(str(part) for part in (seed, *salt))).shuffle(shuffled)
    return shuffled
