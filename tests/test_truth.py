"""Ground truth: HIL_STATE_QUATERNION → the estimate's frame and clock, estimation error statistics, and a
bundled-SITL flight that records it beside the estimate (quadfo_mav.truth, quadfo_mav.offboard.truth_link)."""
from __future__ import annotations

import asyncio
import json
import math

import numpy as np
import pytest

from quadfo_mav import frames
from quadfo_mav.truth import (EARTH_R_M, GeoReference, at_times, correlation_time, estimation_error,
                              geodetic_to_ned, quat_ned_to_euler_nwu, start_offset, truth_track,
                              vehicle_time_from_arrival)

REF = GeoReference(47.397742, 8.545594, 488.0, source="test")


def test_geodetic_to_ned_round_trips_the_sitl_projection():
    n, e, d = 3.0, -2.0, -1.5
    lat = REF.lat_deg + math.degrees(n / EARTH_R_M)
    lon = REF.lon_deg + math.degrees(e / (EARTH_R_M * math.cos(math.radians(REF.lat_deg))))
    ned = geodetic_to_ned(np.array([lat]), np.array([lon]), np.array([REF.alt_m - d]), REF)
    np.testing.assert_allclose(ned[0], [n, e, d], atol=1e-9)
    shifted = GeoReference(REF.lat_deg, REF.lon_deg, REF.alt_m, "home", local_ned_m=(1.0, 2.0, 3.0))
    np.testing.assert_allclose(geodetic_to_ned([lat], [lon], [REF.alt_m - d], shifted)[0], [n + 1, e + 2, d + 3], atol=1e-9)


def test_quaternion_to_nwu_euler_matches_frames():
    rng = np.random.default_rng(1)
    for _ in range(20):
        eul_nwu = rng.uniform([-1, -1, -3], [1, 1, 3])
        q_ned = frames.quat_nwu_to_ned(frames.euler_to_quat(tuple(eul_nwu)))
        np.testing.assert_allclose(quat_ned_to_euler_nwu(np.array([q_ned]))[0], eul_nwu, atol=1e-12)


def _rows(t_s, ned, vel_ned=(0.0, 0.0, 0.0), time_usec=True, arrival=None):
    rows = []
    for k, (t, p) in enumerate(zip(t_s, ned)):
        lat = REF.lat_deg + math.degrees(p[0] / EARTH_R_M)
        lon = REF.lon_deg + math.degrees(p[1] / (EARTH_R_M * math.cos(math.radians(REF.lat_deg))))
        rows.append([t * 1e6 if time_usec else 0.0, round(lat * 1e7), round(lon * 1e7), round((REF.alt_m - p[2]) * 1e3),
                     1, 0, 0, 0, *(100 * v for v in vel_ned), t if arrival is None else arrival[k]])
    return np.array(rows, float)


def test_truth_track_frames_quantisation_and_interpolation():
    t = np.arange(0, 2.0, 0.01)
    ned = np.column_stack([0.5 * t, -0.25 * t, -t])  # north, east, up
    tr = truth_track(_rows(t, ned, (0.5, -0.25, -1.0)), REF)
    np.testing.assert_allclose(tr.pos_nwu_m[:, 0], ned[:, 0], atol=0.006)  # degE7: 1.1 cm north
    np.testing.assert_allclose(tr.pos_nwu_m[:, 1], -ned[:, 1], atol=0.004)
    np.testing.assert_allclose(tr.pos_nwu_m[:, 2], -ned[:, 2], atol=0.0006)
    np.testing.assert_allclose(tr.vel_nwu_m_s[0], [0.5, 0.25, 1.0])
    p, v, e = at_times(tr, np.array([-1.0, 1.005, 5.0]))
    assert np.isnan(p[0]).all() and np.isnan(p[2]).all()
    np.testing.assert_allclose(p[1], [0.5025, 0.25125, 1.005], atol=0.01)


def test_arrival_stamps_map_onto_the_estimate_clock():
    # PX4 SIH: time_usec = 0; the vehicle runs 4x faster than the wall clock; estimate stream at 50 Hz
    est_mono = 100.0 + np.arange(0, 5, 0.02)
    est_stamp = 4.0 * (est_mono - 100.0) + 7.0
    arrival = np.array([99.0, 101.003, 103.5])
    t = vehicle_time_from_arrival(arrival, est_mono, est_stamp)
    assert np.isnan(t[0])
    np.testing.assert_allclose(t[1:], [11.012, 21.0])
    # a duplicate / out-of-order estimate stamp does not bend the map
    t2 = vehicle_time_from_arrival(arrival[1:], np.r_[est_mono, 100.5], np.r_[est_stamp, 0.0])
    np.testing.assert_allclose(t2, [11.012, 21.0])


