"""Camera frames to the normalized ``3 x 224 x 224`` tensor the image encoder takes.

Aspect handling: the shorter side is resized to ``spec.size`` (bilinear, Pillow's antialiased
filter) and the centre ``size x size`` square is cropped, so nothing is squashed; a 16:9 frame
loses the outer 22 % on each side. Values are scaled to [0, 1] and normalized with the ImageNet
mean and std, as the ImageNet-initialized ResNet-18 expects.

JPEG frames are decoded with Pillow's draft mode (DCT scaling) at the smallest power-of-two
reduction that still covers the target size (a 1280x720 frame decodes at 640x360, a quarter of
the pixels), and training and runtime use this same function, so both see the same pixels.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import torch
from PIL import Image, UnidentifiedImageError

from policy_runtime.perception.triples import float_triple

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


@dataclass(frozen=True)
class ImageSpec:
    """Square input size and per-channel (RGB) normalization of the image encoder's input."""

    size: int = 224
    mean: tuple[float, float, float] = IMAGENET_MEAN
    std: tuple[float, float, float] = IMAGENET_STD

    def __post_init__(self) -> None:
        if self.size < 32:
            raise ValueError(f"ImageSpec.size must be at least 32 pixels, got {self.size}")
        if len(self.mean) != 3 or len(self.std) != 3 or min(self.std) <= 0:
            raise ValueError("ImageSpec: mean and std need three values, std positive")

    def to_dict(self) -> dict[str, Any]:
        return {"size": self.size, "mean": list(self.mean), "std": list(self.std)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ImageSpec:
        return cls(
            size=int(data["size"]),
            mean=float_triple(data["mean"], "ImageSpec.mean"),
            std=float_triple(data["std"], "ImageSpec.std"),
        )


class UndecodableImage(ValueError):
    """The frame's bytes are no JPEG or PNG that decodes (a truncated or corrupt frame): the fault
    of that one frame, not of the encoder that was handed it."""


def _decode(data: bytes, size: int) -> Image.Image:
    try:
        image = Image.open(io.BytesIO(data))
        if image.format == "JPEG":
            width, height = image.size
            scale = size / min(width, height)
            image.draft("RGB", (math.ceil(width * scale), math.ceil(height * scale)))
        return image.convert("RGB")
    except (UnidentifiedImageError, Image.DecompressionBombError, OSError, ValueError) as exc:
        raise UndecodableImage(f"image data: not a decodable JPEG/PNG ({exc})") from exc


def _from_array(array: np.ndarray, encoding: str) -> Image.Image:
    if array.ndim != 3 or array.shape[2] != 3 or array.dtype != np.uint8:
        raise ValueError(
            f"image array must be uint8 of shape (H, W, 3), got {array.dtype} {array.shape}"
        )
    if encoding == "bgr":
        array = array[:, :, ::-1]
    return Image.fromarray(np.ascontiguousarray(array))


def preprocess_image(
    data: bytes | bytearray | memoryview | np.ndarray,
    *,
    encoding: Literal["rgb", "bgr"] = "rgb",
    spec: ImageSpec = ImageSpec(),
) -> torch.Tensor:
    """A JPEG/PNG frame (bytes) or a raw ``(H, W, 3)`` uint8 array to a float32 ``(3, S, S)``.

    ``encoding`` is the channel order of a raw array (``"bgr"`` for OpenCV or ROS ``bgr8``);
    compressed bytes carry their own colour model and always decode to RGB.
    """
    if encoding not in ("rgb", "bgr"):
        raise ValueError(f"encoding must be 'rgb' or 'bgr', got {encoding!r}")
    if isinstance(data, np.ndarray):
        image = _from_array(data, encoding)
    elif isinstance(data, bytes | bytearray | memoryview):
        image = _decode(bytes(data), spec.size)
    else:
        raise ValueError(f"image data must be bytes or a numpy array, got {type(data).__name__}")
    width, height = image.size
    side = min(width, height)
    left, top = (width - side) / 2, (height - side) / 2
    # Resizing only the centre square is the same as resize-then-crop, without the discarded part.
    image = image.resize(
        (spec.size, spec.size), Image.Resampling.BILINEAR, box=(left, top, left + side, top + side)
    )
    pixels = np.asarray(image, dtype=np.float32)
    mean = np.asarray(spec.mean, dtype=np.float32) * 255.0
    inverse_std = 1.0 / (np.asarray(spec.std, dtype=np.float32) * 255.0)
    normalized = (pixels - mean) * inverse_std
    return torch.from_numpy(np.ascontiguousarray(normalized.transpose(2, 0, 1)))
