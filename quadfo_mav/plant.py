"""The rigid-body quadrotor of SPEC §2 with rotor dynamics and ground contact, stepped by fixed-step RK4.

Pure: a plant state is a plain tuple of 16 floats, ``y1..y12`` of the paper (φ, φ̇, θ, θ̇, ψ, ψ̇, x, ẋ,
y, ẏ, z, ż in NWU/FLU) followed by the four rotor speeds Ω1..Ω4 (rad/s). Plain floats, not numpy: for a
state this small, numpy's per-call overhead would dominate.

Rotor speeds follow their commands through a first-order lag, integrated exactly; the wrench they
produce enters RK4 at the stage times. The ground is the plane z = 0: the vehicle cannot go below it,
and while its thrust cannot lift it the vehicle rests level, without sliding or spinning.
"""
from __future__ import annotations

import math
from typing import Callable, Sequence

from .model import Coefficients, VehicleParams
from .state import Vec3, VehicleState

PlantState = tuple[float, ...]
Disturbance = tuple[float, float, float, float, float, float]
"""Additive accelerations (dx, dy, dz in m/s², NWU; dφ, dθ, dψ in rad/s²), SPEC §7."""
NO_DISTURBANCE: Disturbance = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
Inputs = tuple[float, float, float, float, float, float]
"""What the rotors do to the dynamics: (T/m, τφ/Ixx, τθ/Iyy, τψ/Izz, λ2·Ω̄, λ5·Ω̄), τ the physical torques."""


def _dynamics(p: VehicleParams, c: Coefficients) -> tuple[Callable[..., Inputs], Callable[..., Inputs],
                                                           Callable[..., tuple[float, ...]], Callable[..., float]]:
    """The model as functions with the vehicle's constants bound once (an RK4 step evaluates the rotor
    inputs 3 times and the stage 4 times):

    - ``wrench_inputs(thrust, torque, residual)``: the :data:`Inputs` of a wrench and residual Ω̄;
    - ``rotor_inputs(w1, w2, w3, w4)``: those of rotor speeds, ``wrench_inputs(*mix(p, w))`` with
      :func:`quadfo_mav.model.mix` inlined (the same expressions);
    - ``stage(y, k, h, u, d)``: dy/dt of the 12 rigid-body states (paper eq. 9 and 14) at the RK4 stage
      state y + h·k under inputs ``u`` and disturbance ``d`` (positions do not enter the dynamics);
    - ``lift(y, u, d)``: the z row of ``stage(y, y, 0.0, u, d)`` alone, for the ground check (same
      expressions, so the same value and the same NaN for a non-finite state).
    """
    l1, l2, l3, l4, l5, l6, l7, l8, l9, l10, l11 = c.lam
    ixx, iyy, izz = p.inertia_kg_m2
    iixx, iiyy, iizz, im, g = 1.0 / ixx, 1.0 / iyy, 1.0 / izz, 1.0 / p.mass_kg, p.gravity_m_s2
    b, lb, cd = p.thrust_coeff_n_s2, p.arm_length_m * p.thrust_coeff_n_s2, p.drag_torque_coeff_n_m_s2
    sin, cos = math.sin, math.cos

    def wrench_inputs(thrust: float, torque: Vec3, residual: float) -> Inputs:
        return thrust * im, torque[0] * iixx, torque[1] * iiyy, torque[2] * iizz, l2 * residual, l5 * residual

    def rotor_inputs(w1: float, w2: float, w3: float, w4: float) -> Inputs:
        s1, s2, s3, s4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
        residual = w1 - w2 + w3 - w4
        return (b * (s1 + s2 + s3 + s4) * im, lb * (s1 - s3) * iixx, lb * (s2 - s4) * iiyy,
                cd * (s1 - s2 + s3 - s4) * iizz, l2 * residual, l5 * residual)

    def stage(y: Sequence[float], k: Sequence[float], h: float, u: Inputs, d: Disturbance) -> tuple[float, ...]:
        tm, u_phi, u_th, u_psi, gyro_phi, gyro_th = u
        phi, dphi, th, dth = y[0] + h * k[0], y[1] + h * k[1], y[2] + h * k[2], y[3] + h * k[3]
        psi, dpsi = y[4] + h * k[4], y[5] + h * k[5]
        vx, vy, vz = y[7] + h * k[7], y[9] + h * k[9], y[11] + h * k[11]
        sphi, cphi, sth, cth, spsi, cpsi = sin(phi), cos(phi), sin(th), cos(th), sin(psi), cos(psi)
        return (
            dphi, l1 * dth * dpsi + gyro_phi * dth + l3 * dphi * dphi + u_phi + d[3],
            dth, l4 * dphi * dpsi + gyro_th * dphi + l6 * dth * dth + u_th + d[4],
            dpsi, l7 * dphi * dth + l8 * dpsi * dpsi + u_psi + d[5],
            vx, l9 * vx + tm * (cphi * sth * cpsi + sphi * spsi) + d[0],
            vy, l10 * vy + tm * (cphi * sth * spsi - sphi * cpsi) + d[1],
            vz, l11 * vz + tm * cphi * cth - g + d[2],
        )

    def lift(y: Sequence[float], u: Inputs, d: Disturbance) -> float:
        phi, th, vz = y[0] + 0.0 * y[0], y[2] + 0.0 * y[2], y[11] + 0.0 * y[11]
        return l11 * vz + u[0] * cos(phi) * cos(th) - g + d[2]

    return wrench_inputs, rotor_inputs, stage, lift


