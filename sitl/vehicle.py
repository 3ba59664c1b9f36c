"""The simulated vehicle: the core plant (``quadfo_mav.plant``) stepped at 1 kHz, with disturbances,
seeded sensor noise on what is published, a battery, and guards so that the physics never blows up.

Time is an integer number of microseconds (``t_us``) so that runs repeat bit for bit.

Guards: rotor commands that are not finite never reach the plant (the previous command is held and
``counters['nonfinite_command']`` counts it); a plant state that is not finite after a step (it should never
happen) or beyond any physical value (|x| ≥ 1e6 in SI units: a tumbling vehicle whose rates would overflow
the float32 fields of its telemetry) is replaced by the previous one at rest and counted ``physics_guard``. The plant's ground contact
keeps the vehicle at or above z = 0.

Disturbances come from a block function (``Scenario.disturbance_array``: times in s → an (N, 6) array),
evaluated :data:`DIST_BLOCK` physics steps at a time rather than once per step: the per-sample evaluation
cost 40 % of a plant step. The values are the same floats as ``Scenario.disturbance(t)`` at each step's
time (tested). A block that raises, has the wrong shape or holds non-finite values gives no disturbance
(for those steps) and counts ``disturbance_error`` once per step affected.
"""

from __future__ import annotations

import math
import random
from collections import Counter
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from quadfo_mav import frames
from quadfo_mav.model import VehicleParams, mix
from quadfo_mav.plant import NO_DISTURBANCE, Plant
from quadfo_mav.state import VehicleState

DT_US = 1000  # physics step: 1 ms
DT_S = DT_US * 1e-6

DisturbanceBlockFn = Callable[[np.ndarray], np.ndarray]
DIST_BLOCK = 1000  # disturbance samples evaluated at once (1 s of physics steps)


@dataclass(frozen=True)
class Noise:
    """1-sigma noise of the published state (0: exact)."""

    pos_m: float = 0.0
    vel_m_s: float = 0.0
    att_rad: float = 0.0
    gyro_rad_s: float = 0.0

    @property
    def any(self) -> bool:
        return bool(self.pos_m or self.vel_m_s or self.att_rad or self.gyro_rad_s)


class Published:
    """What the vehicle's estimator publishes at ``t_us`` (MAVLink frames: NED/FRD), possibly noisy.

    ``pos_ned``, ``vel_ned``, ``euler_ned``, ``rates_frd`` are given (every lockstep frame sends them);
    ``q_ned``, ``accel_frd`` (specific force, m/s²) and ``state`` (the same in the paper frame: the sign flips
    undone, which gives back the very floats) are computed on first use. The noise is drawn once, before
    construction, so what is drawn never depends on what is read.
    """

    __slots__ = ("t_us", "pos_ned", "vel_ned", "euler_ned", "rates_frd", "_x", "_x_prev", "_gz", "_q", "_acc",
                 "_state")

    def __init__(self, t_us, pos_ned, vel_ned, euler_ned, rates_frd, x, x_prev, gz):
        self.t_us = t_us
        self.pos_ned, self.vel_ned, self.euler_ned, self.rates_frd = pos_ned, vel_ned, euler_ned, rates_frd
        self._x, self._x_prev, self._gz = x, x_prev, gz  # for the specific force and the rotor residual, on first use
        self._q = self._acc = self._state = None

    @property
    def q_ned(self):
        if self._q is None:
            self._q = frames.quat_nwu_to_ned(frames.euler_to_quat(frames.euler_ned_to_nwu(self.euler_ned)))
        return self._q

    @property
    def accel_frd(self):
        if self._acc is None:
            x, x0 = self._x, self._x_prev  # world acceleration: finite difference of the last step's velocity
            f_world = ((x[7] - x0[7]) / DT_S, (x[9] - x0[9]) / DT_S, (x[11] - x0[11]) / DT_S + self._gz)
            q_nwu = frames.quat_ned_to_nwu(self.q_ned)
            self._acc = frames.flu_to_frd(frames.rotate_world_to_body(q_nwu, f_world))
        return self._acc

    @property
    def state(self) -> VehicleState:
        if self._state is None:
            x = self._x
            self._state = frames.state_from_ned(self.t_us * 1e-6, self.pos_ned, self.vel_ned, self.euler_ned,
                                                self.rates_frd, x[12] - x[13] + x[14] - x[15])
        return self._state


_UNCACHED = object()  # a disturbance time outside the cached block

