"""Counters: drops keyed by every reason, read-only, alike for the link and the transports."""

import pytest

from firmware_protocol import DropReason, LinkCounters, TransportCounters
from firmware_protocol.host.counters import drop_counts


@pytest.mark.parametrize("counters", [LinkCounters, TransportCounters])
def test_drops_have_every_reason_as_a_key_and_are_read_only(counters):
    dropped = counters(dropped={DropReason.CHECKSUM: 2}).dropped
    assert dropped == drop_counts({DropReason.CHECKSUM: 2})
    assert set(dropped) == set(DropReason) and dropped[DropReason.CHECKSUM] == 2
    assert sum(dropped.values()) == 2
    with pytest.raises(TypeError):
        dropped[DropReason.CHECKSUM] = 3  # type: ignore[index]


def test_the_link_and_the_transports_share_one_drop_mapping():
    from firmware_protocol.transport import base

    assert base.drop_counts is drop_counts


@pytest.mark.parametrize("counters", [LinkCounters, TransportCounters])
def test_frame_gaps_are_counted_and_validated(counters):
    assert counters().frame_gaps == 0 and counters(frame_gaps=3).frame_gaps == 3
    with pytest.raises(ValueError, match="frame_gaps must be an int >= 0"):
        counters(frame_gaps=-1)


def test_link_counters_flatten_with_frame_gaps_last_before_the_drops():
    flat = LinkCounters(frame_gaps=4, dropped={DropReason.LENGTH: 1}).as_dict()
    assert flat["frame_gaps"] == 4 and flat["dropped_length"] == 1
    assert list(flat)[list(flat).index("heartbeats") + 1] == "frame_gaps"
