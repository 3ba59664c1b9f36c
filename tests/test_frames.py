import math

from hypothesis import given, strategies as st

from quadfo_mav import frames
from quadfo_mav.state import VehicleState

angle = st.floats(-math.pi + 1e-3, math.pi - 1e-3)
pitch = st.floats(-1.5, 1.5)
val = st.floats(-1e3, 1e3)
vec = st.tuples(val, val, val)


def close(a, b, tol=1e-9):
    return all(abs(x - y) <= tol * max(1.0, abs(y)) for x, y in zip(a, b))


@given(vec)
def test_world_and_body_vector_conversions_are_involutions(v):
    assert frames.nwu_to_ned(frames.ned_to_nwu(v)) == v
    assert frames.flu_to_frd(frames.frd_to_flu(v)) == v
    assert frames.ned_to_nwu((1.0, 2.0, 3.0)) == (1.0, -2.0, -3.0)


@given(st.tuples(angle, pitch, angle))
def test_euler_quaternion_round_trip(e):
    assert close(frames.quat_to_euler(frames.euler_to_quat(e)), e, 1e-9)


@given(st.tuples(angle, pitch, angle))
def test_quaternion_frame_change_matches_euler_frame_change(e):
    q_nwu = frames.quat_ned_to_nwu(frames.euler_to_quat(e))
    assert close(frames.quat_to_euler(q_nwu), frames.euler_ned_to_nwu(e), 1e-9)


@given(st.tuples(angle, pitch, angle), vec)
def test_body_rate_euler_rate_round_trip(e, rates):
    de = frames.body_rates_to_euler_rates(e, rates)
    assert close(frames.euler_rates_to_body_rates(e, de), rates, 1e-6)


@given(vec, vec, st.tuples(angle, pitch, angle), vec)
def test_state_round_trip_through_ned(pos, vel, euler, rates):
    s = frames.state_from_ned(1.5, pos, vel, euler, rates)
    p2, v2, e2, r2 = frames.state_to_ned(s)
    assert p2 == pos and v2 == vel and close(e2, euler) and close(r2, rates, 1e-6)


def test_known_quaternions_give_known_angles():
    # 30° roll right in NED/FRD (right wing down): roll stays +30° in NWU/FLU.
    q = (math.cos(math.radians(15)), math.sin(math.radians(15)), 0.0, 0.0)
    e_ned = frames.quat_to_euler(q)
    assert close(e_ned, (math.radians(30), 0.0, 0.0))
    assert close(frames.euler_ned_to_nwu(e_ned), (math.radians(30), 0.0, 0.0))
    # 10° nose up in NED is a positive NED pitch and a negative NWU pitch.
    q = (math.cos(math.radians(5)), 0.0, math.sin(math.radians(5)), 0.0)
    assert close(frames.euler_ned_to_nwu(frames.quat_to_euler(q)), (0.0, -math.radians(10), 0.0))
    # Heading 90° (east) in NED is yaw −90° in NWU (east is −y there).
    q = (math.cos(math.radians(45)), 0.0, 0.0, math.sin(math.radians(45)))
    assert close(frames.euler_ned_to_nwu(frames.quat_to_euler(q)), (0.0, 0.0, -math.radians(90)))


def test_hovering_vehicle_tilted_by_known_quaternion():
    q = frames.euler_to_quat((0.1, -0.2, 0.3))
    s = frames.state_from_ned(0.0, (1.0, 2.0, -3.0), (0.0, 0.0, 0.0), frames.quat_to_euler(q), (0.0, 0.0, 0.0))
    assert isinstance(s, VehicleState)
    assert s.pos_nwu_m == (1.0, -2.0, 3.0)
    assert close(s.euler_rad, (0.1, 0.2, -0.3))
    assert close(s.euler_rate_rad_s, (0.0, 0.0, 0.0))


@given(st.tuples(angle, pitch, angle), vec)
def test_body_world_rotations_are_inverse_and_match_the_euler_matrix(e, v):
    q = frames.euler_to_quat(e)
    assert close(frames.rotate_world_to_body(q, frames.rotate_body_to_world(q, v)), v, 1e-9)
    # First column of R = Rz(ψ) Ry(θ) Rx(φ): the body x axis in the world.
    phi, theta, psi = e
    x_axis = (math.cos(psi) * math.cos(theta), math.sin(psi) * math.cos(theta), -math.sin(theta))
    assert close(frames.rotate_body_to_world(q, (1.0, 0.0, 0.0)), x_axis, 1e-9)


def test_body_to_world_known_rotation():
    q = frames.euler_to_quat((0.0, 0.0, math.pi / 2))  # heading +90°: body x points along world y
    assert close(frames.rotate_body_to_world(q, (1.0, 0.0, 0.0)), (0.0, 1.0, 0.0), 1e-12)
    assert close(frames.rotate_world_to_body(q, (0.0, 1.0, 0.0)), (1.0, 0.0, 0.0), 1e-12)


def test_state_from_ned_is_the_composed_conversions_bit_for_bit():
    """state_from_ned writes the sign flips out (hot path): the same bits as composing the conversions, also for
    NaN, infinities, ±0 and pitch at ±90° (where the Euler rates are bounded)."""
    import random
    import struct

    rng = random.Random(2)
    special = [math.nan, math.inf, -math.inf, 0.0, -0.0, math.pi / 2, -math.pi / 2, 1e308, 5e-324]

    def v():
        return tuple(rng.choice(special) if rng.random() < 0.3 else rng.uniform(-4.0, 4.0) for _ in range(3))

    for _ in range(20000):
        pos, vel, e, w = v(), v(), v(), v()
        e = tuple(x if math.isfinite(x) else 0.5 for x in e)  # math.sin/cos of an infinity raise
        euler = frames.euler_ned_to_nwu(e)
        expected = (frames.ned_to_nwu(pos), frames.ned_to_nwu(vel), euler,
                    frames.body_rates_to_euler_rates(euler, frames.frd_to_flu(w)))
        s = frames.state_from_ned(1.0, pos, vel, e, w)
        got = (s.pos_nwu_m, s.vel_nwu_m_s, s.euler_rad, s.euler_rate_rad_s)
        assert [struct.pack("<3d", *a) for a in got] == [struct.pack("<3d", *a) for a in expected]
