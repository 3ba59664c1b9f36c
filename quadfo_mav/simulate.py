"""The in-process closed loop: scenario → controller → allocation → plant, recorded into a TimeSeries.

Pure (no I/O, no wall clock in the results). One call of :func:`simulate` runs one controller through one
scenario:

- the plant (:class:`~quadfo_mav.plant.Plant`, RK4) advances every ``dt_s`` (default 1 ms) with the
  scenario's disturbance evaluated at the start of the step and held over it;
- the controller runs every ``control_dt_s`` (an integer multiple of ``dt_s``; default: every plant step)
  on the plant state at that instant, optionally with seeded white sensor noise (the scenario's
  ``sensor_noise``); its Command goes through :func:`~quadfo_mav.model.allocate` (with the controller's
  own idea of the vehicle, ``alloc_params``) to four rotor speed commands, held until its next tick;
- every plant sample ``t_k = k dt`` (k = 0..N−1, ``t_{N−1} = duration``) is recorded: the state at t_k and
  the command in force over [t_k, t_k + dt).

The loop is written for speed (plain floats; each recorded row packed straight into a preallocated numpy
array by one C call; references, disturbances and noise evaluated with numpy a block of samples at a time,
so memory does not grow with the flight beyond the recorded series, which ``record_every`` can thin).

With a land detector (``land_detector``, :mod:`quadfo_mav.land_detector`), checked at every control tick on
the state and the reference of that tick and the thrust the controller demanded last: once the vehicle is
landed the rotors are commanded to idle (``rotor_speed_min_rad_s``, zero thrust and torques), the controller
is ``reset()`` once and not stepped while landed (its integrators cannot wind up against the ground), and the
recorded command is the idle one: thrust and torques 0, the attitude setpoint the vehicle's own attitude (no
attitude is asked for), the controller's angle errors and σ 0, no saturation; ``landed`` is 1 and
``meta.landed_at_s`` says when (the first landing). If the reference leaves the ground again the controller
flies on from its reset state.

A run that blows up (non-finite state or command, or the vehicle more than ``escape_m`` from the origin)
stops there; the series is truncated and ``SimResult.diverged_at_s`` says when.
"""
from __future__ import annotations

import math
import struct
import time
from dataclasses import dataclass
from itertools import chain, repeat
from typing import Callable, Protocol

import numpy as np

from .land_detector import LandDetector, LandDetectorConfig
from .model import VehicleParams, allocate
from .plant import Plant
from .sensing.regime import PREROLL_S
from .scenario import Scenario
from .state import SAT_ROTOR, Reference, VehicleState
from .timeseries import TimeSeries


class Controller(Protocol):
    def reset(self) -> None: ...
    def update(self, state: VehicleState, ref: Reference): ...  # -> ControlOutput


@dataclass
class SimResult:
    series: TimeSeries
    diverged_at_s: float | None
    """Time of the first sample that was not finite or escaped; None for a complete run."""
    reason: str
    """Why the run stopped early ("" for a complete run)."""
    wall_s: float
    """Wall-clock time of the run (not part of any deterministic output)."""
    steps: int
    """Plant steps taken."""

    @property
    def real_time_factor(self) -> float:
        return self.series.t_s[-1] / self.wall_s if self.wall_s > 0 and len(self.series) else math.inf


# Column layout of the per-sample row written by the loop.
_X = slice(0, 16)          # plant state: y1..y12 then rotor speeds Ω1..Ω4
_C0 = 16                   # controller part starts here:
_EULER_SP = slice(16, 19)
_THRUST = 19
_TORQUE = slice(20, 23)
_SAT = 23
_OMEGA_CMD = slice(24, 28)
_ERR = slice(28, 34)
_SIGMA = slice(34, 40)
_LANDED = 40
_NCOL = 41
_ROW = struct.Struct(f"{_NCOL}d")  # one recorded row as native doubles, the layout of a row of the numpy record
_BLOCK = 8192


def _held_tuples(a: np.ndarray) -> list[tuple[float, ...]]:
    """The rows of ``a`` as tuples, one shared tuple per run of equal rows (references hold for long)."""
    change = np.ones(a.shape[0], dtype=bool)
    change[1:] = np.any(a[1:] != a[:-1], axis=1)
    starts = np.flatnonzero(change)
    lengths = np.diff(starts, append=a.shape[0]).tolist()
    return list(chain.from_iterable(map(repeat, map(tuple, a[starts].tolist()), lengths)))


