"""The compiled batched simulator (quadfo_mav.vector.jit_engine, numba) against the scalar reference simulate().

The same sampled flights as tests/test_vector_engine.py (own plant, start, disturbance scale, noise and
gains per flight, a landing the land detector declares), for all three controllers: every recorded signal of
every flight equals simulate()'s within 1e-9 of its peak. PTFSMC flights of different fractional orders α fly
in one compiled batch (the NumPy engine needs one batch per α) and still each equal their own simulate().
"""
import copy
import math

import numpy as np
import pytest

import numba  # noqa: F401  (the `test` extra installs it: these tests must run in CI, not skip)

from quadfo_mav.controllers import build_controller  # noqa: E402
from quadfo_mav.experiment import prepare  # noqa: E402
from quadfo_mav.plant import Plant  # noqa: E402
from quadfo_mav.simulate import simulate  # noqa: E402
from quadfo_mav.vector import simulate_flights  # noqa: E402
from quadfo_mav.vector.engine import METRIC_COLUMNS  # noqa: E402
from quadfo_mav.vector.jit_engine import check_bank_rounding, simulate_flights_jit, unsupported_reason  # noqa: E402
from test_vector_engine import FIELDS, REL, _gains, short_scenario  # noqa: E402


def _assert_equal(got, ref, where):
    for f in FIELDS:
        a, b = getattr(got, f).astype(float), getattr(ref, f).astype(float)
        assert a.shape == b.shape, (where, f)
        peak = max(float(np.max(np.abs(b))), 1e-300)
        assert float(np.max(np.abs(a - b))) <= REL * peak, (where, f)


def test_this_machine_rounds_the_bank_as_compiled():
    """The premise of the PTFSMC bank's exactness (jit_stages docstring): numpy's BLAS sums as assumed."""
    assert check_bank_rounding()


@pytest.mark.parametrize("name", ["ptfsmc", "pttsmm", "pid"])
def test_each_flight_equals_simulate(name):
    sc = short_scenario()
    exp = prepare(controllers=[name])
    v = exp.vehicle
    rng = np.random.default_rng({"ptfsmc": 1, "pttsmm": 2, "pid": 3}[name])
    n = 3
    plants, ctrls, starts, scale, seeds, noise = [], [], [], [], [], []
    for i in range(n):
        plants.append(v.replace(mass_kg=v.mass_kg * rng.uniform(0.8, 1.2),
                                inertia_kg_m2=tuple(x * rng.uniform(0.8, 1.2) for x in v.inertia_kg_m2),
                                motor_time_constant_s=rng.uniform(0.015, 0.03)))
        g = _gains(name, exp.gains[name], rng)
        if name == "ptfsmc" and i == 2:  # another fractional order in the same batch
            g = {**g, "attitude": {**g["attitude"], "alpha": rng.uniform(0.6, 0.9)}}
        ctrls.append(build_controller(name, v, exp.dt_s, gains=g, disturbance=sc.disturbance,
                                      duration_s=sc.duration_s))
        r, a = rng.uniform(0.0, 0.3), rng.uniform(0.0, 2.0 * math.pi)
        starts.append((r * math.cos(a), r * math.sin(a), 0.0))
        scale.append(rng.uniform(0.0, 1.5))
        seeds.append(int(rng.integers(0, 1000)))
        noise.append([0.001, 0.002, 0.001, 0.003] if i == 1 else [0.0] * 4)
    res = simulate_flights_jit([copy.deepcopy(c) for c in ctrls], plants, sc, models=[v] * n,
                               starts_nwu_m=np.array(starts), disturbance_scale=np.array(scale), noise_seed=seeds,
                               sensor_noise=np.array(noise), land_detector=exp.land_detector, record_every=1)
    landings = 0
    for i in range(n):
        sci = sc.replace(start_pos_nwu_m=starts[i], disturbance_scale=sc.disturbance_scale * scale[i],
                         sensor_noise=dict(zip(("pos_m", "vel_m_s", "euler_rad", "euler_rate_rad_s"), noise[i])))
        ref = simulate(ctrls[i], Plant(plants[i]), sci, seed=seeds[i], alloc_params=v,
                       land_detector=exp.land_detector)
        got = res.series(i, sci)
        assert ref.diverged_at_s is None and math.isnan(res.diverged_at_s[i])
        assert got.meta["landed_at_s"] == ref.series.meta["landed_at_s"]
        landings += ref.series.meta["landed_at_s"] is not None
        _assert_equal(got, ref.series, (name, i))
    assert landings >= 2