class Plant:
    """The vehicle model of SPEC §2 for one :class:`VehicleParams`."""

    def __init__(self, params: VehicleParams):
        self.params = params
        self.coefficients = Coefficients.of(params)
        self._wrench_inputs, self._rotor_inputs, self._stage, self._lift = _dynamics(params, self.coefficients)
        self._rotor_range = (params.rotor_speed_min_rad_s, params.rotor_speed_max_rad_s)
        self._lag_dt = self._lag = 0.0

    def initial_state(self, pos_nwu_m: Vec3 = (0.0, 0.0, 0.0), yaw_rad: float = 0.0,
                      rotor_speed_rad_s: float | None = None) -> PlantState:
        """At rest at ``pos_nwu_m``, level, rotors at ``rotor_speed_rad_s`` (default: the minimum)."""
        w = self.params.rotor_speed_min_rad_s if rotor_speed_rad_s is None else rotor_speed_rad_s
        x, y, z = pos_nwu_m
        return (0.0, 0.0, 0.0, 0.0, yaw_rad, 0.0, x, 0.0, y, 0.0, max(z, 0.0), 0.0, w, w, w, w)

    def derivative(self, y: Sequence[float], thrust_n: float, torque_flu_nm: Vec3, residual_rad_s: float,
                   d: Disturbance) -> tuple[float, ...]:
        """dy/dt of the 12 rigid-body states (paper eq. 9 and 14) for a given wrench, without ground."""
        return self._stage(y, y, 0.0, self._wrench_inputs(thrust_n, torque_flu_nm, residual_rad_s), d)

    def step(self, x: PlantState, omega_cmd_rad_s: Sequence[float], d: Disturbance, dt: float) -> PlantState:
        """The state ``dt`` seconds later, with rotor speed commands held over the step.

        Commands are clamped to the rotors' range; a non-finite command raises ValueError (callers
        must reject such setpoints before they reach the physics).
        """
        lo, hi = self._rotor_range
        c1, c2, c3, c4 = omega_cmd_rad_s
        if not (math.isfinite(c1) and math.isfinite(c2) and math.isfinite(c3) and math.isfinite(c4)):
            raise ValueError(f"rotor speed command {tuple(omega_cmd_rad_s)} is not finite")
        c1 = lo if c1 < lo else hi if c1 > hi else c1
        c2 = lo if c2 < lo else hi if c2 > hi else c2
        c3 = lo if c3 < lo else hi if c3 > hi else c3
        c4 = lo if c4 < lo else hi if c4 > hi else c4
        if dt != self._lag_dt:
            self._lag_dt, self._lag = dt, math.exp(-0.5 * dt / self.params.motor_time_constant_s)
        a = self._lag
        aa = a * a
        # rotor speeds at the stage times t, t + dt/2, t + dt: the first-order lag towards c, exactly
        e1, e2, e3, e4 = x[12] - c1, x[13] - c2, x[14] - c3, x[15] - c4
        w1 = (c1 + e1 * aa, c2 + e2 * aa, c3 + e3 * aa, c4 + e4 * aa)
        inputs, f = self._rotor_inputs, self._stage
        u0 = inputs(x[12], x[13], x[14], x[15])
        uh = inputs(c1 + e1 * a, c2 + e2 * a, c3 + e3 * a, c4 + e4 * a)
        u1 = inputs(*w1)

        k1 = f(x, x, 0.0, u0, d)
        k2 = f(x, k1, 0.5 * dt, uh, d)
        k3 = f(x, k2, 0.5 * dt, uh, d)
        k4 = f(x, k3, dt, u1, d)
        s = dt / 6.0
        y = [x[i] + s * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]) for i in range(12)]

        if y[10] <= 0.0:
            y[10] = 0.0
            if y[11] < 0.0:
                y[11] = 0.0
            if self._lift(y, u1, d) <= 0.0:  # resting on the ground: it holds the vehicle level and still
                y[0] = y[1] = y[2] = y[3] = y[5] = y[7] = y[9] = y[11] = 0.0
                if x[10] <= 0.0 and x[11] <= 0.0:  # was resting already: no creep either
                    y[4], y[6], y[8] = x[4], x[6], x[8]
        return (*y, *w1)

    def on_ground(self, x: PlantState) -> bool:
        return x[10] <= 0.0 and x[11] <= 0.0

    def to_vehicle_state(self, t_s: float, x: PlantState) -> VehicleState:
        """What a perfect sensor suite would report: the controller's view of a plant state."""
        return VehicleState(
            t_s=t_s,
            pos_nwu_m=(x[6], x[8], x[10]),
            vel_nwu_m_s=(x[7], x[9], x[11]),
            euler_rad=(x[0], x[2], x[4]),
            euler_rate_rad_s=(x[1], x[3], x[5]),
            rotor_residual_rad_s=x[12] - x[13] + x[14] - x[15],
        )
