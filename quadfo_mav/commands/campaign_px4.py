"""``quadfo-mav campaign-px4``: fly each controller N times against PX4 SIH and tabulate the outcome.

::

    quadfo-mav campaign-px4 --flights 5 --out runs/px4-campaign          # ptfsmc, pttsmm, pid; speed factor 2
    quadfo-mav campaign-px4 --controllers pttsmm --flights 10 --speed 2 --realtime 10 --out runs/pttsmm10

Each flight starts a PX4 SIH of its own from the shared folder (``$QUADFO_SHARED`` or ``../shared``) and flies
the paper scenario with attitude output (:func:`quadfo_mav.testing.px4_flight.fly_px4`), the client on the
barometer's height (``--height-source baro``, the default; ``autopilot``: EKF2's). One line per flight is
appended to ``OUT/flights.jsonl`` as soon as it ends (flushed), so an interrupted campaign keeps what it flew
and a restarted one (same ``--out``) resumes with the flights still missing. The table gives, per controller:
exit codes, flights landed (PX4's ON_GROUND) and disarmed, clean landings
(:meth:`~quadfo_mav.testing.px4_flight.Px4Flight.landing_problems`, as tests/test_px4_sih.py), and the
median [min, max] of the tracking RMSE over 0-50 s of scenario time (up to the hand-over to PX4's LAND) on the
estimate (EKF2's LOCAL_POSITION_NED, what the controller flies on) and on SIH's ground truth (HIL_STATE_QUATERNION,
recorded per flight beside the client), the flown estimate's error (estimate − truth: EKF2's, with the barometer's
height as z under ``--height-source baro``), and the ground contacts in flight seen on the truth (more than
``CONTACT_MAX_S`` of them is not a clean landing) (:func:`quadfo_mav.testing.px4_flight.truth_window`). ``--reanalyse`` measures the flights already in
``OUT`` again from their run directories (after the analysis changed) before flying the missing ones.

PX4's UDP ports are fixed: run one campaign per host or network namespace.
"""
from __future__ import annotations

import argparse
import asyncio
import datetime
import json
import math
import sys
from pathlib import Path

import numpy as np

from ..config import ConfigError

CONTROLLERS = ("ptfsmc", "pttsmm", "pid")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--controllers", default=",".join(CONTROLLERS), metavar="LIST",
                        help="comma-separated controllers (default: ptfsmc,pttsmm,pid)")
    parser.add_argument("--flights", type=int, default=5, metavar="N", help="flights per controller (default 5)")
    parser.add_argument("--speed", type=float, default=2.0, metavar="K",
                        help="PX4_SIM_SPEED_FACTOR (default 2; 4 starves a loaded 2-core machine)")
    parser.add_argument("--realtime", type=int, default=0, metavar="PRIO",
                        help="run PX4, the client and the relay under SCHED_FIFO at PRIO (needs CAP_SYS_NICE)")
    parser.add_argument("--scenario", default="paper", metavar="NAME|FILE")
    parser.add_argument("--out", default=None, metavar="DIR", help="campaign directory (default runs/px4-<time>)")
    parser.add_argument("--px4-param", action="append", default=[], metavar="NAME=VALUE",
                        help="a PX4 parameter set at each PX4's start (repeatable): a vehicle configuration other "
                             "than SIH's default, e.g. EKF2_HGT_REF=0 (baro height); said in the table's title")
    parser.add_argument("--height-source", choices=("autopilot", "baro"), default="baro",
                        help="the client's estimate.height_source: baro (default: the barometer's height since "
                             "the start; on EKF2's the vehicle sat on the ground in flight in 24 of 30 flights, "
                             "docs/offboard.md) or autopilot (EKF2's z); said in the table's title")
    parser.add_argument("--reanalyse", action="store_true",
                        help="measure the flights already in --out again from their run directories")


def parse_px4_params(items: list[str]) -> dict[str, str]:
    """``--px4-param`` values (``NAME=VALUE``) as {NAME: VALUE}; ConfigError naming the bad one."""
    params = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name or not name.replace("_", "").isalnum() or not value.strip():
            raise ConfigError(f"--px4-param {item!r}: expected NAME=VALUE, e.g. EKF2_HGT_REF=0")
        params[name.upper()] = value.strip()
    return params


def flight_record(res, controller: str, index: int) -> dict:
    """The JSON line of one flight."""
    L = res.landing
    problems = res.landing_problems()
    return {
        "controller": controller, "index": index, "rc": res.rc, "landed": res.landed, "disarmed": res.disarmed,
        "left_offboard": res.left_offboard, "excursion": "excursion" in res.flight_log, "clean_landing": not problems,
        "problems": problems,
        "rmse_cm": list(res.rmse_cm), "rmse_cm_10_50": list(res.rmse_cm_10_50),
        "est_rmse_cm_0_50": list(res.rmse_est_cm_0_50), "truth_rmse_cm": list(res.rmse_truth_cm_0_50),
        "ekf2_error_cm": list(res.ekf2_error_cm_0_50), "contact_in_flight_s": res.contact_in_flight_s,
        "landing_s": L.duration_s, "drift_truth_m": L.drift_truth_m, "slide_truth_m": L.slide_truth_m,
        "after_on_ground_truth_m": L.after_on_ground_truth_m, "climb_truth_m": L.climb_truth_m,
        "wall_s": res.wall_s, "exit_line": _exit_line(res.flight_log) or res.stderr[-200:],
        "run_dir": str(res.run_dir),
    }


def _exit_line(log: str) -> str:
    lines = [ln for ln in log.splitlines() if " exit " in ln]
    return lines[-1].split(" exit ", 1)[1].strip() if lines else ""


def load_records(path: Path) -> list[dict]:
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue  # a line cut by an interruption: that flight is flown again
    return out


