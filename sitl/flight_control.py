"""The emulated autopilot's own flight controller: the project's PX4-style cascade PID, vehicle side.

This adapts :mod:`quadfo_mav.controllers.pid` (gains from ``config/controllers/pid.yaml``) to what the SITL's
modes and offboard setpoints need:

- position and/or velocity setpoints per axis (takeoff, hold, land, return, SET_POSITION_TARGET_LOCAL_NED) →
  :class:`~quadfo_mav.controllers.pid.PositionLoop` (velocity PID, thrust vector, tilt) →
  :class:`~quadfo_mav.controllers.pid.AttitudeLoop`;
- attitude + thrust (SET_ATTITUDE_TARGET) → the attitude loop; body rates + thrust → its rate part;
- torques → rotor speeds through :func:`quadfo_mav.model.allocate`; if a rotor still saturates, yaw gives
  way first, then the collective thrust (roll and pitch kept, as PX4's mixer does).

The PX4 parameters of the SITL override the matching gains file entries: ``MPC_XY_VEL_MAX``,
``MPC_Z_VEL_MAX_UP``/``DN``, ``MPC_TILTMAX_AIR``, ``MC_*RATE_MAX`` (see :class:`Limits`). The loops run at
``pos_dt_s`` and ``att_dt_s`` (the autopilot's 100 Hz and 500 Hz).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

from quadfo_mav import frames
from quadfo_mav.controllers import load_gains
from quadfo_mav.controllers.pid import AttitudeLoop, PositionLoop
from quadfo_mav.model import VehicleParams, allocate
from quadfo_mav.state import Reference, Vec3, VehicleState

_GAINS = None


def _base_gains() -> dict:
    global _GAINS
    if _GAINS is None:
        _GAINS = load_gains("pid")
    return _GAINS


@dataclass
class Limits:
    tilt_max_rad: float = math.radians(45.0)
    thrust_min_frac: float = 0.08  # of thrust_max (reported only; the thrust vector uses the rotors' range)
    thrust_max_frac: float = 1.0
    vel_xy_max: float = 12.0
    vel_up_max: float = 3.0
    vel_dn_max: float = 1.5
    rate_max: Vec3 = (math.radians(220.0), math.radians(220.0), math.radians(200.0))


def _clamp(v, lo, hi):
    return lo if v < lo else hi if v > hi else v


class FlightControl:
    """Position and attitude loops with their state; ``reset()`` on mode changes."""

    def __init__(self, vehicle: VehicleParams, limits: Limits = Limits(), pos_dt_s: float = 0.01,
                 att_dt_s: float = 0.002) -> None:
        self.vehicle = vehicle
        self._limits = limits
        self.pos_dt_s, self.att_dt_s = pos_dt_s, att_dt_s
        self._build()

    # ------------------------------------------------------------------ configuration
    @property
    def limits(self) -> Limits:
        return self._limits

    @limits.setter
    def limits(self, lim: Limits) -> None:
        self._limits = lim
        self._build()

    def set_vehicle(self, vehicle: VehicleParams) -> None:
        self.vehicle = vehicle
        self._build()

    def _build(self) -> None:
        g = copy.deepcopy(_base_gains())
        lim = self._limits
        g["position"]["vel_max_xy_m_s"] = lim.vel_xy_max
        g["position"]["vel_max_up_m_s"] = lim.vel_up_max
        g["position"]["vel_max_down_m_s"] = lim.vel_dn_max
        g["attitude"]["rate_max_deg_s"] = [math.degrees(r) for r in lim.rate_max]
        g["limits"]["tilt_max_deg"] = math.degrees(lim.tilt_max_rad)
        self.gains = g
        self._p_pos = tuple(g["position"]["p"])
        self.pos_loop = PositionLoop(self.vehicle, self.pos_dt_s, g)
        self.att_loop = AttitudeLoop(self.vehicle, self.att_dt_s, g)
        self.reset()

    def reset(self) -> None:
        self.pos_loop.reset()
        self.att_loop.reset()
        self.euler_sp: Vec3 = (0.0, 0.0, 0.0)
        self.rates_sp: Vec3 = (0.0, 0.0, 0.0)  # body rates FLU (for ATTITUDE_TARGET)
        self.thrust_sp_n: float = 0.0

    # ------------------------------------------------------------------ position loop
    def position(self, s: VehicleState, dt: float, pos_sp=None, vel_sp=None, acc_ff=None,
                 yaw_sp: float | None = None) -> tuple[float, Vec3]:
        """(thrust N, euler setpoint) for per-axis position and/or velocity setpoints (NWU).

        ``pos_sp`` entries may be NaN (axis not position-controlled); ``vel_sp`` is the velocity feed-forward
        (or the setpoint, on axes without a position).
        """
        lim = self._limits
        v = [0.0, 0.0, 0.0] if vel_sp is None else list(vel_sp)
        if pos_sp is not None:
            for i in range(3):
                c = pos_sp[i]
                if c is not None and math.isfinite(c):
                    v[i] += self._p_pos[i] * (c - s.pos_nwu_m[i])
        h = math.hypot(v[0], v[1])
        if h > lim.vel_xy_max:
            v[0] *= lim.vel_xy_max / h
            v[1] *= lim.vel_xy_max / h
        v[2] = _clamp(v[2], -lim.vel_dn_max, lim.vel_up_max)
        psi = s.euler_rad[2] if yaw_sp is None else yaw_sp
        sp = self.pos_loop.update_velocity(s, (v[0], v[1], v[2]), psi, acc_ff or (0.0, 0.0, 0.0))
        return sp.thrust_n, sp.euler_sp_rad

    # ------------------------------------------------------------------ attitude / rate loops
    def attitude(self, s: VehicleState, euler_sp: Vec3, thrust_n: float, rate_ff: Vec3 = (0.0, 0.0, 0.0)) -> Vec3:
        """Torques (FLU N m) tracking an Euler setpoint (NWU/FLU); ``rate_ff``: body-rate feed-forward (yaw used)."""
        cmd = self.att_loop.update(s, euler_sp, thrust_n, rate_ff[2])
        self.euler_sp = tuple(euler_sp)
        self.rates_sp = frames.euler_rates_to_body_rates(s.euler_rad, cmd.euler_rate_sp_rad_s)
        return cmd.torque_flu_nm

    def rates(self, s: VehicleState, rates_sp_flu: Vec3, thrust_n: float) -> Vec3:
        lim = self._limits.rate_max
        rsp = tuple(_clamp(rates_sp_flu[i], -lim[i], lim[i]) for i in range(3))
        cmd = self.att_loop.update_body_rates(s, rsp, thrust_n)
        self.euler_sp = s.euler_rad
        self.rates_sp = rsp
        return cmd.torque_flu_nm

    # ------------------------------------------------------------------ mixing
    def rotor_speeds(self, thrust_n: float, torque_flu: Vec3) -> tuple:
        """Rotor speeds; on saturation yaw gives way first, then collective thrust (roll/pitch kept, as PX4)."""
        self.thrust_sp_n = thrust_n
        v = self.vehicle
        w, clamped = allocate(v, thrust_n, torque_flu)
        if not clamped:
            return w
        rp = (torque_flu[0], torque_flu[1], 0.0)
        _, clamped = allocate(v, thrust_n, rp)
        if not clamped:
            lo, hi = 0.0, 1.0
            for _ in range(6):
                mid = 0.5 * (lo + hi)
                _, c = allocate(v, thrust_n, (rp[0], rp[1], torque_flu[2] * mid))
                lo, hi = (mid, hi) if not c else (lo, mid)
            return allocate(v, thrust_n, (rp[0], rp[1], torque_flu[2] * lo))[0]
        mid_t = 0.5 * (v.thrust_max_n + v.thrust_min_n)
        lo, hi = 0.0, 1.0
        for _ in range(8):
            f = 0.5 * (lo + hi)
            _, c = allocate(v, thrust_n + (mid_t - thrust_n) * f, rp)
            lo, hi = (lo, f) if not c else (f, hi)
        return allocate(v, thrust_n + (mid_t - thrust_n) * hi, rp)[0]


__all__ = ["FlightControl", "Limits", "Reference"]
