"""PTFSMC, the paper's predefined-time fractional-order sliding mode controller (SPEC §5, paper eq. 19–23, 42–49).

Six channels, each a second-order system ``ÿ = f(y) + b u + d`` with error ``e = y − yd``:

    σ = I^α[Φ_{q,Tc}(e)] + D^(1−α)[γ e + ė]          (= I^α Φ(e) + γ D^(1−α) e + D^(1−α) ė, by linearity)
    u = (1/b) [ ÿd − f(y) − γ ė − Φ_{q,Tc}(e) − I^(1−α)[Φ_{qs,Td}(σ) + h sign σ] ]

Position channels x, y, z (b = 1, f = λ9 ẋ, λ10 ẏ, λ11 ż − g) give the virtual accelerations Ua, Ub, Uc
(``Uc`` includes g). ``thrust_vector.py`` turns them into T, φd, θd with the saturations of SPEC §3; a
second-order command filter (``attitude_reference.py``) gives φd, θd and their first two derivatives; ψd and
its derivatives come from the reference. The attitude channels φ, θ, ψ (``b1 = l/Ixx``, ``b2 = l/Iyy``,
``b3 = 1/Izz``, f with the λ1..λ8 terms and the gyroscopic ``Ω̄``) give the paper's τφ, τθ (thrust differences,
N) and τψ (N m); the command carries physical torques ``(l τφ, l τθ, τψ)`` clamped to what the rotors can
produce at the commanded thrust (``SAT_TORQUE``).

Fractional operators (``quadfo_mav.fractional``): one operator-sum bank (:func:`make_operator_sum`) of
twelve channels, σ for x, y, z, φ, θ, ψ (``I^α`` on Φ(e) plus ``D^(1−α)`` on ``γe + ė``; linearity turns the
paper's ``γ D^(1−α) e + D^(1−α) ė`` into one operator, exactly for these linear schemes), then the six
integrals ``I^(1−α)`` of the reaching term. Each value is ``history + gain·input``: the bank's ``history()``
(fixed by earlier ticks) is read at the start of the tick, the gains are applied in scalar arithmetic as σ and
the reaching term become known, and one ``commit`` feeds all eighteen inputs; with the default ``sumexp``
the two terms of σ share one state (same kernel). Both loops fit in one bank because the attitude references
at a tick are the command filter's state, which depends on the position loop's output of earlier ticks only
(the filter's ``φ̈d``, which does use this tick's output, enters τ_eq, not an operator). The derivative is
Caputo (the operators start from the first sample), so no ``t^(α−1)`` start-up spike reaches σ; σ(0) = 0.

Recorded errors (``ControlOutput.error``) are ``e = y − yd`` as the law uses them: for φ and θ relative to the
filtered references ``Command.euler_sp_rad``, not the raw thrust-vector angles.

Errors entering Φ and the operators are limited to ``±ERROR_LIMIT`` (1e3 m or rad, m/s or rad/s): far beyond any
meaningful flight error, it keeps every value finite for any finite input (and for non-finite ones).
The yaw error is wrapped to [−π, π).

Switching gain ``h``: per channel from the config, or ``auto`` (``switching_gain.py``): ``h_margin`` times the
largest |D^(1−α) d| of the disturbance profile over the scenario, with the controller's own method and step,
optionally leaving ``h_jump_window_s`` out after each jump of the profile; 0 when no profile is given. The
values used are in :attr:`PTFSMC.switching_gain` (x, y, z, φ, θ, ψ).

Nothing here knows about the ground. Resting on it (the plant holds the vehicle level and still) the fractional
integrals would keep integrating the errors they cannot remove (the attitude setpoint walking to the tilt limit,
the torques saturating): the shells stop the controller once the land detector (:mod:`quadfo_mav.land_detector`)
declares the vehicle landed (the simulation resets it and idles the rotors; the offboard client ends the scenario
and lands/disarms).
"""
from __future__ import annotations

