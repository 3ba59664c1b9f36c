"""Lockstep over real UDP: the protocol, bit-identical tlogs, failsafe timing on simulated time, loss of the client."""

import asyncio


from quadfo_mav.mavlink import px4
from quadfo_mav.mavlink.codec import mavlink2 as m
from quadfo_mav.mavlink.tlog import read_tlog
from sitl.peer import Peer, until
from sitl.server import Sitl, SitlOptions

P_US = 4000


class LockstepClient:
    """A deterministic lockstep client: answers each frame synchronously from the receive callback."""

    def __init__(self, p: Peer, policy):
        self.p = p
        self.policy = policy  # policy(client, k, att, lpos) -> setpoint message (acknowledging lpos time)
        self.k = 0
        self.att = None
        self.frames = []
        p.on_message = self._on

    def _on(self, rx):
        msg = rx.msg
        t = msg.get_type()
        if t == "ATTITUDE":
            self.att = msg
        elif t == "LOCAL_POSITION_NED" and self.att is not None and self.att.time_boot_ms == msg.time_boot_ms:
            self.frames.append((self.att.time_boot_ms, msg.z))
            sp = self.policy(self, self.k, self.att, msg)
            if sp is not None:
                self.p.send(sp)
            self.k += 1

    def cmd(self, command, *params):
        p = list(params) + [0.0] * (7 - len(params))
        self.p.send(self.p.mav.command_long_encode(1, 1, command, 0, *p))

    def actuator(self, t_ms, controls):
        return self.p.mav.set_actuator_control_target_encode(t_ms * 1000, 0, 1, 1, list(controls) + [0.0] * 4)

    def attitude(self, t_ms, thrust, mask=px4.ATT_MASK_ATTITUDE_THRUST):
        return self.p.mav.set_attitude_target_encode(t_ms, 1, 1, mask, [1, 0, 0, 0], 0, 0, 0, thrust)


