"""`quadfo-mav sim`: not built yet (see the tracker)."""
from __future__ import annotations

import argparse
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    pass


def run(args: argparse.Namespace) -> int:
    print("quadfo-mav: 'sim' is not available yet", file=sys.stderr)
    return 2
