"""``quadfo-mav bench``: speed as a measured, visible property (issue 5).

All benchmark code lives in this package, one module per measured concern: :mod:`.timing` (repeats,
medians, spread, RSS), :mod:`.fractional`, :mod:`.baselines` (differint, fotf), :mod:`.control` (controller
and plant steps), :mod:`.loops` (whole loops in-process and over MAVLink), :mod:`.offboard` (the MAVLink
flights those loops time), :mod:`.sitl_client` (the minimal lockstep client the SITL's own cost is measured
against), :mod:`.memory`, :mod:`.profile` (profiles, not figures). :func:`run_bench` runs the selected sections in one
process and one run and returns one JSON-ready dict; :func:`format_table` renders it for people.

Every figure is a median over repeats and carries its spread and sample count under ``details``. A figure
that could not be measured is ``None`` and ``not_measured`` says why; nothing is estimated or hard-coded.
Every speed figure is also given in floor steps (:mod:`.floor`: a plain-Python RK4 step measured just
before and after the figure's section), under ``floor_steps``, so that runs on different machines or loads compare.
"""
from __future__ import annotations

import datetime as _dt
import math
import time

from . import floor, timing

SECTIONS = ("fractional", "baselines", "controller", "plant", "inprocess", "campaign", "lockstep", "latency",
            "memory")
"""What ``--only`` accepts, in the order they run."""

SECTION_KEYS = {
    "fractional": ("fractional_us_per_sample", "fractional_rel_err"),
    "baselines": ("baselines",),
    "controller": ("controller_step_us",),
    "plant": ("plant_step_us",),
    "inprocess": ("rtf_inprocess",),
    "campaign": ("rtf_campaign", "rtf_campaign_batched"),
    "lockstep": ("rtf_mavlink_lockstep",),
    "latency": ("latency_us_p50", "latency_us_p99"),
    "memory": ("peak_rss_mb",),
}
REQUIRED_KEYS = tuple(k for ks in SECTION_KEYS.values() for k in ks)

DEFAULT_REPEATS = {False: 9, True: 5}
"""Repeats of each micro-benchmark (full, quick); whole-loop runs use at most 3 (see :mod:`.loops`)."""
FLOOR_BLOCKS = {False: (7, 0.02), True: (5, 0.01)}
"""(blocks, seconds per block) of each floor measurement (full, quick)."""
LOOP_REPEATS_MAX = {False: 3, True: 3}
"""Most repeats of a whole-loop measurement (each one is a whole flight)."""


def histories(quick: bool) -> tuple[float, ...]:
    """History lengths (s) at which the fractional operators are measured: 1 s and 80 s (5 s when quick)."""
    return (1.0, 5.0) if quick else (1.0, 80.0)