def flying_policy(c, k, att, lp):
    if k == 0:
        c.cmd(px4.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    if k == 3:
        c.cmd(px4.MAV_CMD_DO_SET_MODE, 1, px4.MAIN_OFFBOARD, 0)
    # torque-level attitude hold (FRD), thrust a bit above hover
    r = -0.8 * att.roll - 0.1 * att.rollspeed
    q = -0.8 * att.pitch - 0.1 * att.pitchspeed
    y = -0.5 * att.yaw - 0.2 * att.yawspeed
    thrust = 0.56 if lp.z > -2.0 else 0.5
    return c.actuator(att.time_boot_ms, (r, q, y, thrust))


async def session(tmp_tlog, policy, sim_s, seed=0, timeout_s=5.0, **params):
    opts = SitlOptions(links=("udpin:127.0.0.1:0",), lockstep=True, tlog=str(tmp_tlog) if tmp_tlog else None,
                       seed=seed, lockstep_timeout_s=timeout_s,
                       params={"SIM_POS_NOISE": 0.01, "SIM_ATT_NOISE": 0.002, "SIM_GYRO_NOISE": 0.01, **params})
    s = Sitl(opts)
    await s.start()
    task = asyncio.create_task(s.run(sim_s))
    p = await Peer.open(f"udpout:127.0.0.1:{s.links[0].link.local_address[1]}", sysid=1, compid=191)
    c = LockstepClient(p, policy)
    p.heartbeat(px4.MAV_TYPE_ONBOARD_CONTROLLER)
    p.send(p.mav.command_long_encode(1, 1, px4.MAV_CMD_SET_MESSAGE_INTERVAL, 0, m.MAVLINK_MSG_ID_ATTITUDE, P_US,
                                     0, 0, 0, 0, 0))
    await asyncio.wait_for(task, 60)
    await s.aclose()
    p.close()
    return s, c


def test_lockstep_protocol_and_bit_identical_tlogs(tmp_path):
    runs = []
    for i in range(2):
        path = tmp_path / f"run{i}.tlog"
        s, c = asyncio.run(session(path, flying_policy, 2.0, seed=7))
        runs.append((s, c, [r.frame for r in read_tlog(path)]))
    (s, c, f0), (_, c1, f1) = runs
    # frames every P, stamped with simulated time, answered every time
    ts = [t for t, _ in c.frames]
    assert ts[0] == 0 and set(b - a for a, b in zip(ts, ts[1:])) == {P_US // 1000}
    assert len(ts) == 2000 // (P_US // 1000)
    assert s.ls_periods == len(ts) and s.vehicle.t_us == 2_000_000
    assert s.autopilot.mode_name == "OFFBOARD" and c.frames[-1][1] < -0.5  # it flew
    # determinism: identical bytes after the 8-byte timestamps
    assert len(f0) > 1500 and f0 == f1
    assert c.frames == c1.frames


def test_different_seed_changes_the_noise(tmp_path):
    _, c0 = asyncio.run(session(None, flying_policy, 0.5, seed=1))
    _, c1 = asyncio.run(session(None, flying_policy, 0.5, seed=2))
    assert c0.frames != c1.frames


def test_failsafe_in_lockstep_within_timeout_plus_one_period():
    stop_at = 400  # frames of live setpoints, then thrust-ignoring acks only

    def policy(c, k, att, lp):
        sp = flying_policy(c, k, att, lp)
        if k >= stop_at:
            return c.attitude(att.time_boot_ms, 0.5, px4.ATT_MASK_ATTITUDE_THRUST | px4.ATT_IGNORE_THRUST)
        return sp

    s, c = asyncio.run(session(None, policy, 3.0))
    ap = s.autopilot
    last_live = (stop_at - 1) * P_US
    assert ap.last_live_us == last_live
    dt = (ap.failsafe_t_us - last_live) * 1e-6
    assert 1.0 <= dt <= 1.0 + P_US * 1e-6
    assert ap.mode_name == "AUTO.LAND"
    texts = [t for _, _, t in s.statustexts]
    assert any("Failsafe" in t for t in texts)


def test_no_ack_no_time_then_timeout_free_runs_and_failsafe_acts():
    async def main():
        opts = SitlOptions(links=("udpin:127.0.0.1:0",), lockstep=True, lockstep_timeout_s=0.5)
        s = Sitl(opts)
        await s.start()
        task = asyncio.create_task(s.run())
        p = await Peer.open(f"udpout:127.0.0.1:{s.links[0].link.local_address[1]}")
        alive = {"on": True}

        def policy(c, k, att, lp):
            if not alive["on"]:
                return None
            return flying_policy(c, k, att, lp)

        c = LockstepClient(p, policy)
        p.heartbeat()
        # before a client engages, time is frozen
        await asyncio.sleep(0.3)
        assert s.vehicle.t_us == 0 and s.ls_state == "idle"
        p.send(p.mav.command_long_encode(1, 1, px4.MAV_CMD_SET_MESSAGE_INTERVAL, 0, m.MAVLINK_MSG_ID_ATTITUDE,
                                         P_US, 0, 0, 0, 0, 0))
        await until(lambda: s.vehicle.t_us >= 1_000_000 and s.autopilot.mode_name == "OFFBOARD", 20)
        alive["on"] = False
        await asyncio.sleep(0.1)
        t_frozen = s.vehicle.t_us
        await asyncio.sleep(0.2)
        assert s.vehicle.t_us == t_frozen and s.ls_state == "engaged"  # waits for the ack
        await until(lambda: s.ls_state == "lost", 3)  # gives up, free-runs
        await until(lambda: s.autopilot.mode_name == "AUTO.LAND", 3)  # failsafe on simulated time
        assert any("lockstep" in t for _, _, t in s.statustexts)
        s.request_stop()
        await task
        await s.aclose()
        p.close()

    asyncio.run(asyncio.wait_for(main(), 60))


def test_lockstep_period_must_be_whole_ms():
    async def main():
        s = Sitl(SitlOptions(links=("udpin:127.0.0.1:0",), lockstep=True))
        await s.start()
        task = asyncio.create_task(s.run())
        p = await Peer.open(f"udpout:127.0.0.1:{s.links[0].link.local_address[1]}")
        ack = await p.command(px4.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_ATTITUDE, 2500)
        assert ack.result == px4.MAV_RESULT_DENIED
        assert s.ls_state == "idle"
        s.request_stop()
        await task
        await s.aclose()
        p.close()

    asyncio.run(asyncio.wait_for(main(), 30))
