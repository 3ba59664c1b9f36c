"""How a flight ended on the ground, from its run directory: exit, landed, disarmed, excursion, slide after
touchdown, tracking RMSE on the truth and on the estimate; and the table of many seeded flights
(``quadfo-mav fly --seeds 0-9``, docs/offboard.md "Landing").

Judged on the ground truth (``truth.npz``, the bundled SITL's or ``--truth``), not on the estimate the
controller flew: a GPS-grade estimate can be 0.5 m off in height, so "landed" on it says little.

- *landed*: the truth ends within ``LANDED_HEIGHT_M`` of its height before arming (not at rest as well: the
  record ends when the client exits, which after a disarm on the vehicle's landed state can be the sample of
  the touchdown itself, still at the land speed);
- *disarmed*: the vehicle's last heartbeat state (the embedded SITL's, in ``summary.json``) or, without it,
  the client's own "landed and disarmed";
- *touchdown*: a truth sample at most ``TOUCHDOWN_HEIGHT_M`` above the start height after the vehicle was
  airborne (above ``AIRBORNE_HEIGHT_M``) since the previous one; the last is the landing, those before it are
  *ground contacts in flight* (the height estimate off by the flight level); *slide*: the largest horizontal
  distance from the landing's touchdown in the rest of the record, up to the disarm (a vehicle pushed across
  the ground, or bouncing off it, slides).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

LANDED_HEIGHT_M = 0.05
TOUCHDOWN_HEIGHT_M = 0.02
AIRBORNE_HEIGHT_M = 0.3


@dataclass(frozen=True)
class Landing:
    code: int
    reason: str
    landed: bool | None
    disarmed: bool | None
    excursion: bool
    touchdown_s: float | None
    """Vehicle time of the touchdown (truth), None when it never came down."""
    slide_m: float | None
    contacts_in_flight: int
    """Touchdowns before the last one (the vehicle met the ground and went on flying)."""
    rmse_truth_m: tuple | None
    """Tracking RMSE x, y, z on the true state (the scenario's samples the controller answered)."""
    rmse_estimate_m: tuple | None
    """The same on the estimate the controller flew."""

    @property
    def ok(self) -> bool:
        return (self.code == 0 and bool(self.landed) and bool(self.disarmed) and not self.excursion
                and self.contacts_in_flight == 0 and self.slide_m is not None and self.slide_m <= MAX_SLIDE_M)


MAX_SLIDE_M = 0.05
"""A landing that slides farther than this after touchdown is not one that holds (ours)."""


def touchdowns(pos_m: np.ndarray) -> list[int]:
    """Indices of the touchdowns of a truth track (NWU, m; its first sample on the ground before takeoff)."""
    if len(pos_m) == 0:
        return []
    h = pos_m[:, 2] - pos_m[0, 2]
    out, i = [], 0
    while True:
        up = np.flatnonzero(h[i:] > AIRBORNE_HEIGHT_M)
        if len(up) == 0:
            return out
        i += up[0]
        down = np.flatnonzero(h[i:] <= TOUCHDOWN_HEIGHT_M)
        if len(down) == 0:
            # the record ends as the vehicle comes down (the client exits on the disarm; the truth after the
            # lockstep release arrives at wall-clock pace): its last sample on the ground is the touchdown
            if h[-1] <= LANDED_HEIGHT_M:
                out.append(len(h) - 1)
            return out
        i += down[0]
        out.append(i)


def touchdown_and_slide(t_s: np.ndarray, pos_m: np.ndarray) -> tuple[float | None, float | None, int]:
    """(time of the last touchdown, slide after it, touchdowns before it) of a truth track."""
    td = touchdowns(pos_m)
    if not td:
        return None, None, 0
    i = td[-1]
    d = np.hypot(pos_m[i:, 0] - pos_m[i, 0], pos_m[i:, 1] - pos_m[i, 1])
    return float(t_s[i]), float(d.max()), len(td) - 1


def landing_of(run_dir: str | Path) -> Landing:
    """The :class:`Landing` of one run directory (``summary.json``, ``metrics.json``, ``truth.npz``)."""
    d = Path(run_dir)
    summary = json.loads((d / "summary.json").read_text(encoding="utf-8"))
    code, reason = int(summary["exit_code"]), str(summary.get("reason", ""))
    landed = touchdown = slide = None
    contacts = 0
    truth = d / "truth.npz"
    if truth.exists():
        with np.load(truth) as z:
            t, p = z["t_vehicle_s"], z["pos_nwu_m"]
        if len(t):
            landed = bool(abs(p[-1, 2] - p[0, 2]) <= LANDED_HEIGHT_M)
            touchdown, slide, contacts = touchdown_and_slide(t, p)
    sitl = summary.get("sitl") or {}
    disarmed = (not sitl["armed"]) if "armed" in sitl else ("disarmed" in reason if code == 0 else None)
    rt = re = None
    mpath = d / "metrics.json"
    if mpath.exists():
        m = json.loads(mpath.read_text(encoding="utf-8"))
        c = next(iter(m["controllers"].values()))
        re = tuple(c[a]["rmse"] for a in "xyz")
        if c.get("on_truth"):
            rt = tuple(c["on_truth"][a]["rmse"] for a in "xyz")
    return Landing(code, reason, landed, disarmed, "excursion" in reason, touchdown, slide, contacts, rt, re)


def _yn(v: bool | None) -> str:
    return "?" if v is None else ("yes" if v else "**no**")


def _cm(v: tuple | None) -> str:
    return "-" if v is None else " / ".join(f"{100 * x:.1f}" for x in v)


def landing_table(rows: list[tuple[str, str, int, Landing]]) -> str:
    """Markdown: one row per flight (controller, output, seed), then one summary line per controller and output."""
    lines = ["| controller | output | seed | exit | landed | disarmed | excursion | ground contacts in flight "
             "| slide after touchdown (cm) | RMSE x / y / z on truth (cm) | on the estimate (cm) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for c, o, s, r in rows:
        exit_text = str(r.code) if r.code == 0 else f"**{r.code}**: {r.reason.split(';')[0][:70]}"
        slide = "-" if r.slide_m is None else f"{100 * r.slide_m:.1f}"
        lines.append(f"| {c} | {o} | {s} | {exit_text} | {_yn(r.landed)} | {_yn(r.disarmed)} | "
                     f"{'**yes**' if r.excursion else 'no'} | {r.contacts_in_flight or 0} | {slide} | {_cm(r.rmse_truth_m)} | {_cm(r.rmse_estimate_m)} |")
    lines.append("")
    groups: dict[tuple[str, str], list[Landing]] = {}
    for c, o, _s, r in rows:
        groups.setdefault((c, o), []).append(r)
    for (c, o), rs in groups.items():
        slides = [r.slide_m for r in rs if r.slide_m is not None]
        worst = f"{100 * max(slides):.1f} cm" if slides else "-"
        med = [float(np.median([r.rmse_truth_m[i] for r in rs if r.rmse_truth_m])) * 100 if any(r.rmse_truth_m for r in rs)
               else math.nan for i in range(3)]
        lines.append(f"- {c}, {o}: {sum(r.ok for r in rs)} of {len(rs)} exit 0, landed and disarmed with no "
                     f"excursion, no ground contact in flight and a slide of at most {100 * MAX_SLIDE_M:g} cm (largest slide {worst}; median RMSE on truth "
                     f"{med[0]:.1f} / {med[1]:.1f} / {med[2]:.1f} cm)")
    return "\n".join(lines)


def parse_seeds(text: str) -> list[int]:
    """``0-9``, ``0,3,5`` or a mix (``0-2,7``) → the seeds in order; ValueError otherwise."""
    seeds: list[int] = []
    for part in text.split(","):
        a, sep, b = part.strip().partition("-")
        if not a.isdigit() or (sep and not b.isdigit()):
            raise ValueError(f"{text!r}: expected seeds like 0-9 or 0,3,5")
        lo, hi = int(a), int(b) if sep else int(a)
        if hi < lo:
            raise ValueError(f"{text!r}: {part} is an empty range")
        seeds.extend(range(lo, hi + 1))
    return seeds