def test_start_offset_and_estimation_statistics_on_a_seeded_signal():
    rng = np.random.default_rng(0)
    dt, tau = 0.004, 2.0
    n = int(400 / dt)
    a = math.exp(-dt / tau)
    w = rng.normal(0, 0.2 * math.sqrt(1 - a * a), n)
    e = np.empty(n)
    e[0] = 0.0
    for k in range(1, n):
        e[k] = a * e[k - 1] + w[k]
    t = np.arange(n) * dt
    truth = np.zeros((n, 3))
    est = np.column_stack([e, 0.1 + 0 * e, rng.normal(0, 0.05, n)])
    st = estimation_error(t, est, truth)
    assert st["x"]["rms"] == pytest.approx(0.2, rel=0.2)
    assert st["x"]["tau_s"] == pytest.approx(tau, rel=0.25)
    assert st["y"]["tau_s"] is None and st["y"]["mean"] == pytest.approx(0.1)
    assert st["z"]["tau_s"] < 2 * dt
    off = start_offset(t, est, truth, t0_s=10.0)
    np.testing.assert_allclose(off[1:], [0.1, 0.0], atol=0.01)
    assert correlation_time(np.ones(100), dt) is None


def test_sitl_flight_records_truth_beside_the_estimate(tmp_path):
    """The bundled SITL (perfect sensing) publishes its true state; the run directory has it, and the truth
    differs from the estimate only by the message's resolution (degE7, cm/s)."""
    from quadfo_mav.offboard.flight import plan_from_options
    from quadfo_mav.offboard.session import run_flight

    plan = plan_from_options(connect=None, scenario="paper", controller="pid", output=None, rate_hz=None,
                             config_file=None, duration_s="6", dry_run=False, takeover=False,
                             fractional_method=None, lockstep=False)
    r = asyncio.run(asyncio.wait_for(run_flight(plan, tmp_path / "run", plots=False), 240))
    assert r.code == 0, r.reason
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())["controllers"]["pid"]
    assert m["truth_reference"] == "HOME_POSITION"
    for ax in "xyz":
        assert m["estimation"][ax]["rms"] < 0.006
        assert abs(m["on_truth"][ax]["rmse"] - m[ax]["rmse"]) < 0.006
    z = np.load(tmp_path / "run" / "truth.npz")
    assert z["raw"].shape[1] == 12 and len(z["t_vehicle_s"]) > 500
    assert "Ground truth" in (tmp_path / "run" / "report.md").read_text()
    # an observer only: the same flight without the truth sends the very same setpoints
    r2 = asyncio.run(asyncio.wait_for(run_flight(plan, tmp_path / "bare", plots=False, truth=False), 240))
    assert r2.code == 0 and not (tmp_path / "bare" / "truth.npz").exists()
    a, b = np.load(tmp_path / "run" / "ticks.npz"), np.load(tmp_path / "bare" / "ticks.npz")
    assert np.array_equal(a["setpoint"], b["setpoint"], equal_nan=True) and np.array_equal(a["stamp_us"], b["stamp_us"])


def test_the_truth_recorder_drains_a_backlog_before_the_flight_is_written():
    """A flight that ends with truth datagrams still queued (a loaded machine) keeps them: the event loop reads one
    datagram per turn, and the last tenths of a second, the touchdown, were lost (judged "not landed")."""
    import socket

    from quadfo_mav.mavlink.codec import Codec, mavlink2
    from quadfo_mav.offboard.truth_link import TruthRecorder

    async def run():
        rec = await TruthRecorder().open("udpin:127.0.0.1:0")
        codec = Codec(1, 1)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for k in range(1, 51):
                msg = mavlink2.MAVLink_hil_state_quaternion_message(
                    k * 10_000, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 473977420, 85455940, 488000, 0, 0, 0, 0, 0, 0, 0, 0)
                s.sendto(codec.encode(msg), ("127.0.0.1", rec.local_port))
        ok = await rec.drain(500_000, timeout_s=2.0)
        n = rec.counters["truth_samples"]
        late = await rec.drain(10_000_000, timeout_s=0.05)
        rec.close()
        return ok, n, late

    ok, n, late = asyncio.run(run())
    assert ok and n == 50
    assert not late  # nothing stamped that late: gives up after its timeout
