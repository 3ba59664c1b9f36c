"""µs per controller step (PTFSMC, PTTSMM, PID) and per plant step, on the inputs of a real closed-loop flight.

How: the paper scenario is flown once in-process (:func:`quadfo_mav.simulate.simulate`) with recording
proxies around the controller and the plant, which keep every ``update(state, ref)`` and every
``step(x, omega_cmd, d, dt)`` argument exactly as the loop passed it. The figures are then the cost of
replaying those calls:

- controller: ``reset()`` (untimed) and every recorded ``update`` in order, so the controller goes through
  the same internal states as in the flight (takeoff from the ground, the first reference steps);
- plant: every recorded ``step`` (a pure function of its arguments), in order.

Each repeat replays the whole recording; the figure is the median over repeats of the time per call.
Where the in-process loop has not landed, the plant is measured on a self-made airborne trajectory (hover
commands with small differential inputs) and says so; controllers are then "not measured".
"""
from __future__ import annotations

import importlib
import math

from .timing import time_blocks

CONTROLLERS = ("ptfsmc", "pttsmm", "pid")
DT_S = 1e-3


class _RecordingController:
    def __init__(self, inner):
        self.inner = inner
        self.calls: list = []

    def reset(self):
        self.calls.clear()
        self.inner.reset()

    def update(self, state, ref):
        self.calls.append((state, ref))
        return self.inner.update(state, ref)


class _RecordingPlant:
    def __init__(self, inner):
        self.inner = inner
        self.params = inner.params
        self.calls: list = []

    def initial_state(self, *a, **k):
        return self.inner.initial_state(*a, **k)

    def step(self, x, omega, d, dt):
        self.calls.append((x, omega, d, dt))
        return self.inner.step(x, omega, d, dt)

    def __getattr__(self, name):  # anything else the loop may use
        return getattr(self.inner, name)


def _missing(modules: tuple[str, ...]) -> str | None:
    for m in modules:
        try:
            importlib.import_module(m)
        except Exception as e:
            return f"{m} has not landed or does not import ({type(e).__name__}: {e})"
    return None


def build(name: str, vehicle, scenario, dt_s: float = DT_S):
    """The controller the way ``quadfo-mav sim`` builds it (bundled gains, the scenario's disturbance)."""
    from quadfo_mav.controllers import build_controller

    return build_controller(name, vehicle, dt_s, disturbance=scenario.disturbance, duration_s=scenario.duration_s)


def record_flight(name: str, duration_s: float, dt_s: float = DT_S):
    """Fly ``name`` through the paper scenario for ``duration_s``; (controller calls, plant calls, result)."""
    from quadfo_mav.config import load_vehicle
    from quadfo_mav.plant import Plant
    from quadfo_mav.scenario import load_scenario
    from quadfo_mav.simulate import simulate

    vehicle = load_vehicle()
    scenario = load_scenario("paper")
    ctl = _RecordingController(build(name, vehicle, scenario, dt_s))
    plant = _RecordingPlant(Plant(vehicle))
    res = simulate(ctl, plant, scenario, dt_s=dt_s, duration_s=duration_s)
    return ctl, plant, res


def _synthetic_plant_calls(n: int, dt_s: float = DT_S):
    """An airborne open-loop trajectory: hover rotor speeds plus small sinusoidal differential commands."""
    from quadfo_mav.config import load_vehicle
    from quadfo_mav.plant import Plant

    vehicle = load_vehicle()
    plant = Plant(vehicle)
    w = vehicle.hover_rotor_speed_rad_s
    x = plant.initial_state((0.0, 0.0, 50.0), 0.0, w)
    d = (0.1, -0.1, 0.05, 0.01, -0.01, 0.005)
    calls = []
    for k in range(n):
        s = 2.0 * math.sin(2.0 * math.pi * 0.5 * k * dt_s)
        cmd = (w + s, w - s, w - s, w + s)
        calls.append((x, cmd, d, dt_s))
        x = plant.step(x, cmd, d, dt_s)
    return plant, calls


def run(ctx: dict, repeats: int, quick: bool, want_plant: bool = True, want_controllers: bool = True) -> dict:
    duration = 1.0 if quick else 10.0
    figures: dict = {}
    details: dict = {}
    not_measured: dict = {}
    missing = _missing(("quadfo_mav.controllers", "quadfo_mav.simulate", "quadfo_mav.scenario"))
    recorded: dict = ctx.setdefault("recorded_flights", {})  # shared by the controller and plant sections
    per_ctl: dict = ctx.setdefault("recorded_flights_failed", {})
    if want_controllers or want_plant:
        for name in CONTROLLERS if want_controllers else ("ptfsmc",):
            if name in recorded or name in per_ctl:
                continue
            if missing:
                per_ctl[name] = f"not measured: {missing}"
                continue
            try:
                recorded[name] = record_flight(name, duration)
            except Exception as e:
                per_ctl[name] = f"not measured: building or flying {name} failed: {type(e).__name__}: {e}"

    if want_controllers:
        ctl_fig: dict = {}
        ctl_det: dict = {}
        for name in CONTROLLERS:
            if name not in recorded:
                ctl_fig[name] = None
                not_measured[f"controller_step_us.{name}"] = per_ctl[name].removeprefix("not measured: ")
                continue
            ctl, _, res = recorded[name]
            calls = list(ctl.calls)
            inner = ctl.inner
            upd = inner.update

            def block(calls=calls, upd=upd):
                for s, r in calls:
                    upd(s, r)

            t = time_blocks(block, len(calls), repeats,
                            f"{name}: update(state, ref), whole controller (position and attitude loops), "
                            f"replaying the first {duration:g} s of the paper scenario at 1 kHz",
                            setup=inner.reset)
            rec = t.summary()
            rec["flight"] = {"duration_s": duration, "diverged_at_s": res.diverged_at_s, "reason": res.reason}
            ctl_det[name] = rec
            ctl_fig[name] = float(f"{rec['wall']['median']:.4g}")
        figures["controller_step_us"] = ctl_fig
        details["controller_step_us"] = ctl_det

    if want_plant:
        if "ptfsmc" in recorded:
            _, plant_rec, _ = recorded["ptfsmc"]
            calls = list(plant_rec.calls)
            step = plant_rec.inner.step
            inputs = (f"the {len(calls)} plant steps of the first {duration:g} s of the paper scenario flown by "
                      "ptfsmc (starts on the ground)")
        else:
            plant, calls = _synthetic_plant_calls(1000 if quick else 10000)
            step = plant.step
            inputs = (f"{len(calls)} steps of a self-made airborne trajectory (hover speeds, small differential "
                      f"commands) because the closed loop is not measurable: {missing or per_ctl.get('ptfsmc')}")

        def pblock(calls=calls, step=step):
            for x, w, d, dt in calls:
                step(x, w, d, dt)

        t = time_blocks(pblock, len(calls), repeats, "Plant.step(x, omega_cmd, d, dt): RK4, 1 ms step")
        rec = t.summary()
        rec["inputs"] = inputs
        details["plant_step_us"] = rec
        figures["plant_step_us"] = float(f"{rec['wall']['median']:.4g}")
    return {**figures, "details": details, "not_measured": not_measured}
