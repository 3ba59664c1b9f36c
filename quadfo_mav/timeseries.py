"""The recorded time series of one flight: what metrics and reports take as input.

One structure for every source: the in-process simulation (:mod:`quadfo_mav.simulate`), the SITL and
flights of real vehicles (the offboard client builds a :class:`TimeSeries` from its log). All arrays share
their first dimension N (samples, at increasing times ``t_s``; a fixed step is not required). Frames and
units are the paper's (SPEC §1): world NWU, body FLU, ZYX Euler angles, SI units in the field names.

Required fields describe what the vehicle did and what it was asked to do; optional ones (``None`` when a
source does not have them) are internals of the controller or the simulation. On disk a series is one NPZ
file per controller (``timeseries-<controller>.npz``, see docs/run-directory.md): one array per field of
the same name, plus ``meta_json`` (a JSON string with :attr:`TimeSeries.meta`).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np


CHANNELS = ("x", "y", "z", "phi", "theta", "psi")
"""Order of the six tracked channels in ``error`` and ``sigma`` columns (SPEC: ControlOutput order)."""

_SHAPES: dict[str, tuple[int, ...]] = {
    "t_s": (),
    "pos_nwu_m": (3,), "vel_nwu_m_s": (3,), "euler_rad": (3,), "euler_rate_rad_s": (3,),
    "ref_pos_nwu_m": (3,), "ref_vel_nwu_m_s": (3,), "ref_acc_nwu_m_s2": (3,), "ref_yaw_rad": (),
    "euler_sp_rad": (3,), "thrust_n": (), "torque_flu_nm": (3,), "saturation": (),
    "ctrl_error": (6,), "sigma": (6,), "rotor_speed_rad_s": (4,), "rotor_cmd_rad_s": (4,), "disturbance": (6,),
    "landed": (),
    "true_pos_nwu_m": (3,), "true_vel_nwu_m_s": (3,), "true_euler_rad": (3,),
}


@dataclass
class TimeSeries:
    """A flight as arrays over N samples (see the module docstring).

    Required:

    - ``t_s`` (N,): time in s since the scenario started.
    - ``pos_nwu_m``, ``vel_nwu_m_s``, ``euler_rad`` (φ, θ, ψ), ``euler_rate_rad_s`` (φ̇, θ̇, ψ̇): (N, 3), the
      vehicle's true (simulation) or estimated (flight) state.
    - ``ref_pos_nwu_m``, ``ref_vel_nwu_m_s``, ``ref_acc_nwu_m_s2`` (N, 3), ``ref_yaw_rad`` (N,): the
      scenario's reference.
    - ``euler_sp_rad`` (N, 3): the attitude setpoint (φd, θd, ψd) the controller produced.
    - ``thrust_n`` (N,), ``torque_flu_nm`` (N, 3): the commanded total thrust and body torques
      (physical torques l(T1 − T3), l(T2 − T4), τψ, as in :class:`~quadfo_mav.state.Command`).
    - ``saturation`` (N,) int: OR of the flags in :data:`~quadfo_mav.state.SAT_NAMES` active at each sample.

    Optional (``None`` when unknown):

    - ``ctrl_error``, ``sigma`` (N, 6): the controller's own errors and sliding variables, order
      x, y, z, φ, θ, ψ (``sigma`` is all zeros for controllers without one).
    - ``rotor_speed_rad_s`` (N, 4): actual rotor speeds; ``rotor_cmd_rad_s`` (N, 4): commanded ones.
    - ``disturbance`` (N, 6): the additive accelerations applied (dx, dy, dz, dφ, dθ, dψ).
    - ``landed`` (N,) int: 1 where the land detector (:mod:`quadfo_mav.land_detector`) had declared the
      vehicle landed (rotors idle, controller frozen), else 0.
    - ``true_pos_nwu_m``, ``true_vel_nwu_m_s``, ``true_euler_rad`` (N, 3): the true state at each sample when
      the state fields are an estimate (a flight with ground truth, a simulation with a sensor profile); NaN
      where the truth is unknown. An observer only: nothing the controller saw (:mod:`quadfo_mav.truth`).

    ``meta``: JSON-serialisable facts about the series (``controller``, ``scenario``, ``step_times_s``,
    ``dt_s``, ``diverged_at_s``...). Metrics use ``meta["step_times_s"]`` when it is given.
    """

    t_s: np.ndarray
    pos_nwu_m: np.ndarray
    vel_nwu_m_s: np.ndarray
    euler_rad: np.ndarray
    euler_rate_rad_s: np.ndarray
    ref_pos_nwu_m: np.ndarray
    ref_vel_nwu_m_s: np.ndarray
    ref_acc_nwu_m_s2: np.ndarray
    ref_yaw_rad: np.ndarray
    euler_sp_rad: np.ndarray
    thrust_n: np.ndarray
    torque_flu_nm: np.ndarray
    saturation: np.ndarray
    ctrl_error: np.ndarray | None = None
    sigma: np.ndarray | None = None
    rotor_speed_rad_s: np.ndarray | None = None
    rotor_cmd_rad_s: np.ndarray | None = None
    disturbance: np.ndarray | None = None
    landed: np.ndarray | None = None
    true_pos_nwu_m: np.ndarray | None = None
    true_vel_nwu_m_s: np.ndarray | None = None
    true_euler_rad: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = None
        for f in fields(self):
            if f.name == "meta":
                continue
            a = getattr(self, f.name)
            if a is None:
                continue
            a = np.asarray(a, dtype=np.int64 if f.name in ("saturation", "landed") else np.float64)
            want = _SHAPES[f.name]
            if a.ndim != 1 + len(want) or a.shape[1:] != want:
                raise ValueError(f"TimeSeries.{f.name} has shape {a.shape}, expected (N{''.join(', ' + str(w) for w in want)})")
            if n is None:
                n = a.shape[0]
            elif a.shape[0] != n:
                raise ValueError(f"TimeSeries.{f.name} has {a.shape[0]} samples, t_s has {n}")
            setattr(self, f.name, a)

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def tracking_error(self) -> np.ndarray:
        """(N, 6) errors ``e = y − y_d`` in order x, y, z, φ, θ, ψ, computed from the recorded state and
        references: positions against ``ref_pos_nwu_m``, angles against the attitude setpoint
        ``euler_sp_rad`` (ψ wrapped to (−π, π]). Metrics use these, not ``ctrl_error``, so that every
        controller (and a real flight) is measured the same way."""
        e = np.empty((len(self), 6))
        e[:, :3] = self.pos_nwu_m - self.ref_pos_nwu_m
        d = self.euler_rad - self.euler_sp_rad
        e[:, 3:] = (d + np.pi) % (2 * np.pi) - np.pi
        return e

    @property
    def has_truth(self) -> bool:
        return self.true_pos_nwu_m is not None

    def on_truth(self) -> "TimeSeries":
        """The series with the true state in place of the estimate (where the truth is known: samples without
        it keep the estimate), for metrics of what the vehicle really did."""
        kw = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "meta"}
        for est, true in (("pos_nwu_m", "true_pos_nwu_m"), ("vel_nwu_m_s", "true_vel_nwu_m_s"),
                          ("euler_rad", "true_euler_rad")):
            t = kw[true]
            if t is not None:
                kw[est] = np.where(np.isfinite(t), t, kw[est])
            kw[true] = None
        return TimeSeries(**kw, meta={**self.meta, "state": "truth"})

    def head(self, n: int) -> "TimeSeries":
        """The first ``n`` samples."""
        kw = {f.name: (getattr(self, f.name)[:n] if getattr(self, f.name) is not None else None)
              for f in fields(self) if f.name != "meta"}
        return TimeSeries(**kw, meta=dict(self.meta))

    def thin(self, every: int) -> "TimeSeries":
        """Every ``every``-th sample (the last one always kept), e.g. to store a long run compactly."""
        if every <= 1:
            return self
        idx = np.unique(np.r_[np.arange(0, len(self), every), len(self) - 1]) if len(self) else np.arange(0)
        kw = {f.name: (getattr(self, f.name)[idx] if getattr(self, f.name) is not None else None)
              for f in fields(self) if f.name != "meta"}
        return TimeSeries(**kw, meta={**self.meta, "thinned_every": every})

    def save_npz(self, path: Path | str, compress: bool = True) -> None:
        arrays = {f.name: getattr(self, f.name) for f in fields(self)
                  if f.name != "meta" and getattr(self, f.name) is not None}
        arrays["meta_json"] = np.array(json.dumps(self.meta, sort_keys=True))
        (np.savez_compressed if compress else np.savez)(path, **arrays)

    @classmethod
    def load_npz(cls, path: Path | str) -> "TimeSeries":
        with np.load(path, allow_pickle=False) as z:
            kw = {f.name: (z[f.name] if f.name in z.files else None) for f in fields(cls) if f.name != "meta"}
            meta = json.loads(str(z["meta_json"])) if "meta_json" in z.files else {}
        return cls(**kw, meta=meta)
