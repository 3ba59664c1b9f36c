"""A cascade PID in the style of PX4's multicopter controller (SPEC §6), as a practitioner would fly it.

Cascade (PX4 modules in brackets; gains in ``config/controllers/pid.yaml`` with the PX4 parameter names):

1. position P → velocity setpoint, plus the reference's velocity as feed-forward, limited to
   ``vel_max_xy`` (horizontal norm) and ``vel_max_up`` / ``vel_max_down`` (``mc_pos_control``);
2. velocity PID → acceleration setpoint, plus the reference's acceleration as feed-forward; D acts on the
   measured acceleration (velocity differentiated through a first-order low-pass at ``d_cutoff_hz``, like
   PX4's ``vel_dot``), never on the setpoint; anti-windup as PX4: horizontally the integrator sees
   ``e_v − (2/P)(a_sp − a_produced)`` (tracking anti-windup against the tilt-limited acceleration),
   vertically it stops while the vertical force is saturated in the error's direction; both clamped to
   ``int_lim``;
3. thrust vector and tilt: ``(a_x, a_y, a_z + g)`` through :mod:`.thrust_vector` (tilt limit, thrust range);
4. attitude P → rate setpoint, limited to ``rate_max`` (``mc_att_control``), plus the yaw-rate feed-forward;
5. rate PID → torques (``mc_rate_control``): output normalised like PX4's (1 = the vehicle's full-scale
   torque, :attr:`VehicleParams.torque_max_flu_nm`, i.e. the mixer's normalisation), D on the measured
   rate's derivative through a low-pass at ``d_cutoff_hz`` (PX4's ``IMU_DGYRO_CUTOFF``), integrator clamped
   to ``int_lim`` and frozen in the direction of a torque saturation; torques are finally clamped to what
   the rotors can produce at the commanded thrust (:func:`.thrust_vector.torque_limits`).

Rates: the paper's plant (SPEC §2) is written in Euler-angle rates, torques driving φ̈, θ̈, ψ̈ directly, so
the attitude and rate loops here work on Euler angles and Euler rates (for small tilt they equal body
rates). A body-rate setpoint (MAVLink ``SET_ATTITUDE_TARGET`` carries FRD body rates; convert them to FLU
with :func:`quadfo_mav.frames.frd_to_flu`) enters through :meth:`AttitudeLoop.update_body_rates`, which maps
it to Euler rates with :func:`quadfo_mav.frames.body_rates_to_euler_rates` at the current attitude.

Classes, usable separately: :class:`AttitudeLoop` (attitude setpoint + thrust → torques; or rate setpoint +
thrust → torques), :class:`PositionLoop` (position or velocity setpoint → thrust and attitude setpoint) and
:class:`CascadePID` (both, the common controller interface, plus :meth:`CascadePID.update_velocity`).
"""
from __future__ import annotations

import math
from typing import Any, Mapping

from ..frames import body_rates_to_euler_rates, wrap_pi
from ..model import VehicleParams
from ..state import (SAT_THRUST, SAT_TORQUE, SAT_VERTICAL, Command, ControlOutput, Reference, Vec3,
                     VehicleState)
from .thrust_vector import ThrustVectorLimits, thrust_vector_limited, torque_limits

__all__ = ["AttitudeLoop", "PositionLoop", "CascadePID", "ThrustSetpoint"]


def _lpf_gain(dt_s: float, cutoff_hz: float) -> float:
    """Gain of the discrete first-order low-pass ``y += k (x − y)`` with the given cutoff."""
    return dt_s / (dt_s + 1.0 / (2.0 * math.pi * cutoff_hz))


def _finite(v: float, default: float = 0.0) -> float:
    return v if -1e9 < v < 1e9 else default


