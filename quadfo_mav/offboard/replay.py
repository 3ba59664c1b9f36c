"""Replay: re-feed a recorded flight's vehicle messages through the same controller, compare every setpoint.

The flight's ``config.yaml`` (next to its ``flight.tlog``) rebuilds the exact plan (:mod:`.flight`); a fresh
:class:`~quadfo_mav.offboard.pilot.Pilot` then gets, in the recorded order, every message the vehicle sent,
with the tlog's timestamps as its wall clock, and its housekeeping ``timer`` at the live watchdog's period
on that clock. What the pilot produces is compared with what the live pilot sent (our own frames in the same
tlog): every SET_ATTITUDE_TARGET / SET_ACTUATOR_CONTROL_TARGET, in order, payload byte for byte (that is,
each float32 field bit for bit).

Events that are not vehicle messages but change the flight are in the tlog too: a Ctrl-C is announced to the
vehicle by a STATUSTEXT (:data:`INTERRUPT_TEXT`), which the replay turns back into an interrupt.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import yaml

from ..config import ConfigError, load_overrides
from ..mavlink.codec import Codec
from ..mavlink.tlog import read_tlog
from .client import INTERRUPT_TEXT, WATCHDOG_PERIOD_S
from .flight import plan_from_config
from .pilot import SETPOINT_TYPES


@dataclass
class Difference:
    index: int
    """0-based index of the setpoint in the flight's setpoint stream."""
    t_vehicle_s: float | None
    field: str
    recorded: Any
    replayed: Any

    def __str__(self) -> str:
        t = f"{self.t_vehicle_s:.3f} s" if self.t_vehicle_s is not None else "?"
        return (f"setpoint #{self.index} (vehicle time {t}): {self.field}: recorded {self.recorded!r}, "
                f"replayed {self.replayed!r}")


@dataclass
class ReplayResult:
    recorded: int
    replayed: int
    difference: Difference | None
    vehicle_messages: int
    exit_code: int | None
    """Exit code of the replayed flight's sequence (None if it did not finish within the log)."""

    @property
    def identical(self) -> bool:
        return self.difference is None


def _payload(frame: bytes) -> bytes:
    """The payload bytes of a MAVLink 2 frame (MAVLink 2 trims trailing zeros the same way on both sides)."""
    return bytes(frame[10:10 + frame[1]])


def _stamp_s(m) -> float | None:
    if m.get_type() == "SET_ATTITUDE_TARGET":
        return m.time_boot_ms / 1000.0
    return m.time_usec / 1e6


def _fields(m) -> list[tuple[str, Any]]:
    out = []
    for name in m.get_fieldnames():
        v = getattr(m, name)
        if isinstance(v, (list, tuple)):
            out += [(f"{name}[{i}]", x) for i, x in enumerate(v)]
        else:
            out.append((name, v))
    return out


def _bits(v: Any) -> Any:
    return struct.pack("<f", v) if isinstance(v, float) else v


def _first_difference(i: int, rec, rep_frame: bytes, rep_msg) -> Difference | None:
    if rec.msg.get_type() != rep_msg.get_type():
        return Difference(i, _stamp_s(rec.msg), "message", rec.msg.get_type(), rep_msg.get_type())
    if _payload(rec.frame) == _payload(rep_frame):
        return None
    back = Codec(255, 0).decode(rep_frame)
    rep = back[0] if back else rep_msg
    for (name, a), (_n, b) in zip(_fields(rec.msg), _fields(rep)):
        if _bits(a) != _bits(b) and not (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)):
            return Difference(i, _stamp_s(rec.msg), name, a, b)
    return Difference(i, _stamp_s(rec.msg), "payload", _payload(rec.frame).hex(), _payload(rep_frame).hex())


def load_run_config(tlog_path: Path) -> dict[str, Any]:
    cfg = tlog_path.parent / "config.yaml"
    if not cfg.exists():
        raise ConfigError(f"{tlog_path}: no config.yaml next to it (replay needs the flight's run directory)")
    try:
        return yaml.safe_load(cfg.read_text(encoding="utf-8"))
    except yaml.YAMLError as e:
        raise ConfigError(f"{cfg}: not valid YAML: {e}") from None


def replay(tlog_path: str | Path, config: Mapping[str, Any] | None = None,
           overrides: Mapping[str, Any] | None = None) -> ReplayResult:
    """Replay ``tlog_path`` with the flight's config (default: the ``config.yaml`` beside it)."""
    path = Path(tlog_path)
    if not path.exists():
        raise ConfigError(f"{path}: no such tlog")
    cfg = load_run_config(path) if config is None else config
    plan = plan_from_config(cfg, str(path.parent / "config.yaml"), overrides)
    pilot = plan.build_pilot()
    ident = plan.settings["identity"]
    me = (ident["source_system"], ident["source_component"])
    vehicle = (ident["target_system"], ident["target_component"])
    enc = Codec(*me)
    recorded: list = []
    replayed: list = []  # (frame, msg)
    n_vehicle = 0
    started = False
    next_timer = 0.0

    def take(out: list) -> None:
        for m in out:
            if m.get_type() in SETPOINT_TYPES:
                replayed.append((enc.encode(m), m))

    for rec in read_tlog(path):
        m = rec.msg
        if m is None:
            continue
        now = rec.t_us / 1e6
        if not started:
            started = True
            take(pilot.start(now))
            next_timer = now + WATCHDOG_PERIOD_S
        while next_timer <= now and pilot.finished is None:
            take(pilot.timer(next_timer))
            next_timer += WATCHDOG_PERIOD_S
        src = (m.get_srcSystem(), m.get_srcComponent())
        if src == me:
            name = m.get_type()
            if name in SETPOINT_TYPES:
                recorded.append(rec)
            elif name == "STATUSTEXT" and pilot.finished is None:
                text = m.text if isinstance(m.text, str) else bytes(m.text).decode("utf-8", "replace")
                if text.split("\0", 1)[0] == INTERRUPT_TEXT:
                    take(pilot.interrupt(now))
        elif src == vehicle and pilot.finished is None:
            n_vehicle += 1
            take(pilot.handle(m, now))
    diff = None
    for i, (rec, (frame, msg)) in enumerate(zip(recorded, replayed)):
        diff = _first_difference(i, rec, frame, msg)
        if diff is not None:
            break
    if diff is None and len(recorded) != len(replayed):
        i = min(len(recorded), len(replayed))
        extra = recorded[i].msg if len(recorded) > i else replayed[i][1]
        diff = Difference(i, _stamp_s(extra), "count", len(recorded), len(replayed))
    code = pilot.finished.code if pilot.finished is not None else None
    return ReplayResult(len(recorded), len(replayed), diff, n_vehicle, code)


def replay_command(tlog: str, config_file: str | None = None) -> tuple[int, str]:
    """(exit code, one line) for ``quadfo-mav replay``: 0 and "identical", else 1 and the first difference."""
    overrides = load_overrides(config_file) if config_file else None
    r = replay(tlog, overrides=overrides)
    if r.recorded == 0:
        return 1, f"{tlog}: the log holds no setpoints to compare"
    if r.identical:
        return 0, f"identical: {r.recorded} setpoints replayed bit for bit from {r.vehicle_messages} vehicle messages"
    return 1, f"different: {r.difference} ({r.recorded} recorded, {r.replayed} replayed)"
