"""Path parameters shared by the routers, each bounded before it reaches the database."""

from __future__ import annotations

from typing import Annotated

from fastapi import Path

MAX_ROW_ID = 2**31 - 1
"""The largest id a table can hold on PostgreSQL (``integer``); a larger one names no row, and
the database would refuse the query itself (a 500) rather than find nothing."""

RowId = Annotated[int, Path(ge=1, le=MAX_ROW_ID, description="a row's id")]
