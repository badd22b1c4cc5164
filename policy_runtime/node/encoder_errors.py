"""The two ways an encode fails, shared by the encoder threads and the encoder process.

They live apart from both so that :mod:`.encoder_process` (torch) can raise them and
:mod:`.encoders` (no torch until a learned planner is configured) can catch them, without either
module importing the other's.
"""

from __future__ import annotations


class EncoderError(RuntimeError):
    """An encode that failed, in the extractor (its exception, as ``Type: message``) or because
    the encoder process is gone."""


class FrameRejected(ValueError):
    """The frame itself could not be read (a truncated camera frame): it is dropped and counted
    as malformed, and the planner keeps driving on the frames before and after it."""