def _spread(values: list) -> str:
    v = np.array([x for x in values if x is not None and math.isfinite(x)])
    if v.size == 0:
        return "n/a"
    return f"{np.median(v):.1f} [{v.min():.1f}, {v.max():.1f}]"


def _axes(rs: list[dict], key: str) -> str:
    """x / y / z of a per-flight (3,) figure as median [min, max]; n/a where the records lack it."""
    return " / ".join(_spread([(r.get(key) or [None] * 3)[k] for r in rs]) for k in range(3))


def table(records: list[dict], controllers: tuple[str, ...]) -> str:
    """The markdown table of a campaign: cm, median [min, max] over the flights, scenario time 0-50 s."""
    head = ("| controller | flights | exit codes | landed / disarmed | clean landings | RMSE x / y / z on the estimate "
            "| RMSE x / y / z on the truth | estimate error (flown estimate − truth) RMS x / y / z | ground contact in flight "
            "(truth): flights, longest | slide below 0.2 m (m), max |\n"
            "|---|---|---|---|---|---|---|---|---|---|")
    rows = [head]
    for c in controllers:
        rs = [r for r in records if r["controller"] == c]
        if not rs:
            continue
        codes: dict = {}
        for r in rs:
            codes[r["rc"]] = codes.get(r["rc"], 0) + 1
        slides = [r["slide_truth_m"] for r in rs if r["slide_truth_m"] is not None and math.isfinite(r["slide_truth_m"])]
        slide = f"{max(slides):.2f}" if slides else "n/a"
        contact = [r.get("contact_in_flight_s") for r in rs]
        contact = [v for v in contact if v is not None and math.isfinite(v)]
        touched = f"{sum(v > 0 for v in contact)} of {len(contact)}, {max(contact):.1f} s" if contact else "n/a"
        rows.append(
            f"| {c} | {len(rs)} | {', '.join(f'{k}: {v}' for k, v in sorted(codes.items(), key=str))} | "
            f"{sum(r['landed'] for r in rs)} / {sum(r['disarmed'] for r in rs)} | "
            f"{sum(r['clean_landing'] for r in rs)} of {len(rs)} | {_axes(rs, 'est_rmse_cm_0_50')} | "
            f"{_axes(rs, 'truth_rmse_cm')} | {_axes(rs, 'ekf2_error_cm')} | {touched} | {slide} |")
    return "\n".join(rows)


async def campaign(out: Path, controllers: tuple[str, ...], flights: int, speed: float, realtime: int,
                   scenario: str, say=print, reanalyse: bool = False, px4_params: dict | None = None,
                   height_source: str = "baro") -> list[dict]:
    from ..testing.px4_flight import flight_from_dir, fly_px4

    out.mkdir(parents=True, exist_ok=True)
    path = out / "flights.jsonl"
    records = load_records(path)
    if reanalyse and records:
        records = [flight_record(flight_from_dir(Path(r["run_dir"]).parent, r["controller"]), r["controller"],
                                 r["index"]) | {"exit_line": r["exit_line"], "wall_s": r["wall_s"]} for r in records]
        tmp = path.with_suffix(".tmp")
        tmp.write_text("".join(json.dumps(r) + "\n" for r in records))
        tmp.replace(path)
    done = {(r["controller"], r["index"]) for r in records}
    for i in range(flights):  # interleaved, so that slow drifts of the machine's load spread over all controllers
        for c in controllers:
            if (c, i) in done:
                continue
            res = await fly_px4(out / f"{c}-{i:02d}", c, speed_factor=speed, realtime_priority=realtime,
                                scenario=scenario, px4_params=px4_params, height_source=height_source)
            rec = flight_record(res, c, i)
            with path.open("a") as f:
                f.write(json.dumps(rec) + "\n")
                f.flush()
            records.append(rec)
            say(f"[{c} {i + 1}/{flights}] {res.describe()}")
    return records


def run(args: argparse.Namespace) -> int:
    from ..testing.autopilots import Px4Sih

    controllers = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
    bad = [c for c in controllers if c not in CONTROLLERS]
    if bad or not controllers:
        raise ConfigError(f"--controllers {args.controllers!r}: expected a comma-separated list of "
                          f"{', '.join(CONTROLLERS)}")
    if args.flights < 1:
        raise ConfigError(f"--flights {args.flights}: expected an integer >= 1")
    if not (0.1 <= args.speed <= 20):
        raise ConfigError(f"--speed {args.speed:g}: expected a number in [0.1, 20]")
    params = parse_px4_params(args.px4_param)
    why = Px4Sih.unavailable()
    if why:
        print(f"quadfo-mav campaign-px4: {why}", file=sys.stderr)
        return 1
    out = Path(args.out) if args.out else Path("runs") / datetime.datetime.now().strftime("px4-%Y%m%d-%H%M%S")
    records = asyncio.run(campaign(out, controllers, args.flights, args.speed, args.realtime, args.scenario,
                                   say=lambda s: print(s, file=sys.stderr, flush=True), reanalyse=args.reanalyse,
                                   px4_params=params, height_source=args.height_source))
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%d %b %Y %H:%M UTC")
    text = (f"PX4 SIH campaign, {args.flights} flight(s) per controller, PX4_SIM_SPEED_FACTOR {args.speed:g}, "
            f"scenario {args.scenario}, {stamp}"
            + f", client height source {args.height_source}"
            + (f", PX4 parameters {' '.join(f'{k}={v}' for k, v in params.items())} (not SIH's default)" if params else "")
            + "\n\n" + table(records, controllers))
    (out / "table.md").write_text(text + "\n")
    print(text)
    ok = all(r["clean_landing"] for r in records)
    return 0 if ok else 1
