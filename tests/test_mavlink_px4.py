"""PX4 mode words and byte-wise INT32 parameters."""

import struct

import pytest
from hypothesis import given, strategies as st

from quadfo_mav.mavlink import px4


def test_custom_mode_values():
    assert px4.custom_mode(px4.MAIN_OFFBOARD) == 0x00060000 == px4.OFFBOARD_CUSTOM_MODE
    assert px4.custom_mode(px4.MAIN_AUTO, px4.SUB_AUTO_LOITER) == (4 << 16) | (3 << 24)
    assert px4.decode_custom_mode(0x03040000) == (4, 3)
    assert px4.mode_name(4, 3) == "AUTO.LOITER"
    assert px4.mode_name(4, 2) == "AUTO.TAKEOFF" and px4.mode_name(4, 6) == "AUTO.LAND"
    assert px4.mode_name(6) == "OFFBOARD" and px4.mode_name(3) == "POSCTL"
    assert px4.mode_from_name("hold") == (4, 3)
    with pytest.raises(ValueError):
        px4.mode_from_name("FLY")


@given(st.sampled_from(sorted(px4._MAIN_NAMES)), st.integers(0, 9))
def test_mode_name_round_trip(main, sub):
    if main != px4.MAIN_AUTO:
        sub = 0
    name = px4.mode_name(main, sub)
    if "UNKNOWN" not in name:
        assert px4.mode_from_name(name) == (main, sub)
    assert px4.decode_custom_mode(px4.custom_mode(main, sub)) == (main, sub)


def test_base_mode():
    bm = px4.base_mode(px4.MAIN_OFFBOARD, 0, armed=True)
    assert bm & px4.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and px4.is_armed(bm)
    assert not px4.is_armed(px4.base_mode(px4.MAIN_POSCTL, 0, armed=False))


@given(st.integers(-(2**31), 2**31 - 1))
def test_int32_bytewise(v):
    w = px4.param_to_wire(v, px4.MAV_PARAM_TYPE_INT32)
    raw = struct.pack("<f", w)
    # what a PX4 ground station does: reinterpret the float's bytes
    if (v & 0x7F800000) != 0x7F800000 or (v & 0x00400000):  # signalling NaN payloads may be quieted by the FPU
        assert struct.unpack("<i", raw)[0] == v
        assert px4.param_from_wire(w, px4.MAV_PARAM_TYPE_INT32) == v


def test_small_ints_and_real32():
    for v in (0, 1, 2, -1, 4, 1000):
        assert px4.param_from_wire(px4.param_to_wire(v, px4.MAV_PARAM_TYPE_INT32), px4.MAV_PARAM_TYPE_INT32) == v
    assert px4.param_to_wire(1, px4.MAV_PARAM_TYPE_INT32) != 1.0  # byte-wise, not a cast
    assert px4.param_to_wire(0.5, px4.MAV_PARAM_TYPE_REAL32) == 0.5
    assert px4.param_id_str(b"COM_OF_LOSS_T\0\0\0") == "COM_OF_LOSS_T"
