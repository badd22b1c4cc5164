"""sensor_msgs/PointCloud2 to an ``(N, 3)`` float32 array of x, y, z.

The fields are read through one numpy structured view of the message's byte buffer (any field
order, offsets, ``point_step`` padding, row padding of organized clouds, either endianness,
float32 or float64 coordinates), so the only copy is the final vectorized gather of three
columns; no Python code runs per point. Any layout the message cannot satisfy raises
:class:`~policy_runtime.rosmsg.MessageDecodeError`, which the runtime counts and drops.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from policy_runtime.rosmsg import FLOAT32, FLOAT64, MessageDecodeError, decode_pointcloud2

_FORMATS = {FLOAT32: "f4", FLOAT64: "f8"}


def _coordinate_dtype(msg: Any) -> np.dtype:
    fields = {field.name: field for field in msg.fields}
    order = ">" if msg.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for name in ("x", "y", "z"):
        field = fields.get(name)
        if field is None:
            raise MessageDecodeError(f"PointCloud2.fields: no '{name}' field")
        if field.datatype not in _FORMATS:
            raise MessageDecodeError(
                f"PointCloud2.fields['{name}']: datatype {field.datatype} is not float32 (7) "
                "or float64 (8)"
            )
        size = 4 if field.datatype == FLOAT32 else 8
        if field.offset + size > msg.point_step:
            raise MessageDecodeError(
                f"PointCloud2.fields['{name}']: offset {field.offset} + {size} bytes exceeds "
                f"point_step {msg.point_step}"
            )
        names.append(name)
        formats.append(order + _FORMATS[field.datatype])
        offsets.append(field.offset)
    return np.dtype(
        {"names": names, "formats": formats, "offsets": offsets, "itemsize": msg.point_step}
    )


def points_from_pointcloud2(msg: Any | bytes | bytearray | memoryview) -> np.ndarray:
    """The x, y, z of every point of a PointCloud2, ``(height * width, 3)`` float32.

    ``msg`` is the object :func:`policy_runtime.rosmsg.decode_pointcloud2` returns, or the raw
    CDR bytes of one. Invalid points (NaN) are kept; :func:`voxelize` drops them.
    """
    if isinstance(msg, bytes | bytearray | memoryview):
        msg = decode_pointcloud2(bytes(msg))
    height, width = int(msg.height), int(msg.width)
    point_step, row_step = int(msg.point_step), int(msg.row_step)
    if height * width == 0:
        return np.empty((0, 3), dtype=np.float32)
    if row_step < width * point_step:
        raise MessageDecodeError(
            f"PointCloud2.row_step {row_step} is less than width {width} * point_step {point_step}"
        )
    data = np.asarray(msg.data, dtype=np.uint8)
    needed = (height - 1) * row_step + width * point_step
    if data.size < needed:  # checked first: a point_step past the data is past numpy's C int
        raise MessageDecodeError(
            f"PointCloud2.data has {data.size} bytes; {height}x{width} points need {needed}"
        )
    dtype = _coordinate_dtype(msg)
    cloud = np.ndarray(
        shape=(height, width), dtype=dtype, buffer=data, strides=(row_step, point_step)
    )
    points = np.empty((height * width, 3), dtype=np.float32)
    grid = points.reshape(height, width, 3)  # a view: each field is gathered straight into it
    for column, name in enumerate(("x", "y", "z")):
        grid[:, :, column] = cloud[name]
    return points
