"""Counters: drops keyed by every reason, read-only, alike for the link and the transports."""

import pytest

from firmware_protocol import DropReason, LinkCounters, TransportCounters
from firmware_protocol.counters import drop_counts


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
