"""The hub's zenoh log keeps every refusal, once, with who was refused, and nothing else of note.

The lines are zenoh 1.10's own, as its access-control code writes them at trace level."""

from __future__ import annotations

from policy_runtime.protocol.zenoh_log import REPEAT_EVERY, RefusalFilter

ZID = "9ca957088005f76d5ab159e09cd48551"
SUBJECT = f"Interface(lo)+Username(sim-jackal1)+Transport(Tcp)+{ZID}"
ESTOP = "navstudy/jackal1/estop"


def trace(thread: int, text: str) -> bytes:
    prefix = f"2026-12-15T15:27:12.156368Z TRACE rx-1 ThreadId({thread}) "
    return (prefix + "zenoh::net::routing::interceptor::access_control: " + text + "\n").encode()


def test_permissions_computed_for_a_key_are_not_refusals_but_name_the_user() -> None:
    log = RefusalFilter()
    block = [
        trace(10, "ACL (ingress): caching permissions for `navstudy/jackal1/estop` ..."),
        trace(
            10, f"{ZID} on {SUBJECT} is unauthorized to Query (ingress) on navstudy/jackal1/estop"
        ),
        trace(10, f"{ZID} on {SUBJECT} is authorized to Put (ingress) on {ESTOP}"),
    ]
    assert [log.line(line) for line in block] == [None, None, None]
    refused = log.line(
        trace(10, f"Using cached result: {ZID} is unauthorized to Query (ingress) on "
              "navstudy/jackal1/estop")
    )  # fmt: skip
    assert refused is not None
    assert b"zenoh REFUSED sim-jackal1: Query (ingress) on navstudy/jackal1/estop" in refused


def test_an_uncached_refusal_is_reported_and_allowed_messages_are_dropped() -> None:
    log = RefusalFilter()
    allowed = trace(11, f"{ZID} on {SUBJECT} is authorized to Put (ingress) on velodyne_points")
    assert log.line(allowed) is None
    assert log.line(trace(11, f"Using cached result: {ZID} is authorized to Put on odom")) is None
    refused = log.line(trace(11, f"{ZID} on {SUBJECT} is unauthorized to Put (ingress) on cmd_vel"))
    assert refused is not None and b"REFUSED sim-jackal1: Put (ingress) on cmd_vel" in refused


def test_a_flood_of_one_refusal_is_written_once_then_every_hundredth_time() -> None:
    log = RefusalFilter()
    line = trace(12, f"{ZID} on {SUBJECT} is unauthorized to Put (ingress) on cmd_vel")
    written = [out for _ in range(2 * REPEAT_EVERY) if (out := log.line(line)) is not None]
    assert len(written) == 3  # the 1st, the 100th and the 200th
    assert b"(200 times so far)" in written[-1]


def test_other_lines_pass_without_colours() -> None:
    log = RefusalFilter()
    line = (
        b"\x1b[2m2026-12-15T15:27:19.537177Z\x1b[0m DEBUG acc-0 ThreadId(05) "
        b"zenoh_transport::unicast::establishment::accept: UsrPwd extension - Recv OpenSyn. "
        b"Invalid password.\n"
    )
    out = log.line(line)
    assert out is not None and b"\x1b" not in out and b"Invalid password." in out


def test_a_login_that_succeeded_is_not_written() -> None:
    """It is logged at the level of a refused one; in the demo it scrolled the URL away."""
    line = (
        b"2026-12-15T19:59:58.752203Z DEBUG acc-0 ThreadId(05) "
        b"zenoh_transport::unicast::establishment::accept: New transport link accepted from "
        b"4860fc6692af338f6c36204306682757 to 12f3880df5f4653afc475d3cc008a7a1: "
        b"TransportLinkUnicast { link: Link { src: tcp/127.0.0.1:47411 } }\n"
    )
    assert RefusalFilter().line(line) is None
