"""`quadfo-mav fly` (the default command): fly a vehicle over MAVLink with PTFSMC or a comparator.

    quadfo-mav [fly] [--connect URL] [--scenario NAME|FILE] [--controller ptfsmc|pttsmm|pid]
                     [--output attitude|torque] [--rate HZ] [--config FILE] [--out DIR]
                     [--signing-key FILE] [--require-signed] [--dry-run] [--takeover] [--duration S]
                     [--fractional-method M] [--lockstep] [--truth URL|none] [--sensors P] [--quiet]

Without ``--connect`` the bundled SITL is started on a free loopback port, in lockstep, and the paper's
scenario is flown with the full torque cascade (``--output torque``); with ``--connect`` the output defaults to
``attitude`` (SET_ATTITUDE_TARGET, what PX4 and ArduPilot accept). The run directory is described in
:mod:`quadfo_mav.offboard.rundir`; the metrics table goes to stdout, the flight log to stderr.

Exit codes: 0 flight complete (or dry run passed), 1 a step failed, 2 bad input (config, URL, key file),
3 failsafe in flight, 4 the vehicle left OFFBOARD or disarmed, 130 interrupted.
"""
from __future__ import annotations

import argparse
import asyncio
import sys
import time
from pathlib import Path

from ..config import ConfigError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--connect", metavar="URL",
                        help="vehicle link: udpin:HOST:PORT, udpout:HOST:PORT, udp:, tcp:HOST:PORT, /dev/ttyX:BAUD "
                             "(default: start the bundled SITL on loopback, in lockstep)")
    parser.add_argument("--truth", metavar="URL",
                        help="ground truth (HIL_STATE_QUATERNION) to record beside the estimate, e.g. "
                             "udpin:127.0.0.1:19410 for PX4 SIH (default: the bundled SITL's, without --connect; "
                             "'none': no truth)")
    parser.add_argument("--sensors", choices=("perfect", "mocap", "gps"),
                        help="without --connect: the bundled SITL's sensor profile (config/sensors.yaml; default "
                             "the config's sensors.profile, perfect)")
    parser.add_argument("--seed", metavar="N", help="without --connect: seed of the bundled SITL's sensors (default 0)")
    parser.add_argument("--seeds", metavar="LIST",
                        help="without --connect: fly once per seed (0-9, 0,3,5), and per controller and output when "
                             "--controller / --output are comma lists, into --out DIR/<controller>-<output>-<seed>; "
                             "then print the landing table (exit, landed, disarmed, slide after touchdown, RMSE on "
                             "truth and estimate; quadfo_mav/offboard/landings.py); exit 0 only if every flight landed")
    parser.add_argument("--scenario", default="paper", metavar="NAME|FILE", help="scenario (default: paper)")
    parser.add_argument("--controller", default="ptfsmc", metavar="NAME", help="ptfsmc (default), pttsmm or pid")
    parser.add_argument("--output", metavar="MODE",
                        help="attitude (SET_ATTITUDE_TARGET) or torque (SET_ACTUATOR_CONTROL_TARGET group 0); "
                             "default: torque without --connect, attitude with it")
    parser.add_argument("--rate", metavar="HZ", help="control and setpoint rate (default 250)")
    parser.add_argument("--config", metavar="FILE",
                        help="YAML with sections vehicle/ptfsmc/pttsmm/pid/scenario/offboard overriding the bundled values")
    parser.add_argument("--out", metavar="DIR", help="run directory (default: runs/fly-<timestamp>)")
    parser.add_argument("--signing-key", metavar="FILE", help="MAVLink 2 signing key (32 raw bytes or 64 hex; chmod 600)")
    parser.add_argument("--require-signed", action="store_true",
                        help="with --signing-key: drop unsigned vehicle traffic")
    parser.add_argument("--dry-run", action="store_true", help="connect, check, print the plan; never arm")
    parser.add_argument("--takeover", action="store_true", help="accept a vehicle already armed in another mode")
    parser.add_argument("--duration", metavar="S", help="fly only the first S seconds of the scenario")
    parser.add_argument("--fractional-method", metavar="M", help="sumexp, oustaloup or gl (PTFSMC)")
    parser.add_argument("--lockstep", action="store_true",
                        help="with --connect: the vehicle is a bundled SITL started with 'quadfo-sitl --lockstep' "
                             "(its clock waits for our setpoints; output defaults to torque as for the embedded SITL)")
    parser.add_argument("--quiet", action="store_true", help="only warnings and errors on stderr")
    parser.add_argument("--no-plots", action="store_true",
                        help="write the run directory without its figures (`quadfo-mav report DIR` draws them later)")


