"""Where the tests find R: Debian's ``Rscript`` (scripts/ensure-r installs it).

Skipped when it is missing, unless NAVSTUDY_REQUIRE_R=1 (CI), which fails the run instead: a
comparison with R that silently did not run would look like one that passed.
"""

from __future__ import annotations

import os
import shutil

import pytest


def rscript() -> str:
    """The path of Rscript, or skip (fail under NAVSTUDY_REQUIRE_R=1)."""
    found = shutil.which("Rscript")
    if found is None:
        reason = "Rscript is missing: run scripts/ensure-r (Debian's r-base-core)"
        if os.environ.get("NAVSTUDY_REQUIRE_R") == "1":
            pytest.fail(f"{reason} (NAVSTUDY_REQUIRE_R=1)")
        pytest.skip(reason)
    return found