def check_steps(dt_s: float, control_dt_s: float | None, duration_s: float) -> tuple[int, int]:
    """(number of samples, plant steps per control tick); ValueError for steps that do not fit."""
    if not (dt_s > 0.0 and math.isfinite(dt_s)):
        raise ValueError(f"plant step dt = {dt_s!r} s must be a positive number")
    if not (duration_s > 0.0 and math.isfinite(duration_s)):
        raise ValueError(f"duration = {duration_s!r} s must be a positive number")
    ratio = 1 if control_dt_s is None else control_dt_s / dt_s
    every = int(round(ratio))
    if every < 1 or abs(ratio - every) > 1e-9 * max(1.0, ratio):
        raise ValueError(f"control period {control_dt_s!r} s must be a whole multiple of the plant step {dt_s!r} s")
    n = int(round(duration_s / dt_s)) + 1
    return n, every


def simulate(controller: Controller, plant: Plant, scenario: Scenario, *, dt_s: float = 1e-3,
             control_dt_s: float | None = None, duration_s: float | None = None, seed: int = 0,
             alloc_params: VehicleParams | None = None, escape_m: float = 1e3, record_every: int = 1,
             progress: Callable[[int, int], None] | None = None, progress_every: int = 2000,
             meta: dict | None = None, land_detector: LandDetectorConfig | None = None,
             sensors=None, sensing_preroll_s: float = PREROLL_S) -> SimResult:
    """Fly ``controller`` on ``plant`` through ``scenario``; see the module docstring.

    ``duration_s`` defaults to the scenario's; ``seed`` seeds the sensor noise (unused when the scenario
    has none); ``record_every`` keeps every k-th sample (and the last) in the series, for long flights;
    ``progress(k, N)`` is called every ``progress_every`` samples and at the end; ``meta`` is merged into
    the series' meta; ``land_detector`` enables the land detector (None: the controller flies to the end).

    ``sensors`` (a :class:`~quadfo_mav.sensing.SensorConfig` whose profile is ``mocap`` or ``gps``): the controller
    and the land detector see the regime's estimate instead of the plant state (:mod:`quadfo_mav.sensing.regime`,
    stepped every estimator period on the plant's clock, seeded by ``seed``). The estimator first runs
    ``sensing_preroll_s`` on the vehicle at rest (converged, as a vehicle is before take-off); the scenario is then
    flown relative to where the *estimate* puts the start (as the offboard client flies it), and the series
    records the estimate as the state, the plant state as ``true_*`` shifted by the estimate's mean error over the
    pre-roll's last second (``meta.truth_offset_at_start_m``; see :mod:`quadfo_mav.truth`). The euler-rate
    estimate adds the gyro's body-rate error to the true Euler rates (equal to first order in the tilt).

    Memory: references, disturbances and noise are prepared a block of ``_BLOCK`` samples at a time, so
    what a run holds beyond its fixed size is the recorded series (41 floats per recorded sample plus the
    references and disturbances recomputed for those samples at the end).
    """
    wall0 = time.perf_counter()
    duration = scenario.duration_s if duration_s is None else duration_s
    n, every = check_steps(dt_s, control_dt_s, duration)
    if isinstance(record_every, bool) or not isinstance(record_every, int) or record_every < 1:
        raise ValueError(f"record_every = {record_every!r} must be a whole number >= 1")
    ap = plant.params if alloc_params is None else alloc_params
    rec_idx = np.arange(0, n, record_every)
    if rec_idx[-1] != n - 1:
        rec_idx = np.append(rec_idx, n - 1)
    rec = np.empty((rec_idx.shape[0], _NCOL))
    nrec = 0                # rows written into rec so far
    pack_row, row_bytes = _ROW.pack_into, _ROW.size  # one call per row, no Python floats kept alive

    sn = scenario.sensor_noise
    noisy = any(v > 0.0 for v in sn.values())
    rng = np.random.default_rng(seed)
    scale = np.repeat([sn["pos_m"], sn["vel_m_s"], sn["euler_rad"], sn["euler_rate_rad_s"]], 3)

    x = plant.initial_state(scenario.start_pos_nwu_m, scenario.start_yaw_rad)
    regime = None
    sense_every = 0
    truth_offset = None
    if sensors is not None and sensors.profile != "perfect":
        from .sensing.regime import SensedState

        regime = SensedState(sensors, seed, plant.params.gravity_m_s2)
        sense_every = int(round(regime.period_us * 1e-6 / dt_s))
        if sense_every < 1 or abs(sense_every * dt_s - regime.period_us * 1e-6) > 1e-9:
            raise ValueError(f"estimator period {regime.period_us * 1e-6:g} s must be a whole multiple of the plant "
                             f"step {dt_s!r} s")
        truth_offset = regime.preroll(x, sensing_preroll_s)
        e0 = regime.err[0]
        scenario = scenario.relative_to((x[6] + e0[0], x[8] + e0[1], x[10] + e0[2]))
        est_rec = np.empty((rec_idx.shape[0], 12))
    controller.reset()
    ld = None if land_detector is None else LandDetector(land_detector, ap.mass_kg, ap.gravity_m_s2,
                                                          x[10] if regime is None else x[10] + regime.err[0][2])
    landed = False
    landed_at: float | None = None
    last_thrust = math.inf  # no demand yet: not "low thrust" before the controller has run
    w_idle = plant.params.rotor_speed_min_rad_s
    idle_omega = (w_idle, w_idle, w_idle, w_idle)
    update, step, VS, REF = controller.update, plant.step, VehicleState, Reference
    isfinite = math.isfinite
    diverged_at, reason = None, ""
    omega: tuple = ()
    ctrl: tuple = ()
    next_progress = 0 if progress is not None else n + 1
    i = 0
    try:
        for b0 in range(0, n, _BLOCK):
            b1 = min(n, b0 + _BLOCK)
            tl = (np.arange(b0, b1) * dt_s).tolist()
            dl = scenario.disturbance_array(np.arange(b0, b1) * dt_s).tolist()
            c0 = -(-b0 // every) * every  # first control tick in the block
            tc = np.arange(c0, b1, every) * dt_s
            ref = scenario.reference_arrays(tc)
            rp, rv, ra = (_held_tuples(ref[k]) for k in ("pos", "vel", "acc"))
            ry, ryr, rya = (ref[k].tolist() for k in ("yaw", "yaw_rate", "yaw_acc"))
            if noisy:
                noise = (rng.standard_normal((tc.shape[0], 12)) * scale).tolist()
            j = 0
            for i, ti, di in zip(range(b0, b1), tl, dl):
                if regime is not None and i % sense_every == 0:
                    regime.update(int(round(ti * 1e6)), x)
                    ep, ev, ee, ew = regime.err
                if i % every == 0:
                    if regime is not None:
                        vs = VS(ti, (x[6] + ep[0], x[8] + ep[1], x[10] + ep[2]),
                                (x[7] + ev[0], x[9] + ev[1], x[11] + ev[2]),
                                (x[0] + ee[0], x[2] + ee[1], x[4] + ee[2]),
                                (x[1] + ew[0], x[3] + ew[1], x[5] + ew[2]), x[12] - x[13] + x[14] - x[15])
                        if noisy:
                            w = noise[j]
                            vs = VS(ti, tuple(a + b for a, b in zip(vs.pos_nwu_m, w[0:3])),
                                    tuple(a + b for a, b in zip(vs.vel_nwu_m_s, w[3:6])),
                                    tuple(a + b for a, b in zip(vs.euler_rad, w[6:9])),
                                    tuple(a + b for a, b in zip(vs.euler_rate_rad_s, w[9:12])), vs.rotor_residual_rad_s)
                    elif noisy:
                        w = noise[j]
                        vs = VS(ti, (x[6] + w[0], x[8] + w[1], x[10] + w[2]),
                                (x[7] + w[3], x[9] + w[4], x[11] + w[5]),
                                (x[0] + w[6], x[2] + w[7], x[4] + w[8]),
                                (x[1] + w[9], x[3] + w[10], x[5] + w[11]), x[12] - x[13] + x[14] - x[15])
                    else:
                        vs = VS(ti, (x[6], x[8], x[10]), (x[7], x[9], x[11]), (x[0], x[2], x[4]),
                                (x[1], x[3], x[5]), x[12] - x[13] + x[14] - x[15])
                    if ld is not None:
                        now_landed = ld.update(ti, vs.pos_nwu_m, vs.vel_nwu_m_s, rp[j][2], rv[j][2], last_thrust)
                        if now_landed and not landed:
                            controller.reset()  # forget what was integrated against the ground
                            if landed_at is None:
                                landed_at = ti
                        landed = now_landed
                    if landed:
                        rpj = rp[j]
                        omega = idle_omega
                        ctrl = (*vs.euler_rad, 0.0, 0.0, 0.0, 0.0, 0, *omega,
                                vs.pos_nwu_m[0] - rpj[0], vs.pos_nwu_m[1] - rpj[1], vs.pos_nwu_m[2] - rpj[2],
                                0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1)
                        last_thrust = 0.0
                    else:
                        out = update(vs, REF(ti, rp[j], rv[j], ra[j], ry[j], ryr[j], rya[j]))
                        cmd = out.command
                        omega, clamped = allocate(ap, cmd.thrust_n, cmd.torque_flu_nm)
                        ctrl = (*cmd.euler_sp_rad, cmd.thrust_n, *cmd.torque_flu_nm,
                                cmd.saturation | SAT_ROTOR if clamped else cmd.saturation,
                                *omega, *out.error, *out.sigma, 0)
                        last_thrust = cmd.thrust_n
                    j += 1
                if i % 100 == 0 and not (isfinite(sum(x)) and -escape_m < x[6] < escape_m
                                         and -escape_m < x[8] < escape_m and x[10] < escape_m):
                    diverged_at, reason = ti, "state not finite or vehicle escaped"
                    break
                if record_every == 1 or i % record_every == 0 or i == n - 1:
                    pack_row(rec, nrec * row_bytes, *x, *ctrl)
                    if regime is not None:
                        est_rec[nrec] = (*ep, *ev, *ee, *ew)
                    nrec += 1
                if i == next_progress:
                    progress(i, n)
                    next_progress += progress_every
                if i + 1 < n:
                    x = step(x, omega, di, dt_s)
            if diverged_at is not None:
                break
    except (ValueError, ArithmeticError) as e:  # non-finite command or state, from the physics or the controller
        diverged_at, reason = i * dt_s, f"{type(e).__name__}: {e}"
    if diverged_at is not None:  # on a failure at sample i keep the samples before i (i has the bad values)
        nrec = min(nrec, int(np.searchsorted(rec_idx, i, side="left")))
    m = n if diverged_at is None else i
    if progress is not None:
        progress(m, n)

    r = rec[:nrec]
    t = rec_idx[:nrec] * dt_s
    ref = scenario.reference_arrays(t)
    info = {"dt_s": dt_s, "control_dt_s": dt_s * every, "duration_s": duration, "seed": seed,
            "scenario": scenario.name, "step_times_s": [s for s in scenario.step_times_s if s < duration],
            "diverged_at_s": diverged_at, "diverged_reason": reason}
    if ld is not None:
        info["landed_at_s"] = landed_at
        info["land_detector"] = land_detector.as_config()
    if record_every > 1:
        info["recorded_every"] = record_every
    info.update(meta or {})
    state = {"pos_nwu_m": r[:, [6, 8, 10]], "vel_nwu_m_s": r[:, [7, 9, 11]], "euler_rad": r[:, [0, 2, 4]],
             "euler_rate_rad_s": r[:, [1, 3, 5]]}
    truth = {}
    if regime is not None:  # the state is the estimate; the plant state is the truth (shifted by the start offset)
        er = est_rec[:nrec]
        truth = {"true_pos_nwu_m": state["pos_nwu_m"] + truth_offset, "true_vel_nwu_m_s": state["vel_nwu_m_s"],
                 "true_euler_rad": state["euler_rad"]}
        eul = state["euler_rad"] + er[:, 6:9]
        eul[:, 2] = (eul[:, 2] + np.pi) % (2 * np.pi) - np.pi
        state = {"pos_nwu_m": state["pos_nwu_m"] + er[:, 0:3], "vel_nwu_m_s": state["vel_nwu_m_s"] + er[:, 3:6],
                 "euler_rad": eul, "euler_rate_rad_s": state["euler_rate_rad_s"] + er[:, 9:12]}
        info.update(sensors=sensors.profile, truth_reference="simulation (plant state)",
                    truth_offset_at_start_m=[float(v) for v in truth_offset], sensing_preroll_s=sensing_preroll_s)
    series = TimeSeries(
        t_s=t, **state, **truth,
        ref_pos_nwu_m=ref["pos"], ref_vel_nwu_m_s=ref["vel"], ref_acc_nwu_m_s2=ref["acc"],
        ref_yaw_rad=ref["yaw"],
        euler_sp_rad=r[:, _EULER_SP], thrust_n=r[:, _THRUST], torque_flu_nm=r[:, _TORQUE],
        saturation=r[:, _SAT].astype(np.int64),
        ctrl_error=r[:, _ERR], sigma=r[:, _SIGMA],
        rotor_speed_rad_s=r[:, 12:16], rotor_cmd_rad_s=r[:, _OMEGA_CMD],
        disturbance=scenario.disturbance_array(t), landed=None if ld is None else r[:, _LANDED].astype(np.int64),
        meta=info,
    )
    return SimResult(series=series, diverged_at_s=diverged_at, reason=reason,
                     wall_s=time.perf_counter() - wall0, steps=max(m - 1, 0))
