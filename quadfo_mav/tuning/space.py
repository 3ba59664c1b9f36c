"""The search space of ``quadfo-mav tune``: which gains are tuned, their bounds and scales, and the map
between a gain set and CMA-ES's normalised coordinates.

Each controller's gains file (``config/controllers/<name>.yaml``) declares it in a ``tuning`` section, one
list per output (``torque``: the controller's own attitude law; ``attitude``: an autopilot's attitude loop
flies the setpoint, so only the position-side gains are searched)::

    tuning:
      torque:
        - {key: position.Tc, lo: 0.5, hi: 20.0, scale: log}    # s
        - {key: velocity.p[0,1], lo: 0.5, hi: 8.0, scale: log} # PID: one value for x and y

``key`` is a dotted path into the gains :func:`~quadfo_mav.controllers.load_gains` returns (for PTFSMC the
selected preset, flattened), optionally with element indices of a 3-vector that share one value. The unit is
the gain's own (the schema's); bounds must lie in the schema's range, and ``log`` needs ``lo > 0``.

A gain set is a plain ``{key: value}`` dict. CMA-ES searches ``u`` in [0, 1]^n: ``linear`` maps
``v = lo + u (hi − lo)``, ``log`` maps ``v = lo (hi/lo)^u``, so a step in ``u`` is a relative change of a
log-scaled gain whatever its magnitude.
"""
from __future__ import annotations

import copy
import math
import re
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from ..config import ConfigError, Num, Vec

SCALES = ("linear", "log")
_KEY = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*)(?:\[([0-9](?:,[0-9])*)\])?$")


@dataclass(frozen=True)
class Param:
    """One tuned gain: ``key`` (dotted path, ``indices`` of a vector it sets, empty for a scalar), bounds, scale."""

    key: str
    path: tuple[str, ...]
    indices: tuple[int, ...]
    lo: float
    hi: float
    scale: str
    unit: str

    def to_unit(self, v: float) -> float:
        if self.scale == "log":
            return (math.log(v) - math.log(self.lo)) / (math.log(self.hi) - math.log(self.lo))
        return (v - self.lo) / (self.hi - self.lo)

    def from_unit(self, u: float) -> float:
        """The gain at ``u`` (clipped to [0, 1]), rounded to 5 significant digits: the value a preset file
        shows is exactly the one that was flown."""
        u = min(1.0, max(0.0, float(u)))
        if self.scale == "log":
            v = math.exp(math.log(self.lo) + u * (math.log(self.hi) - math.log(self.lo)))
        else:
            v = self.lo + u * (self.hi - self.lo)
        return min(self.hi, max(self.lo, float(f"{v:.5g}")))


def _schema_item(schema: Mapping[str, Any], path: Sequence[str]):
    node: Any = schema
    for part in path:
        if not isinstance(node, Mapping) or part not in node:
            return None
        node = node[part]
    return node


def parse_space(entries: Any, schema: Mapping[str, Any], source: str, where: str) -> tuple[Param, ...]:
    """The declared parameters of one output, checked against the controller's gains ``schema``."""
    if not isinstance(entries, list) or not entries:
        raise ConfigError(f"{source}: key '{where}' = {entries!r} is not allowed: expected a non-empty list of "
                          "{key, lo, hi, scale}")
    out: list[Param] = []
    seen: set[tuple[tuple[str, ...], int]] = set()
    for i, e in enumerate(entries):
        at = f"{where}[{i}]"
        if not isinstance(e, Mapping):
            raise ConfigError(f"{source}: key '{at}' = {e!r} is not allowed: expected a mapping with key, lo, hi, scale")
        unknown = sorted(str(k) for k in set(e) - {"key", "lo", "hi", "scale"})
        if unknown:
            raise ConfigError(f"{source}: unknown key '{at}.{unknown[0]}'; allowed keys: key, lo, hi, scale")
        for k in ("key", "lo", "hi", "scale"):
            if k not in e:
                raise ConfigError(f"{source}: missing key '{at}.{k}'")
        key = e["key"]
        m = _KEY.match(key) if isinstance(key, str) else None
        if m is None:
            raise ConfigError(f"{source}: key '{at}.key' = {key!r} is not allowed: expected a dotted gain path, "
                              "e.g. position.Tc or velocity.p[0,1]")
        path = tuple(m.group(1).split("."))
        indices = tuple(int(k) for k in m.group(2).split(",")) if m.group(2) else ()
        item = _schema_item(schema, path)
        if isinstance(item, Vec) and indices and all(k < item.n for k in indices) and len(set(indices)) == len(indices):
            num = item.item
        elif isinstance(item, Num) and not indices:
            num = item
        else:
            raise ConfigError(f"{source}: key '{at}.key' = {key!r} is not allowed: not a numeric gain of this "
                              "controller (a 3-vector needs element indices, a number none)")
        for k in indices or (-1,):
            if (path, k) in seen:
                raise ConfigError(f"{source}: key '{at}.key' = {key!r} is not allowed: that gain is declared twice")
            seen.add((path, k))
        if not isinstance(e["scale"], str) or e["scale"] not in SCALES:
            raise ConfigError(f"{source}: key '{at}.scale' = {e['scale']!r} is not allowed: expected one of "
                              + ", ".join(repr(s) for s in SCALES))
        lo, hi = (num.check(e[b]) for b in ("lo", "hi"))
        for b, v in (("lo", lo), ("hi", hi)):
            if v is None:
                raise ConfigError(f"{source}: key '{at}.{b}' = {e[b]!r} is not allowed: expected {num.describe()}")
        if not lo < hi:
            raise ConfigError(f"{source}: key '{at}.hi' = {e['hi']!r} is not allowed: expected a number > lo = {lo:g}")
        if e["scale"] == "log" and lo <= 0.0:
            raise ConfigError(f"{source}: key '{at}.lo' = {e['lo']!r} is not allowed: a log scale needs lo > 0")
        out.append(Param(key, path, indices, float(lo), float(hi), e["scale"], num.unit))
    return tuple(out)


