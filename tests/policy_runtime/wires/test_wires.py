"""Each robot wire's keys and bytes, checked against what the other side expects.

- ros2dds: today's bytes, pinned by their sha256, and today's keys (the namespace as prefix).
- ros1: the key layout of zenoh-bridge-ros1 (``topic_utilities.rs``: hex of the ROS 1 type
  name, its md5, the bridge namespace or ``*``, the topic), the md5 sums recomputed here from the
  typestore's message definitions with ROS 1's own algorithm (genmsg's ``compute_md5_text``),
  and the bytes read back by rosbags' ROS 1 deserializer.
- rmw_zenoh: the key layout, the type hashes (rosbags' RIHS01), the attachment's bytes laid out
  by hand as zenoh-cpp's serializer writes them, and the graph tokens on a real session.
"""

from __future__ import annotations

import hashlib
import re
import struct
import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest
import zenoh

from policy_runtime import rosmsg
from policy_runtime.node.sensors import decode_camera_frame
from policy_runtime.perception.pointcloud import points_from_pointcloud2
from policy_runtime.protocol.zenoh_config import loopback_config
from policy_runtime.wires import WIRE_NAMES, WireName, wire
from policy_runtime.wires import ros1 as ros1_wire
from policy_runtime.wires.rmw_zenoh import attachment, dds_type

TYPES = (rosmsg.TWIST, rosmsg.POINTCLOUD2, rosmsg.COMPRESSED_IMAGE, rosmsg.ODOMETRY, rosmsg.PATH)
POINTS = np.random.default_rng(0).normal(size=(100, 4))


def samples(codec: rosmsg.Codec) -> list[bytes]:
    """One message of every type navstudy sends, from ``codec``."""
    return [
        codec.encode_twist(0.3, -0.2),
        codec.encode_pointcloud2(POINTS, 12.25),
        codec.encode_pointcloud2(POINTS, 1.0, "x", extra_intensity=False),
        codec.encode_compressed_image(b"\xff\xd8\xffabc", 3.5),
        codec.encode_odometry(4.75, 1, 2, 0.3, 0.1, 0.2),
        codec.encode_path(np.arange(10.0).reshape(5, 2), 7.0),
    ]


def test_the_ros2dds_wire_is_byte_for_byte_what_it_was() -> None:
    ros2dds = wire("ros2dds", namespace="/bot1/")
    assert ros2dds.codec is rosmsg.CDR
    digest = hashlib.sha256(b"".join(samples(ros2dds.codec))).hexdigest()
    # the sha256 of these samples before the wires existed (rosmsg's module functions)
    assert digest == "0ba6fbc99e39df04c963c8f6b19bfe9e7ed73f83a96e1d10b8e1690a5d19bee1"
    assert ros2dds.key("cmd_vel", rosmsg.TWIST) == "bot1/cmd_vel"
    assert wire("ros2dds").key("move_base/cmd_vel", rosmsg.TWIST) == "move_base/cmd_vel"


@pytest.mark.parametrize("name", WIRE_NAMES)
def test_every_wire_reads_back_what_it_writes(name: WireName) -> None:
    codec = wire(name).codec
    twist, cloud, _, image, odom, path = samples(codec)
    assert codec.decode_twist(twist) == (0.3, -0.2)
    msg = codec.decode_pointcloud2(cloud)
    assert (msg.width, msg.header.frame_id) == (100, "velodyne")
    assert np.allclose(np.frombuffer(msg.data, "<f4").reshape(100, 4), POINTS, atol=1e-6)
    assert codec.decode_compressed_image(image) == rosmsg.Image(
        3.5, "camera", "jpeg", b"\xff\xd8\xffabc"
    )
    assert codec.decode_odometry(odom) == pytest.approx(rosmsg.Odom(4.75, 1, 2, 0.3, 0.1, 0.2))
    assert codec.decode_path(path).tolist() == np.arange(10.0).reshape(5, 2).tolist()
    for garbage in (b"", b"\x00\x01", b"\xff" * 3):
        with pytest.raises(rosmsg.MessageDecodeError):
            codec.decode_odometry(garbage)
    with pytest.raises(rosmsg.MessageDecodeError, match="more than"):
        codec.decode_twist(b"\x00" * (rosmsg.MAX_BYTES[rosmsg.TWIST] + 1))


# --- ROS 1 ---------------------------------------------------------------------------------

ROS1_BUILTINS = {
    *(f"{sign}int{bits}" for sign in ("", "u") for bits in (8, 16, 32, 64)),
    "bool", "byte", "char", "float32", "float64", "string", "time", "duration",
}  # fmt: skip