def run_bench(only: tuple[str, ...] | None = None, quick: bool = False, repeats: int | None = None,
              progress=None) -> dict:
    """Run the sections ``only`` (default all) and return the result object (see module doc)."""
    selected = tuple(s for s in SECTIONS if only is None or s in only)
    reps = DEFAULT_REPEATS[quick] if repeats is None else int(repeats)
    loop_reps = max(1, min(reps, LOOP_REPEATS_MAX[quick]))
    out: dict = {
        "bench": "quadfo-mav bench",
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "mode": "quick" if quick else "full",
        "repeats": reps,
        "loop_repeats": loop_reps,
        "sections": list(selected),
        "machine": timing.machine(),
        "load_average_start": timing.load_average(),
        "timer_overhead_ns": timing.timer_overhead_ns(),
    }
    for k in REQUIRED_KEYS:
        out[k] = {} if k in ("fractional_us_per_sample", "fractional_rel_err", "controller_step_us", "baselines") else None
    not_measured: dict = {}
    details: dict = {}
    elapsed: dict = {}
    elapsed_cpu: dict = {}
    floors: dict = {}
    ctx: dict = {}
    hs = histories(quick)
    for s in SECTIONS:
        if s not in selected:
            for k in SECTION_KEYS[s]:
                not_measured[k] = f"not requested (--only {','.join(selected)})"
            continue
        if progress:
            progress(s)
        before = floor.measure(*FLOOR_BLOCKS[quick])
        t0, c0 = time.perf_counter(), timing.cpu_s_with_children()
        try:
            res = _run_section(s, ctx, hs, reps, loop_reps, quick)
        except Exception as e:  # a section that breaks says so; the others still run
            res = {k: None for k in SECTION_KEYS[s]}
            res["not_measured"] = {k: f"section '{s}' failed: {type(e).__name__}: {e}" for k in SECTION_KEYS[s]}
        elapsed[s] = round(time.perf_counter() - t0, 2)
        elapsed_cpu[s] = round(timing.cpu_s_with_children() - c0, 2)
        floors[s] = (before, floor.measure(*FLOOR_BLOCKS[quick]))
        for k, v in res.items():
            if k == "details":
                details[s] = v
            elif k == "not_measured":
                not_measured.update(v)
            else:
                out[k] = v
    out["not_measured"] = not_measured
    out["load_average_end"] = timing.load_average()
    out["elapsed_s"] = elapsed
    out["elapsed_cpu_s"] = elapsed_cpu
    out["details"] = details
    by_section = {s: timing._round(0.5 * (a["us_per_step"] + b["us_per_step"]), 4) for s, (a, b) in floors.items()}
    out["floor_us"] = timing.spread(list(by_section.values()))["median"] if by_section else None
    out["floor"] = {"what": "plain-Python RK4 step of a 12-state quadrotor rigid body (quadfo_mav.bench.floor), measured "
                    "just before and just after each section; each section's figures are divided by the mean of "
                    "its two",
                    "us_per_step_by_section": by_section,
                    "before_after_us_by_section": {s: [a["us_per_step"], b["us_per_step"]] for s, (a, b) in floors.items()},
                    "cpu_us_per_step_by_section": {s: [a["cpu"]["median"], b["cpu"]["median"]]
                                                   for s, (a, b) in floors.items()}}
    out["floor_steps"] = floor_steps(out)
    return out


def floor_steps(r: dict) -> dict:
    """Every speed figure of ``r`` in floor steps (wall µs per item / the floor of its section)."""
    fl = (r.get("floor") or {}).get("us_per_step_by_section", {})
    out: dict = {}
    for m, v in (r.get("fractional_us_per_sample") or {}).items():
        out[f"fractional_us_per_sample.{m}"] = floor.ratio(v, fl.get("fractional"))
    for name, b in (r.get("baselines") or {}).items():
        if "us_per_sample" in b:
            out[f"baselines.{name}"] = floor.ratio(b["us_per_sample"], fl.get("baselines"))
    for c, v in (r.get("controller_step_us") or {}).items():
        out[f"controller_step_us.{c}"] = floor.ratio(v, fl.get("controller"))
    out["plant_step_us"] = floor.ratio(r.get("plant_step_us"), fl.get("plant"))
    for key, sec in (("rtf_inprocess", "inprocess"), ("rtf_campaign", "campaign"),
                     ("rtf_campaign_batched", "campaign"), ("rtf_mavlink_lockstep", "lockstep")):
        out[key] = floor.rtf_ratio(r.get(key), fl.get(sec))
    for key in ("latency_us_p50", "latency_us_p99"):
        out[key] = floor.ratio(r.get(key), fl.get("latency"))
    return {k: v for k, v in out.items() if v is not None}


def _run_section(s: str, ctx: dict, hs, reps: int, loop_reps: int, quick: bool) -> dict:
    if s == "fractional":
        from . import fractional

        return fractional.run(ctx, hs, reps)
    if s == "baselines":
        from . import baselines

        return baselines.run(ctx, hs, reps, quick)
    if s == "controller":
        from . import control

        r = control.run(ctx, reps, quick, want_plant=False, want_controllers=True)
        return {"controller_step_us": r["controller_step_us"], "details": r["details"],
                "not_measured": r["not_measured"]}
    if s == "plant":
        from . import control

        r = control.run(ctx, reps, quick, want_plant=True, want_controllers=False)
        return {"plant_step_us": r["plant_step_us"], "details": r["details"], "not_measured": r["not_measured"]}
    if s == "inprocess":
        from . import loops

        return loops.inprocess(ctx, loop_reps, quick)
    if s == "campaign":
        from . import campaign

        return campaign.run(ctx, quick)
    if s == "lockstep":
        from . import loops

        return loops.mavlink_lockstep(ctx, loop_reps, quick)
    if s == "latency":
        from . import loops

        return loops.mavlink_latency(ctx, loop_reps, quick)
    if s == "memory":
        from . import memory

        return memory.run(ctx, quick)
    raise ValueError(f"unknown section {s!r}")