class AttitudeLoop:
    """Attitude P and rate PID (PX4 ``mc_att_control`` + ``mc_rate_control``) for one vehicle at ``dt_s``.

    ``gains`` is the ``attitude``/``rate`` part of ``pid.yaml`` (see :func:`quadfo_mav.controllers.load_gains`).
    """

    def __init__(self, vehicle: VehicleParams, dt_s: float, gains: Mapping[str, Any]):
        self.vehicle, self.dt_s = vehicle, float(dt_s)
        att, rate = gains["attitude"], gains["rate"]
        self._p_att = tuple(att["p"])
        self._rate_max = tuple(math.radians(v) for v in att["rate_max_deg_s"])
        self._kp, self._ki, self._kd = tuple(rate["p"]), tuple(rate["i"]), tuple(rate["d"])
        self._int_lim = tuple(rate["int_lim"])
        self._k_d = _lpf_gain(self.dt_s, rate["d_cutoff_hz"])
        self._scale = vehicle.torque_max_flu_nm
        self._clamp = torque_limits(vehicle)
        self.reset()

    def reset(self) -> None:
        self._integral = [0.0, 0.0, 0.0]
        self._rate_prev: list[float] | None = None
        self._rate_dot = [0.0, 0.0, 0.0]
        self._sat_sign = [0, 0, 0]

    def reset_integrals(self) -> None:
        self._integral = [0.0, 0.0, 0.0]

    def rate_setpoint(self, state: VehicleState, euler_sp_rad: Vec3, yaw_rate_ff_rad_s: float = 0.0) -> Vec3:
        """Attitude P: Euler-rate setpoint (rad/s) for an attitude setpoint (yaw error wrapped)."""
        phi, theta, psi = state.euler_rad
        e = (euler_sp_rad[0] - phi, euler_sp_rad[1] - theta, wrap_pi(euler_sp_rad[2] - psi))
        out = []
        for i in range(3):
            r = self._p_att[i] * _finite(e[i]) + (yaw_rate_ff_rad_s if i == 2 else 0.0)
            lim = self._rate_max[i]
            out.append(lim if r > lim else -lim if r < -lim else r)
        return out[0], out[1], out[2]

    def update(self, state: VehicleState, euler_sp_rad: Vec3, thrust_n: float,
               yaw_rate_ff_rad_s: float = 0.0, saturation: int = 0) -> Command:
        """Attitude setpoint (NWU/FLU Euler, rad) and thrust (N) → command with torques."""
        rates = self.rate_setpoint(state, euler_sp_rad, yaw_rate_ff_rad_s)
        return self.update_rates(state, rates, thrust_n, saturation, euler_sp_rad)

    def update_body_rates(self, state: VehicleState, body_rates_flu_rad_s: Vec3, thrust_n: float,
                          saturation: int = 0) -> Command:
        """Body-rate setpoint (p, q, r in FLU, rad/s) and thrust → command (see module docstring)."""
        rates = body_rates_to_euler_rates(state.euler_rad, body_rates_flu_rad_s)
        return self.update_rates(state, rates, thrust_n, saturation)

    def update_rates(self, state: VehicleState, euler_rates_sp_rad_s: Vec3, thrust_n: float,
                     saturation: int = 0, euler_sp_rad: Vec3 | None = None) -> Command:
        """Rate PID: Euler-rate setpoint (rad/s) and thrust (N) → command with torques (N m, FLU)."""
        dt = self.dt_s
        p = self.vehicle
        thrust = _finite(thrust_n, p.weight_n)
        thrust = p.thrust_max_n if thrust > p.thrust_max_n else p.thrust_min_n if thrust < p.thrust_min_n else thrust
        meas = [_finite(v) for v in state.euler_rate_rad_s]
        if self._rate_prev is None:
            self._rate_prev = list(meas)
        u = []
        for i in range(3):
            e = _finite(euler_rates_sp_rad_s[i]) - meas[i]
            self._rate_dot[i] += self._k_d * ((meas[i] - self._rate_prev[i]) / dt - self._rate_dot[i])
            # integrate unless the last output saturated in the direction this error pushes
            if not (self._sat_sign[i] and (e > 0.0) == (self._sat_sign[i] > 0)):
                lim = self._int_lim[i]
                v = self._integral[i] + self._ki[i] * e * dt
                self._integral[i] = lim if v > lim else -lim if v < -lim else v
            u.append(self._kp[i] * e + self._integral[i] - self._kd[i] * self._rate_dot[i])
        self._rate_prev = meas
        s = self._scale
        tx, ty, tz = u[0] * s[0], u[1] * s[1], u[2] * s[2]
        cx, cy, cz, sat = self._clamp(thrust, tx, ty, tz)
        self._sat_sign = [0 if c == t else (1 if t > c else -1) for c, t in ((cx, tx), (cy, ty), (cz, tz))]
        flags = saturation | (SAT_TORQUE if sat else 0)
        if euler_sp_rad is None:
            euler_sp_rad = state.euler_rad
        return Command(state.t_s, thrust, (cx, cy, cz), tuple(euler_sp_rad),
                       tuple(euler_rates_sp_rad_s), flags)


