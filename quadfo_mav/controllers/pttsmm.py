"""PTTSMM, the paper's comparator (SPEC §6): integer-order predefined-time terminal sliding mode.

Reference [6] of the paper is not recoverable verbatim; this is the law SPEC §6 states. Per channel
``ÿ = f(y) + b u + d``, ``e = y − yd``:

    s = ė + Φ_{q,Tc}(e)
    u = (1/b) [ ÿd − f(y) − Φ'_{q,Tc}(e) ė − Φ_{qs,Td}(s) − k sign s ]

so that ``ṡ = −Φ_{qs,Td}(s) − k sign s + d``: with ``k ≥ sup|d|`` s reaches 0 before ``Td``, and then
``ė = −Φ_{q,Tc}(e)`` brings e to 0 before ``Tc`` (predefined time ``Td + Tc`` in all).

``Φ'`` is unbounded at e = 0 (it grows like |e|^(−q)); the manifold uses the C¹ regularisation of
:mod:`.predefined` with half-width ``eps`` (per loop in the config): Φ unchanged for |e| ≥ eps, the odd cubic
matching it inside, and ``Φ'`` its exact (bounded) derivative, so ``ṡ`` is as above with no mismatch term.
Inside |e| < eps the error decays exponentially instead of in finite time.

Structure, saturations, command filter and torque output are as in PTFSMC (:mod:`.ptfsmc`): position
channels give Ua, Ub, Uc (Uc includes g), :mod:`.thrust_vector` gives T, φd, θd, the command filter gives
their derivatives, the attitude channels give τφ, τθ (N, multiplied by the arm length into N m) and τψ.
``sign_boundary`` (per loop, in the unit of s: m/s or rad/s; 0 = the law as written): ``k sign s`` becomes
``k sat(s / sign_boundary)``, the classic boundary layer. The pure relay limit-cycles behind a slow inner loop
(an autopilot's attitude loop, ``--output attitude``); inside the layer the reaching is no longer finite-time
and a disturbance leaves an error of about ``sign_boundary · |d| / k`` in s.
``k: auto`` is ``k_margin · max|d|`` of the disturbance profile over the scenario (:mod:`.switching_gain`), 0
without a profile, plus, for x, y, z, the position loop's ``k_unmodelled_m_s2``: a declared bound (m/s²) of the
constant disturbances the profile does not model. SPEC's condition is ``k ≥ sup|d|`` of the whole disturbance;
behind a real autopilot that includes its estimator's tilt bias and its hover-thrust error, which this law
(no integral action) can reject only with k: with the profile's bound alone ``Φs(s)`` takes the excess
``d − k``, at a steady error (pttsmm.yaml's ``attitude_output.autopilot`` gives the measured values; a real
autopilot only). A numeric ``k`` is the whole gain (nothing is added). The values used are
:attr:`PTTSMM.switching_gain` (:func:`switching_gains`).
"""
from __future__ import annotations

import math
from typing import Any, Mapping

from ..model import Coefficients, VehicleParams
from ..state import SAT_TORQUE, Command, ControlOutput, Reference, VehicleState
from .attitude_reference import CommandFilter
from .predefined import cubic_coefficients
from .ptfsmc import ERROR_LIMIT
from .switching_gain import Disturbance, switching_gain_sup
from .thrust_vector import ThrustVectorLimits, thrust_vector, torque_limits

__all__ = ["PTTSMM", "PTTSMMChannel", "switching_gains"]

_TWO_PI = 2.0 * math.pi