_STATE_LIMIT = 1e6
"""Bound of every plant state value (rad, rad/s, m, m/s, rotor rad/s) that the guard accepts."""


class SimVehicle:
    def __init__(self, params: VehicleParams, *, seed: int = 0, noise: Noise = Noise(),
                 disturbance: Optional[DisturbanceBlockFn] = None, dist_scale: float = 1.0,
                 sensing=None) -> None:
        self.params = params
        self.plant = Plant(params)
        self.x = self.plant.initial_state()
        self.t_us = 0
        self.noise = noise  # (property: also sets _noisy)
        self.rng = random.Random(seed)
        self.disturbance = disturbance
        self.dist_scale = dist_scale
        self.dist_t0_us: Optional[int] = None  # disturbance time origin (None: inactive)
        self._dist_rows: dict = {}  # disturbance time (µs since dist_t0_us) → scaled row (None: unusable)
        self._dist_rows_scale = 1.0  # the dist_scale _dist_rows were scaled by
        self.omega_cmd = (0.0, 0.0, 0.0, 0.0)
        self.counters: Counter = Counter()
        self._pub: Optional[Published] = None
        self._x_prev = self.x
        # battery (PX4 SITL model: linear drain while armed, floored at SIM_BAT_MIN_PCT)
        self.battery_remaining = 1.0
        self.battery_drain_s = 60.0
        self.battery_min = 0.5
        self.armed = False
        self.sensing = sensing
        """A :class:`quadfo_mav.sensing.regime.SensedState` (``mocap`` or ``gps`` profile), or None: the true state is published."""
        if sensing is not None:  # powered and at rest before the clock starts, as simulate() does
            sensing.preroll(self.x)
            sensing.update(self.t_us, self.x)

    # ------------------------------------------------------------------ configuration
    def set_params(self, params: VehicleParams) -> None:
        """Change the true vehicle at once, keeping the state."""
        self.params = params
        self.plant = Plant(params)
        self._pub = None

    @property
    def noise(self) -> Noise:
        return self._noise

    @noise.setter
    def noise(self, noise: Noise) -> None:
        """A new noise (SIM_*_NOISE changed): whether there is any is known once, not asked every publication."""
        self._noise, self._noisy = noise, noise.any
        self._pub = None

    def start_disturbance(self) -> None:
        if self.dist_t0_us is None:
            self.dist_t0_us = self.t_us

    # ------------------------------------------------------------------ physics
    @property
    def t_s(self) -> float:
        return self.t_us * 1e-6

    def current_disturbance(self) -> tuple:
        if self.disturbance is None or self.dist_t0_us is None or self.dist_scale == 0.0:
            return NO_DISTURBANCE
        rel_us = self.t_us - self.dist_t0_us
        d = self._dist_rows.get(rel_us, _UNCACHED)
        if d is _UNCACHED or self._dist_rows_scale != self.dist_scale:
            d = self._dist_block(rel_us).get(rel_us)
        if d is None:
            self.counters["disturbance_error"] += 1
            return NO_DISTURBANCE
        return d

    def _dist_block(self, rel_us: int) -> dict:
        """Evaluate and cache the scaled disturbance of the DIST_BLOCK steps from ``rel_us`` on, by disturbance
        time (µs; one lookup per step), None for a non-finite row ({} if the block function failed: nothing
        cached, the next step tries again)."""
        s = self.dist_scale
        t_s = (rel_us + DT_US * np.arange(DIST_BLOCK, dtype=np.int64)) * 1e-6  # = (rel_us + k DT_US) * 1e-6
        try:
            d = np.asarray(self.disturbance(t_s), dtype=float)
        except Exception:
            return {}
        if d.shape != (DIST_BLOCK, 6):
            return {}
        d = d * s
        ok = np.isfinite(d).all(axis=1).tolist()
        rows = zip(*d.T.tolist())
        if not all(ok):
            rows = (r if good else None for r, good in zip(rows, ok))
        self._dist_rows = dict(zip(range(rel_us, rel_us + DIST_BLOCK * DT_US, DT_US), rows))
        self._dist_rows_scale = s
        return self._dist_rows

    def step(self, omega_cmd: tuple) -> None:
        """Advance one 1 ms physics step with the rotor speed commands (rad/s, rotors 1..4)."""
        if omega_cmd is not self.omega_cmd:  # the command held since the last step was checked then
            w1, w2, w3, w4 = omega_cmd
            if math.isfinite(w1 + w2 + w3 + w4):
                self.omega_cmd = omega_cmd
            else:
                self.counters["nonfinite_command"] += 1
        d = NO_DISTURBANCE if self.dist_t0_us is None else self.current_disturbance()
        x0 = self.x
        try:
            x1 = self.plant.step(x0, self.omega_cmd, d, DT_S)
        except (ValueError, OverflowError, ZeroDivisionError):
            x1 = None
        # every value within ±_STATE_LIMIT (false for NaN); the norm bounds them all, so a norm within the limit
        # accepts at once (a tenth of the cost of comparing the 16 values one by one)
        if x1 is None or not (math.hypot(*x1) < _STATE_LIMIT or all(-_STATE_LIMIT < v < _STATE_LIMIT for v in x1)):
            self.counters["physics_guard"] += 1
            x1 = tuple(x0[i] if i in (0, 2, 4, 6, 8, 10) else 0.0 for i in range(12)) + tuple(x0[12:16])
        self._x_prev = x0
        self.x = x1
        self.t_us += DT_US
        self._pub = None
        sensing = self.sensing
        if sensing is not None and self.t_us >= sensing.next_us:
            sensing.update(self.t_us, x1)
        if self.armed and self.battery_remaining > self.battery_min:
            b = self.battery_remaining - DT_S / self.battery_drain_s
            self.battery_remaining = b if b > self.battery_min else self.battery_min  # max(), without the call

    # ------------------------------------------------------------------ state
    def true_state(self) -> VehicleState:
        return self.plant.to_vehicle_state(self.t_s, self.x)

    def on_ground(self) -> bool:
        return self.plant.on_ground(self.x)

    def thrust_n(self) -> float:
        return mix(self.params, self.x[12:16])[0]

    def published(self) -> Published:
        """The (possibly noisy) estimate at the current time; the same object until the next step."""
        p = self._pub
        if p is not None:
            return p
        x = self.x
        w = frames.euler_rates_to_body_rates((x[0], x[2], x[4]), (x[1], x[3], x[5]))  # FLU
        if self.sensing is not None:  # the regime's estimate: the true state plus its error (quadfo_mav.sensing.regime)
            ep, ev, ee, ew = self.sensing.err
            pos = (x[6] + ep[0], x[8] + ep[1], x[10] + ep[2])
            vel = (x[7] + ev[0], x[9] + ev[1], x[11] + ev[2])
            eul = (x[0] + ee[0], x[2] + ee[1], frames.wrap_pi(x[4] + ee[2]))
            w = (w[0] + ew[0], w[1] + ew[1], w[2] + ew[2])
            p = Published(self.t_us, frames.nwu_to_ned(pos), frames.nwu_to_ned(vel), frames.euler_nwu_to_ned(eul),
                          frames.flu_to_frd(w), x, self._x_prev, self.params.gravity_m_s2)
        elif self._noisy:
            n = self._noise
            pos, vel, eul = (x[6], x[8], x[10]), (x[7], x[9], x[11]), (x[0], x[2], x[4])
            g = self.rng.gauss
            if n.pos_m:
                pos = (pos[0] + g(0, n.pos_m), pos[1] + g(0, n.pos_m), max(0.0, pos[2] + g(0, n.pos_m)))
            if n.vel_m_s:
                vel = (vel[0] + g(0, n.vel_m_s), vel[1] + g(0, n.vel_m_s), vel[2] + g(0, n.vel_m_s))
            if n.att_rad:
                eul = (eul[0] + g(0, n.att_rad), eul[1] + g(0, n.att_rad), frames.wrap_pi(eul[2] + g(0, n.att_rad)))
            if n.gyro_rad_s:
                w = (w[0] + g(0, n.gyro_rad_s), w[1] + g(0, n.gyro_rad_s), w[2] + g(0, n.gyro_rad_s))
            p = Published(self.t_us, frames.nwu_to_ned(pos), frames.nwu_to_ned(vel), frames.euler_nwu_to_ned(eul),
                          frames.flu_to_frd(w), x, self._x_prev, self.params.gravity_m_s2)
        else:  # NWU/FLU → NED/FRD written out: the frame of every lockstep period is built from these
            p = Published(self.t_us, (x[6], -x[8], -x[10]), (x[7], -x[9], -x[11]), (x[0], -x[2], -frames.wrap_pi(x[4])),
                          (w[0], -w[1], -w[2]), x, self._x_prev, self.params.gravity_m_s2)
        self._pub = p
        return p
