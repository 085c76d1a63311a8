"""The one rounding rule and the out-of-range policy."""

import math
from collections import Counter

import pytest
from hypothesis import given
from hypothesis import strategies as st
from protocol_strategies import PROPERTY

from firmware_protocol.errors import EncodeError
from firmware_protocol.wire.scaling import OutOfRange, from_code, round_half_away, to_code
from firmware_protocol.wire.schema import I16, U12, Field, Role
from firmware_protocol.wire.vocabulary import RangeSentinel

RANGE = Field("range_mm", U12, Role.PHYSICAL, "test", unit="mm", sentinels=tuple(RangeSentinel))
TENTH = Field("tenth", I16, Role.PHYSICAL, "test", scale=0.1, offset=-5.0)


@pytest.mark.parametrize(
    ("x", "expected"),
    [
        (0.5, 1), (-0.5, -1), (1.5, 2), (2.5, 3), (-2.5, -3), (2.4999999999999996, 2),
        (0.49999999999999994, 0), (-0.49999999999999994, 0), (7.0, 7), (-7.0, -7), (1e15 + 0.5, 10**15 + 1),
    ],
)
def test_round_half_away_from_zero(x, expected):
    assert round_half_away(x) == expected


@PROPERTY
@given(st.floats(-1e12, 1e12))
def test_rounding_is_never_more_than_half_away_and_symmetric(x):
    assert abs(round_half_away(x) - x) <= 0.5
    assert round_half_away(-x) == -round_half_away(x)


def test_sentinel_codes_are_above_the_largest_distance():
    assert RANGE.max_code == 4093
    assert RANGE.max_value == 4093.0


def test_out_of_range_raises_under_raise_and_names_field_and_value():
    with pytest.raises(EncodeError, match=r"M\.range_mm = 5000.0"):
        to_code(5000.0, RANGE, OutOfRange.RAISE, None, "M")
    with pytest.raises(EncodeError):
        to_code(-0.5, RANGE, OutOfRange.RAISE, None, "M")


def test_out_of_range_saturates_and_counts_under_saturate():
    counts: Counter[str] = Counter()
    assert to_code(5000.0, RANGE, OutOfRange.SATURATE, counts, "M") == 4093
    assert to_code(-3.0, RANGE, OutOfRange.SATURATE, counts, "M") == 0
    assert to_code(4093.4, RANGE, OutOfRange.SATURATE, counts, "M") == 4093
    assert to_code(-0.4, RANGE, OutOfRange.SATURATE, counts, "M") == 0
    assert counts == Counter({"M.range_mm": 2})


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("policy", list(OutOfRange))
def test_nan_and_infinity_are_refused_under_both_policies(value, policy):
    with pytest.raises(EncodeError, match="finite"):
        to_code(value, RANGE, policy, Counter(), "M")


def test_scale_and_offset_apply_both_ways():
    assert to_code(-5.0, TENTH, OutOfRange.RAISE, None, "M") == 0
    # (7.35 + 5) / 0.1 is 123.49999999999999 in double: the rule rounds what IEEE computes.
    assert to_code(7.35, TENTH, OutOfRange.RAISE, None, "M") == 123
    assert to_code(7.55, TENTH, OutOfRange.RAISE, None, "M") == 126
    assert from_code(124, TENTH) == pytest.approx(7.4)


@PROPERTY
@given(st.floats(-3000.0, 3000.0))
def test_round_trip_is_within_half_a_unit(value):
    code = to_code(value, TENTH, OutOfRange.RAISE, None, "M")
    assert abs(from_code(code, TENTH) - value) <= 0.5 * TENTH.scale + 1e-9