@pytest.mark.parametrize("name", ["ptfsmc", "pttsmm", "pid"])
def test_same_record_as_the_numpy_engine(name):
    """Control every 4 ms, noise, a thinned record of the metric columns only: the NumPy engine's record."""
    exp = prepare(controllers=[name], duration_s=1.0, control_dt_s=0.004)
    sc = exp.scenario.replace(sensor_noise={"pos_m": 0.001, "vel_m_s": 0.001, "euler_rad": 0.001,
                                            "euler_rate_rad_s": 0.001})
    v, c = exp.vehicle, exp.build(name)
    kw = dict(models=[v, v], noise_seed=[3, 4], control_dt_s=0.004, record_every=7, record_columns=METRIC_COLUMNS,
              land_detector=exp.land_detector)
    a = simulate_flights([c, c], [v, v.replace(mass_kg=2.2)], sc, **kw)
    b = simulate_flights_jit([c, c], [v, v.replace(mass_kg=2.2)], sc, **kw)
    assert b.columns == a.columns and np.array_equal(b.t_s, a.t_s) and np.array_equal(b.recorded, a.recorded)
    assert np.allclose(b.record, a.record, rtol=0.0, atol=REL * float(np.max(np.abs(a.record))))


def test_every_bank_layout_compiles_bit_for_bit():
    """Random α pairs give operator banks of 4, 5 and 6 groups: the 4-group ones run as the compiled FMA chains,
    the others as ExpSum's own BLAS products through numba (the "blas" form); all in one batch, each flight's
    whole record equal to the NumPy engine's (itself simulate()'s, tests/test_vector_engine.py) bit for bit."""
    from quadfo_mav.vector.jit_engine import bank_form
    from test_tune_vector import _gain_sets, _problem

    problem, _ = _problem("ptfsmc", duration_s=0.5)
    gains = _gain_sets(problem, 12, seed=7)
    ctrls = [problem.build(g, 0.002) for g in gains]
    groups = {c._ops._hist.shape[0] for c in ctrls}
    forms = [bank_form(c._ops) for c in ctrls]
    assert {4, 5, 6} <= groups and {"chain", "blas"} == set(forms)
    v, n = problem.vehicle, len(ctrls)
    kw = dict(models=[v] * n, control_dt_s=0.002, dt_s=problem.dt_s, land_detector=problem.land_detector,
              record_every=1, noise_seed=list(range(n)))
    a = simulate_flights([copy.deepcopy(c) for c in ctrls], [v] * n, problem.scenario, **kw)
    b = simulate_flights_jit([copy.deepcopy(c) for c in ctrls], [v] * n, problem.scenario, **kw)
    assert np.array_equal(a.record, b.record)


def test_divergence_is_reported_as_by_the_numpy_engine():
    """A disturbance 300 times the scenario's pushes one flight through the escape bound: same time, reason
    and record length as the NumPy engine's, the other flight unaffected."""
    exp = prepare(controllers=["pid"])
    v, c = exp.vehicle, exp.build("pid")
    kw = dict(models=[v, v], escape_m=3.0, record_every=10, disturbance_scale=np.array([1.0, 300.0]),
              duration_s=40.0)
    a = simulate_flights([c, c], [v, v], exp.scenario, **kw)
    b = simulate_flights_jit([c, c], [v, v], exp.scenario, **kw)
    assert np.isnan(a.diverged_at_s[0]) and not np.isnan(a.diverged_at_s[1])
    assert np.array_equal(np.isnan(a.diverged_at_s), np.isnan(b.diverged_at_s))
    assert np.allclose(np.nan_to_num(a.diverged_at_s), np.nan_to_num(b.diverged_at_s))
    assert a.reason == b.reason and np.array_equal(a.recorded, b.recorded)


def test_what_it_cannot_fly_is_said():
    exp = prepare(controllers=["ptfsmc"], fractional_method="oustaloup")
    assert "oustaloup" in unsupported_reason([exp.build("ptfsmc")])
    with pytest.raises(ValueError, match="NumPy engine"):
        simulate_flights_jit([exp.build("ptfsmc")], [exp.vehicle], exp.scenario, duration_s=0.01)


