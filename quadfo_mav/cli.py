"""The ``quadfo-mav`` command line: a thin dispatcher to one module per subcommand.

``quadfo-mav [--connect URL] ...`` flies a vehicle (the bundled SITL when no URL is given); the other
subcommands are ``sim``, ``replay``, ``report``, ``tune``, ``bench`` and ``campaign-px4``. Each lives in
``quadfo_mav/commands/<name>.py`` (``-`` read as ``_``) with ``add_arguments(parser)`` and ``run(args) -> exit code``.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from .config import ConfigError

SUBCOMMANDS = {
    "fly": "fly a vehicle over MAVLink (the default; without --connect, the bundled SITL)",
    "sim": "run controllers on the plant in-process (the paper's experiment), no MAVLink",
    "replay": "re-feed a recorded flight through the controller and compare the setpoints bit for bit",
    "report": "(re)draw the plots and report.md of a run directory",
    "tune": "tune a controller's gains for a vehicle (CMA-ES over Monte-Carlo flights) into a --config preset",
    "bench": "measure speed: fractional operators, controllers, plant, whole loops",
    "campaign-px4": "fly each controller N times against PX4 SIH (shared folder) and tabulate exit, landing, RMSE",
}


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="quadfo-mav",
        description="Predefined-time fractional-order sliding mode control of quadrotors over MAVLink.",
        epilog="Without a subcommand, 'fly' is assumed: 'quadfo-mav --connect udpin:0.0.0.0:14540'.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, help_text in SUBCOMMANDS.items():
        module = importlib.import_module(f"quadfo_mav.commands.{name.replace('-', '_')}")
        p = sub.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or (argv[0] not in SUBCOMMANDS and argv[0] not in ("-h", "--help")):
        argv.insert(0, "fly")
    args = _parser().parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except ConfigError as e:
        print(f"quadfo-mav: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("quadfo-mav: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
