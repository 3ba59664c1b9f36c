"""`quadfo-mav bench`: measure the speed of the fractional operators, controllers, plant and whole loops.

See :mod:`quadfo_mav.bench` and docs/performance.md for what each figure means.
"""
from __future__ import annotations

import argparse
import json
import sys

from quadfo_mav.bench import SECTIONS, format_table, run_bench
from quadfo_mav.progress import progress


def _sections(value: str) -> list[str]:
    out = [v.strip() for v in value.split(",") if v.strip()]
    bad = [v for v in out if v not in SECTIONS]
    if bad or not out:
        raise argparse.ArgumentTypeError(f"unknown section {', '.join(bad) or repr(value)}; choose from {', '.join(SECTIONS)}")
    return out


def _positive(value: str) -> int:
    try:
        n = int(value)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"--repeats must be a whole number >= 1, got {value!r}")
    return n


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    parser.add_argument("--quick", action="store_true",
                        help="short runs (5 s of operator history, 1-3 s flights, fewer repeats): real measurements, "
                             "for tests and CI")
    parser.add_argument("--only", action="append", type=_sections, metavar="SECTION",
                        help=f"run only these sections (repeatable or comma-separated): {', '.join(SECTIONS)}")
    parser.add_argument("--repeats", type=_positive, metavar="N",
                        help="repeats of each micro-benchmark (default 9, quick 5); whole loops use at most 3")


def run(args: argparse.Namespace) -> int:
    only = None if not args.only else tuple(s for group in args.only for s in group)
    sections = [s for s in SECTIONS if only is None or s in only]
    started: list[str] = []
    with progress(total=len(sections), unit="section", desc="bench", stream=sys.stderr) as bar:
        def on_section(section: str) -> None:
            if started:
                bar.update(1)
            started.append(section)
            bar.note(section)

        result = run_bench(only=only, quick=args.quick, repeats=args.repeats, progress=on_section)
        bar.update(len(sections) - bar.n)
        bar.note(f"sections {', '.join(f'{k} {v:.0f} s' for k, v in result['elapsed_s'].items())}")
    if args.json:
        print(json.dumps(result, indent=1, default=_jsonable))
    else:
        print(format_table(result))
    return 0


def _jsonable(o):
    if isinstance(o, tuple):
        return list(o)
    if hasattr(o, "item"):
        return o.item()
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")
