"""The choices of how a training step runs, without torch: the command line lists them while
``navstudy --help`` builds every command's parser, and that must not load torch."""

from __future__ import annotations

from typing import Literal, get_args

Precision = Literal["fp32", "bf16", "fp16"]
"""fp32; bf16 autocast (CPU or GPU, no scaler needed); fp16 autocast with a loss scaler (GPU)."""
Schedule = Literal["constant", "cosine"]
"""The learning rate per epoch: constant, or cosine annealing from ``lr`` to 0 over the epochs."""
PRECISIONS: tuple[Precision, ...] = get_args(Precision)
SCHEDULES: tuple[Schedule, ...] = get_args(Schedule)
