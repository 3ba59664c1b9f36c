"""The emulated autopilot's own flight controller: a PX4-style cascade in the paper frame (NWU/FLU).

position P → velocity PID → specific force → (thrust, roll/pitch setpoint) → attitude P → body-rate PID
→ torques → :func:`quadfo_mav.model.allocate` → rotor speeds.

The modes other than OFFBOARD (takeoff, hold, land, return) and SET_POSITION_TARGET_LOCAL_NED use the full
cascade; SET_ATTITUDE_TARGET uses the attitude and rate part, body-rate setpoints the rate part only;
SET_ACTUATOR_CONTROL_TARGET bypasses it. Gains are scaled by the vehicle's inertia and mass, so a vehicle
change (``QF_*`` params) keeps the loop bandwidths.

This is the SITL's *vehicle-side* controller, standing in for PX4's; the companion's controllers live in
``quadfo_mav.controllers``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from quadfo_mav import frames
from quadfo_mav.model import VehicleParams, allocate
from quadfo_mav.state import Vec3, VehicleState


@dataclass
class Limits:
    tilt_max_rad: float = math.radians(45.0)
    thrust_min_frac: float = 0.08  # of thrust_max
    thrust_max_frac: float = 1.0
    vel_xy_max: float = 12.0
    vel_up_max: float = 3.0
    vel_dn_max: float = 1.5
    rate_max: Vec3 = (math.radians(220.0), math.radians(220.0), math.radians(200.0))


@dataclass(frozen=True)
class Gains:
    # position / velocity loops (1/s, 1/s, 1/s²): PX4 MPC_* defaults
    pos_xy_p: float = 0.95
    pos_z_p: float = 1.0
    vel_xy_p: float = 1.8
    vel_xy_i: float = 0.4
    vel_xy_d: float = 0.2
    vel_z_p: float = 4.0
    vel_z_i: float = 2.0
    # attitude (1/s) and rate loops, expressed as angular-acceleration gains (torque = I * gain * error)
    att_p: Vec3 = (6.5, 6.5, 2.8)
    rate_p: Vec3 = (25.0, 25.0, 8.0)
    rate_i: Vec3 = (10.0, 10.0, 2.0)
    rate_d: Vec3 = (0.25, 0.25, 0.0)
    rate_i_max: Vec3 = (5.0, 5.0, 2.0)  # rad/s² of integral authority


def _clamp(v, lo, hi):
    return lo if v < lo else hi if v > hi else v


class FlightControl:
    """Stateful cascade (integrators, previous errors); ``reset()`` on mode changes."""

    def __init__(self, vehicle: VehicleParams, gains: Gains = Gains(), limits: Limits = Limits()) -> None:
        self.vehicle = vehicle
        self.gains = gains
        self.limits = limits
        self.hover_thrust_frac = vehicle.weight_n / vehicle.thrust_max_n
        self.reset()

    def set_vehicle(self, vehicle: VehicleParams) -> None:
        self.vehicle = vehicle

    def reset(self) -> None:
        self._vi = [0.0, 0.0, 0.0]
        self._ri = [0.0, 0.0, 0.0]
        self._prev_rate_err = None
        self._prev_vel = None
        # last outputs (for ATTITUDE_TARGET)
        self.euler_sp: Vec3 = (0.0, 0.0, 0.0)
        self.rates_sp: Vec3 = (0.0, 0.0, 0.0)
        self.thrust_sp_n: float = 0.0

    # ------------------------------------------------------------------ position loop
    def position(self, s: VehicleState, dt: float, pos_sp=None, vel_sp=None, acc_ff=None,
                 yaw_sp: float | None = None) -> tuple[float, Vec3]:
        """(thrust N, euler setpoint) for position and/or velocity setpoints (NWU; None = not used)."""
        g, lim, v = self.gains, self.limits, self.vehicle
        vx, vy, vz = s.vel_nwu_m_s
        vsp = [0.0, 0.0, 0.0] if vel_sp is None else list(vel_sp)
        if pos_sp is not None:
            px, py, pz = s.pos_nwu_m
            for i, (kp, e) in enumerate(((g.pos_xy_p, pos_sp[0] - px), (g.pos_xy_p, pos_sp[1] - py), (g.pos_z_p, pos_sp[2] - pz))):
                if pos_sp[i] is not None and math.isfinite(pos_sp[i]):
                    vsp[i] += kp * e
        # velocity limits
        h = math.hypot(vsp[0], vsp[1])
        if h > lim.vel_xy_max:
            vsp[0] *= lim.vel_xy_max / h
            vsp[1] *= lim.vel_xy_max / h
        vsp[2] = _clamp(vsp[2], -lim.vel_dn_max, lim.vel_up_max)
        ev = (vsp[0] - vx, vsp[1] - vy, vsp[2] - vz)
        if self._prev_vel is None:
            dv = (0.0, 0.0, 0.0)
        else:
            dv = ((vx - self._prev_vel[0]) / dt, (vy - self._prev_vel[1]) / dt, (vz - self._prev_vel[2]) / dt)
        self._prev_vel = (vx, vy, vz)
        a = [0.0, 0.0, 0.0]
        for i in range(3):
            kp, ki, kd = (g.vel_xy_p, g.vel_xy_i, g.vel_xy_d) if i < 2 else (g.vel_z_p, g.vel_z_i, 0.0)
            a[i] = kp * ev[i] + self._vi[i] - kd * dv[i]
            if acc_ff is not None:
                a[i] += acc_ff[i]
        # specific force U = a + g (NWU), with integrators anti-windup by clamping
        gz = v.gravity_m_s2
        u = [a[0], a[1], a[2] + gz]
        # thrust limits in specific force
        t_max = v.thrust_max_n * lim.thrust_max_frac
        t_min = v.thrust_max_n * lim.thrust_min_frac
        u[2] = max(u[2], 0.1 * gz)
        hmax = u[2] * math.tan(lim.tilt_max_rad)
        hh = math.hypot(u[0], u[1])
        saturated = False
        if hh > hmax:
            u[0] *= hmax / hh
            u[1] *= hmax / hh
            saturated = True
        norm = math.sqrt(u[0] ** 2 + u[1] ** 2 + u[2] ** 2)
        thrust = v.mass_kg * norm
        if thrust > t_max or thrust < t_min:
            saturated = True
        thrust = _clamp(thrust, t_min, t_max)
        # integrate unless saturated pushing the same way
        for i in range(3):
            ki = g.vel_xy_i if i < 2 else g.vel_z_i
            if not saturated or (ev[i] * self._vi[i] < 0):
                self._vi[i] = _clamp(self._vi[i] + ki * ev[i] * dt, -gz * 0.5, gz * 0.5)
        psi = s.euler_rad[2] if yaw_sp is None else yaw_sp
        sp, cp = math.sin(psi), math.cos(psi)
        phi_d = math.asin(_clamp((u[0] * sp - u[1] * cp) / norm, -1.0, 1.0))
        theta_d = math.atan2(u[0] * cp + u[1] * sp, u[2])
        return thrust, (phi_d, theta_d, psi)

    # ------------------------------------------------------------------ attitude / rate loops
    def attitude(self, s: VehicleState, euler_sp: Vec3, dt: float, rate_ff: Vec3 = (0.0, 0.0, 0.0)) -> Vec3:
        """Torques (FLU N m) tracking an Euler setpoint (NWU/FLU)."""
        g = self.gains
        e = s.euler_rad
        err = (euler_sp[0] - e[0], euler_sp[1] - e[1], frames.wrap_pi(euler_sp[2] - e[2]))
        # Euler-angle-rate setpoint → body rates
        de_sp = (g.att_p[0] * err[0], g.att_p[1] * err[1], g.att_p[2] * err[2])
        rsp = frames.euler_rates_to_body_rates(e, de_sp)
        rsp = (rsp[0] + rate_ff[0], rsp[1] + rate_ff[1], rsp[2] + rate_ff[2])
        self.euler_sp = euler_sp
        return self.rates(s, rsp, dt)

    def rates(self, s: VehicleState, rates_sp_flu: Vec3, dt: float) -> Vec3:
        g, lim = self.gains, self.limits
        rsp = tuple(_clamp(rates_sp_flu[i], -lim.rate_max[i], lim.rate_max[i]) for i in range(3))
        self.rates_sp = rsp
        w = frames.euler_rates_to_body_rates(s.euler_rad, s.euler_rate_rad_s)
        err = (rsp[0] - w[0], rsp[1] - w[1], rsp[2] - w[2])
        prev = self._prev_rate_err
        self._prev_rate_err = err
        inertia = self.vehicle.inertia_kg_m2
        out = []
        for i in range(3):
            d = 0.0 if prev is None else (err[i] - prev[i]) / dt
            self._ri[i] = _clamp(self._ri[i] + g.rate_i[i] * err[i] * dt, -g.rate_i_max[i], g.rate_i_max[i])
            acc = g.rate_p[i] * err[i] + self._ri[i] + g.rate_d[i] * d
            out.append(inertia[i] * acc)
        return (out[0], out[1], out[2])

    # ------------------------------------------------------------------ mixing
    def rotor_speeds(self, thrust_n: float, torque_flu: Vec3) -> tuple:
        """Rotor speeds; on saturation yaw gives way first, then collective thrust (roll/pitch kept, as PX4)."""
        self.thrust_sp_n = thrust_n
        v = self.vehicle
        w, clamped = allocate(v, thrust_n, torque_flu)
        if not clamped:
            return w
        rp = (torque_flu[0], torque_flu[1], 0.0)
        w2, clamped = allocate(v, thrust_n, rp)
        if not clamped:
            # keep as much yaw as fits
            lo, hi = 0.0, 1.0
            for _ in range(6):
                mid = 0.5 * (lo + hi)
                _, c = allocate(v, thrust_n, (rp[0], rp[1], torque_flu[2] * mid))
                lo, hi = (mid, hi) if not c else (lo, mid)
            return allocate(v, thrust_n, (rp[0], rp[1], torque_flu[2] * lo))[0]
        # move the collective toward mid-range until roll/pitch fit (bisection)
        mid_t = 0.5 * (v.thrust_max_n + v.thrust_min_n)
        lo, hi = 0.0, 1.0
        for _ in range(8):
            f = 0.5 * (lo + hi)
            _, c = allocate(v, thrust_n + (mid_t - thrust_n) * f, rp)
            lo, hi = (lo, f) if not c else (f, hi)
        return allocate(v, thrust_n + (mid_t - thrust_n) * hi, rp)[0]