class ThrustSetpoint(tuple):
    """``(thrust_n, euler_sp_rad, saturation, acc_sp_nwu_m_s2)``: what :class:`PositionLoop` hands on."""

    __slots__ = ()

    def __new__(cls, thrust_n: float, euler_sp_rad: Vec3, saturation: int, acc_sp_nwu_m_s2: Vec3):
        return super().__new__(cls, (thrust_n, euler_sp_rad, saturation, acc_sp_nwu_m_s2))

    thrust_n = property(lambda self: self[0])
    euler_sp_rad = property(lambda self: self[1])
    saturation = property(lambda self: self[2])
    acc_sp_nwu_m_s2 = property(lambda self: self[3])


class PositionLoop:
    """Position P and velocity PID with anti-windup, then thrust vector and tilt (PX4 ``mc_pos_control``)."""

    def __init__(self, vehicle: VehicleParams, dt_s: float, gains: Mapping[str, Any]):
        self.vehicle, self.dt_s = vehicle, float(dt_s)
        pos, vel, lim = gains["position"], gains["velocity"], gains["limits"]
        self._p_pos = tuple(pos["p"])
        self._vmax_xy, self._vmax_up, self._vmax_dn = (pos["vel_max_xy_m_s"], pos["vel_max_up_m_s"],
                                                       pos["vel_max_down_m_s"])
        self._kp, self._ki, self._kd = tuple(vel["p"]), tuple(vel["i"]), tuple(vel["d"])
        self._int_lim = tuple(vel["int_lim_m_s2"])
        self._k_d = _lpf_gain(self.dt_s, vel["d_cutoff_hz"])
        self._limits = ThrustVectorLimits.of(vehicle, lim["uc_min_m_s2"], lim["tilt_max_deg"])
        self.reset()

    def reset(self) -> None:
        self._integral = [0.0, 0.0, 0.0]
        self._vel_prev: list[float] | None = None
        self._vel_dot = [0.0, 0.0, 0.0]

    def reset_integrals(self) -> None:
        self._integral = [0.0, 0.0, 0.0]

    def velocity_setpoint(self, state: VehicleState, ref: Reference) -> Vec3:
        """Position P plus velocity feed-forward, limited (horizontal norm, up, down)."""
        v = [self._p_pos[i] * _finite(ref.pos_nwu_m[i] - state.pos_nwu_m[i]) + _finite(ref.vel_nwu_m_s[i])
             for i in range(3)]
        h = math.hypot(v[0], v[1])
        if h > self._vmax_xy:
            k = self._vmax_xy / h
            v[0] *= k
            v[1] *= k
        v[2] = self._vmax_up if v[2] > self._vmax_up else -self._vmax_dn if v[2] < -self._vmax_dn else v[2]
        return v[0], v[1], v[2]

    def update(self, state: VehicleState, ref: Reference) -> ThrustSetpoint:
        """Position reference → thrust and attitude setpoint."""
        return self.update_velocity(state, self.velocity_setpoint(state, ref), ref.yaw_rad, ref.acc_nwu_m_s2)

    def update_velocity(self, state: VehicleState, vel_sp_nwu_m_s: Vec3, yaw_sp_rad: float,
                        acc_ff_nwu_m_s2: Vec3 = (0.0, 0.0, 0.0)) -> ThrustSetpoint:
        """Velocity setpoint (NWU, m/s) → thrust and attitude setpoint (velocity PID, thrust vector, tilt)."""
        dt = self.dt_s
        vel = [_finite(v) for v in state.vel_nwu_m_s]
        if self._vel_prev is None:
            self._vel_prev = list(vel)
        e = [_finite(vel_sp_nwu_m_s[i]) - vel[i] for i in range(3)]
        acc = []
        for i in range(3):
            self._vel_dot[i] += self._k_d * ((vel[i] - self._vel_prev[i]) / dt - self._vel_dot[i])
            acc.append(self._kp[i] * e[i] + self._integral[i] - self._kd[i] * self._vel_dot[i]
                       + _finite(acc_ff_nwu_m_s2[i]))
        self._vel_prev = vel
        g = self.vehicle.gravity_m_s2
        thrust, phi_d, theta_d, flags, ua, ub, uc = thrust_vector_limited(
            acc[0], acc[1], acc[2] + g, yaw_sp_rad, self.vehicle.mass_kg, self._limits)
        # anti-windup (PX4 PositionControl::_velocityControl)
        for i, produced in ((0, ua), (1, ub)):
            kp = self._kp[i]
            ei = e[i] - (2.0 / kp) * (acc[i] - produced) if kp > 0.0 else e[i]
            self._integrate(i, ei)
        vert_sat = flags & (SAT_THRUST | SAT_VERTICAL)
        pushes_up = e[2] > 0.0
        at_max = uc < acc[2] + g  # commanded less than asked: upper limit
        if not (vert_sat and pushes_up == at_max):
            self._integrate(2, e[2])
        return ThrustSetpoint(thrust, (phi_d, theta_d, yaw_sp_rad), flags, (acc[0], acc[1], acc[2]))

    def _integrate(self, i: int, e: float) -> None:
        lim = self._int_lim[i]
        v = self._integral[i] + self._ki[i] * e * self.dt_s
        self._integral[i] = lim if v > lim else -lim if v < -lim else v


