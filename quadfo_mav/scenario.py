"""Benchmark scenarios: position/yaw references and additive disturbances as functions of time (SPEC §7).

Pure and generic: the in-process simulation, the SITL and the offboard client all import this module.
A scenario comes from a YAML file in ``config/scenarios/`` (or any path) and is validated before use;
a bad value raises :class:`~quadfo_mav.config.ConfigError` naming the file, the key, the value and what
is allowed.

- References: waypoints ``(t_k, p_k, ψ_k)``; each one holds from ``t_k`` until the next. The vehicle starts
  at ``start`` (the value "before" the first waypoint). With ``transition: step`` the reference jumps at
  ``t_k`` and its derivatives are zero (Table 3 as printed); with ``transition: min_jerk`` it moves from the
  previous value to ``p_k`` along ``10s³ − 15s⁴ + 6s⁵``, ``s = (t − t_k)/transition_s``, with the exact
  velocity and acceleration of that polynomial (continuous position, velocity and acceleration).
- Disturbances: per channel (x, y, z, φ, θ, ψ) a list of segments ``offset + Σ a sin(ω t) + Σ a cos(ω t)``
  on ``[from_s, to_s)`` (``[from_s, to_s]`` when ``to_s`` is the scenario's end), zero elsewhere, all times the
  global ``disturbance_scale``. Accelerations in m/s² (NWU) and rad/s², the plant's order.

Scalar functions (:meth:`Scenario.reference`, :meth:`Scenario.disturbance`) serve streaming users; the
``*_array`` forms evaluate a whole time grid at once with numpy (same formulas) for the simulation loop,
plots and tests.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field, replace as _dc_replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .config import (CONFIG_DIR, Choice, ConfigError, Num, Text, Vec, config_path, deep_merge, load_yaml, validate,
                     with_overrides)
from .state import ZERO3, Reference, Vec3

CHANNELS = ("x", "y", "z", "phi", "theta", "psi")
"""Disturbance channels in the plant's order (dx, dy, dz, dφ, dθ, dψ)."""

TRANSITIONS = ("step", "min_jerk")

_TIME = Num(0.0, unit="s")
_POS = Num(-1e4, 1e4, unit="m")
_ANGLE = Num(-4 * math.pi, 4 * math.pi, unit="rad")
_TOP = {
    "base": Text(),
    "name": Text(),
    "description": Text(),
    "duration_s": Num(0.0, 1e6, lo_open=True, unit="s"),
    "start": {"pos_nwu_m": Vec(3, _POS), "yaw_rad": _ANGLE},
    "reference": {
        "transition": Choice(TRANSITIONS),
        "transition_s": Num(0.0, 1e4, unit="s"),
        "yaw_rad": _ANGLE,
        "waypoints": None,  # a list, checked item by item
    },
    "disturbance_scale": Num(0.0, 1e3, unit="(factor)"),
    "disturbance": {c: None for c in CHANNELS},
    "sensor_noise": {
        "pos_m": Num(0.0, 10.0, unit="m"),
        "vel_m_s": Num(0.0, 10.0, unit="m/s"),
        "euler_rad": Num(0.0, 1.0, unit="rad"),
        "euler_rate_rad_s": Num(0.0, 10.0, unit="rad/s"),
    },
}
_OPTIONAL_TOP = ("base", "description", "disturbance_scale", "sensor_noise")
_WAYPOINT = {"t_s": _TIME, "pos_nwu_m": Vec(3, _POS), "yaw_rad": _ANGLE}
_SEGMENT = {
    "from_s": _TIME,
    "to_s": _TIME,
    "offset": Num(-1e3, 1e3),
    "sin": None,  # lists of [amplitude, angular frequency rad/s]
    "cos": None,
}
_AMP = Num(-1e3, 1e3)
_OMEGA = Num(0.0, 1e4, unit="rad/s")
_NOISE_KEYS = ("pos_m", "vel_m_s", "euler_rad", "euler_rate_rad_s")