def genmsg_md5(typename: str, definitions: dict[str, str]) -> str:
    """ROS 1's md5 of a message type (genmsg ``compute_md5_text``): constants first as ``type
    NAME=value``, then each field as ``type name``, a message type replaced by its own md5."""
    constants, fields = [], []
    for line in definitions[typename].splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        type_, rest = line.split(maxsplit=1)
        if "=" in rest:
            name, value = (part.strip() for part in rest.split("=", 1))
            constants.append(f"{type_} {name}={value}")
            continue
        base = re.sub(r"\[\d*\]$", "", type_)
        if base in ROS1_BUILTINS:
            fields.append(f"{type_} {rest}")
        else:
            nested = "std_msgs/Header" if base == "Header" else base
            fields.append(f"{genmsg_md5(nested, definitions)} {rest}")
    return hashlib.md5("\n".join(constants + fields).encode()).hexdigest()


def ros1_definitions(typename: str) -> dict[str, str]:
    """Each type's own definition, from the ROS 1 typestore's concatenated message definition."""
    text, _ = ros1_wire.TYPESTORE.generate_msgdef(typename, ros_version=1)
    main, *others = text.split("=" * 80 + "\n")
    definitions = {ros1_wire.ros1_name(typename): main}
    for other in others:
        header, _, body = other.partition("\n")
        definitions[header.removeprefix("MSG: ")] = body
    return definitions


@pytest.mark.parametrize("typename", TYPES)
def test_ros1_keys_carry_the_type_and_the_md5_of_its_definition(typename: str) -> None:
    name = ros1_wire.ros1_name(typename)
    assert name == typename.replace("/msg/", "/")
    md5 = genmsg_md5(name, ros1_definitions(typename))
    assert ros1_wire.md5sum(typename) == md5
    hex_type = name.encode().hex()
    assert wire("ros1").key("cmd_vel", typename) == f"{hex_type}/{md5}/*/cmd_vel"
    assert wire("ros1", namespace="bot1").key("a/b", typename) == f"{hex_type}/{md5}/bot1/a/b"


def test_ros1_bytes_are_rosbags_ros1_serialisation() -> None:
    codec = wire("ros1").codec
    store = ros1_wire.TYPESTORE
    twist = codec.encode_twist(0.5, -0.25)
    assert twist == struct.pack("<6d", 0.5, 0, 0, 0, 0, -0.25)  # no header, no padding
    raw = codec.encode_odometry(2.5, 1, 2, 0.3, 0.4, 0.5)
    # by hand: ROS 1's Header (seq, time as two uint32, the frame), child_frame_id, then 85
    # float64s (pose 7, its covariance 36, twist 6, its covariance 36)
    laid_out = struct.pack("<IIII", 0, 2, 500_000_000, 4) + b"odom" + struct.pack("<I", 9)
    assert raw.startswith(laid_out + b"base_link")
    assert len(raw) == len(laid_out) + len(b"base_link") + 8 * 85
    odom = store.deserialize_ros1(raw, rosmsg.ODOMETRY)
    assert (odom.header.seq, odom.header.stamp.sec, odom.header.stamp.nanosec) == (0, 2, 5e8)
    assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_link")
    assert bytes(store.serialize_ros1(odom, rosmsg.ODOMETRY)) == codec.encode_odometry(
        2.5, 1, 2, 0.3, 0.4, 0.5
    )


# --- rmw_zenoh ------------------------------------------------------------------------------


@pytest.mark.parametrize("typename", TYPES)
def test_rmw_zenoh_keys_carry_the_dds_type_and_its_rihs01_hash(typename: str) -> None:
    package, _, name = typename.split("/")
    assert dds_type(typename) == f"{package}::msg::dds_::{name}_"
    type_hash = rosmsg.TYPESTORE.hash_rihs01(typename)
    assert re.fullmatch(r"RIHS01_[0-9a-f]{64}", type_hash)
    key = wire("rmw_zenoh", namespace="/bot1", domain=5).key("navstudy/plan", typename)
    assert key == f"5/bot1/navstudy/plan/{dds_type(typename)}/{type_hash}"


def test_the_attachment_is_laid_out_as_zenoh_cpps_serializer_writes_it() -> None:
    gid = bytes(range(16))
    laid_out = struct.pack("<qq", 7, 1_700_000_000_123_456_789) + bytes([16]) + gid
    assert attachment(7, 1_700_000_000_123_456_789, gid) == laid_out
    with pytest.raises(ValueError, match="16 bytes"):
        attachment(1, 1, b"short")


