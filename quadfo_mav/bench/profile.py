"""Profiles behind docs/performance.md: where the time of a controller step and of the in-process loop goes.

    python -m quadfo_mav.bench.profile controller [--name ptfsmc] [--seconds 5] [--top 20]
    python -m quadfo_mav.bench.profile inprocess  [--name ptfsmc] [--seconds 20] [--top 20]
    python -m quadfo_mav.bench.profile fractional [--method sumexp] [--top 20]

cProfile (deterministic, adds per-call overhead, so it exaggerates many small calls) by default;
``--pyinstrument`` uses the sampling profiler instead when it is installed. Nothing here is a bench figure.
"""
from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys


def _work(args):
    if args.what == "controller":
        from .control import record_flight

        ctl, _, _ = record_flight(args.name, args.seconds)
        inner, calls = ctl.inner, list(ctl.calls)
        inner.reset()

        def work():
            for s, r in calls:
                inner.update(s, r)

        return work
    if args.what == "inprocess":
        from quadfo_mav.config import load_vehicle
        from quadfo_mav.plant import Plant
        from quadfo_mav.scenario import load_scenario
        from quadfo_mav.simulate import simulate

        from .control import build

        vehicle = load_vehicle()
        scenario = load_scenario("paper")
        ctl = build(args.name, vehicle, scenario)
        return lambda: simulate(ctl, Plant(vehicle), scenario, duration_s=args.seconds)
    from . import fractional as F
    from quadfo_mav.fractional import make_operator

    method, options = F.VARIANTS[args.method]
    spec = F.CHANNEL_SPEC
    op = make_operator([k for k, _, _ in spec], [a for _, a, _ in spec], F.DT, method=method, **options)
    rows = list(F.inputs(int(args.seconds * F.RATE_HZ), spec))

    def work():
        op.reset()
        for x in rows:
            op.step(x)

    return work


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m quadfo_mav.bench.profile", description=__doc__.split("\n")[0])
    ap.add_argument("what", choices=("controller", "inprocess", "fractional"))
    ap.add_argument("--name", default="ptfsmc", help="controller (ptfsmc, pttsmm, pid)")
    ap.add_argument("--method", default="sumexp", help="fractional variant (sumexp, oustaloup, gl_short, gl_full)")
    ap.add_argument("--seconds", type=float, default=5.0, help="simulated seconds (history for fractional)")
    ap.add_argument("--top", type=int, default=20)
    ap.add_argument("--sort", default="tottime", choices=("tottime", "cumulative"))
    ap.add_argument("--pyinstrument", action="store_true", help="sampling profiler (if installed)")
    args = ap.parse_args(argv)
    work = _work(args)
    if args.pyinstrument:
        try:
            from pyinstrument import Profiler
        except ImportError:
            print("pyinstrument is not installed; falling back to cProfile", file=sys.stderr)
        else:
            p = Profiler(interval=0.0002)
            p.start()
            work()
            p.stop()
            print(p.output_text(unicode=True, color=False, show_all=False))
            return 0
    pr = cProfile.Profile()
    pr.enable()
    work()
    pr.disable()
    buf = io.StringIO()
    pstats.Stats(pr, stream=buf).strip_dirs().sort_stats(args.sort).print_stats(args.top)
    print(buf.getvalue())
    return 0


if __name__ == "__main__":
    sys.exit(main())