import math
from math import copysign
from typing import Any, Mapping

import numpy as np

from ..fractional import make_operator, make_operator_sum
from ..model import Coefficients, VehicleParams
from ..state import SAT_TORQUE, Command, ControlOutput, Reference, VehicleState
from .attitude_reference import CommandFilter
from .switching_gain import Disturbance, fractional_switching_gain
from .thrust_vector import ThrustVectorLimits, thrust_vector_limited, torque_limits

__all__ = ["PTFSMC", "PTFSMCChannel", "ERROR_LIMIT"]

ERROR_LIMIT = 1.0e3
_TWO_PI = 2.0 * math.pi


def fractional_options(gains: Mapping[str, Any], method: str) -> dict[str, Any]:
    """make_operator keyword options for ``method`` from the config's ``fractional_options`` section
    (GL ``memory_s: 0`` means full memory)."""
    opts = dict(gains.get("fractional_options", {}).get(method, {}))
    if method == "gl" and opts.get("memory_s", None) == 0:
        opts["memory_s"] = None
    if method == "oustaloup" and "band_rad_s" in opts:
        opts["band_rad_s"] = tuple(opts["band_rad_s"])
    return opts


def _loop_constants(g: Mapping[str, Any]) -> tuple[float, float, float, float, float, float, float]:
    """(γ, k_c, 1−q, 1+q, k_s, 1−qs, 1+qs) of one loop, k = π/(2 q T)."""
    q, qs = g["q"], g["qs"]
    return (g["gamma"], math.pi / (2.0 * q * g["Tc"]), 1.0 - q, 1.0 + q,
            math.pi / (2.0 * qs * g["Td"]), 1.0 - qs, 1.0 + qs)


class PTFSMCChannel:
    """One PTFSMC channel alone (reference implementation; the six-channel :class:`PTFSMC` inlines it).

    For ``ÿ = f + b u + d``: ``update(e, ė, ÿd − f)`` returns ``(u, σ)`` with
    ``u = (1/b)[ÿd − f − γė − Φ_{q,Tc}(e) − I^(1−α)[Φ_{qs,Td}(σ) + h sign σ]]``. ``loop`` holds
    Tc, Td, gamma, alpha, q, qs (a loop section of ptfsmc.yaml); ``h`` is a number.
    """

    def __init__(self, loop: Mapping[str, Any], dt_s: float, h: float, b: float = 1.0,
                 method: str = "sumexp", **options: Any):
        self.dt_s, self.h, self.b = dt_s, float(h), float(b)
        a = loop["alpha"]
        self._k = _loop_constants(loop)
        self._op1 = make_operator(["I", "D"], [a, 1.0 - a], dt_s, method=method, **options)
        self._op2 = make_operator("I", 1.0 - a, dt_s, method=method, **options)

    def reset(self) -> None:
        self._op1.reset()
        self._op2.reset()

    def update(self, e: float, de: float, ydd_d_minus_f: float) -> tuple[float, float]:
        gam, kc, pc1, pc2, ks, ps1, ps2 = self._k
        a = abs(e)
        f = copysign(kc * (a ** pc1 + a ** pc2), e)
        y = self._op1.step(np.array((f, gam * e + de))).tolist()
        sigma = y[0] + y[1]
        a = abs(sigma)
        w = copysign(ks * (a ** ps1 + a ** ps2) + self.h, sigma) if a > 0.0 else 0.0
        v = self._op2.step(np.array((w,))).tolist()[0]
        return (ydd_d_minus_f - gam * de - f - v) / self.b, sigma