# --- the human table -------------------------------------------------------------------------------------

def _fmt(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        if not math.isfinite(x):
            return str(x)
        a = abs(x)
        if a != 0 and (a >= 1e5 or a < 1e-3):
            return f"{x:.3g}"
        return f"{x:.4g}"
    return str(x)


def _spread(rec: dict | None, key: str = "wall") -> tuple[str, str]:
    if not rec or key not in rec or not rec[key]:
        return "", ""
    w = rec[key]
    n = f"{rec.get('repeats', w.get('n'))}x{rec['items_per_repeat']}" if "items_per_repeat" in rec else f"{w['n']}"
    return _range(w), n


def _range(w: dict | None) -> str:
    if not w:
        return ""
    return f"{_fmt(w['q1'])}-{_fmt(w['q3'])} [{_fmt(w['min'])}-{_fmt(w['max'])}]"


def _cpu(rec: dict | None, key: str = "cpu") -> str:
    return _fmt(rec[key]["median"]) if rec and rec.get(key) else ""


TARGETS = {
    "fractional sumexp": "target <= 1 us/sample/channel",
    "controller ptfsmc": "target <= 25 us",
    "plant": "target <= 10 us",
    "in-process ptfsmc": "target >= 50x",
    "lockstep": "target >= 20x",
    "latency p99": "target <= 1000 us",
    "differint": "target: ours >= 1000x faster at 80 s",
}
"""Issue 5's targets, quoted in the table's notes (text only: no figure is judged here)."""


def format_table(r: dict) -> str:
    rows: list[tuple[str, ...]] = []  # figure, median, floor steps, cpu median, spread, n, notes
    nm = r.get("not_measured", {})
    det = r.get("details", {})
    fls = (r.get("floor") or {}).get("us_per_step_by_section", {})
    fsteps = r.get("floor_steps", {})

    def put(row: tuple, fl: float | None = None) -> None:
        rows.append((row[0], row[1], "" if fl is None else _fmt(fl), *row[2:]))

    def missing(key: str, label: str):
        reason = nm.get(key)
        if reason is None or reason.startswith("not requested"):
            return
        put((label, "-", "", "", "", f"not measured: {reason}"))

    fd = det.get("fractional", {}).get("methods", {})
    if fd:
        for m, info in fd.items():
            for h, rec in info["by_history"].items():
                acc = rec.get("accuracy") or {}
                note = "rel. err at t: " + ", ".join(f"{k} {_fmt(v['rel_err_at_t'])}" for k, v in acc.items())
                if m == "sumexp":
                    note += "; " + TARGETS["fractional sumexp"]
                sp, n = _spread(rec)
                put((f"fractional {m} @{h} history [us/sample/channel]", _fmt(rec["wall"]["median"]),
                     _cpu(rec), sp, n, note), floor.ratio(rec["wall"]["median"], fls.get("fractional")))
    else:
        missing("fractional_us_per_sample", "fractional operators [us/sample/channel]")
    bd = det.get("baselines", {}).get("packages", {})
    for name, b in (r.get("baselines") or {}).items():
        if "not_measured" in b:
            put((f"baseline {name}", "-", "", "", "", f"not measured: {b['not_measured']}"))
            continue
        for h, rec in bd.get(name, {}).get("by_history", {}).items():
            sp, n = _spread(rec)
            put((f"baseline {name} @{h} history [us/sample]", _fmt(rec["wall"]["median"]), _cpu(rec), sp, n,
                         f"{_fmt(rec['ratio_vs_24ch'])}x ours (sumexp 24-ch), {_fmt(rec['ratio_vs_1ch'])}x ours 1-ch; "
                         f"rel. err {_fmt(rec['rel_err_at_t'])}" + (f"; {TARGETS['differint']}" if name == "differint" else "")),
                floor.ratio(rec["wall"]["median"], fls.get("baselines")))
    if "baselines" in nm:
        missing("baselines", "baselines")
    cd = det.get("controller", {}).get("controller_step_us", {})
    for name, v in (r.get("controller_step_us") or {}).items():
        if v is None:
            missing(f"controller_step_us.{name}", f"controller {name} step [us]")
        else:
            sp, n = _spread(cd.get(name))
            put((f"controller {name} step [us]", _fmt(v), _cpu(cd.get(name)), sp, n,
                         "update(state, ref), replayed flight" + ("; " + TARGETS["controller ptfsmc"] if name == "ptfsmc" else "")),
                fsteps.get(f"controller_step_us.{name}"))
    if not r.get("controller_step_us"):
        missing("controller_step_us", "controller steps [us]")
    pd = det.get("plant", {}).get("plant_step_us")
    if r.get("plant_step_us") is not None:
        sp, n = _spread(pd)
        put(("plant step [us]", _fmt(r["plant_step_us"]), _cpu(pd), sp, n, "RK4, 1 ms; " + TARGETS["plant"]), fsteps.get("plant_step_us"))
    else:
        missing("plant_step_us", "plant step [us]")
    ip = det.get("inprocess", {})
    for name, rec in ip.items():
        if rec.get("rtf") is None:
            continue
        w = rec["rtf"]
        put((f"in-process {rec['simulated_s_per_repeat']:g} s scenario, {name} [x real time]",
                     _fmt(w["median"]), _fmt((rec.get("rtf_cpu") or {}).get("median")), _range(w), str(w["n"]),
                     "headline; cpu column: simulated s / CPU s; " + TARGETS["in-process ptfsmc"] if name == "ptfsmc" else ""),
            floor.rtf_ratio(w["median"], fls.get("inprocess")))
    lo = det.get("inprocess", {}).get("loop_overhead")
    if lo:
        label = "in-process loop overhead per step [us]"
        if "not_measured" in lo:
            put((label, "-", "", "", "", f"not measured: {lo['not_measured']}"))
        else:
            w = lo["loop_us_per_step"]
            put((label, "", _fmt(w["median"]), _range(w), f"{lo['repeats']}x{lo['steps']}",
                         "simulate() with a constant hover command minus its plant calls replayed (CPU)"),
                floor.ratio(w["median"], fls.get("inprocess")))
    cp = det.get("campaign", {})
    for key, kind, label in (("rtf_campaign", "scalar", "campaign, scalar engine, local pool"),
                             ("rtf_campaign_batched", "batched", "campaign, batched engine")):
        rec = cp.get(kind)
        if rec is None:
            missing(key, f"{label} [x real time aggregate]")
            continue
        put((f"{label}: {rec['flights']} x {rec['simulated_s_per_flight']:g} s [x real time aggregate]", _fmt(rec["rtf"]),
             "", "", "1", f"{_fmt(rec['vehicle_steps_per_s'])} vehicle-steps/s, {_fmt(rec['wall_s'])} s wall; "
             + rec.get("what", "")), fsteps.get(key))
        for n_vehicles, v in (rec.get("vehicle_steps_per_s_by_n") or {}).items():
            mb = (rec.get("peak_mb_by_n") or {}).get(n_vehicles)
            put((f"{label}, N = {n_vehicles} in one process [vehicle-steps/s]", _fmt(v), "", "", "",
                 f"{_fmt((rec.get('simulated_s_by_n') or {}).get(n_vehicles))} s simulated; peak traced memory "
                 f"{_fmt(mb)} MB"), floor.ratio(1e6 / v, fls.get("campaign")) if v else None)
    for k, label in (("rtf_inprocess", "in-process scenario [x real time]"),):
        if r.get(k) is None:
            missing(k, label)
    for k, label in (("rtf_mavlink_lockstep", "MAVLink lockstep scenario [x real time]"),
                     ("latency_us_p50", "loop latency p50 [us]"), ("latency_us_p99", "loop latency p99 [us]")):
        if r.get(k) is None:
            missing(k, label)
        else:
            rec = det.get("lockstep" if k.startswith("rtf") else "latency", {})
            target = TARGETS["lockstep"] if k.startswith("rtf") else TARGETS["latency p99"] if k.endswith("p99") else ""
            put((label, _fmt(r[k]), "", rec.get("spread_text", ""), str(rec.get("samples", "")),
                 rec.get("note", "") + (f"; {target}" if target else "")), fsteps.get(k))
    rt = det.get("latency", {}).get("realtime")
    if rt and r.get("latency_us_p99") is not None:
        label = f"loop latency p99, client SCHED_FIFO {rt['priority']} [us]"
        if "not_measured" in rt:
            put((label, "-", "", "", "", f"not measured: {rt['not_measured']}"))
        else:
            put((label, _fmt(rt["p99_us"]), "", f"p50 {_fmt(rt['p50_us'])}, {rt['spread_text']}",
                         str(rt["samples"]), "the same flight with the client's loop real-time "
                         "(control.realtime_priority, docs/offboard.md)"), floor.ratio(rt["p99_us"], fls.get("latency")))
    ss = det.get("lockstep", {}).get("sitl_side")
    if ss:
        if "not_measured" in ss:
            put(("SITL cost per lockstep period [us]", "-", "", "", "", f"not measured: {ss['not_measured']}"))
        else:
            w = ss["sitl_cpu_us_per_period"]
            put(("SITL cost per lockstep period [us]", "", _fmt(w["median"]), _range(w),
                         f"{ss['repeats']}x{min(ss['periods_measured'])}+",
                         f"CPU of the SITL process; minimal client at 250 Hz, its loop ran "
                         f"{_fmt(ss['realtime_factor_minimal_client']['median'])}x real time"),
                floor.ratio(w["median"], fls.get("lockstep")))
    md = det.get("memory", {})
    if r.get("peak_rss_mb") is not None:
        lp = md["loop"]
        put(("peak RSS, long run [MiB]", _fmt(r["peak_rss_mb"]), "", "", f"{len(lp['rss_samples_mb'])} samples",
                     f"{lp['simulated_s']:g} s simulated; growth after the first tenth {_fmt(lp['growth_after_warmup_mb'])} MiB, "
                     f"over the second half {_fmt(lp['growth_second_half_mb'])} MiB (the 1 h soak: robustness issue)"))
        if "simulate" in md:
            sm = md["simulate"]
            put(("simulate() holds [MiB per simulated s]", _fmt(sm["held_mb_per_sim_s"]), "", "", "1",
                         f"records the whole series by design; allocation peak {_fmt(sm['traced_peak_mb_per_sim_s'])} "
                         f"MiB per simulated s ({sm['simulated_s']:g} s run)"))
    else:
        missing("peak_rss_mb", "peak RSS [MiB]")

    head = ("figure", "median", "floor steps", "cpu", "q1-q3 [min-max]", "n", "notes")
    k = len(head) - 1
    widths = [max(len(x[i]) for x in rows + [head]) for i in range(k)]
    lines = [
        f"quadfo-mav bench ({r['mode']}, {r['repeats']} repeats, loops {r['loop_repeats']}) {r['date']}",
        f"machine: {r['machine'].get('processor')}, {r['machine'].get('cpus')} cpus, Python {r['machine'].get('python')}, "
        f"numpy {r['machine'].get('numpy')}; load average {r.get('load_average_start')} -> {r.get('load_average_end')}",
        "median: wall-clock median over repeats (spread and n = repeats x items per repeat beside it); cpu: the "
        "median of this thread's CPU time over the same blocks (a large gap = the run waited for a core)",
        _floor_line(r),
        "",
        "  ".join(h.ljust(widths[i]) if i < k else h for i, h in enumerate(head)),
        "  ".join("-" * widths[i] for i in range(k)) + "  -----",
    ]
    for row in rows:
        lines.append("  ".join(c.ljust(widths[i]) if i < k else c for i, c in enumerate(row)))
    el, cpu = r.get("elapsed_s") or {}, r.get("elapsed_cpu_s") or {}
    lines += ["", f"sections took {sum(el.values()):.0f} s wall, {sum(cpu.values()):.0f} s CPU (this process and its "
              "children): " + ", ".join(f"{s} {v:.0f}/{cpu.get(s, 0):.0f} s" for s, v in el.items())]
    return "\n".join(lines)


def _floor_line(r: dict) -> str:
    fl = (r.get("floor") or {}).get("us_per_step_by_section") or {}
    if not fl:
        return "floor: not measured"
    return (f"floor steps: wall us per item / the floor, a plain-Python RK4 step (quadfo_mav.bench.floor) measured "
            f"before and after each section: median {_fmt(r.get('floor_us'))} us [{_fmt(min(fl.values()))}-{_fmt(max(fl.values()))}]; "
            "x real time figures count per simulated 1 ms step (1000/rtf us)")