@pytest.mark.parametrize("output,profile", [("attitude", "perfect"), ("torque", "gps"), ("torque", "mocap")])
def test_what_is_not_compiled_is_refused_and_auto_picks_numpy(output, profile):
    """Attitude output and the sensing regimes are the NumPy engine's only: the compiled path refuses them
    with the reason, --accel numba is a ConfigError, and auto flies NumPy and says why."""
    from quadfo_mav.config import ConfigError
    from quadfo_mav.vector.accel import resolve_accel

    exp = prepare(controllers=["pid"], output=output, sensors=profile, duration_s=0.01)
    c = exp.build("pid")
    why = unsupported_reason([c], sensors=exp.sensors)
    assert why and (output in why or profile in why)
    with pytest.raises(ValueError, match="NumPy engine"):
        simulate_flights_jit([c], [exp.vehicle], exp.scenario, sensors=exp.sensors, duration_s=0.01)
    accel, note = resolve_accel("auto", [c], exp.sensors)
    assert accel == "numpy" and why in note
    with pytest.raises(ConfigError, match="--accel numpy"):
        resolve_accel("numba", [c], exp.sensors)


def test_a_campaign_gives_the_same_tables_on_both_implementations(tmp_path, capsys):
    """quadfo-mav sim --runs with --accel numpy and --accel numba: byte-identical tables, and the run says which
    implementation flew; a campaign started on one resumes on the other (the choice is not in its manifest)."""
    from quadfo_mav.cli import main

    args = ["sim", "--controller", "ptfsmc", "--controller", "pid", "--duration", "2", "--runs", "6",
            "--vary", "mass=0.8:1.2", "--vary", "disturbance=0:1.5", "--seed", "5", "--jobs", "1"]
    tables = ("batch.csv", "batch.json", "summary.json")
    got = {}
    for accel in ("numpy", "numba"):
        assert main([*args, "--accel", accel, "--out", str(tmp_path / accel)]) == 0
        assert f"batched simulator: {'NumPy' if accel == 'numpy' else 'numba'}" in capsys.readouterr().err
        got[accel] = {t: (tmp_path / accel / t).read_bytes() for t in tables}
    assert got["numpy"] == got["numba"]
    # resume: 3 of 6 runs' lines kept from the numpy campaign, the rest flown by numba
    res = tmp_path / "numpy" / "results.jsonl"
    lines = res.read_text().splitlines(keepends=True)
    res.write_text("".join(lines[: len(lines) // 2]))
    assert main([*args, "--accel", "numba", "--out", str(tmp_path / "numpy")]) == 0
    assert {t: (tmp_path / "numpy" / t).read_bytes() for t in tables} == got["numba"]


def test_tune_evaluator_on_the_compiled_path_equals_scalar():
    """A CMA-ES-like generation of PTFSMC gain sets, each with its own α, over samples at two controller periods:
    the compiled evaluator (one batch per period, banks of both compiled forms) returns the scalar evaluator's
    metrics; auto takes the compiled evaluator at any batch width."""
    from quadfo_mav.tuning import sample as sampling
    from quadfo_mav.tuning.evaluate import ScalarEvaluator
    from quadfo_mav.tuning.vector_evaluate import VectorEvaluator, batch_width, resolve_engine
    from test_tune_vector import _gain_sets, _problem

    problem, settings = _problem("ptfsmc")
    samples = sampling.draw(settings["sample"], 4, seed=5)
    gains = _gain_sets(problem, 3)
    assert len({(g["position.alpha"], g["attitude.alpha"]) for g in gains}) == 3
    from quadfo_mav.vector.jit_engine import bank_form
    forms = [bank_form(problem.build(g, 0.002)._ops) for g in gains]
    assert "chain" in forms and "blas" in forms  # both compiled forms of the bank in one batch
    ref = ScalarEvaluator(problem, 1).evaluate(gains, samples)
    import quadfo_mav.tuning.vector_evaluate as ve

    fell_back = []
    real = ve._fly_narrow_fallbacks

    def spy(*a):
        left = real(*a)
        fell_back.append(len(a[3]) - len(left))
        return left
    ve._fly_narrow_fallbacks = spy
    try:
        with VectorEvaluator(problem, 1, accel="numba") as ev:
            got = ev.evaluate(gains, samples)
    finally:
        ve._fly_narrow_fallbacks = real
    assert sum(fell_back) == 0  # every bank compiles: none left for simulate()
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=0.0)
    with VectorEvaluator(problem, 2, accel="numba") as ev:  # the same over two worker processes
        np.testing.assert_array_equal(ev.evaluate(gains, samples), got)
    assert batch_width(problem, settings, 1) < ve.MIN_BATCH
    assert resolve_engine(problem, "auto", batch_width(problem, settings, 1), "numba") == (
        "vector", "tune: vector evaluator (batched simulator, numba)")