class _Printer:
    def __init__(self, quiet: bool):
        self.quiet = quiet
        self.t0 = time.monotonic()

    def __call__(self, level: str, text: str) -> None:
        if self.quiet and level in ("info", "vehicle"):
            return
        tag = {"info": "", "vehicle": "vehicle: ", "warning": "warning: ", "error": "error: "}.get(level, "")
        print(f"[{time.monotonic() - self.t0:8.3f}] {tag}{text}", file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    if args.seeds is not None:
        return _run_seeds(args)
    return _run_one(args)


def _run_seeds(args: argparse.Namespace) -> int:
    """``--seeds``: the same flight per seed (and controller, output), one after the other; the landing table."""
    from ..offboard.landings import landing_of, landing_table, parse_seeds

    if args.connect is not None or args.seed is not None:
        raise ConfigError("--seeds flies the bundled SITL once per seed: it takes no --connect and no --seed")
    try:
        seeds = parse_seeds(args.seeds)
    except ValueError as e:
        raise ConfigError(f"--seeds {e}") from None
    base = Path(args.out) if args.out else Path("runs") / time.strftime("seeds-%Y%m%d-%H%M%S")
    controllers = args.controller.split(",")
    outputs = (args.output or "torque").split(",")
    rows = []
    for c in controllers:
        for o in outputs:
            for s in seeds:
                one = argparse.Namespace(**{**vars(args), "seeds": None, "seed": str(s), "controller": c,
                                            "output": o, "out": str(base / f"{c}-{o}-{s}")})
                code = _run_one(one, echo=False)
                if code in (2, 130):  # a bad option, or Ctrl-C / SIGTERM: the campaign stops, not only this flight
                    return code
                rows.append((c, o, s, landing_of(one.out)))
                print(f"{c} {o} seed {s}: exit {code}", file=sys.stderr, flush=True)
    print(landing_table(rows))
    return 0 if all(r.ok for *_, r in rows) else 1


def _run_one(args: argparse.Namespace, echo: bool = True) -> int:
    from ..mavlink.link import LinkError, parse_url
    from ..mavlink.signing import SigningKeyError, load_key
    from ..offboard.flight import plan_from_options
    from ..offboard.priority import realtime
    from ..offboard.session import run_flight

    if args.connect is not None:
        try:
            parse_url(args.connect)
        except ValueError as e:
            raise ConfigError(f"--connect: {e}") from None
    truth_url = None if args.truth in (None, "none") else args.truth
    if truth_url is not None:
        try:
            parse_url(truth_url)
        except ValueError as e:
            raise ConfigError(f"--truth: {e}") from None
    sitl_options = None
    if args.connect is None:
        from ..config import load_overrides
        from ..sensing import load_sensors

        sections = load_overrides(args.config) if args.config else {}
        sitl_options = {"sensors": load_sensors(sections.get("sensors"), args.sensors)}
        if args.seed is not None:
            if not args.seed.isdigit():
                raise ConfigError(f"--seed {args.seed!r} is not allowed: expected a whole number >= 0")
            sitl_options["seed"] = int(args.seed)
    elif args.sensors is not None or args.seed is not None:
        raise ConfigError("--sensors and --seed choose the bundled SITL's sensors: they need no --connect (a real "
                          "vehicle has its own)")
    if args.require_signed and not args.signing_key:
        raise ConfigError("--require-signed needs --signing-key FILE")
    plan = plan_from_options(connect=args.connect, scenario=args.scenario, controller=args.controller,
                             output=args.output, rate_hz=args.rate, config_file=args.config,
                             duration_s=args.duration, dry_run=args.dry_run, takeover=args.takeover,
                             fractional_method=args.fractional_method, lockstep=args.lockstep)
    key = None
    if args.signing_key:
        try:
            key = load_key(args.signing_key)
        except SigningKeyError as e:
            raise ConfigError(str(e)) from None
    require = args.require_signed or bool(plan.settings["signing"]["require_signed"] and key is not None)
    with realtime(plan.settings["control"]["realtime_priority"]):  # refused here, before anything is written
        out = Path(args.out) if args.out else Path("runs") / time.strftime("fly-%Y%m%d-%H%M%S")
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ConfigError(f"--out {str(out)!r}: cannot create the run directory: {e.strerror}") from None
        try:
            result = asyncio.run(run_flight(plan, out, url=args.connect, signing_key=key, require_signed=require,
                                            log=_Printer(args.quiet), truth_url=truth_url, sitl_options=sitl_options,
                                            truth=args.truth != "none", plots=not args.no_plots))
        except LinkError as e:
            print(f"quadfo-mav: {e}", file=sys.stderr)
            return 2
    if echo:
        print(result.text, file=sys.stdout)
    return result.code
