"""`quadfo-mav tune`: tune a controller's gains for a vehicle (quadfo_mav/tuning, docs/tuning.md).

    quadfo-mav tune --controller ptfsmc|pttsmm|pid [--vehicle FILE] [--output attitude|torque] [--budget EVALS]
                    [--seed S] [--jobs J] [--engine auto|vector|scalar] [--accel auto|numpy|numba]
                    [--config FILE] [--tuning FILE] --out DIR

With ``--controller`` given more than once, each is tuned into ``DIR/<name>`` with the same budget, objective,
sample and seed, and ``DIR/comparison.md`` compares them on one held-out sample (the equal-effort comparison).
A killed run resumes from its last generation when started again with the same arguments; a larger
``--budget`` extends a finished one. Progress: a bar on stderr when it is a terminal, one line at the end
otherwise.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ..config import ConfigError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--controller", action="append", metavar="NAME",
                        help="ptfsmc, pttsmm or pid; repeat for an equal-effort comparison")
    parser.add_argument("--vehicle", metavar="FILE", help="vehicle YAML (default config/vehicle.yaml), e.g. "
                                                          "config/vehicles/px4_sih.yaml")
    parser.add_argument("--output", default="torque", metavar="attitude|torque",
                        help="what the gains drive: torque (own attitude law, default) or attitude (an autopilot's "
                             "attitude loop flies the setpoint, as SET_ATTITUDE_TARGET)")
    parser.add_argument("--budget", default="100", metavar="EVALS",
                        help="gain sets to evaluate, each over the whole tuning sample (default 100)")
    parser.add_argument("--seed", default="0", metavar="S", help="seed of the sample and of CMA-ES (default 0)")
    parser.add_argument("--jobs", default="1", metavar="J", help="worker processes (default 1)")
    parser.add_argument("--engine", default="auto", metavar="auto|vector|scalar",
                        help="simulator of the evaluations: vector (batched) or scalar (simulate()); auto (default): "
                             "vector wherever it can fly the problem, on the compiled path always, on the NumPy "
                             "path in batches of >= 32 flights; else scalar")
    parser.add_argument("--accel", default="auto", metavar="auto|numpy|numba",
                        help="the vector engine's implementation: numpy, numba (compiled: every gain set's fractional "
                             "orders in one batch; pip install 'quadfo-mav[fast]'), auto (default: numba where "
                             "installed and it can fly the problem: torque output); same results")
    parser.add_argument("--config", metavar="FILE", help="a --config file to start from (its gains, vehicle, scenario)")
    parser.add_argument("--tuning", metavar="FILE", help="partial config/tuning.yaml: flight, sample, objective, optimiser")
    parser.add_argument("--out", required=True, metavar="DIR", help="output directory (also the checkpoint)")


def _int(name: str, value: str, lo: int) -> int:
    try:
        v = int(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} {value!r} is not allowed: expected a whole number >= {lo}") from None
    if v < lo:
        raise ConfigError(f"{name} {value!r} is not allowed: expected a whole number >= {lo}")
    return v


def progress_bar(stream=None):
    """The tune's progress display, in one place: ``start(total, done, flights_per_eval)`` returns
    ``tick(n_evaluations, best_score)``. tqdm on a terminal; otherwise one line when the run ends."""
    err = sys.stderr if stream is None else stream

    def start(total: int, done: int, per_eval: int):
        t0 = time.perf_counter()
        count = [done]
        if getattr(err, "isatty", lambda: False)():
            from tqdm import tqdm
            bar = tqdm(total=total, initial=done, unit="eval", file=err, dynamic_ncols=True)

            def tick(n: int, best: float) -> None:
                bar.update(n)
                bar.set_postfix(best=f"{best:.4g}", flights=count[0] * per_eval)
                count[0] += n
                if bar.n + 1 > total:
                    bar.close()
            return tick

        def tick_quiet(n: int, best: float) -> None:
            count[0] += n
            if count[0] + 1 > total:  # stays quiet until the end
                err.write(f"tune: {count[0]} evaluations ({count[0] * per_eval} flights) in "
                          f"{time.perf_counter() - t0:.0f} s, best score {best:.4g}\n")
        return tick_quiet
    return start


def run(args: argparse.Namespace) -> int:
    from ..controllers import CONTROLLERS, OUTPUTS
    from ..tuning.session import TuneArgs, compare, tune_one

    names = args.controller or []
    if not names:
        raise ConfigError("--controller is required: one of " + ", ".join(CONTROLLERS) + " (repeat to compare)")
    for n in names:
        if n not in CONTROLLERS:
            raise ConfigError(f"--controller {n!r} is not allowed: expected one of {', '.join(CONTROLLERS)}")
    if len(set(names)) != len(names):
        raise ConfigError("--controller: a controller is listed twice")
    if args.output not in OUTPUTS:
        raise ConfigError(f"--output {args.output!r} is not allowed: expected one of {', '.join(OUTPUTS)}")
    a = TuneArgs(controller=names[0], output=args.output, vehicle_file=args.vehicle, config_file=args.config,
                 tuning_file=args.tuning, budget=_int("--budget", args.budget, 1), seed=_int("--seed", args.seed, 0),
                 jobs=_int("--jobs", args.jobs, 1), out=Path(args.out))
    from ..tuning.session import make_problem
    from ..tuning.settings import load_tuning
    from ..tuning.vector_evaluate import batch_width, make_evaluator, resolve_engine, unsupported

    settings = load_tuning(a.tuning_file)
    problem = make_problem(a, settings)
    from ..tuning.space import start_values
    from ..vector.accel import resolve_accel

    accel, note = "numpy", None
    if args.engine != "scalar" and unsupported(problem) is None:
        accel, note = resolve_accel(args.accel, [problem.build(start_values(problem.gains, problem.space,
                                                                             problem.controller))])
    engine, message = resolve_engine(problem, args.engine, batch_width(problem, settings, a.jobs), accel)
    print(f"{message}, {a.jobs} worker(s)" + (f"; {note}" if engine == "vector" and note else ""), file=sys.stderr)
    factory = lambda p: make_evaluator(p, engine, a.jobs, accel)  # noqa: E731
    try:
        if len(names) == 1:
            facts = tune_one(a, progress_bar(), evaluator_factory=factory, engine=engine)
            _print(facts, a.out)
        else:
            results = compare(a, names, progress_bar(), evaluator_factory=factory, engine=engine)
            for n, f in results.items():
                _print(f, a.out / n)
            print(f"comparison: {a.out / 'comparison.md'}")
    except KeyboardInterrupt:
        print(f"quadfo-mav tune: interrupted; the last finished generation is saved in {a.out} - "
              "run the same command again to resume", file=sys.stderr)
        return 130
    return 0


def _print(f, out: Path) -> None:
    ho = f.get("held_out")
    line = (f"{f['controller']} ({f['output']}): score {f['start_score']:.4g} -> {f['best_score']:.4g} on the tuning "
            f"sample, {f['evaluations']} evaluations, {f['wall_s']:g} s")
    if ho:
        line += (f"; held-out {ho['start']['score']:.4g} -> {ho['tuned']['score']:.4g} "
                 f"({'better' if ho['tuned_beats_start'] else 'NOT better'})")
    print(line)
    print(f"preset: {out / 'preset.yaml'}  report: {out / 'report.md'}")