@pytest.fixture
def two_sessions(zenoh_endpoint: str) -> Iterator[tuple[zenoh.Session, zenoh.Session]]:
    listen = zenoh.Config.from_json5(loopback_config(listen=[zenoh_endpoint]))
    connect = zenoh.Config.from_json5(loopback_config(connect=[zenoh_endpoint]))
    with zenoh.open(listen) as one, zenoh.open(connect) as other:
        yield one, other


def test_an_rmw_zenoh_node_declares_its_graph_and_attaches_every_sample(
    two_sessions: tuple[zenoh.Session, zenoh.Session],
) -> None:
    node_session, observer = two_sessions
    on = wire("rmw_zenoh", namespace="bot1", domain=3)
    attachments: list[bytes | None] = []
    arrived = threading.Event()

    def record(sample: zenoh.Sample) -> None:
        attachments.append(None if sample.attachment is None else sample.attachment.to_bytes())
        arrived.set()

    heard = observer.declare_subscriber(on.key("cmd_vel", rosmsg.TWIST), record)
    node = on.open(node_session, "navstudy_runtime")
    try:
        publisher = node.publisher("cmd_vel", rosmsg.TWIST)
        node.subscriber("odom", rosmsg.ODOMETRY, zenoh.handlers.RingChannel(1))
        tokens = sorted(
            str(reply.ok.key_expr)
            for reply in observer.liveliness().get("@ros2_lv/3/**", timeout=5.0)
            if reply.ok is not None
        )
        zid = str(node_session.zid())
        prefix = f"@ros2_lv/3/{zid}/0"
        twist, odom = (
            f"{dds_type(t)}/{rosmsg.TYPESTORE.hash_rihs01(t)}"
            for t in (rosmsg.TWIST, rosmsg.ODOMETRY)
        )
        assert tokens == [
            f"{prefix}/0/NN/%/%bot1/navstudy_runtime",
            f"{prefix}/1/MP/%/%bot1/navstudy_runtime/%bot1%cmd_vel/{twist}/::,:,:,:,,",
            f"{prefix}/2/MS/%/%bot1/navstudy_runtime/%bot1%odom/{odom}/::,:,:,:,,",
        ]
        deadline = time.monotonic() + 5.0
        while not arrived.is_set():  # a new route takes a moment: offer until a sample arrives
            assert time.monotonic() < deadline, "no cmd_vel reached the observer"
            publisher.put(on.codec.encode_twist(0.5, 0.0))
            arrived.wait(0.05)
        extra = attachments[0]
        assert extra is not None and len(extra) == 8 + 8 + 1 + 16
        sequence, stamp, length = struct.unpack_from("<qqB", extra)
        assert sequence >= 1 and abs(stamp - time.time_ns()) < 5e9 and length == 16
    finally:
        node.close()
        heard.undeclare()
    left = list(observer.liveliness().get("@ros2_lv/3/**", timeout=5.0))
    assert [reply for reply in left if reply.ok is not None] == []


@pytest.mark.parametrize("name", WIRE_NAMES)
def test_garbage_of_every_kind_is_a_decode_error_on_every_wire(name: WireName) -> None:
    """Random, truncated, bit-flipped, length-inflated and wrongly typed samples: each decodes
    to a value or raises MessageDecodeError, nothing else (the sensor threads count those)."""
    codec = wire(name).codec
    rng = np.random.default_rng(7)
    valid = dict(
        zip(("twist", "cloud", "cloud3", "image", "odom", "path"), samples(codec), strict=True)
    )
    decoders = {
        "twist": codec.decode_twist,
        "cloud": lambda raw: points_from_pointcloud2(codec.decode_pointcloud2(raw)),
        "image": lambda raw: decode_camera_frame(raw, codec),
        "odom": codec.decode_odometry,
        "path": codec.decode_path,
    }
    for kind, decode in decoders.items():
        good = valid[kind]
        others = [raw for other, raw in valid.items() if not other.startswith(kind)]
        garbage = [*others, b"", b"\xff" * 4096]
        for _ in range(150):
            cut = int(rng.integers(0, len(good)))
            flipped = bytearray(good)
            for index in rng.integers(0, len(good), size=3):
                flipped[index] ^= 0xFF
            inflated = bytearray(good)
            at = int(rng.integers(0, max(1, len(good) - 4)))
            inflated[at : at + 4] = b"\xff\xff\xff\x7f"  # a length field, or any field, made huge
            garbage += [good[:cut], bytes(flipped), bytes(inflated), rng.bytes(cut)]
        for raw in garbage:
            try:
                decode(raw)
            except rosmsg.MessageDecodeError:  # anything else escapes and fails the test
                continue
