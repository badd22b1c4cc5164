"""Integer rating scales, and the one formula of reverse-coding.

A negatively worded item is coded ``min + max - raw`` so that a higher coded value always means
a better-rated robot; :meth:`Scale.reverse` is the only place that formula is written.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import TYPE_CHECKING, Annotated, Generic, TypeVar

from pydantic import (
    BeforeValidator,
    Field,
    StrictInt,
    ValidationInfo,
    field_serializer,
    field_validator,
)

from questionnaires.errors import NestedRule
from questionnaires.fields import Frozen
from questionnaires.texts import ShortText, Text

if TYPE_CHECKING:
    import numpy as np

MAX_SCALE_POINTS = 101
"""The tablet draws one button per scale point; a 0-100 slider-like scale is the widest."""
SCALE_BOUND = 1000
"""Scale ends lie within ±this: the coded values are stored as small integers."""
Points = TypeVar("Points", int, "np.ndarray")
Label = TypeVar("Label", str, Text)


class Labels(Mapping[int, Label], Generic[Label]):
    """A scale's point labels (texts, or strings in one language), read-only, in point order.

    A plain mapping class rather than ``types.MappingProxyType``, so that an instrument can be
    pickled and deep-copied like any other value.
    """

    __slots__ = ("_labels",)

    def __init__(self, labels: Mapping[int, Label] | None = None) -> None:
        self._labels: dict[int, Label] = dict(sorted((labels or {}).items()))

    def __getitem__(self, point: int) -> Label:
        return self._labels[point]

    def __iter__(self) -> Iterator[int]:
        return iter(self._labels)

    def __len__(self) -> int:
        return len(self._labels)

    def __repr__(self) -> str:
        return f"Labels({self._labels!r})"


class Scale(Frozen):
    """An integer rating scale ``min..max`` with optional labels for some or all points.

    ``labels`` gives them in the default language, sorted by point (what the service shows
    today); ``point_labels`` (``labels`` in the file) holds them in every language.
    """

    min: StrictInt = Field(ge=-SCALE_BOUND, le=SCALE_BOUND)
    max: StrictInt = Field(ge=-SCALE_BOUND, le=SCALE_BOUND)
    point_labels: Annotated[
        Mapping[StrictInt, ShortText],
        BeforeValidator(lambda value: {} if value is None else value),
        Field(max_length=MAX_SCALE_POINTS, alias="labels"),
    ] = Field(default_factory=Labels)

    @field_validator("max")
    @classmethod
    def _above_min(cls, high: int, info: ValidationInfo) -> int:
        low = info.data.get("min")
        if low is None:
            return high
        if high <= low:
            raise ValueError(f"must be greater than scale.min ({low})")
        if high - low + 1 > MAX_SCALE_POINTS:
            widest = low + MAX_SCALE_POINTS - 1
            raise ValueError(
                f"must be at most {widest}: a scale has at most {MAX_SCALE_POINTS} points"
            )
        return high

    @field_validator("point_labels")
    @classmethod
    def _on_the_scale(cls, labels: Mapping[int, Text], info: ValidationInfo) -> Labels[Text]:
        low, high = info.data.get("min"), info.data.get("max")
        if low is not None and high is not None:
            for point in labels:
                if not low <= point <= high:
                    raise NestedRule((point,), f"must be a point of {low}..{high}")
        return Labels(labels)

    @field_serializer("point_labels")
    def _plain_labels(self, labels: Mapping[int, Text]) -> dict[int, Text]:
        return dict(labels)

    @property
    def labels(self) -> Labels[str]:
        """The point labels in the default language, read-only, by point."""
        return self.labels_in(None)

    def labels_in(self, language: str | None) -> Labels[str]:
        """The point labels in ``language`` (``None``: the default language)."""
        return Labels({p: text.in_language(language) for p, text in self.point_labels.items()})

    def reverse(self, points: Points) -> Points:
        """``min + max - points``: the one formula of reverse-coding, for a point or an array."""
        return self.min + self.max - points

    def contains(self, value: int) -> bool:
        return self.min <= value <= self.max

    @property
    def points(self) -> list[int]:
        return list(range(self.min, self.max + 1))
