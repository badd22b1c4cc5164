"""Voxelization at every boundary, PointCloud2 layouts as real CDR bytes, image preprocessing."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
import torch
from PIL import Image

from policy_runtime import rosmsg
from policy_runtime.perception import (
    ImageSpec,
    VoxelSpec,
    dense_from_indices,
    points_from_pointcloud2,
    preprocess_image,
    voxel_indices,
    voxelize,
)

SPEC = VoxelSpec()


def cells_of(points: np.ndarray, extrinsics: np.ndarray | None = None) -> set[tuple[int, int, int]]:
    return {(int(x), int(y), int(z)) for x, y, z in voxel_indices(points, SPEC, extrinsics)}


def below(value: float, dtype: type) -> float:
    """The largest number of ``dtype`` below ``value``: the last one still inside the cell."""
    return dtype(np.nextafter(dtype(value), dtype(-math.inf)))


def test_default_spec_is_the_papers_grid() -> None:
    assert SPEC.shape == (160, 120, 50)
    assert voxelize(np.zeros((0, 3), np.float32)).shape == (160, 120, 50)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_cell_indices_at_every_boundary(dtype: type) -> None:
    cases = {
        (0.0, -3.0, 0.0): (0, 0, 0),  # lower corner included
        (below(8.0, dtype), 0.0, 1.0): (159, 60, 20),  # just short of 8 m: last x cell
        (1.0, below(3.0, dtype), 1.0): (20, 119, 20),  # just short of +3 m: last y cell
        (1.0, 0.0, below(2.5, dtype)): (20, 60, 49),  # just under 2.5 m: top cell
        (0.25, -2.5, 1.25): (5, 10, 25),  # exactly on cell edges: the upper cell
        (below(0.25, dtype), below(-2.5, dtype), below(1.25, dtype)): (4, 9, 24),
        (0.05, 0.0, 0.0): (1, 60, 0),  # 0.05 rounds up in binary: floor(1.0000000x) = 1
    }
    outside = [
        (8.0, 0.0, 1.0),  # x upper edge excluded
        (1.0, 3.0, 1.0),  # y upper edge excluded
        (1.0, 0.0, 2.5),  # z upper edge excluded
        (below(0.0, dtype), 0.0, 1.0),  # behind the robot, however slightly
        (1.0, below(-3.0, dtype), 1.0),
        (1.0, 0.0, -0.01),
    ]
    for point, cell in cases.items():
        assert cells_of(np.array([point], dtype=dtype)) == {cell}, point
    for point in outside:
        assert cells_of(np.array([point], dtype=dtype)) == set(), point


def test_nan_and_inf_rows_are_dropped_and_others_kept() -> None:
    points = np.array(
        [
            [1.0, 0.0, 1.0],
            [np.nan, 0.0, 1.0],
            [2.0, np.inf, 1.0],
            [2.0, 0.0, -np.inf],
            [np.inf, np.nan, np.nan],
            [3.0, 1.0, 0.5],
        ],
        dtype=np.float32,
    )
    assert cells_of(points) == {(20, 60, 20), (60, 80, 10)}
    assert int(voxelize(points).sum()) == 2


def test_extra_columns_are_ignored() -> None:
    rng = np.random.default_rng(1)
    xyz = rng.uniform((-1, -4, -0.5), (9, 4, 3), size=(5000, 3)).astype(np.float32)
    extra = np.concatenate([xyz, rng.uniform(0, 255, size=(5000, 2)).astype(np.float32)], axis=1)
    assert np.array_equal(voxelize(extra), voxelize(xyz))
    assert voxelize(xyz).sum() > 1000


def test_extrinsics_are_applied_before_the_crop() -> None:
    yaw = math.pi / 2  # LiDAR turned left by 90 degrees, mounted 0.4 m up and 0.1 m ahead
    extrinsics = np.array(
        [
            [math.cos(yaw), -math.sin(yaw), 0.0, 0.1],
            [math.sin(yaw), math.cos(yaw), 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.4],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )
    # In the LiDAR frame this point is 2 m to the right and below the sensor (z < 0: cropped
    # without the transform); in the base frame it is 2.13 m ahead, 0.52 m left, 0.23 m up.
    lidar_points = np.array([[0.52, -2.03, -0.17]], dtype=np.float32)
    assert cells_of(lidar_points) == set()
    assert cells_of(lidar_points, extrinsics=extrinsics) == {(42, 70, 4)}
    rng = np.random.default_rng(2)
    cloud = rng.uniform(-6, 6, size=(2000, 3)).astype(np.float32)
    by_hand = cloud.astype(np.float64) @ extrinsics[:3, :3].T + extrinsics[:3, 3]
    assert np.array_equal(voxelize(cloud, SPEC, extrinsics), voxelize(by_hand))


def test_bad_extrinsics_and_points_are_refused() -> None:
    with pytest.raises(ValueError, match="4x4"):
        voxelize(np.zeros((1, 3)), SPEC, np.eye(3))
    with pytest.raises(ValueError, match="last row"):
        voxelize(np.zeros((1, 3)), SPEC, np.ones((4, 4)))
    with pytest.raises(ValueError, match=r"\(N, >=3\)"):
        voxelize(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="floating point"):
        voxelize(np.zeros((4, 3), dtype=np.int32))


def test_sparse_indices_expand_to_the_same_grid() -> None:
    rng = np.random.default_rng(3)
    cloud = rng.uniform((-1, -4, -0.5, 0), (9, 4, 3, 1), size=(20000, 4)).astype(np.float32)
    indices = voxel_indices(cloud)
    assert indices.dtype == np.int16 and indices.shape[1] == 3
    assert len(np.unique(indices, axis=0)) == len(indices)
    dense = dense_from_indices(indices)
    assert np.array_equal(dense, voxelize(cloud))
    assert int(dense.sum()) == len(indices)
    with pytest.raises(ValueError, match="lie in"):
        dense_from_indices(np.array([[160, 0, 0]], dtype=np.int16))
    with pytest.raises(ValueError, match="integers"):
        dense_from_indices(np.zeros((2, 3), dtype=np.float32))


def test_torch_output_and_input() -> None:
    points = torch.tensor([[1.0, 0.0, 1.0]])
    grid = voxelize(points, as_torch=True)
    assert isinstance(grid, torch.Tensor) and grid.dtype == torch.bool
    assert grid.shape == (160, 120, 50) and bool(grid[20, 60, 20]) and int(grid.sum()) == 1


def test_voxel_spec_validation_and_round_trip() -> None:
    assert VoxelSpec.from_dict(SPEC.to_dict()) == SPEC
    with pytest.raises(ValueError, match="whole number"):
        VoxelSpec(upper=(8.02, 3.0, 2.5))
    with pytest.raises(ValueError, match="positive"):
        VoxelSpec(cell=0.0)
    # A checkpoint or manifest from before ground removal has no key: it loads as None, and a
    # spec without it writes exactly the old dict.
    older = {"lower": [0.0, -3.0, 0.0], "upper": [8.0, 3.0, 2.5], "cell": 0.05}
    assert VoxelSpec.from_dict(older) == SPEC and SPEC.to_dict() == older
    ground = VoxelSpec(ground_height=0.1)
    assert VoxelSpec.from_dict(ground.to_dict()) == ground != SPEC
    for bad in (2.5, math.nan):
        with pytest.raises(ValueError, match="ground_height"):
            VoxelSpec(ground_height=bad)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_ground_height_drops_points_below_it_exactly(dtype: type) -> None:
    spec = VoxelSpec(ground_height=0.1)
    points = np.array(
        [
            [1.0, 0.0, 0.0],  # the floor
            [1.0, 0.0, below(0.1, dtype)],  # just under the threshold
            [1.0, 0.0, 0.1],  # on it: kept, in the cell the crop alone gives it
            [1.0, 0.0, 1.0],
        ],
        dtype=dtype,
    )
    kept = {(int(x), int(y), int(z)) for x, y, z in voxel_indices(points, spec)}
    assert kept == {(20, 60, 2), (20, 60, 20)}
    assert cells_of(points) == {(20, 60, 0), (20, 60, 1), (20, 60, 2), (20, 60, 20)}
    # in the base frame, after the extrinsics: a LiDAR 0.35 m up sees the floor at z = -0.35
    lifted = np.eye(4)
    lifted[2, 3] = 0.35
    floor = np.array([[1.0, 0.0, -0.35], [1.0, 0.0, 0.5]], dtype=dtype)
    assert voxel_indices(floor, spec, lifted).tolist() == [[20, 60, 17]]
    # below the crop's own floor it changes nothing
    assert cells_of(points) == {
        (int(x), int(y), int(z)) for x, y, z in voxel_indices(points, VoxelSpec(ground_height=-1))
    }


# ---- PointCloud2 ------------------------------------------------------------------------

_T = rosmsg.TYPESTORE.types


def cloud_message(
    points: np.ndarray,
    *,
    order: tuple[str, ...] = ("x", "y", "z"),
    dtype: str = "f4",
    point_step: int | None = None,
    bigendian: bool = False,
    height: int = 1,
    row_padding: int = 0,
) -> bytes:
    """Real CDR bytes of a PointCloud2 with the given layout, the way a driver would pack it."""
    size = np.dtype(dtype).itemsize
    names = list(order)
    offsets = [i * size for i in range(len(names))]
    step = point_step or size * len(names)
    endian = ">" if bigendian else "<"
    layout = np.dtype(
        {
            "names": names,
            "formats": [endian + dtype] * len(names),
            "offsets": offsets,
            "itemsize": step,
        }
    )
    width = len(points) // height
    row_step = width * step + row_padding
    buffer = np.zeros(height * row_step, dtype=np.uint8)
    rows = np.ndarray((height, width), dtype=layout, buffer=buffer, strides=(row_step, step))
    grid = points.reshape(height, width, 3)
    for name in names:
        rows[name] = grid[:, :, "xyz".index(name)] if name in "xyz" else 7.0
    datatype = rosmsg.FLOAT32 if dtype == "f4" else rosmsg.FLOAT64
    msg = _T[rosmsg.POINTCLOUD2](
        header=rosmsg.header(1.0, "velodyne"),
        height=height,
        width=width,
        fields=[
            _T["sensor_msgs/msg/PointField"](name=n, offset=o, datatype=datatype, count=1)
            for n, o in zip(names, offsets, strict=True)
        ],
        is_bigendian=bigendian,
        point_step=step,
        row_step=row_step,
        data=buffer,
        is_dense=False,
    )
    return rosmsg.serialize(msg, rosmsg.POINTCLOUD2)


@pytest.fixture
def points() -> np.ndarray:
    rng = np.random.default_rng(4)
    return rng.uniform(-10, 10, size=(24, 3)).astype(np.float32)


def test_pointcloud2_from_the_shared_encoder(points: np.ndarray) -> None:
    raw = rosmsg.encode_pointcloud2(points, stamp=3.0)
    out = points_from_pointcloud2(rosmsg.decode_pointcloud2(raw))
    assert out.dtype == np.float32 and out.shape == (24, 3)
    assert np.array_equal(out, points)
    assert np.array_equal(points_from_pointcloud2(raw), points)  # raw CDR bytes accepted too


@pytest.mark.parametrize(
    "layout",
    [
        {"order": ("z", "intensity", "x", "y")},
        {"order": ("x", "y", "z", "intensity", "ring"), "point_step": 32},
        {"bigendian": True},
        {"bigendian": True, "order": ("y", "x", "z"), "point_step": 16},
        {"dtype": "f8"},
        {"dtype": "f8", "bigendian": True, "order": ("intensity", "z", "y", "x")},
        {"height": 4},
        {"height": 3, "row_padding": 5, "point_step": 13},
    ],
    ids=lambda layout: "-".join(f"{k}={v}" for k, v in layout.items()),
)
def test_pointcloud2_layouts(points: np.ndarray, layout: dict) -> None:
    raw = cloud_message(points, **layout)
    out = points_from_pointcloud2(rosmsg.decode_pointcloud2(raw))
    assert out.dtype == np.float32 and out.shape == (24, 3)
    assert np.array_equal(out, points)  # float32 values survive float64 storage exactly


def test_pointcloud2_nan_points_reach_the_voxelizer_and_are_dropped() -> None:
    points = np.array([[1.0, 0.0, 1.0], [np.nan, np.nan, np.nan]], dtype=np.float32)
    out = points_from_pointcloud2(rosmsg.encode_pointcloud2(points, stamp=1.0))
    assert np.isnan(out[1]).all()
    assert cells_of(out) == {(20, 60, 20)}


def test_pointcloud2_malformed_layouts_are_refused(points: np.ndarray) -> None:
    msg = rosmsg.decode_pointcloud2(cloud_message(points, order=("x", "y", "intensity")))
    with pytest.raises(rosmsg.MessageDecodeError, match="no 'z' field"):
        points_from_pointcloud2(msg)
    msg = rosmsg.decode_pointcloud2(cloud_message(points))
    msg.fields[1].datatype = 5  # int32
    with pytest.raises(rosmsg.MessageDecodeError, match=r"fields\['y'\]: datatype 5"):
        points_from_pointcloud2(msg)
    msg = rosmsg.decode_pointcloud2(cloud_message(points))
    msg.width = 25
    with pytest.raises(rosmsg.MessageDecodeError, match="row_step"):
        points_from_pointcloud2(msg)
    msg.row_step = 25 * 12
    with pytest.raises(rosmsg.MessageDecodeError, match="data has 288 bytes"):
        points_from_pointcloud2(msg)
    with pytest.raises(rosmsg.MessageDecodeError):
        points_from_pointcloud2(b"\x00\x01\x00\x00garbage")


# ---- images -----------------------------------------------------------------------------


def encoded(array: np.ndarray, fmt: str) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(array).save(buffer, format=fmt, quality=95)
    return buffer.getvalue()


def normalized(rgb: tuple[int, int, int]) -> np.ndarray:
    mean, std = np.array(ImageSpec().mean), np.array(ImageSpec().std)
    return (np.array(rgb) / 255.0 - mean) / std


def test_png_pixel_value_is_normalized_exactly() -> None:
    frame = np.empty((480, 640, 3), dtype=np.uint8)
    frame[:] = (10, 128, 250)
    tensor = preprocess_image(encoded(frame, "PNG"))
    assert tensor.dtype == torch.float32 and tensor.shape == (3, 224, 224)
    expected = normalized((10, 128, 250))
    assert np.allclose(tensor.numpy(), expected[:, None, None], atol=1e-5)


def test_jpeg_bytes_decode_close_to_the_colour() -> None:
    frame = np.empty((720, 1280, 3), dtype=np.uint8)
    frame[:] = (200, 60, 30)
    tensor = preprocess_image(encoded(frame, "JPEG"))
    assert tensor.shape == (3, 224, 224)
    expected = normalized((200, 60, 30))
    # JPEG is lossy: a few levels of 255 per channel.
    assert np.abs(tensor.mean(dim=(1, 2)).numpy() - expected).max() < 4 / 255 / 0.224


def test_shorter_side_is_resized_and_the_centre_cropped() -> None:
    frame = np.zeros((100, 300, 3), dtype=np.uint8)  # red | green | blue thirds
    frame[:, :100, 0] = 255
    frame[:, 100:200, 1] = 255
    frame[:, 200:, 2] = 255
    tensor = preprocess_image(frame)
    green, inner = normalized((0, 255, 0)), tensor[:, :, 4:-4].numpy()
    assert np.allclose(inner, green[:, None, None], atol=1e-4)  # no red or blue: not squashed
    portrait = np.ascontiguousarray(frame.transpose(1, 0, 2))  # top to bottom now
    assert np.allclose(preprocess_image(portrait)[:, 4:-4, :], green[:, None, None], atol=1e-4)


def test_bgr_arrays_are_reordered() -> None:
    rng = np.random.default_rng(5)
    rgb = rng.integers(0, 256, size=(240, 320, 3), dtype=np.uint8)
    bgr = np.ascontiguousarray(rgb[:, :, ::-1])
    from_rgb = preprocess_image(rgb)
    assert torch.equal(preprocess_image(bgr, encoding="bgr"), from_rgb)
    assert not torch.equal(preprocess_image(bgr), from_rgb)
    corner = np.zeros((224, 224, 3), dtype=np.uint8)
    corner[:] = (0, 0, 255)  # pure blue in BGR order is red
    assert np.allclose(
        preprocess_image(corner, encoding="bgr")[:, 100, 100].numpy(), normalized((255, 0, 0))
    )


def test_bad_images_are_refused() -> None:
    with pytest.raises(ValueError, match="not a decodable"):
        preprocess_image(b"definitely not an image")
    with pytest.raises(ValueError, match=r"uint8 of shape \(H, W, 3\)"):
        preprocess_image(np.zeros((10, 10, 3), dtype=np.float32))
    with pytest.raises(ValueError, match="encoding"):
        rgba = np.zeros((10, 10, 3), dtype=np.uint8)
        preprocess_image(rgba, encoding="rgba")  # type: ignore[arg-type]  # a wrong one on purpose
