"""Run-time choice of the torch device, so that no code path hard-codes CPU or CUDA."""

from __future__ import annotations

import torch


def select_device(preference: str = "auto") -> torch.device:
    """``"auto"``: CUDA when available, else CPU; ``"cpu"``; ``"cuda"`` or ``"cuda:K"``.

    Asking for CUDA on a machine without it raises ``ValueError`` instead of falling back
    silently, so a lab that expects the GPU learns at start-up that it is not in use.
    """
    if preference == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(preference)
    except RuntimeError as exc:
        raise ValueError(f"device: {preference!r} is not 'auto', 'cpu' or 'cuda[:K]'") from exc
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"device: {preference!r} was asked for but CUDA is not available")
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise ValueError(
                f"device: {preference!r}, but only {torch.cuda.device_count()} CUDA device(s)"
            )
    elif device.type != "cpu":
        raise ValueError(f"device: {preference!r} is not 'auto', 'cpu' or 'cuda[:K]'")
    return device
