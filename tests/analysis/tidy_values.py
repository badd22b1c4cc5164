"""TidyData straight from values, for tests that need fractional ratings no export can hold.

The loader insists on the instrument's integer scale; the statistics downstream only read
:attr:`TidyData.means`, so a frame of any ``coded`` floats exercises them at any n.
"""

from __future__ import annotations

from collections.abc import Sequence

import pandas as pd

from analysis import TidyData
from questionnaires import load_instrument


def tidy_from_values(
    frame: pd.DataFrame, planners: Sequence[str], scenarios: Sequence[str]
) -> TidyData:
    """``frame``: one row per trial with scenario, planner, participant, item and coded."""
    frame = frame.copy()
    for column in ("scenario", "planner", "participant", "item"):
        frame[column] = frame[column].astype("category")
    instrument = load_instrument("pirk2022-social-navigation")
    return TidyData(frame, instrument, tuple(planners), tuple(scenarios))