class _Law:
    """One loop's constants and the scalar law (three channels share them)."""

    __slots__ = ("q", "kc", "p1", "p2", "dp1", "dp2", "eps", "ca", "cc", "ks", "ps1", "ps2", "ib")

    def __init__(self, g: Mapping[str, Any]):
        q, qs, eps = g["q"], g["qs"], g["eps"]
        self.q = q
        self.kc = math.pi / (2.0 * q * g["Tc"])
        self.p1, self.p2 = 1.0 - q, 1.0 + q
        self.dp1, self.dp2 = self.kc * (1.0 - q), self.kc * (1.0 + q)
        self.eps = eps
        self.ca, self.cc = cubic_coefficients(q, g["Tc"], eps)
        self.ks = math.pi / (2.0 * qs * g["Td"])
        self.ps1, self.ps2 = 1.0 - qs, 1.0 + qs
        b = g.get("sign_boundary", 0.0)
        self.ib = 1.0 / b if b > 0.0 else math.inf

    def terms(self, e: float, de: float, k: float) -> tuple[float, float]:
        """(s, Φ'(e)·ė + Φs(s) + k sign s) for one channel."""
        a = e if e >= 0.0 else -e
        if a < self.eps:
            f = e * (self.ca + self.cc * e * e)
            df = self.ca + 3.0 * self.cc * e * e
        else:
            f = math.copysign(self.kc * (a ** self.p1 + a ** self.p2), e)
            aq = a ** self.q  # Φ' = k((1 − q)|e|^(−q) + (1 + q)|e|^q)
            df = self.dp1 / aq + self.dp2 * aq
        s = de + f
        b = s if s >= 0.0 else -s
        if b > 0.0:  # k sign s, or k sat(s / boundary) inside a boundary layer
            kb = b * self.ib
            r = math.copysign(self.ks * (b ** self.ps1 + b ** self.ps2) + (k if kb >= 1.0 else k * kb), s)
        else:
            r = 0.0
        return s, df * de + r


def switching_gains(gains: Mapping[str, Any], profile_bound: tuple[float, ...]) -> tuple[float, ...]:
    """k for x, y, z (m/s²), φ, θ, ψ (rad/s²) from PTTSMM ``gains`` and ``profile_bound``, the six channels'
    ``k_margin · max|d|`` of the disturbance profile (zeros without one): a loop's numeric ``k`` as given; ``auto``
    the profile's bound, plus ``position.k_unmodelled_m_s2`` for x, y, z (module docstring)."""
    pos, att = gains["position"], gains["attitude"]
    if pos["k"] == "auto":
        kp = tuple(float(b + u) for b, u in zip(profile_bound[:3], pos["k_unmodelled_m_s2"]))
    else:
        kp = tuple(float(v) for v in pos["k"])
    ka = tuple(float(v) for v in (profile_bound[3:] if att["k"] == "auto" else att["k"]))
    return kp + ka


class PTTSMMChannel:
    """One PTTSMM channel alone: ``update(e, ė, ÿd − f) -> (u, s)`` for ``ÿ = f + b u + d`` (reference for tests).

    ``loop`` holds Tc, Td, q, qs, eps (a loop section of pttsmm.yaml); ``k`` is the switching gain.
    """

    def __init__(self, loop: Mapping[str, Any], k: float, b: float = 1.0):
        self._law, self.k, self.b = _Law(loop), float(k), float(b)

    def reset(self) -> None:
        pass

    def update(self, e: float, de: float, ydd_d_minus_f: float) -> tuple[float, float]:
        s, w = self._law.terms(e, de, self.k)
        return (ydd_d_minus_f - w) / self.b, s