@dataclass(frozen=True)
class Segment:
    """One piece of a disturbance channel: ``offset + Σ a sin(ω t) + Σ a cos(ω t)`` on its interval."""

    from_s: float
    to_s: float
    closed: bool
    """Whether ``to_s`` itself belongs to the segment (it does when the segment ends the scenario)."""
    offset: float = 0.0
    sin: tuple[tuple[float, float], ...] = ()
    cos: tuple[tuple[float, float], ...] = ()

    def contains(self, t: float) -> bool:
        return self.from_s <= t < self.to_s or (self.closed and t == self.to_s)

    def value(self, t: float) -> float:
        v = self.offset
        for a, w in self.sin:
            v += a * math.sin(w * t)
        for a, w in self.cos:
            v += a * math.cos(w * t)
        return v


@dataclass(frozen=True)
class Scenario:
    """A validated scenario. Build it with :func:`load_scenario` (or :func:`scenario_from_dict`)."""

    name: str
    duration_s: float
    start_pos_nwu_m: Vec3
    start_yaw_rad: float
    transition: str
    transition_s: float
    waypoint_times_s: tuple[float, ...]
    waypoint_pos_nwu_m: tuple[Vec3, ...]
    waypoint_yaw_rad: tuple[float, ...]
    disturbance_segments: tuple[tuple[Segment, ...], ...]
    """Per channel (x, y, z, φ, θ, ψ) its segments, in time order."""
    disturbance_scale: float = 1.0
    sensor_noise: Mapping[str, float] = field(default_factory=lambda: {k: 0.0 for k in _NOISE_KEYS})
    """1-σ of white noise on the controller's measurements: pos_m, vel_m_s, euler_rad, euler_rate_rad_s."""
    description: str = ""

    # ----------------------------------------------------------------------------------- references
    @property
    def step_times_s(self) -> tuple[float, ...]:
        """Times at which the reference starts to change (one per waypoint before the end)."""
        return tuple(t for t in self.waypoint_times_s if t < self.duration_s)

    def final_descent_s(self, below_m: float, until_s: float | None = None) -> float | None:
        """Scenario time at which the reference starts its final descent to the ground, or None.

        The ground is ``start`` (where the vehicle stands). The final descent is the last run of waypoints
        (among those before ``until_s``, default ``duration_s``) whose height above the ground is at most ``below_m``, when the
        scenario ends on it; it starts at its first waypoint's time, where a step jumps and a min-jerk
        transition starts to move. None when the scenario ends in the air, or on the ground from its start."""
        z0 = self.start_pos_nwu_m[2]
        end = self.duration_s if until_s is None else until_s
        ks = [k for k, t in enumerate(self.waypoint_times_s) if t < end]
        first = None
        for k in reversed(ks):
            if self.waypoint_pos_nwu_m[k][2] - z0 > below_m:
                break
            first = k
        if first is None or first == 0:
            return None
        return self.waypoint_times_s[first]

    def _segment(self, k: int) -> tuple[Vec3, float, Vec3, float]:
        """(previous position, previous yaw, target position, target yaw) of waypoint k."""
        if k == 0:
            prev, prev_yaw = self.start_pos_nwu_m, self.start_yaw_rad
        else:
            prev, prev_yaw = self.waypoint_pos_nwu_m[k - 1], self.waypoint_yaw_rad[k - 1]
        return prev, prev_yaw, self.waypoint_pos_nwu_m[k], self.waypoint_yaw_rad[k]

    def reference(self, t: float) -> Reference:
        """The reference at time ``t`` (s since the scenario's start)."""
        k = bisect.bisect_right(self.waypoint_times_s, t) - 1
        if k < 0:
            return Reference(t, self.start_pos_nwu_m, ZERO3, ZERO3, self.start_yaw_rad)
        prev, prev_yaw, pos, yaw = self._segment(k)
        T = self.transition_s
        tau = (t - self.waypoint_times_s[k]) / T if self.transition == "min_jerk" else 1.0
        if tau >= 1.0:
            return Reference(t, pos, ZERO3, ZERO3, yaw)
        s, ds, dds = _min_jerk(tau)
        ds /= T
        dds /= T * T
        d = (pos[0] - prev[0], pos[1] - prev[1], pos[2] - prev[2])
        dy = yaw - prev_yaw
        return Reference(
            t,
            (prev[0] + d[0] * s, prev[1] + d[1] * s, prev[2] + d[2] * s),
            (d[0] * ds, d[1] * ds, d[2] * ds),
            (d[0] * dds, d[1] * dds, d[2] * dds),
            prev_yaw + dy * s, dy * ds, dy * dds,
        )

    def reference_arrays(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """The reference on a time grid: ``pos``, ``vel``, ``acc`` of shape (N, 3) and ``yaw``,
        ``yaw_rate``, ``yaw_acc`` of shape (N,); same values as :meth:`reference` at each time.

        Each sample's waypoint is looked up once and its segment gathered with ``np.take`` (the simulation
        calls this for every block of samples and for its whole record: one pass per array, not per waypoint).
        """
        t = np.asarray(t, dtype=float)
        n = t.shape[0]
        if not self.waypoint_times_s:
            return {"pos": np.tile(np.asarray(self.start_pos_nwu_m, dtype=float), (n, 1)),
                    "vel": np.zeros((n, 3)), "acc": np.zeros((n, 3)), "yaw": np.full(n, self.start_yaw_rad),
                    "yaw_rate": np.zeros(n), "yaw_acc": np.zeros(n)}
        times = np.asarray(self.waypoint_times_s, dtype=float)
        segs = [self._segment(j) for j in range(times.shape[0])]
        prev = np.array([sg[0] for sg in segs], dtype=float)
        delta = np.array([np.subtract(sg[2], sg[0]) for sg in segs], dtype=float)
        prev_yaw = np.array([sg[1] for sg in segs], dtype=float)
        dyaw = np.array([sg[3] - sg[1] for sg in segs], dtype=float)
        k = np.searchsorted(times, t, side="right") - 1
        kc = np.maximum(k, 0)
        if self.transition == "min_jerk":
            T = self.transition_s
            s, ds, dds = _min_jerk(np.minimum((t - np.take(times, kc)) / T, 1.0))
            ds, dds = ds / T, dds / (T * T)
        else:
            s, ds, dds = np.ones(n), np.zeros(n), np.zeros(n)
        d = np.take(delta, kc, axis=0)
        dy = np.take(dyaw, kc)
        out = {"pos": np.take(prev, kc, axis=0) + s[:, None] * d, "vel": ds[:, None] * d, "acc": dds[:, None] * d,
               "yaw": np.take(prev_yaw, kc) + dy * s, "yaw_rate": dy * ds, "yaw_acc": dy * dds}
        before = k < 0  # before the first waypoint the start holds
        if before.any():
            out["pos"][before] = self.start_pos_nwu_m
            out["yaw"][before] = self.start_yaw_rad
            for key in ("vel", "acc", "yaw_rate", "yaw_acc"):
                out[key][before] = 0.0
        return out

    # -------------------------------------------------------------------------------- disturbances
    def disturbance(self, t: float) -> tuple[float, float, float, float, float, float]:
        """(dx, dy, dz, dφ, dθ, dψ) at time ``t``: m/s² and rad/s²."""
        k = self.disturbance_scale
        out = []
        for segs in self.disturbance_segments:
            v = 0.0
            for s in segs:
                if s.contains(t):
                    v = k * s.value(t)
                    break
            out.append(v)
        return (out[0], out[1], out[2], out[3], out[4], out[5])

    def disturbance_array(self, t: np.ndarray) -> np.ndarray:
        """The disturbances on a time grid, shape (N, 6)."""
        t = np.asarray(t, dtype=float)
        out = np.zeros((t.shape[0], 6))
        for c, segs in enumerate(self.disturbance_segments):
            for s in segs:
                m = (t >= s.from_s) & (t < s.to_s)
                if s.closed:
                    m |= t == s.to_s
                tm = t[m]
                v = np.full(tm.shape, s.offset)
                for a, w in s.sin:
                    v += a * np.sin(w * tm)
                for a, w in s.cos:
                    v += a * np.cos(w * tm)
                out[m, c] = self.disturbance_scale * v
        return out

    # ------------------------------------------------------------------------------------ variants
    def relative_to(self, origin_nwu_m: Vec3, yaw_rad: float | None = None) -> "Scenario":
        """The same scenario moved so that it starts at ``origin_nwu_m`` (where the vehicle stands).

        Waypoints keep their offsets from ``start``; with ``yaw_rad`` the whole pattern is also rotated
        about the start by ``yaw_rad − start_yaw_rad`` and the yaw references shift by the same angle.
        """
        sx, sy, sz = self.start_pos_nwu_m
        ox, oy, oz = origin_nwu_m
        dpsi = 0.0 if yaw_rad is None else yaw_rad - self.start_yaw_rad
        c, s = math.cos(dpsi), math.sin(dpsi)
        wps = tuple(
            (ox + c * (x - sx) - s * (y - sy), oy + s * (x - sx) + c * (y - sy), oz + (z - sz))
            for x, y, z in self.waypoint_pos_nwu_m
        )
        return _dc_replace(
            self,
            start_pos_nwu_m=(float(ox), float(oy), float(oz)),
            start_yaw_rad=self.start_yaw_rad + dpsi,
            waypoint_pos_nwu_m=wps,
            waypoint_yaw_rad=tuple(y + dpsi for y in self.waypoint_yaw_rad),
        )

    def replace(self, **changes: Any) -> "Scenario":
        """A copy with some fields changed (e.g. ``duration_s``, ``start_pos_nwu_m``, ``disturbance_scale``)."""
        if "duration_s" in changes and not (changes["duration_s"] > 0 and math.isfinite(changes["duration_s"])):
            raise ConfigError(f"scenario '{self.name}': duration {changes['duration_s']!r} s is not allowed: "
                              "expected a number in (0, inf) s")
        return _dc_replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The scenario as the YAML structure it was read from (fully resolved: no ``base``)."""
        def seg(s: Segment) -> dict[str, Any]:
            d: dict[str, Any] = {"from_s": s.from_s, "to_s": s.to_s}
            if s.offset:
                d["offset"] = s.offset
            if s.sin:
                d["sin"] = [list(p) for p in s.sin]
            if s.cos:
                d["cos"] = [list(p) for p in s.cos]
            return d

        return {
            "name": self.name,
            "description": self.description,
            "duration_s": self.duration_s,
            "start": {"pos_nwu_m": list(self.start_pos_nwu_m), "yaw_rad": self.start_yaw_rad},
            "reference": {
                "transition": self.transition,
                "transition_s": self.transition_s,
                "yaw_rad": self.waypoint_yaw_rad[0] if self.waypoint_yaw_rad else self.start_yaw_rad,
                "waypoints": [{"t_s": t, "pos_nwu_m": list(p), "yaw_rad": y} for t, p, y in
                              zip(self.waypoint_times_s, self.waypoint_pos_nwu_m, self.waypoint_yaw_rad)],
            },
            "disturbance_scale": self.disturbance_scale,
            "disturbance": {c: [seg(s) for s in segs] for c, segs in zip(CHANNELS, self.disturbance_segments)},
            "sensor_noise": dict(self.sensor_noise),
        }


def _min_jerk(tau):
    """Normalised minimum-jerk profile s(τ) and its first two τ-derivatives (floats or arrays)."""
    t2 = tau * tau
    s = t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2)
    ds = 30.0 * t2 * (1.0 - tau) * (1.0 - tau)
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
    return s, ds, dds


# ---------------------------------------------------------------------------------------- loading
def _check_pairs(value: Any, source: str, name: str) -> tuple[tuple[float, float], ...]:
    if not isinstance(value, list):
        raise ConfigError(f"{source}: key '{name}' = {value!r} is not allowed: expected a list of "
                          "[amplitude, angular frequency rad/s] pairs")
    out = []
    for i, pair in enumerate(value):
        if not isinstance(pair, (list, tuple)) or len(pair) != 2:
            raise ConfigError(f"{source}: key '{name}[{i}]' = {pair!r} is not allowed: expected "
                              "[amplitude, angular frequency rad/s]")
        a, w = _AMP.check(pair[0]), _OMEGA.check(pair[1])
        if a is None or w is None:
            raise ConfigError(f"{source}: key '{name}[{i}]' = {pair!r} is not allowed: expected amplitude "
                              f"{_AMP.describe()} and angular frequency {_OMEGA.describe()}")
        out.append((a, w))
    return tuple(out)


def _check_list(value: Any, source: str, name: str) -> list:
    if not isinstance(value, list):
        raise ConfigError(f"{source}: key '{name}' = {value!r} is not allowed: expected a list")
    return value


def scenario_from_dict(data: Mapping[str, Any], source: str) -> Scenario:
    """A :class:`Scenario` from a resolved mapping (no ``base``), validated; ``source`` names it in errors."""
    data = dict(data)
    top_schema = {k: v for k, v in _TOP.items() if k in data or k not in _OPTIONAL_TOP}
    # Lists (waypoints, segments) are checked by hand below: take them out of the schema walk.
    ref = data.get("reference")
    dist = data.get("disturbance")
    schema = dict(top_schema)
    schema["reference"] = {k: v for k, v in _TOP["reference"].items() if v is not None}
    schema["disturbance"] = {}
    shallow = dict(data)
    if isinstance(ref, Mapping):
        if "waypoints" not in ref:
            raise ConfigError(f"{source}: missing key 'reference.waypoints' (a list of {{t_s, pos_nwu_m}})")
        shallow["reference"] = {k: v for k, v in ref.items() if k != "waypoints"}
    if isinstance(dist, Mapping):
        unknown = sorted(set(dist) - set(CHANNELS))
        if unknown:
            raise ConfigError(f"{source}: unknown key 'disturbance.{unknown[0]}'; allowed keys: "
                              + ", ".join("disturbance." + c for c in CHANNELS))
        shallow["disturbance"] = {}
    elif "disturbance" in data:
        raise ConfigError(f"{source}: key 'disturbance' must be a mapping of channels to segment lists, got {dist!r}")
    v = validate(shallow, schema, source)
    duration = v["duration_s"]

    # Waypoints: strictly increasing times (later than the end is allowed: a shortened run never gets there).
    wps = _check_list(ref["waypoints"], source, "reference.waypoints")
    if not wps:
        raise ConfigError(f"{source}: key 'reference.waypoints' is empty: at least one waypoint is needed")
    times, poss, yaws = [], [], []
    for i, w in enumerate(wps):
        name = f"reference.waypoints[{i}]"
        wv = validate(w, _WAYPOINT, source, name + ".", required=False)
        for key in ("t_s", "pos_nwu_m"):
            if key not in wv:
                raise ConfigError(f"{source}: missing key '{name}.{key}' ({_WAYPOINT[key].describe()})")
        t = wv["t_s"]
        if times and t <= times[-1]:
            raise ConfigError(f"{source}: key '{name}.t_s' = {t:g} is not allowed: waypoint times must increase "
                              f"(the previous one is at {times[-1]:g} s)")
        times.append(t)
        poss.append(tuple(wv["pos_nwu_m"]))
        yaws.append(wv.get("yaw_rad", v["reference"]["yaw_rad"]))
    transition, T = v["reference"]["transition"], v["reference"]["transition_s"]
    if transition == "min_jerk":
        if T <= 0.0:
            raise ConfigError(f"{source}: key 'reference.transition_s' = {T:g} is not allowed: min_jerk needs a "
                              "duration in (0, inf) s")
        for i, (t0, t1) in enumerate(zip(times, times[1:])):  # (the last one may run past the end)
            if t0 + T > t1 + 1e-12:
                raise ConfigError(f"{source}: key 'reference.transition_s' = {T:g} is not allowed: the transition "
                                  f"from waypoint {i} at {t0:g} s would overrun waypoint {i + 1} at {t1:g} s")

    # Disturbance segments: ordered, non-overlapping, from < to.
    chans = []
    for c in CHANNELS:
        raw = _check_list([] if dist.get(c) is None else dist[c], source, f"disturbance.{c}") if isinstance(dist, Mapping) else []
        segs: list[Segment] = []
        for i, s in enumerate(raw):
            name = f"disturbance.{c}[{i}]"
            sv = validate({k: x for k, x in s.items() if k not in ("sin", "cos")} if isinstance(s, Mapping) else s,
                          {k: x for k, x in _SEGMENT.items() if x is not None}, source, name + ".", required=False)
            unknown = sorted(set(s) - set(_SEGMENT))
            if unknown:
                raise ConfigError(f"{source}: unknown key '{name}.{unknown[0]}'; allowed keys: "
                                  + ", ".join(f"{name}.{k}" for k in _SEGMENT))
            for key in ("from_s", "to_s"):
                if key not in sv:
                    raise ConfigError(f"{source}: missing key '{name}.{key}' ({_TIME.describe()})")
            if sv["to_s"] <= sv["from_s"]:
                raise ConfigError(f"{source}: key '{name}.to_s' = {sv['to_s']:g} is not allowed: must be after "
                                  f"from_s = {sv['from_s']:g} s")
            if segs and sv["from_s"] < segs[-1].to_s:
                raise ConfigError(f"{source}: key '{name}.from_s' = {sv['from_s']:g} is not allowed: segments "
                                  f"must be in time order without overlap (the previous one ends at {segs[-1].to_s:g} s)")
            segs.append(Segment(
                sv["from_s"], sv["to_s"], False, sv.get("offset", 0.0),
                _check_pairs(s["sin"], source, name + ".sin") if "sin" in s else (),
                _check_pairs(s["cos"], source, name + ".cos") if "cos" in s else (),
            ))
        chans.append(tuple(_dc_replace(g, closed=True) if g.to_s >= duration else g for g in segs))

    noise = v.get("sensor_noise", {k: 0.0 for k in _NOISE_KEYS})
    return Scenario(
        name=v["name"],
        description=v.get("description", ""),
        duration_s=duration,
        start_pos_nwu_m=tuple(v["start"]["pos_nwu_m"]),
        start_yaw_rad=v["start"]["yaw_rad"],
        transition=transition,
        transition_s=T,
        waypoint_times_s=tuple(times),
        waypoint_pos_nwu_m=tuple(poss),
        waypoint_yaw_rad=tuple(yaws),
        disturbance_segments=tuple(chans),
        disturbance_scale=v.get("disturbance_scale", 1.0),
        sensor_noise=dict(noise),
    )


def _resolve(path: Path, seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """The raw mapping of a scenario file with its ``base`` chain merged in (base first)."""
    if path.resolve() in seen:
        raise ConfigError(f"{path}: 'base' refers back to itself ({' -> '.join(str(p) for p in seen)})")
    data = load_yaml(path)
    base = data.pop("base", None)
    if base is None:
        return data
    if not isinstance(base, str):
        raise ConfigError(f"{path}: key 'base' = {base!r} is not allowed: expected a scenario name or path")
    if "/" in base or base.endswith((".yaml", ".yml")):
        base_path = path.parent / base  # a path, relative to the file that names it (or absolute)
    else:
        try:
            base_path = config_path("scenarios", base)
        except ConfigError as e:  # the file that names it, and the key
            raise ConfigError(f"{path}: key 'base' = {base!r} is not allowed: {e}") from None
    return deep_merge(_resolve(base_path, seen + (path.resolve(),)), data)


def load_scenario(name_or_path: str | Path = "paper", overrides: Mapping[str, Any] | None = None) -> Scenario:
    """A bundled scenario by name (``config/scenarios/<name>.yaml``) or a scenario file by path, with the
    ``scenario:`` section of a ``--config`` file merged over it key by key (lists are replaced whole)."""
    path = Path(name_or_path) if isinstance(name_or_path, Path) else config_path("scenarios", str(name_or_path))
    if overrides and "base" in overrides:
        raise ConfigError(f"{path} (with overrides): key 'scenario.base' cannot be overridden")
    return scenario_from_dict(*with_overrides(_resolve(path), path, overrides))


def available_scenarios() -> list[str]:
    return sorted(p.stem for p in (CONFIG_DIR / "scenarios").glob("*.yaml"))
