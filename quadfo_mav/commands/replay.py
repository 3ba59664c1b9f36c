"""`quadfo-mav replay RUN_DIR/flight.tlog [--config FILE]`: re-feed a recorded flight, compare the setpoints.

The recorded vehicle messages go, in order, through a controller rebuilt from the run directory's
``config.yaml`` (see :mod:`quadfo_mav.offboard.replay`); every SET_ATTITUDE_TARGET / SET_ACTUATOR_CONTROL_TARGET it
produces is compared bit for bit with the one the flight sent. Exit 0 and "identical" when all match, 1 and
the first difference (setpoint index, vehicle time, field, recorded vs replayed value) otherwise, 2 for bad
input. ``--config`` applies overrides on top of the recorded configuration (sections as in config.yaml, e.g.
``ptfsmc: {position: {gamma: 5.5}}``), to see what a change would have commanded.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from ..config import ConfigError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("tlog", metavar="TLOG", help="RUN_DIR/flight.tlog (or the run directory itself)")
    parser.add_argument("--config", metavar="FILE", help="overrides applied on top of the recorded config.yaml")


def run(args: argparse.Namespace) -> int:
    from ..offboard.replay import replay_command

    path = Path(args.tlog)
    if path.is_dir():
        path = path / "flight.tlog"
    if not path.exists():
        raise ConfigError(f"{path}: no such tlog")
    code, line = replay_command(str(path), args.config)
    print(line)
    return code