class CascadePID:
    """The full cascade with the common controller interface (``name``, ``dt_s``, ``reset``, ``update``)."""

    name = "pid"

    def __init__(self, vehicle: VehicleParams, dt_s: float, gains: Mapping[str, Any]):
        self.vehicle, self.dt_s, self.gains = vehicle, float(dt_s), gains
        self.position = PositionLoop(vehicle, dt_s, gains)
        self.attitude = AttitudeLoop(vehicle, dt_s, gains)

    def reset(self) -> None:
        self.position.reset()
        self.attitude.reset()

    def reset_integrals(self) -> None:
        """Zero the velocity and rate integrators only (PX4's ``resetIntegral()``); derivative filters go on."""
        self.position.reset_integrals()
        self.attitude.reset_integrals()

    def update(self, state: VehicleState, ref: Reference) -> ControlOutput:
        sp = self.position.update(state, ref)
        cmd = self.attitude.update(state, sp.euler_sp_rad, sp.thrust_n, ref.yaw_rate_rad_s, sp.saturation)
        return self._output(state, ref.pos_nwu_m, cmd)

    def update_velocity(self, state: VehicleState, vel_sp_nwu_m_s: Vec3, yaw_sp_rad: float,
                        acc_ff_nwu_m_s2: Vec3 = (0.0, 0.0, 0.0), yaw_rate_ff_rad_s: float = 0.0) -> ControlOutput:
        """Velocity-setpoint entry point (PX4 offboard velocity control); position errors are reported as 0."""
        sp = self.position.update_velocity(state, vel_sp_nwu_m_s, yaw_sp_rad, acc_ff_nwu_m_s2)
        cmd = self.attitude.update(state, sp.euler_sp_rad, sp.thrust_n, yaw_rate_ff_rad_s, sp.saturation)
        return self._output(state, state.pos_nwu_m, cmd)

    @staticmethod
    def _output(state: VehicleState, pos_sp: Vec3, cmd: Command) -> ControlOutput:
        (x, y, z), (px, py, pz) = state.pos_nwu_m, pos_sp
        (phi, theta, psi), (sphi, stheta, spsi) = state.euler_rad, cmd.euler_sp_rad
        err = (x - px, y - py, z - pz, phi - sphi, theta - stheta, wrap_pi(psi - spsi))
        return ControlOutput(cmd, err, (0.0,) * 6)
