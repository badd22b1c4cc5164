"""How one training step runs on its device: the optimizer and its schedule, mixed precision,
gradient clipping, and when a run stops early.

Every option is off by default, and off means the run of before these options existed, bit for
bit: Adam (AdamW only with a weight decay), a constant learning rate, float32, no clipping. A
resumed run continues the schedule and the loss scaler where they were, so that it still equals
an uninterrupted one.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import torch

from policy_runtime.training.step_choices import Precision, Schedule


@dataclass(frozen=True)
class StepOptions:
    """The optimization settings of a run that change its result (all off by default)."""

    weight_decay: float = 0.0
    clip_grad_norm: float | None = None
    schedule: Schedule = "constant"
    precision: Precision = "fp32"

    def checks(self, device: torch.device) -> None:
        if not (self.weight_decay >= 0 and math.isfinite(self.weight_decay)):
            raise ValueError(f"--weight-decay: must be >= 0, got {self.weight_decay}")
        if self.clip_grad_norm is not None and not self.clip_grad_norm > 0:
            raise ValueError(f"--clip-grad-norm: must be > 0, got {self.clip_grad_norm}")
        if self.precision == "fp16" and device.type != "cuda":
            raise ValueError(f"--precision fp16 needs a CUDA device (this is {device}); use bf16")


class Stepper:
    """Backward, clip and step for one batch's loss, and the schedule's step per epoch."""

    def __init__(
        self,
        parameters: Iterable[torch.nn.Parameter],
        lr: float,
        epochs: int,
        options: StepOptions,
        device: torch.device,
    ) -> None:
        options.checks(device)
        self.options, self.device = options, device
        self.parameters = list(parameters)
        if options.weight_decay > 0:
            self.optimizer: torch.optim.Optimizer = torch.optim.AdamW(
                self.parameters, lr=lr, weight_decay=options.weight_decay
            )
        else:
            self.optimizer = torch.optim.Adam(self.parameters, lr=lr)
        self.scheduler = (
            torch.optim.lr_scheduler.CosineAnnealingLR(self.optimizer, T_max=epochs)
            if options.schedule == "cosine"
            else None
        )
        self.scaler = torch.amp.GradScaler("cuda") if options.precision == "fp16" else None

    @contextlib.contextmanager
    def autocast(self) -> Iterator[None]:
        """The forward pass and the loss in the run's precision."""
        if self.options.precision == "fp32":
            yield
            return
        dtype = torch.bfloat16 if self.options.precision == "bf16" else torch.float16
        with torch.autocast(self.device.type, dtype=dtype):
            yield

    def step(self, loss: torch.Tensor) -> None:
        self.optimizer.zero_grad(set_to_none=True)
        if self.scaler is None:
            loss.backward()
            self._clip()
            self.optimizer.step()
            return
        self.scaler.scale(loss).backward()
        self.scaler.unscale_(self.optimizer)  # clip the true gradients, not the scaled ones
        self._clip()
        self.scaler.step(self.optimizer)
        self.scaler.update()

    def _clip(self) -> None:
        if self.options.clip_grad_norm is not None:
            torch.nn.utils.clip_grad_norm_(self.parameters, self.options.clip_grad_norm)

    def end_epoch(self) -> None:
        if self.scheduler is not None:
            self.scheduler.step()

    @property
    def lr(self) -> float:
        return float(self.optimizer.param_groups[0]["lr"])

    def state_dict(self) -> dict[str, Any]:
        return {
            "optimizer": self.optimizer.state_dict(),
            "scheduler": None if self.scheduler is None else self.scheduler.state_dict(),
            "scaler": None if self.scaler is None else self.scaler.state_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.optimizer.load_state_dict(state["optimizer"])
        if self.scheduler is not None and state.get("scheduler") is not None:
            self.scheduler.load_state_dict(state["scheduler"])
        if self.scaler is not None and state.get("scaler") is not None:
            self.scaler.load_state_dict(state["scaler"])


def epochs_without_improvement(scores: Sequence[float]) -> int:
    """How many epochs since the lowest score (0 when the last epoch is the best so far)."""
    if not scores:
        return 0
    best = min(range(len(scores)), key=lambda i: (scores[i], i))
    return len(scores) - 1 - best


def should_stop(scores: Sequence[float], patience: int | None) -> bool:
    """Early stopping: ``patience`` epochs in a row without a new lowest score."""
    return patience is not None and epochs_without_improvement(scores) >= patience