class PTTSMM:
    """The comparator of SPEC §6; same interface as :class:`~quadfo_mav.controllers.ptfsmc.PTFSMC`."""

    name = "pttsmm"

    def __init__(self, vehicle: VehicleParams, dt_s: float, gains: Mapping[str, Any],
                 disturbance: Disturbance | None = None, duration_s: float | None = None):
        self.vehicle, self.dt_s, self.gains = vehicle, float(dt_s), gains
        pos, att = gains["position"], gains["attitude"]
        self._lp, self._la = _Law(pos), _Law(att)
        bound = (0.0,) * 6
        if ((pos["k"] == "auto" or att["k"] == "auto") and disturbance is not None
                and duration_s is not None and duration_s > 0):
            bound = switching_gain_sup(disturbance, duration_s, self.dt_s, gains["k_margin"])
        self.switching_gain: tuple[float, ...] = switching_gains(gains, bound)
        """k for x, y, z (m/s²), φ, θ, ψ (rad/s²)."""
        c = Coefficients.of(vehicle)
        self._lam = c.lam
        self._ib = (1.0 / c.b[0], 1.0 / c.b[1], 1.0 / c.b[2])
        self._arm, self._m, self._g = vehicle.arm_length_m, vehicle.mass_kg, vehicle.gravity_m_s2
        lim = gains["limits"]
        self._tv_limits = ThrustVectorLimits.of(vehicle, lim["uc_min_m_s2"], lim["tilt_max_deg"])
        self._clamp_torque = torque_limits(vehicle)
        flt = gains["attitude_filter"]
        self._filter = CommandFilter(self.dt_s, flt["natural_frequency_rad_s"], flt["damping"], 2,
                                     flt["rate_max_rad_s"], flt["acc_max_rad_s2"])

    def reset(self) -> None:
        self._filter.reset()

    def reset_integrals(self) -> None:
        """No integral or fractional state to hold (the command filter is the attitude reference, kept)."""

    def update(self, state: VehicleState, ref: Reference) -> ControlOutput:
        L = ERROR_LIMIT
        lam, k = self._lam, self.switching_gain

        def clip(v: float) -> float:
            return v if -L < v < L else (L if v > 0.0 else -L)

        x, y, z = state.pos_nwu_m
        vx, vy, vz = state.vel_nwu_m_s
        rx, ry, rz = ref.pos_nwu_m
        rvx, rvy, rvz = ref.vel_nwu_m_s
        rax, ray, raz = ref.acc_nwu_m_s2
        lp = self._lp
        e0, e1, e2 = clip(x - rx), clip(y - ry), clip(z - rz)
        s0, w0 = lp.terms(e0, clip(vx - rvx), k[0])
        s1, w1 = lp.terms(e1, clip(vy - rvy), k[1])
        s2, w2 = lp.terms(e2, clip(vz - rvz), k[2])
        ua = clip(rax) - lam[8] * clip(vx) - w0
        ub = clip(ray) - lam[9] * clip(vy) - w1
        uc = clip(raz) + self._g - lam[10] * clip(vz) - w2
        psi_d = ref.yaw_rad
        psi_d = psi_d if -L < psi_d < L else 0.0
        thrust, phi_raw, theta_raw, flags = thrust_vector(ua, ub, uc, psi_d, self._m, self._tv_limits)
        phi, theta, psi = state.euler_rad
        phi_d, dphi_d, theta_d, dtheta_d = self._filter.peek2(phi if -1.6 < phi < 1.6 else 0.0,
                                                               theta if -1.6 < theta < 1.6 else 0.0)
        ddphi_d, ddtheta_d = self._filter.advance2(phi_raw, theta_raw)

        dp, dt_, dy_ = (clip(v) for v in state.euler_rate_rad_s)
        la = self._la
        e3, e4 = clip(phi - phi_d), clip(theta - theta_d)
        e5 = psi - psi_d
        e5 = (e5 + math.pi) % _TWO_PI - math.pi if -L < e5 < L else 0.0
        s3, w3 = la.terms(e3, clip(dp - dphi_d), k[3])
        s4, w4 = la.terms(e4, clip(dt_ - dtheta_d), k[4])
        s5, w5 = la.terms(e5, clip(dy_ - ref.yaw_rate_rad_s), k[5])
        om = state.rotor_residual_rad_s
        om = om if -1e5 < om < 1e5 else 0.0
        ib = self._ib
        tau_phi = ib[0] * (ddphi_d - lam[0] * dt_ * dy_ - lam[1] * om * dt_ - lam[2] * dp * dp - w3)
        tau_theta = ib[1] * (ddtheta_d - lam[3] * dp * dy_ - lam[4] * om * dp - lam[5] * dt_ * dt_ - w4)
        tau_psi = ib[2] * (clip(ref.yaw_acc_rad_s2) - lam[6] * dp * dt_ - lam[7] * dy_ * dy_ - w5)
        arm = self._arm
        tx, ty, tz, sat = self._clamp_torque(thrust, arm * tau_phi, arm * tau_theta, tau_psi)
        if sat:
            flags |= SAT_TORQUE
        cmd = Command(state.t_s, thrust, (tx, ty, tz), (phi_d, theta_d, psi_d),
                      (dphi_d, dtheta_d, ref.yaw_rate_rad_s), flags)
        return ControlOutput(cmd, (e0, e1, e2, e3, e4, e5), (s0, s1, s2, s3, s4, s5))
