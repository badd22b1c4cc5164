"""Every control-plane payload is bounded and strictly typed before anything acts on it."""

from __future__ import annotations

import json

import pytest

from policy_runtime.protocol import (
    MAX_DEPTH,
    MAX_PAYLOAD_BYTES,
    EstopRequest,
    ProtocolError,
    TrialRequest,
    decode,
)


@pytest.mark.parametrize(
    ("payload", "message"),
    [
        (b"[" * 100_000 + b"]" * 100_000, f"more than the {MAX_PAYLOAD_BYTES} allowed"),
        (b"[" * 30_000 + b"]" * 30_000, f"nested deeper than {MAX_DEPTH} levels"),
        (b'{"v": 1, "engage": ' + b"[" * 20 + b"]" * 20 + b"}", "nested deeper than"),
        (b"1" * 5000, "payload is not JSON"),  # more digits than Python converts
        (b"\xff\xfe", "payload is not JSON"),
        (b'{"v": true, "engage": true}', "v: must be 1 (an integer), got True"),
        (b'{"v": 1.0, "engage": true}', "v: must be 1 (an integer), got 1.0"),
        (b'{"v": 1, "engage": "yes"}', "engage: Input should be a valid boolean"),
        (b'{"v": 1, "engage": 1}', "engage: Input should be a valid boolean"),
        (b'{"v": 1, "engage": true, "extra": 0}', "extra: Extra inputs are not permitted"),
    ],
)
def test_bad_estop_payloads_are_refused_naming_the_bound_or_field(
    payload: bytes, message: str
) -> None:
    with pytest.raises(ProtocolError, match=None) as refused:
        decode(payload, EstopRequest)
    assert message in str(refused.value)


def test_text_fields_are_bounded_and_types_strict() -> None:
    stop = {"v": 1, "action": "stop", "trial_id": "7", "reason": "x" * 500}
    assert decode(json.dumps(stop).encode(), TrialRequest).reason == "x" * 500
    with pytest.raises(ProtocolError, match="reason: String should have at most 500"):
        decode(json.dumps({**stop, "reason": "x" * 501}).encode(), TrialRequest)
    with pytest.raises(ProtocolError, match="trial_id: String should have at most 64"):
        decode(json.dumps({**stop, "trial_id": "7" * 65}).encode(), TrialRequest)
    with pytest.raises(ProtocolError, match="goal_distance_m"):
        decode(
            b'{"v": 1, "action": "start", "trial_id": "7", "goal_distance_m": true}', TrialRequest
        )
