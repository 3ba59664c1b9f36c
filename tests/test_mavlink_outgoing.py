"""Codec.encode of an Outgoing (class + constructor arguments, no pymavlink object): the bytes pymavlink makes."""
import math
import random
import struct

import pytest

from quadfo_mav.mavlink.codec import Codec, Outgoing, mavlink2
from quadfo_mav.offboard.setpoints import ActuatorSetpoint, AttitudeSetpoint
from quadfo_mav.testing import mavfuzz as fz

KEY = bytes(range(32))


def _pair(signed: bool):
    a, b = Codec(7, 42), Codec(7, 42)
    if signed:
        a.setup_signing(KEY, initial_timestamp=1000)
        b.setup_signing(KEY, initial_timestamp=1000)
    return a, b


@pytest.mark.parametrize("signed", [False, True])
def test_outgoing_encodes_like_the_pymavlink_message_for_every_message(signed):
    """Every message of the dialect (strings fall back to the object), wild and all-zero fields, several
    sequence numbers: the same frame."""
    rng = random.Random(11)
    ours, ref = _pair(signed)
    for cls in fz.MSG_CLASSES:
        for wild in (0.0, 0.3, 1.0):
            args = fz.random_message_args(rng, cls, wild=wild)
            assert ours.encode(Outgoing(cls, tuple(args))) == ref.encode(cls(*args)), cls.msgname
    assert ours.counters == ref.counters and ours.mav.seq == ref.mav.seq


def test_outgoing_fails_like_pymavlink_on_a_value_it_cannot_pack():
    for args in ((4000, 0, 1, 1, [1e39] + [0.0] * 7), (-1, 0, 1, 1, [0.0] * 8), (4000, 256, 1, 1, [0.0] * 8)):
        cls = mavlink2.MAVLink_set_actuator_control_target_message
        with pytest.raises((struct.error, OverflowError)) as theirs:
            Codec(1, 1).encode(cls(*args))
        with pytest.raises((struct.error, OverflowError)) as ours:
            Codec(1, 1).encode(Outgoing(cls, args))
        assert (type(ours.value), str(ours.value)) == (type(theirs.value), str(theirs.value))


@pytest.mark.parametrize("signed", [False, True])
def test_setpoints_encode_like_pymavlink_with_extreme_values(signed):
    values = [0.0, -0.0, 1.0, -1.0, math.nan, math.inf, -math.inf, 3.4028234e38, -3.4028234e38, 1.4e-45, 1e-38]
    ours, ref = _pair(signed)
    rng = random.Random(3)
    for _ in range(400):
        v = [rng.choice(values) if rng.random() < 0.5 else rng.uniform(-2, 2) for _ in range(5)]
        stamp = rng.choice([0, 1, 2**32 - 1, rng.randrange(2**32)])
        for sp, msg in (
                (AttitudeSetpoint(stamp, tuple(v[:4]), v[4]),
                 mavlink2.MAVLink_set_attitude_target_message(stamp, 1, 1, 7, v[:4], 0.0, 0.0, 0.0, v[4])),
                (ActuatorSetpoint(stamp * 1000, tuple(v[:4])),
                 mavlink2.MAVLink_set_actuator_control_target_message(stamp * 1000, 0, 1, 1, v[:4] + [0.0] * 4))):
            assert ours.encode(sp.message(1, 1)) == ref.encode(msg)


def test_outgoing_reads_like_the_message():
    o = ActuatorSetpoint(4000, (0.1, -0.2, 0.3, 0.5)).message(1, 2)
    assert o.get_type() == "SET_ACTUATOR_CONTROL_TARGET"
    assert (o.time_usec, o.group_mlx, o.target_system, o.target_component) == (4000, 0, 1, 2)
    assert o.controls == (0.1, -0.2, 0.3, 0.5, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(AttributeError):
        o.no_such_field  # noqa: B018