def get_value(gains: Mapping[str, Any], p: Param) -> float:
    node: Any = gains
    for part in p.path:
        node = node[part]
    if p.indices:
        vals = [float(node[k]) for k in p.indices]
        if max(vals) != min(vals):
            raise ConfigError(f"gain '{p.key}': its elements differ ({vals}); a tuned vector group starts equal")
        return vals[0]
    if not isinstance(node, (int, float)) or isinstance(node, bool):
        raise ConfigError(f"gain '{p.key}' = {node!r} cannot be tuned: it is not a number")
    return float(node)


def apply(gains: Mapping[str, Any], space: Sequence[Param], gain_set: Mapping[str, float]) -> dict[str, Any]:
    """A copy of ``gains`` with the values of ``gain_set`` (keys of ``space``) put in."""
    out = copy.deepcopy(dict(gains))
    for p in space:
        v = float(gain_set[p.key])
        node: Any = out
        for part in p.path[:-1]:
            node = node[part]
        last = p.path[-1]
        if p.indices:
            vec = list(node[last])
            for k in p.indices:
                vec[k] = v
            node[last] = tuple(vec)
        else:
            node[last] = v
    return out


def start_values(gains: Mapping[str, Any], space: Sequence[Param], source: str) -> dict[str, float]:
    """The gain set of ``gains`` (the starting point); ConfigError if a value lies outside its declared bounds."""
    out = {}
    for p in space:
        v = get_value(gains, p)
        if not p.lo <= v <= p.hi:
            raise ConfigError(f"{source}: the starting value of '{p.key}' = {v:g} lies outside its tuning bounds "
                              f"[{p.lo:g}, {p.hi:g}]; widen the bounds or change the gain")
        out[p.key] = v
    return out


def normalise(space: Sequence[Param], gain_set: Mapping[str, float]) -> np.ndarray:
    return np.array([p.to_unit(float(gain_set[p.key])) for p in space])


def denormalise(space: Sequence[Param], u: Sequence[float]) -> dict[str, float]:
    return {p.key: p.from_unit(x) for p, x in zip(space, u)}


def load_space(name: str, output: str, overrides: Mapping[str, Any] | None = None) -> tuple[Param, ...]:
    """The declared search space of controller ``name`` for ``output`` (its gains file's ``tuning`` section,
    with a ``--config`` file's section for this controller merged over it)."""
    from ..config import config_path, load_yaml, with_overrides
    from ..controllers import GAIN_SCHEMAS, OUTPUTS

    if output not in OUTPUTS:
        raise ConfigError(f"--output {output!r} is not allowed: expected one of {', '.join(OUTPUTS)}")
    path = config_path("controllers", name)
    data, source = with_overrides(load_yaml(path), path, overrides)
    return validate_tuning(data.get("tuning"), GAIN_SCHEMAS[name], source)[output]


def validate_tuning(section: Any, schema: Mapping[str, Any], source: str) -> dict[str, tuple[Param, ...]]:
    """A gains file's ``tuning`` section checked: ``{output: params}`` for both outputs."""
    from ..controllers import OUTPUTS

    if not isinstance(section, Mapping):
        raise ConfigError(f"{source}: key 'tuning' = {section!r} is not allowed: expected a mapping of output "
                          "(torque, attitude) to a list of tuned gains")
    unknown = sorted(str(k) for k in set(section) - set(OUTPUTS))
    if unknown:
        raise ConfigError(f"{source}: unknown key 'tuning.{unknown[0]}'; allowed keys: "
                          + ", ".join(f"tuning.{o}" for o in OUTPUTS))
    out = {}
    for o in OUTPUTS:
        if o not in section:
            raise ConfigError(f"{source}: missing key 'tuning.{o}' (the gains tuned for --output {o})")
        out[o] = parse_space(section[o], schema, source, f"tuning.{o}")
    return out


def _plain(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


def preset_section(name: str, output: str, gains: Mapping[str, Any], space: Sequence[Param]) -> dict[str, Any]:
    """The ``--config`` section of controller ``name`` that makes :func:`~quadfo_mav.controllers.load_gains`
    (with this ``output``) return ``gains``'s values for every section a tuned key lives in.

    Torque output: the sections themselves (PTFSMC: inside ``presets.<selected preset>``). Attitude output
    (PTFSMC, PTTSMM): ``attitude_output.position``, which load_gains puts over the position loop only then,
    so the file's torque-output gains stay as they were.
    """
    sections = sorted({p.path[0] for p in space})
    body = {s: _plain(gains[s]) for s in sections}
    if output == "attitude" and name in ("ptfsmc", "pttsmm"):
        if sections != ["position"]:
            raise ConfigError(f"{name} tuning.attitude: only position-loop gains can be tuned for attitude output "
                              f"(got sections {', '.join(sections)})")
        return {"attitude_output": {"use": True, "position": body["position"]}}
    if name == "ptfsmc":
        return {"preset": gains["preset"], "presets": {gains["preset"]: body}}
    return body
