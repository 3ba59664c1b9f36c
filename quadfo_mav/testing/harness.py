"""A socket-free harness around the bundled SITL's receive path, for fuzzing (tests and fuzz/).

:class:`SitlHarness` starts a :class:`sitl.server.Sitl` on one ``udpin`` loopback link and pushes datagrams
into that link's receive callback (the same ``Link._on_data`` the UDP protocol calls: codec, signing,
dispatcher, autopilot), stepping the physics between inputs with :meth:`Sitl.step`. No wall clock is
involved, so a seed replays a run exactly.

Invariants checked by :meth:`SitlHarness.check` after every input:

- no exception escaped a handler (``handler_error`` / ``handler_errors`` / ``step_error`` all 0);
- nothing non-finite reached the physics: the vehicle's own last-line guards never fired
  (``nonfinite_command``, ``physics_guard``) and the plant state and rotor commands are finite;
- the autopilot's current setpoint holds only finite numbers;
- simulated time only moves forward.
"""
from __future__ import annotations

import math
import random
from typing import Optional

from quadfo_mav.mavlink import px4
from quadfo_mav.mavlink.codec import Codec, mavlink2

PEER = ("127.0.0.1", 9)  # the discard port: what the SITL answers goes nowhere


class InvariantError(AssertionError):
    pass


class SitlHarness:
    def __init__(self, *, signing_key: Optional[bytes] = None, seed: int = 0, params: Optional[dict] = None,
                 scenario: Optional[str] = None) -> None:
        from sitl.server import Sitl, SitlOptions  # the SITL is the code under test

        self.opts = SitlOptions(links=("udpin:127.0.0.1:0",), seed=seed, signing_key=signing_key,
                                params=dict(params or {}), status_interval_s=1.0, scenario=scenario)
        self.sitl = Sitl(self.opts)
        self.companion = Codec(1, 191)
        if signing_key is not None:
            self.companion.setup_signing(signing_key, sign_outgoing=True)
        self.inputs = 0
        self._last_t = -1

    async def start(self) -> "SitlHarness":
        await self.sitl.start()
        self.link = self.sitl.links[0].link
        return self

    async def close(self) -> None:
        await self.sitl.aclose()

    # ---------------------------------------------------------------- input
    def push(self, datagram: bytes, steps: int = 0) -> None:
        self.link._on_data(bytes(datagram), PEER)
        self.inputs += 1
        if steps:
            self.sitl.step(steps)

    def send(self, msg, steps: int = 0) -> None:
        self.push(self.companion.encode(msg), steps)

    @property
    def t_ms(self) -> int:
        return self.sitl.vehicle.t_us // 1000

    def setpoint(self, thrust: float = 0.5, q=(1.0, 0.0, 0.0, 0.0), t_ms: Optional[int] = None):
        return mavlink2.MAVLink_set_attitude_target_message(
            self.t_ms if t_ms is None else t_ms, 1, 1, px4.ATT_MASK_ATTITUDE_THRUST, list(q), 0.0, 0.0, 0.0, thrust)

    def command(self, cmd: int, *p: float):
        p = list(p) + [0.0] * (7 - len(p))
        return mavlink2.MAVLink_command_long_message(1, 1, cmd, 0, *p)

    def take_off_in_offboard(self, seconds: float = 1.5) -> None:
        """Heartbeat, a setpoint stream, OFFBOARD, arm: the vehicle ends up flying on our setpoints."""
        self.send(mavlink2.MAVLink_heartbeat_message(mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, 8, 0, 0, 4, 3))
        for _ in range(int(seconds * 250)):
            self.send(self.setpoint(0.55), steps=4)
        self.send(self.command(176, 1, px4.MAIN_OFFBOARD, 0), steps=4)
        self.send(self.command(400, 1), steps=4)
        for _ in range(250):
            self.send(self.setpoint(0.6), steps=4)

    # ---------------------------------------------------------------- invariants
    def check(self) -> None:
        s = self.sitl
        c, lc, vc = s.counters, self.link.counters, s.vehicle.counters
        for name, counter, key in (("sitl", c, "handler_error"), ("link", lc, "handler_errors"),
                                   ("sitl", c, "step_error"), ("vehicle", vc, "nonfinite_command"),
                                   ("vehicle", vc, "physics_guard")):
            if counter[key]:
                raise InvariantError(f"{name} counter {key} = {counter[key]} after {self.inputs} inputs")
        v = s.vehicle
        if not all(math.isfinite(x) for x in v.x):
            raise InvariantError(f"plant state not finite: {v.x}")
        if not all(math.isfinite(w) for w in v.omega_cmd):
            raise InvariantError(f"rotor command not finite: {v.omega_cmd}")
        sp = s.autopilot.sp
        if sp is not None:
            for name in ("thrust_n", "euler_nwu", "rates_flu", "rate_ff", "pos_nwu", "vel_nwu", "acc_nwu", "yaw",
                         "yaw_rate", "omega", "controls"):
                val = getattr(sp, name)
                vals = val if isinstance(val, tuple) else (val,)
                if not all(x is None or math.isfinite(x) for x in vals):
                    raise InvariantError(f"autopilot setpoint {sp.kind}.{name} not finite: {val}")
        if v.t_us < self._last_t:
            raise InvariantError(f"simulated time went back from {self._last_t} to {v.t_us}")
        self._last_t = v.t_us

    def counters(self) -> dict:
        return {"sitl": dict(self.sitl.counters), "link": dict(self.link.counters),
                "vehicle": dict(self.sitl.vehicle.counters), "autopilot": dict(self.sitl.autopilot.counters)}


