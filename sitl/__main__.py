"""``quadfo-sitl`` / ``python -m sitl``: run the bundled PX4-like vehicle.

Exit codes: 0 after a clean stop (Ctrl-C, SIGTERM, ``--duration``), 1 if a link cannot be opened (port in
use, unknown host, missing device), 2 for bad input (URL, config, parameter, key file). Errors are one line
on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import signal
import sys
from typing import TYPE_CHECKING

from quadfo_mav.config import ConfigError, load_overrides, load_vehicle
from quadfo_mav.mavlink.link import LinkError, parse_url
from quadfo_mav.mavlink.signing import SigningKeyError, load_key

from .params import ParamError, ParamTable, parse_param_assignments

# sitl.server (and through it the controllers package, which loads scipy) is imported only once the
# command line is valid, so that --help and bad input answer at once.
from . import DEFAULT_LINKS

if TYPE_CHECKING:
    from .server import SitlOptions

PROG = "quadfo-sitl"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG,
        description="A PX4-like simulated quadrotor (system 1, component 1) speaking MAVLink 2. "
                    "By default it sends to 127.0.0.1:14540 (offboard APIs) and 127.0.0.1:14550 (ground "
                    "station) from ports of its own and talks to whoever answers, like PX4's SITL.",
        epilog="Docs: docs/sitl.md (links, parameters, modes, failsafes, the lockstep protocol).",
    )
    p.add_argument("--link", action="append", metavar="URL",
                   help="udpout:HOST:PORT, udpin:HOST:PORT, udp:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or "
                        "/dev/ttyX:BAUD; repeatable (default: " + " ".join(DEFAULT_LINKS) + ")")
    p.add_argument("--sensors", choices=("perfect", "mocap", "gps"),
                   help="sensor profile (config/sensors.yaml; default: the config's 'sensors.profile', perfect): "
                        "perfect = the true state, mocap = millimetre white noise, gps = IMU + GPS + baro through "
                        "an EKF2-like estimator (docs/sensing.md)")
    p.add_argument("--truth", metavar="URL", default="udpout:127.0.0.1:19410",
                   help="where to send the true state as HIL_STATE_QUATERNION at 100 Hz, like PX4 SIH "
                        "(default udpout:127.0.0.1:19410; 'none': do not)")
    p.add_argument("--config", metavar="FILE", help="a quadfo-mav --config file; its 'vehicle' section is used")
    p.add_argument("--vehicle", metavar="FILE", help="vehicle file (default config/vehicle.yaml)")
    p.add_argument("--scenario", metavar="NAME", help="scenario whose disturbances act on the vehicle (e.g. paper)")
    p.add_argument("--dist-start", choices=("offboard", "armed", "boot"), default="offboard",
                   help="time origin of the scenario's disturbances (default: first entry into OFFBOARD)")
    p.add_argument("--lockstep", action="store_true",
                   help="advance only when the lockstep client answers (see docs/sitl.md)")
    p.add_argument("--lockstep-timeout", type=float, default=5.0, metavar="S",
                   help="wall seconds without an answer before lockstep gives up and free-runs (default 5)")
    p.add_argument("--speed", type=float, default=1.0, metavar="FACTOR",
                   help="free-running speed, times real time (default 1)")
    p.add_argument("--tlog", metavar="FILE", help="write every frame sent and received to this tlog")
    p.add_argument("--seed", type=int, default=0, help="seed of the sensor noise (default 0)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="initial parameter value, e.g. COM_OF_LOSS_T=0.5 or SIM_POS_NOISE=0.02; repeatable")
    p.add_argument("--noise", action="store_true",
                   help="typical sensor noise: SIM_POS_NOISE=0.01 SIM_VEL_NOISE=0.02 SIM_ATT_NOISE=0.002 "
                        "SIM_GYRO_NOISE=0.005 (explicit --param values win)")
    p.add_argument("--signing-key", metavar="FILE",
                   help="MAVLink 2 signing key (32 raw bytes or 64 hex chars, mode 600): sign everything, "
                        "accept only signed frames")
    p.add_argument("--accept-mavlink1", action="store_true", help="accept MAVLink 1 frames (dropped by default)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after this much simulated time")
    p.add_argument("-v", "--verbose", action="store_true", help="log every STATUSTEXT and peer")
    p.add_argument("-q", "--quiet", action="store_true", help="only errors and the summary line")
    return p


def options_from_args(a: argparse.Namespace) -> SitlOptions:
    """Validate everything before anything starts; raises ValueError/ConfigError with one line."""
    links = tuple(a.link) if a.link else DEFAULT_LINKS
    for url in links:
        parse_url(url)
    truth = () if a.truth in (None, "", "none") else (a.truth,)
    for url in truth:
        parse_url(url)
    if not a.speed > 0 or a.speed > 1000:
        raise ValueError(f"bad --speed {a.speed:g}: expected a factor in (0, 1000]")
    if not a.lockstep_timeout > 0:
        raise ValueError(f"bad --lockstep-timeout {a.lockstep_timeout:g}: expected seconds > 0")
    if a.duration is not None and not a.duration > 0:
        raise ValueError(f"bad --duration {a.duration:g}: expected seconds > 0")
    sections = load_overrides(a.config) if a.config else {}
    vehicle = load_vehicle(a.vehicle, sections.get("vehicle"))
    from quadfo_mav.sensing import load_sensors

    sensors = load_sensors(sections.get("sensors"), a.sensors)
    params = {}
    if a.noise:
        params.update(SIM_POS_NOISE=0.01, SIM_VEL_NOISE=0.02, SIM_ATT_NOISE=0.002, SIM_GYRO_NOISE=0.005)
    params.update(parse_param_assignments(a.param))
    ParamTable(vehicle, params)  # unknown names and out-of-range values fail here, before anything starts
    key = load_key(a.signing_key) if a.signing_key else None
    if a.scenario:
        from quadfo_mav.scenario import load_scenario

        load_scenario(a.scenario)  # fail early with the scenario module's own message
    from .server import SitlOptions

    return SitlOptions(links=links, vehicle=vehicle, scenario=a.scenario, dist_start=a.dist_start,
                       lockstep=a.lockstep, speed=a.speed, tlog=a.tlog, seed=a.seed, params=params,
                       signing_key=key, lockstep_timeout_s=a.lockstep_timeout,
                       accept_mavlink1=a.accept_mavlink1, truth_links=truth,
                       sensors=sensors)


async def _amain(opts, duration):
    from .server import Sitl

    sitl = Sitl(opts)
    await sitl.start()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            loop.add_signal_handler(sig, sitl.request_stop)
        except (NotImplementedError, RuntimeError):  # pragma: no cover - non-POSIX
            pass
    try:
        await sitl.run(duration)
    finally:
        await sitl.aclose()
    return sitl


def main(argv=None) -> int:
    a = build_parser().parse_args(argv)
    level = logging.WARNING if a.quiet else logging.DEBUG if a.verbose else logging.INFO
    logging.basicConfig(level=level, format=f"{PROG}: %(message)s", stream=sys.stderr)
    try:
        opts = options_from_args(a)
    except (ValueError, ConfigError, SigningKeyError, ParamError) as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return 2
    try:
        sitl = asyncio.run(_amain(opts, a.duration))
    except LinkError as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return 1
    except (ValueError, ParamError) as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # pragma: no cover - the signal handler normally catches it
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 0
    print(f"{PROG}: stopped: {sitl.summary()}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