class PTFSMC:
    """The paper's controller; see the module docstring. ``update`` is fixed-step at ``dt_s``."""

    name = "ptfsmc"

    def __init__(self, vehicle: VehicleParams, dt_s: float, gains: Mapping[str, Any],
                 fractional_method: str | None = None, disturbance: Disturbance | None = None,
                 duration_s: float | None = None):
        self.vehicle = vehicle
        self.dt_s = float(dt_s)
        self.gains = gains
        self.preset = gains.get("preset", "")
        self.fractional_method = method = fractional_method or gains["fractional_method"]
        pos, att = gains["position"], gains["attitude"]
        ap, aa = pos["alpha"], att["alpha"]
        dt = self.dt_s
        self.fractional_options = opts = fractional_options(gains, method)
        # inputs: Φc(e) into σ (I^α), γe + ė into σ (D^(1−α)), the reaching term into channels 6..11 (I^(1−α)),
        # each for x, y, z, φ, θ, ψ
        self._ops = make_operator_sum(["I"] * 6 + ["D"] * 6 + ["I"] * 6,
                                      [ap] * 3 + [aa] * 3 + [1.0 - ap] * 3 + [1.0 - aa] * 3 + [1.0 - ap] * 3
                                      + [1.0 - aa] * 3, [0, 1, 2, 3, 4, 5] * 2 + [6, 7, 8, 9, 10, 11],
                                      dt, method=method, **opts)
        self._kp = _loop_constants(pos)
        self._ka = _loop_constants(att)

        hp, ha = pos["h"], att["h"]
        auto = None
        if hp == "auto" or ha == "auto":
            if disturbance is not None and duration_s is not None and duration_s > 0:
                auto = fractional_switching_gain(disturbance, duration_s, dt, ap, aa, method, gains["h_margin"],
                                                 exclude_after_jump_s=(pos["h_jump_window_s"],
                                                                       att["h_jump_window_s"]), options=opts)
            else:
                auto = (0.0,) * 6
        h = (tuple(auto[:3]) if hp == "auto" else tuple(hp)) + (tuple(auto[3:]) if ha == "auto" else tuple(ha))
        self.switching_gain: tuple[float, ...] = h
        """h for x, y, z, φ, θ, ψ (position: m/s² per s^(1−α); attitude: rad/s² per s^(1−α))."""
        self.switching_gain_auto = auto is not None
        self.virtual_acc: tuple[float, float, float] = (0.0, 0.0, 0.0)
        """Ua, Ub, Uc (m/s²) of the last update, before the thrust-vector limits (for logs and tests)."""

        c = Coefficients.of(vehicle)
        self._lam = c.lam
        self._ib = (1.0 / c.b[0], 1.0 / c.b[1], 1.0 / c.b[2])
        self._arm = vehicle.arm_length_m
        self._m, self._g = vehicle.mass_kg, vehicle.gravity_m_s2
        lim = gains["limits"]
        self._tv_limits = ThrustVectorLimits.of(vehicle, lim["uc_min_m_s2"], lim["tilt_max_deg"])
        self._clamp_torque = torque_limits(vehicle)
        flt = gains["attitude_filter"]
        self._filter = CommandFilter(dt, flt["natural_frequency_rad_s"], flt["damping"], 2,
                                     flt["rate_max_rad_s"], flt["acc_max_rad_s2"])
        self.reset()

    def reset(self) -> None:
        """Forget all history: operators, command filter."""
        self._ops.reset()
        self._filter.reset()

    def reset_integrals(self) -> None:
        """Forget the fractional operators' memories only (PX4's ``resetIntegral()``), not the attitude
        command filter: the attitude loop keeps holding the attitude the position loop asks for."""
        self._ops.reset()

    def update(self, state: VehicleState, ref: Reference) -> ControlOutput:
        """One control tick at vehicle time ``state.t_s`` (must advance by ``dt_s`` per call)."""
        L = ERROR_LIMIT
        lam = self._lam
        x, y, z = state.pos_nwu_m
        vx, vy, vz = state.vel_nwu_m_s
        rx, ry, rz = ref.pos_nwu_m
        rvx, rvy, rvz = ref.vel_nwu_m_s
        phi, theta, psi = state.euler_rad
        dphi, dtheta, dpsi = state.euler_rate_rad_s
        psi_d = ref.yaw_rad
        psi_d = psi_d if -L < psi_d < L else 0.0
        # attitude references at this tick (they depend on the position loop's earlier outputs only)
        phi_d, dphi_d, theta_d, dtheta_d = self._filter.peek2(phi if -1.6 < phi < 1.6 else 0.0,
                                                               theta if -1.6 < theta < 1.6 else 0.0)

        # ---- errors (limited to ±L), e = y − yd: x, y, z, φ, θ, ψ
        e0, e1, e2 = x - rx, y - ry, z - rz
        d0, d1, d2 = vx - rvx, vy - rvy, vz - rvz
        e3, e4, e5 = phi - phi_d, theta - theta_d, psi - psi_d
        d3, d4, d5 = dphi - dphi_d, dtheta - dtheta_d, dpsi - ref.yaw_rate_rad_s
        e0 = e0 if -L < e0 < L else (L if e0 > 0.0 else -L)
        e1 = e1 if -L < e1 < L else (L if e1 > 0.0 else -L)
        e2 = e2 if -L < e2 < L else (L if e2 > 0.0 else -L)
        e3 = e3 if -L < e3 < L else (L if e3 > 0.0 else -L)
        e4 = e4 if -L < e4 < L else (L if e4 > 0.0 else -L)
        e5 = (e5 + math.pi) % _TWO_PI - math.pi if -L < e5 < L else 0.0
        d0 = d0 if -L < d0 < L else (L if d0 > 0.0 else -L)
        d1 = d1 if -L < d1 < L else (L if d1 > 0.0 else -L)
        d2 = d2 if -L < d2 < L else (L if d2 > 0.0 else -L)
        d3 = d3 if -L < d3 < L else (L if d3 > 0.0 else -L)
        d4 = d4 if -L < d4 < L else (L if d4 > 0.0 else -L)
        d5 = d5 if -L < d5 < L else (L if d5 > 0.0 else -L)

        # ---- σ = I^α[Φc(e)] + D^(1−α)[γ e + ė], both loops: history + gain · input
        ops = self._ops
        hs = ops.history().tolist()
        k = ops.gain
        gp, kcp, p1p, p2p, ksp, s1p, s2p = self._kp
        ga, kca, p1a, p2a, ksa, s1a, s2a = self._ka
        a = abs(e0)
        f0 = copysign(kcp * (a ** p1p + a ** p2p), e0)
        a = abs(e1)
        f1 = copysign(kcp * (a ** p1p + a ** p2p), e1)
        a = abs(e2)
        f2 = copysign(kcp * (a ** p1p + a ** p2p), e2)
        a = abs(e3)
        f3 = copysign(kca * (a ** p1a + a ** p2a), e3)
        a = abs(e4)
        f4 = copysign(kca * (a ** p1a + a ** p2a), e4)
        a = abs(e5)
        f5 = copysign(kca * (a ** p1a + a ** p2a), e5)
        g0, g1, g2, g3, g4, g5 = gp * e0 + d0, gp * e1 + d1, gp * e2 + d2, ga * e3 + d3, ga * e4 + d4, ga * e5 + d5
        s0 = hs[0] + k[0] * f0 + k[6] * g0
        s1 = hs[1] + k[1] * f1 + k[7] * g1
        s2 = hs[2] + k[2] * f2 + k[8] * g2
        s3 = hs[3] + k[3] * f3 + k[9] * g3
        s4 = hs[4] + k[4] * f4 + k[10] * g4
        s5 = hs[5] + k[5] * f5 + k[11] * g5

        # ---- I^(1−α)[Φs(σ) + h sign σ], both loops; then the tick's inputs are all known: commit them
        h = self.switching_gain
        a = abs(s0)
        w0 = copysign(ksp * (a ** s1p + a ** s2p) + h[0], s0) if a > 0.0 else 0.0
        a = abs(s1)
        w1 = copysign(ksp * (a ** s1p + a ** s2p) + h[1], s1) if a > 0.0 else 0.0
        a = abs(s2)
        w2 = copysign(ksp * (a ** s1p + a ** s2p) + h[2], s2) if a > 0.0 else 0.0
        a = abs(s3)
        w3 = copysign(ksa * (a ** s1a + a ** s2a) + h[3], s3) if a > 0.0 else 0.0
        a = abs(s4)
        w4 = copysign(ksa * (a ** s1a + a ** s2a) + h[4], s4) if a > 0.0 else 0.0
        a = abs(s5)
        w5 = copysign(ksa * (a ** s1a + a ** s2a) + h[5], s5) if a > 0.0 else 0.0
        v0 = hs[6] + k[12] * w0
        v1 = hs[7] + k[13] * w1
        v2 = hs[8] + k[14] * w2
        v3 = hs[9] + k[15] * w3
        v4 = hs[10] + k[16] * w4
        v5 = hs[11] + k[17] * w5
        ops.commit((f0, f1, f2, f3, f4, f5, g0, g1, g2, g3, g4, g5, w0, w1, w2, w3, w4, w5))

        # ---- position law: Ua, Ub, Uc (b = 1, Uc includes g)
        rax, ray, raz = ref.acc_nwu_m_s2
        vx = vx if -L < vx < L else (L if vx > 0.0 else -L)
        vy = vy if -L < vy < L else (L if vy > 0.0 else -L)
        vz = vz if -L < vz < L else (L if vz > 0.0 else -L)
        rax = rax if -L < rax < L else (L if rax > 0.0 else -L)
        ray = ray if -L < ray < L else (L if ray > 0.0 else -L)
        raz = raz if -L < raz < L else (L if raz > 0.0 else -L)
        ua = rax - lam[8] * vx - gp * d0 - f0 - v0
        ub = ray - lam[9] * vy - gp * d1 - f1 - v1
        uc = raz + self._g - lam[10] * vz - gp * d2 - f2 - v2
        self.virtual_acc = (ua, ub, uc)
        thrust, phi_raw, theta_raw, flags, _, _, _ = thrust_vector_limited(ua, ub, uc, psi_d, self._m,
                                                                           self._tv_limits)
        ddphi_d, ddtheta_d = self._filter.advance2(phi_raw, theta_raw)

        # ---- attitude law: τφ, τθ (N, thrust differences), τψ (N m)
        om = state.rotor_residual_rad_s
        om = om if -1e5 < om < 1e5 else 0.0
        dp = dphi if -L < dphi < L else (L if dphi > 0.0 else -L)
        dt_ = dtheta if -L < dtheta < L else (L if dtheta > 0.0 else -L)
        dy_ = dpsi if -L < dpsi < L else (L if dpsi > 0.0 else -L)
        ydd = ref.yaw_acc_rad_s2
        ydd = ydd if -L < ydd < L else (L if ydd > 0.0 else -L)
        ib = self._ib
        tau_phi = ib[0] * (ddphi_d - lam[0] * dt_ * dy_ - lam[1] * om * dt_ - lam[2] * dp * dp - ga * d3 - f3 - v3)
        tau_theta = ib[1] * (ddtheta_d - lam[3] * dp * dy_ - lam[4] * om * dp - lam[5] * dt_ * dt_ - ga * d4 - f4 - v4)
        tau_psi = ib[2] * (ydd - lam[6] * dp * dt_ - lam[7] * dy_ * dy_ - ga * d5 - f5 - v5)
        arm = self._arm
        tx, ty, tz, sat = self._clamp_torque(thrust, arm * tau_phi, arm * tau_theta, tau_psi)
        if sat:
            flags |= SAT_TORQUE
        cmd = Command(state.t_s, thrust, (tx, ty, tz), (phi_d, theta_d, psi_d),
                      (dphi_d, dtheta_d, ref.yaw_rate_rad_s), flags)
        return ControlOutput(cmd, (e0, e1, e2, e3, e4, e5), (s0, s1, s2, s3, s4, s5))
