"""One ``quadfo-mav tune``: configuration → problem and sample → CMA-ES → preset, convergence plot, report; and
the equal-effort comparison of several controllers (the same budget, objective, sample and held-out sample).

The imperative shell around the pure pieces (:mod:`.space`, :mod:`.sample`, :mod:`.objective`) and the
evaluator seam (:mod:`.evaluate`). Files written to the output directory (docs/tuning.md):

- ``preset.yaml``: a ``--config`` file (sim and fly) with the tuned gains, the vehicle (with ``--vehicle``) and
  a ``provenance`` section (objective, sample, budget, seed, best score, score of the starting gains, engine);
- ``convergence.png``, ``report.md``, ``heldout.json``: starting against tuned gains on held-out samples;
- ``state.pkl``, ``history.json``: the checkpoint a killed run resumes from, and its history.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..config import ConfigError, load_overrides, load_vehicle
from ..controllers import load_gains
from ..land_detector import load_land_detector
from ..scenario import load_scenario
from . import sample as sampling
from . import tuner
from .evaluate import Evaluator, Problem, ScalarEvaluator
from .objective import METRICS, summary
from .settings import load_tuning
from .space import load_space, preset_section, start_values


@dataclass
class TuneArgs:
    controller: str
    output: str = "torque"
    vehicle_file: str | None = None
    config_file: str | None = None
    tuning_file: str | None = None
    budget: int = 100
    seed: int = 0
    jobs: int = 1
    out: Path = Path("tune")


def make_problem(a: TuneArgs, settings: Mapping[str, Any], held_out: bool = False) -> Problem:
    """The :class:`Problem` of a tune (``held_out``: with the held-out flight's duration and steps)."""
    overrides = load_overrides(a.config_file)
    vehicle = load_vehicle(a.vehicle_file, overrides.get("vehicle"))
    gains = load_gains(a.controller, overrides.get(a.controller), output=a.output)
    space = load_space(a.controller, a.output, overrides.get(a.controller))
    f = settings["flight"]
    sc = load_scenario(f["scenario"], overrides.get("scenario"))
    h = settings["held_out"]
    dur = (h if held_out else f)["duration_s"]
    if dur > 0:
        sc = sc.replace(duration_s=dur)
    dt, cdt = (h["dt_s"], h["control_dt_s"]) if held_out else (f["dt_s"], f["control_dt_s"])
    return Problem(a.controller, a.output, vehicle, gains, space, sc, dt, cdt, f["autopilot_attitude_dt_s"],
                   dict(settings["sample"]["noise_profile"]), land_detector=load_land_detector(overrides.get("land_detector")))


def identity(a: TuneArgs, problem: Problem, settings: Mapping[str, Any], samples: Sequence[Mapping[str, Any]]) -> str:
    return tuner.fingerprint({
        "controller": a.controller, "output": a.output, "vehicle": problem.vehicle.as_config(),
        "gains": problem.gains, "space": [p.__dict__ for p in problem.space], "samples": samples,
        "settings": {k: v for k, v in settings.items() if k not in ("source", "held_out")}, "seed": a.seed,
    })


def _sorted_gain_set(space, g: Mapping[str, float]) -> dict[str, float]:
    return {p.key: float(g[p.key]) for p in space}


def held_out_samples(settings: Mapping[str, Any], seed: int) -> list[dict[str, Any]]:
    return sampling.draw(settings["sample"], settings["held_out"]["size"], seed + settings["held_out"]["seed_offset"])


def evaluate_held_out(problem: Problem, gain_sets: Sequence[Mapping[str, float]], settings: Mapping[str, Any],
                      seed: int, jobs: int, evaluator_factory=None) -> np.ndarray:
    samples = held_out_samples(settings, seed)
    factory = evaluator_factory or (lambda p: ScalarEvaluator(p, jobs))
    ev = factory(problem)
    try:
        return ev.evaluate(list(gain_sets), samples)
    finally:
        close = getattr(ev, "close", None)
        if close:
            close()


def tune_one(a: TuneArgs, progress: Callable[[int, int, int], Callable[[int, float], None]] | None = None,
             evaluator_factory: Callable[[Problem], Evaluator] | None = None, held_out: bool = True,
             engine: str = "scalar", settings: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Run (or resume) one tune into ``a.out``; returns the facts written to preset.yaml's provenance.
    ``settings``: config/tuning.yaml as loaded (default: load it with ``a.tuning_file``)."""
    settings = load_tuning(a.tuning_file) if settings is None else settings
    problem = make_problem(a, settings)
    start = start_values(problem.gains, problem.space, f"config/controllers/{a.controller}.yaml")
    samples = sampling.draw(settings["sample"], settings["sample"]["size"], a.seed)
    try:
        a.out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ConfigError(f"--out {str(a.out)!r}: cannot create the directory: {e.strerror}") from None
    ident = identity(a, problem, settings, samples)
    opt = settings["optimiser"]
    factory = evaluator_factory or (lambda p: ScalarEvaluator(p, a.jobs))
    ev = factory(problem)
    tick = None
    try:
        prior = tuner.load_state(a.out, ident)
        if progress is not None:
            tick = progress(a.budget, prior.evaluations if prior else 0, len(samples))
        st = tuner.run(ev, problem.space, start, samples, settings["objective"], a.budget, a.seed, opt["sigma0"],
                       opt["popsize"], a.out, ident,
                       on_generation=(lambda s, n: tick(n, s.best["score"])) if tick else None)
    finally:
        close = getattr(ev, "close", None)
        if close:
            close()
    best = _sorted_gain_set(problem.space, st.best["gains"])
    facts: dict[str, Any] = {
        "tool": "quadfo-mav tune", "engine": engine, "controller": a.controller, "output": a.output,
        "vehicle": a.vehicle_file or "config/vehicle.yaml", "config_file": a.config_file,
        "seed": a.seed, "budget": a.budget, "evaluations": st.evaluations, "generations": len(st.generations),
        "popsize": int(st.es.popsize), "flights_per_evaluation": len(samples),
        "flights": st.evaluations * len(samples), "wall_s": round(st.wall_s, 1), "jobs": a.jobs,
        "objective": settings["objective"], "flight": settings["flight"],
        "sample": {k: (list(v) if isinstance(v, tuple) else v) for k, v in settings["sample"].items()},
        "sample_seed": a.seed, "start_gains": _sorted_gain_set(problem.space, start), "tuned_gains": best,
        "start_score": st.start_score, "best_score": st.best["score"],
        "best_found_at_evaluation": st.best["evaluation"],
    }
    if held_out:
        hp = make_problem(a, settings, held_out=True)
        m = evaluate_held_out(hp, [start, best], settings, a.seed, a.jobs, evaluator_factory)
        obj = settings["objective"]
        ho = {"size": settings["held_out"]["size"], "seed": a.seed + settings["held_out"]["seed_offset"],
              "duration_s": hp.scenario.duration_s, "dt_s": hp.dt_s, "control_dt_s": hp.control_dt_s,
              "start": summary(m[0], obj), "tuned": summary(m[1], obj)}
        ho["tuned_beats_start"] = bool(ho["tuned"]["score"] < ho["start"]["score"])
        facts["held_out"] = ho
        (a.out / "heldout.json").write_text(json.dumps({"held_out": ho, "metrics_columns": list(METRICS),
                                                        "metrics": m.tolist()}, indent=1) + "\n", encoding="utf-8")
    write_preset(a, problem, best, facts)
    write_convergence_plot(a.out, st)
    write_report(a, problem, facts)
    return facts


def _plain(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, Path):
        return str(x)
    return x


def write_preset(a: TuneArgs, problem: Problem, best: Mapping[str, float], facts: Mapping[str, Any]) -> Path:
    from .preset import dump

    doc: dict[str, Any] = {a.controller: preset_section(a.controller, a.output, problem.gains_for(best), problem.space)}
    if a.vehicle_file:
        doc["vehicle"] = _plain(problem.vehicle.as_config())
    doc["provenance"] = {k: v for k, v in _plain(facts).items() if v is not None}
    head = (f"# quadfo-mav tune preset: {a.controller}, --output {a.output}, vehicle {facts['vehicle']}.\n"
            f"# Use with --config (quadfo-mav sim{' --output attitude' if a.output == 'attitude' else ''} / fly"
            f"{' --output attitude' if a.output == 'attitude' else ''}).\n"
            f"# Budget {facts['budget']} evaluations ({facts['evaluations']} used, {facts['flights']} flights of "
            f"{problem.scenario.duration_s:g} s, {facts['engine']} engine, {facts['wall_s']:g} s wall); "
            f"score {facts['start_score']:.4g} -> {facts['best_score']:.4g} on the tuning sample.\n")
    path = a.out / "preset.yaml"
    tuner.write_atomic(path, dump(_plain(doc), head))
    return path


def write_convergence_plot(out: Path, st: tuner.TuneState) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.axhline(st.start_score, color="grey", ls="--", label="starting gains")
    ev, best, allx, ally = [1], [st.start_score], [], []
    for g in st.generations:
        n0 = g["evaluations"] - len(g["scores"])
        allx += [n0 + i + 1 for i in range(len(g["scores"]))]
        ally += g["scores"]
        ev.append(g["evaluations"])
        best.append(g["best_score"])
    if allx:
        ax.scatter(allx, ally, s=6, color="tab:blue", alpha=0.4, label="evaluated gain sets")
    ax.step(ev, best, where="post", color="tab:red", label="best so far")
    ax.set_yscale("log")
    ax.set_xlabel("evaluations")
    ax.set_ylabel("robust score (lower is better)")
    ax.set_title("quadfo-mav tune: convergence")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "convergence.png", dpi=110)
    plt.close(fig)


_SUMMARY_ROWS = (("score", "robust score (objective)"), ("mean_cost", "mean flight cost"),
                 ("worst_cost", "worst flight cost"), ("iae_pos_per_s_m", "position IAE / T (m)"),
                 ("iae_att_per_s_rad", "attitude IAE / T (rad)"), ("tv_torque_fs_per_s", "torque TV / T (full scale/s)"),
                 ("saturation_fraction", "time saturated (fraction)"), ("max_pos_err_m", "max position error (m)"),
                 ("failed", "diverged or excursion (flights)"))


def sensing_regime(sample_cfg: Mapping[str, Any]) -> str:
    """The sample's sensing, in words (a verdict holds in this regime only)."""
    lo, hi = sample_cfg["sensor_noise"]
    prof = sample_cfg["noise_profile"]
    if hi <= 0.0 or not any(v > 0 for v in prof.values()):
        return "perfect measurements (no sensor noise)"
    return (f"white sensor noise at {lo:g}..{hi:g} x (1 sigma) position {prof['pos_m']:g} m, velocity "
            f"{prof['vel_m_s']:g} m/s, angles {prof['euler_rad']:g} rad, rates {prof['euler_rate_rad_s']:g} rad/s "
            + ("(motion-capture grade; not GPS/EKF-grade)" if hi * prof["pos_m"] < 0.01 else
               "(white, uncorrelated: not the slow wander of a GPS/EKF estimate)"))


def _sample_words(sample_cfg: Mapping[str, Any]) -> str:
    r = lambda k: f"{sample_cfg[k][0]:g}..{sample_cfg[k][1]:g}"  # noqa: E731
    rates = sample_cfg.get("control_dt_s") or ()
    return (f"mass x {r('mass')}, inertia x {r('inertia')}, motor time constant x {r('motor_time_constant')}, "
            f"disturbance x {r('disturbance')}, start offset {r('initial_error_m')} m"
            + (f"; controller at {' / '.join(f'{1 / x:g}' for x in rates)} Hz, in turn" if rates else "")
            + "; sensing: " + sensing_regime(sample_cfg))


def _g(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def write_report(a: TuneArgs, problem: Problem, facts: Mapping[str, Any]) -> None:
    obj = facts["objective"]
    lines = [f"# Tune: {a.controller}, output {a.output}", "",
             f"Vehicle `{facts['vehicle']}`; {facts['evaluations']} of a budget of {facts['budget']} evaluations "
             f"({facts['generations']} CMA-ES generations of {facts['popsize']}, each evaluation "
             f"{facts['flights_per_evaluation']} flights of {problem.scenario.duration_s:g} s at "
             f"dt {problem.dt_s:g} s / control {problem.control_dt_s:g} s), {facts['engine']} engine, "
             f"{facts['jobs']} worker(s), {facts['wall_s']:g} s wall; seed {facts['seed']}.", "",
             f"Objective: weights {obj['weights']}, divergence penalty {obj['divergence_penalty']:g} (excursion "
             f"{obj['excursion_m']:g} m), robust score: {obj['robust']}"
             + (f" at level {obj['cvar_level']:g}" if obj["robust"] == "cvar" else "") + ".", "",
             f"Sample ({facts['flights_per_evaluation']} flights, seed {facts['sample_seed']}; the same for every gain "
             f"set): {_sample_words(facts['sample'])}.", "",
             f"Tuning sample score: starting gains {facts['start_score']:.4g}, tuned {facts['best_score']:.4g} "
             f"(found at evaluation {facts['best_found_at_evaluation']}).", "", "![convergence](convergence.png)", "",
             "| gain | unit | bounds | scale | start | tuned |", "|---|---|---|---|---|---|"]
    for p in problem.space:
        lines.append(f"| `{p.key}` | {p.unit or '-'} | [{p.lo:g}, {p.hi:g}] | {p.scale} | "
                     f"{facts['start_gains'][p.key]:.4g} | {facts['tuned_gains'][p.key]:.4g} |")
    ho = facts.get("held_out")
    if ho:
        lines += ["", "## Held-out samples", "",
                  f"{ho['size']} flights drawn with seed {ho['seed']} (the tuner never saw them), "
                  f"{ho['duration_s']:g} s at dt {ho['dt_s']:g} s / control {ho['control_dt_s']:g} s.", "",
                  "| metric | starting gains | tuned gains |", "|---|---|---|"]
        for k, label in _SUMMARY_ROWS:
            lines.append(f"| {label} | {_g(ho['start'][k])} | {_g(ho['tuned'][k])} |")
        verdict = ("The tuned gains beat the starting gains on the held-out samples"
                   if ho["tuned_beats_start"] else
                   "The tuned gains do NOT beat the starting gains on the held-out samples")
        lines += ["", f"**Verdict:** {verdict} (robust score {ho['start']['score']:.4g} -> {ho['tuned']['score']:.4g})."]
    lines += ["", "Files: `preset.yaml` (use with `--config`), `history.json`, `heldout.json`, `state.pkl` "
                  "(the checkpoint; rerun the same command to resume or extend the budget)."]
    (a.out / "report.md").write_text("\n".join(lines) + "\n", encoding="utf-8")


def compare(base: TuneArgs, controllers: Sequence[str], progress=None, evaluator_factory=None,
            engine: str = "scalar") -> dict[str, Any]:
    """Tune each controller with the same budget, objective, sample and seed into ``base.out/<name>``, then fly
    all tuned presets on one held-out sample; write ``comparison.md`` and ``comparison.json``."""
    results = {}
    settings = load_tuning(base.tuning_file)  # read once: every controller gets the same, whatever happens to the file
    for name in controllers:
        a = replace(base, controller=name, out=base.out / name)
        results[name] = tune_one(a, progress, evaluator_factory, engine=engine, settings=settings)
    lines = _comparison_lines(base, results)
    (base.out / "comparison.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    (base.out / "comparison.json").write_text(json.dumps(_plain(results), indent=1) + "\n", encoding="utf-8")
    return results


def verdicts(results: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """Sentences computed from the held-out figures of an equal-effort comparison."""
    out = []
    ho = {n: r["held_out"] for n, r in results.items() if "held_out" in r}
    if not ho:
        return out
    order = sorted(ho, key=lambda n: ho[n]["tuned"]["score"])
    out.append("Ranking by held-out robust score after tuning (lower is better): "
               + " < ".join(f"{n} ({ho[n]['tuned']['score']:.4g})" for n in order) + ".")
    if "ptfsmc" in ho and "pttsmm" in ho:
        f, t = ho["ptfsmc"]["tuned"], ho["pttsmm"]["tuned"]
        for key, what in (("score", "overall (robust score)"), ("iae_pos_per_s_m", "position tracking (IAE)"),
                          ("tv_torque_fs_per_s", "chattering (torque total variation)")):
            better = "PTFSMC" if f[key] < t[key] else "PTTSMM"
            out.append(f"{what}: {better} is better at equal tuning effort ({f[key]:.4g} PTFSMC vs {t[key]:.4g} PTTSMM); "
                       + ("the paper's claim that PTFSMC outperforms PTTSMM holds here."
                          if better == "PTFSMC" else "the paper's claim that PTFSMC outperforms PTTSMM does not hold here."))
    if "pid" in ho and len(ho) > 1:
        smc = min((n for n in ho if n != "pid"), key=lambda n: ho[n]["tuned"]["score"])
        p, q = ho["pid"]["tuned"]["score"], ho[smc]["tuned"]["score"]
        out.append(f"against the practitioner's baseline: the tuned cascade PID scores {p:.4g}, the best tuned sliding-mode "
                   f"controller ({smc}) {q:.4g}: " + ("the PID is better." if p < q else f"{smc} is better."))
    for n, h in ho.items():
        if not h["tuned_beats_start"]:
            out.append(f"{n}: the tuned gains did not beat the starting gains on the held-out samples.")
    return out


def _comparison_lines(base: TuneArgs, results: Mapping[str, Mapping[str, Any]]) -> list[str]:
    any_r = next(iter(results.values()))
    ho0 = any_r.get("held_out", {})
    lines = ["# Equal-effort comparison", "",
             f"Every controller tuned with a budget of {base.budget} evaluations, the same objective, the same tuning "
             f"sample (seed {base.seed}) and output `{base.output}`, vehicle `{any_r['vehicle']}`; compared on the same "
             f"{ho0.get('size', '?')} held-out flights (seed {ho0.get('seed', '?')}, {ho0.get('duration_s', '?')} s). "
             f"Sample: {_sample_words(any_r['sample'])}.", "",
             "| controller | evaluations | wall (s) | held-out score, start | held-out score, tuned | position IAE/T (m) | "
             "attitude IAE/T (rad) | torque TV/T (fs/s) | saturated | failed |", "|---|---|---|---|---|---|---|---|---|---|"]
    for n, r in results.items():
        h = r.get("held_out")
        if not h:
            continue
        t = h["tuned"]
        lines.append(f"| {n} | {r['evaluations']} | {r['wall_s']:g} | {h['start']['score']:.4g} | {t['score']:.4g} | "
                     f"{t['iae_pos_per_s_m']:.4g} | {t['iae_att_per_s_rad']:.4g} | {t['tv_torque_fs_per_s']:.4g} | "
                     f"{t['saturation_fraction']:.3g} | {t['failed']} |")
    lines += ["", f"Verdicts (held-out figures, in this sensing regime only: {sensing_regime(any_r['sample'])}):", ""]
    if base.output == "attitude":
        lines += ["(Attitude output: the torques, and so the chattering figures, are the autopilot attitude loop's, "
                  "driven by each controller's attitude setpoint.)", ""]
    lines += [f"- {v}" for v in verdicts(results)]
    return lines
