"""A land detector, the equivalent of PX4's ``MulticopterLandDetector`` for our two shells. Pure: no I/O, no clock.

Why: the paper scenario's last reference is z = 0 (from 50 s to 80 s), so the vehicle lands and then rests on
the ground, where it cannot remove the errors the controllers keep integrating (PTFSMC's fractional integrals,
PTTSMM's and the PID's integrators): the tilt setpoint walks to its limit and the torques saturate for the rest
of the run. A real autopilot declares the vehicle landed, puts the rotors to idle, resets its integrators and
disarms. :class:`LandDetector` decides "landed"; the shells act on it:

- :func:`quadfo_mav.simulate.simulate`: rotors to idle, the controller ``reset()`` once and then not stepped
  (frozen) while landed, the time series' ``landed`` column set;
- the offboard client (:mod:`quadfo_mav.offboard.pilot`), with ``landing.handover: controller``: the scenario
  stops there, the flight sequence lands and disarms the vehicle as it does at the scenario's end. By default
  (``landing.handover: autopilot``) the client hands the final descent to the vehicle's own LAND instead and
  ends on the vehicle's landed state (docs/offboard.md, Landing), so this detector does not come into play.

Landed = all of these held continuously for ``hold_s`` (``config/land_detector.yaml``, units in the names):

1. the reference asks to be on the ground: its height above ground ≤ ``ref_max_height_m`` and its vertical
   velocity ≤ ``ref_max_climb_m_s`` (so a vehicle standing on the ground before a takeoff is never "landed");
2. the vehicle is close to the ground: height above ground ≤ ``max_height_m``;
3. no vertical movement: |ż| ≤ ``max_climb_rate_m_s``; no horizontal movement: |v_xy| ≤
   ``max_horizontal_speed_m_s``;
4. the controller does not try to lift off: thrust demand ≤ ``max_thrust_weight_ratio`` · m g.

Once landed the state latches (the thrust demand is then idle, it no longer counts) until the reference asks
to leave the ground (condition 1 fails): then :meth:`LandDetector.update` returns False again and the shell
flies on from a reset controller, as from the start of a run.

The ground is the height where the scenario started (``ground_z_m``: the scenario's start in the simulation,
the vehicle's position when it armed in a flight).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Mapping

from .config import CONFIG_DIR, Num, load_yaml, validate, with_overrides

__all__ = ["LandDetectorConfig", "LandDetector", "LAND_DETECTOR_SCHEMA", "load_land_detector",
           "land_detector_from_dict"]

LAND_DETECTOR_SCHEMA = {
    "ref_max_height_m": Num(0.0, 10.0, unit="m"),
    "ref_max_climb_m_s": Num(0.0, 10.0, unit="m/s"),
    "max_height_m": Num(0.0, 10.0, lo_open=True, unit="m"),
    "max_climb_rate_m_s": Num(0.0, 10.0, lo_open=True, unit="m/s"),
    "max_horizontal_speed_m_s": Num(0.0, 100.0, lo_open=True, unit="m/s"),
    "max_thrust_weight_ratio": Num(0.0, 10.0, lo_open=True),
    "hold_s": Num(0.0, 60.0, unit="s"),
}


@dataclass(frozen=True)
class LandDetectorConfig:
    """``config/land_detector.yaml`` (see there for the provenance of each default)."""

    ref_max_height_m: float = 0.01
    ref_max_climb_m_s: float = 0.0
    max_height_m: float = 0.05
    max_climb_rate_m_s: float = 0.25
    max_horizontal_speed_m_s: float = 1.5
    max_thrust_weight_ratio: float = 1.1
    hold_s: float = 1.0

    def as_config(self) -> dict[str, float]:
        return asdict(self)


def land_detector_from_dict(data: Mapping[str, Any], source: str) -> LandDetectorConfig:
    return LandDetectorConfig(**validate(data, LAND_DETECTOR_SCHEMA, source))


def load_land_detector(overrides: Mapping[str, Any] | None = None) -> LandDetectorConfig:
    """``config/land_detector.yaml`` with a ``--config`` file's ``land_detector`` section on top, validated."""
    path = CONFIG_DIR / "land_detector.yaml"
    return land_detector_from_dict(*with_overrides(load_yaml(path), path, overrides))


class LandDetector:
    """Landed-state decision for one vehicle; ``update`` once per control tick (vehicle time)."""

    def __init__(self, config: LandDetectorConfig, mass_kg: float, gravity_m_s2: float, ground_z_m: float = 0.0):
        self.config = config
        self.ground_z_m = float(ground_z_m)
        self._thrust_max = config.max_thrust_weight_ratio * mass_kg * gravity_m_s2
        self.reset()

    def reset(self) -> None:
        self.landed = False
        self.landed_at_s: float | None = None
        """Vehicle time of the latest transition to landed (None: not landed since the reset)."""
        self._since: float | None = None

    def reference_on_ground(self, ref_z_m: float, ref_vz_m_s: float) -> bool:
        c = self.config
        return ref_z_m - self.ground_z_m <= c.ref_max_height_m and ref_vz_m_s <= c.ref_max_climb_m_s

    def update(self, t_s: float, pos_nwu_m, vel_nwu_m_s, ref_z_m: float, ref_vz_m_s: float,
               thrust_n: float) -> bool:
        """Landed at ``t_s``? ``thrust_n`` is the thrust the controller demanded last (N)."""
        c = self.config
        if not self.reference_on_ground(ref_z_m, ref_vz_m_s):
            self.landed, self._since = False, None
            return False
        if self.landed:
            return True
        vx, vy, vz = vel_nwu_m_s
        ok = (pos_nwu_m[2] - self.ground_z_m <= c.max_height_m and abs(vz) <= c.max_climb_rate_m_s
              and math.hypot(vx, vy) <= c.max_horizontal_speed_m_s and thrust_n <= self._thrust_max)
        if not ok:  # also NaN anywhere: not landed
            self._since = None
            return False
        if self._since is None:
            self._since = t_s
        if t_s - self._since >= c.hold_s - 1e-9:
            self.landed, self.landed_at_s = True, t_s
        return self.landed