# -------------------------------------------------------------------- inputs
SETPOINT_CLASSES = (mavlink2.MAVLink_set_attitude_target_message, mavlink2.MAVLink_set_position_target_local_ned_message,
                    mavlink2.MAVLink_set_actuator_control_target_message)
VEHICLE_INPUT_CLASSES = SETPOINT_CLASSES + (
    mavlink2.MAVLink_command_long_message, mavlink2.MAVLink_command_int_message, mavlink2.MAVLink_set_mode_message,
    mavlink2.MAVLink_param_set_message, mavlink2.MAVLink_param_request_read_message,
    mavlink2.MAVLink_param_request_list_message, mavlink2.MAVLink_heartbeat_message,
    mavlink2.MAVLink_timesync_message, mavlink2.MAVLink_ping_message, mavlink2.MAVLink_mission_count_message,
    mavlink2.MAVLink_mission_request_list_message, mavlink2.MAVLink_mission_clear_all_message,
)
# commands that would end the flight on purpose (their handling is tested elsewhere); the fuzzer keeps the
# vehicle flying so that the setpoint path stays under test
_FLIGHT_ENDING = {400, 21, 20, 246, 185, 176}


def random_vehicle_input(rng: random.Random, h: SitlHarness, wild: float = 0.3) -> bytes:
    """One datagram for the SITL: a message it handles with random (often wild) fields, from the companion
    or from someone else, or any mutation of one, or garbage."""
    from . import mavfuzz as fz

    r = rng.random()
    if r < 0.08:
        return fz.garbage(rng)
    cls = rng.choice(VEHICLE_INPUT_CLASSES) if rng.random() < 0.85 else rng.choice(fz.MSG_CLASSES)
    args = fz.random_message_args(rng, cls, wild)
    names = [n for n, _t, _k in fz.field_specs(cls)]
    if "target_system" in names and rng.random() < 0.8:
        args[names.index("target_system")] = 1
    if "target_component" in names and rng.random() < 0.8:
        args[names.index("target_component")] = rng.choice([1, 0])
    if "time_boot_ms" in names and rng.random() < 0.7:
        args[names.index("time_boot_ms")] = max(0, h.t_ms - rng.choice([0, 0, 4, 8, 1000]))
    if cls is mavlink2.MAVLink_command_long_message and args[names.index("command")] in _FLIGHT_ENDING:
        args[names.index("command")] = 511  # SET_MESSAGE_INTERVAL: the rates path instead
    if cls is mavlink2.MAVLink_param_set_message:
        args[names.index("param_id")] = rng.choice([b"COM_OF_LOSS_T", b"SIM_DIST_SCALE", b"MPC_THR_HOVER",
                                                    b"SIM_POS_NOISE", b"NOPE", b"", b"A" * 16])
    if cls is mavlink2.MAVLink_set_mode_message:
        args[names.index("custom_mode")] = rng.choice([px4.OFFBOARD_CUSTOM_MODE, 0, rng.randrange(2**32)])
    msg = cls(*args)
    src = h.companion if rng.random() < 0.8 else rng.choice([Codec(0, 0), Codec(1, 1), Codec(2, 191), Codec(255, 190)])
    frame = src.encode(msg)
    if rng.random() < 0.2:
        frame, _ = fz.mutate(rng, frame)
    return frame
