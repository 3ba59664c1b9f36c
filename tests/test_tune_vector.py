"""quadfo-mav tune on the batched simulator: the vector evaluator returns the scalar evaluator's metrics."""
import numpy as np
import pytest

from quadfo_mav.config import ConfigError
from quadfo_mav.tuning import sample as sampling
from quadfo_mav.tuning.evaluate import ScalarEvaluator
from quadfo_mav.tuning.session import TuneArgs, make_problem
from quadfo_mav.tuning.settings import load_tuning
from quadfo_mav.tuning.space import denormalise, normalise, start_values
from quadfo_mav.tuning.vector_evaluate import VectorEvaluator, batch_width, make_evaluator, resolve_engine, unsupported


def _problem(controller, output="torque", duration_s=2.0):
    settings = load_tuning()
    settings["flight"] = dict(settings["flight"], duration_s=duration_s)
    return make_problem(TuneArgs(controller, output=output), settings), settings


def _gain_sets(problem, n, seed=3):
    """The starting gains and ``n - 1`` random neighbours (another α for PTFSMC: its own engine batch)."""
    start = start_values(problem.gains, problem.space, problem.controller)
    u0 = normalise(problem.space, start)
    rng = np.random.default_rng(seed)
    return [start] + [denormalise(problem.space, np.clip(u0 + rng.normal(0, 0.15, u0.shape), 0, 1))
                      for _ in range(n - 1)]


@pytest.mark.parametrize("controller, jobs", [("ptfsmc", 2), ("pttsmm", 1), ("pid", 1)])
def test_vector_evaluator_equals_scalar(controller, jobs):
    problem, settings = _problem(controller)
    samples = sampling.draw(settings["sample"], 4, seed=5)  # 250 and 500 Hz in turn, noise, lag, mass, ...
    assert {s["control_dt_s"] for s in samples} == {0.004, 0.002}
    gains = _gain_sets(problem, 3)
    ref = ScalarEvaluator(problem, 1).evaluate(gains, samples)
    with VectorEvaluator(problem, jobs) as ev:
        got = ev.evaluate(gains, samples)
    assert got.shape == ref.shape == (3, 4, 8)
    # bit for bit for most gain sets; a few PTFSMC ones differ in the last bits (3.7e-15 relative measured here:
    # numpy's SIMD pow over the engine's arrays, at every batch width), hence the engine's own bound
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=0.0)


@pytest.mark.parametrize("controller", ["ptfsmc", "pid"])
def test_vector_evaluator_equals_scalar_with_attitude_output(controller):
    """--output attitude (the PX4 SIH presets' output): the autopilot's attitude loop at attitude_dt_s behind the
    controller at each sample's own period, in both evaluators."""
    problem, settings = _problem(controller, output="attitude", duration_s=1.5)
    samples = sampling.draw(settings["sample"], 2, seed=9)
    gains = _gain_sets(problem, 2)
    ref = ScalarEvaluator(problem, 1).evaluate(gains, samples)
    with VectorEvaluator(problem, 1) as ev:
        got = ev.evaluate(gains, samples)
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=0.0)


@pytest.mark.parametrize("controller, accel", [("pttsmm", "numpy"), ("pid", "numpy"), ("pid", "numba")])
def test_a_sample_over_sensing_profiles_is_scored_on_the_truth_by_both_evaluators(controller, accel):
    """sample.sensors [perfect, gps]: every (period, profile) pair flown, gps flights on their estimator (scored
    on the truth), the same rows from both evaluators (on the compiled path the gps flights fly on NumPy)."""
    problem, settings = _problem(controller, duration_s=2.0)
    cfg = dict(settings["sample"], sensors=("perfect", "gps"))
    samples = sampling.draw(cfg, 4, seed=5)
    assert [(s["control_dt_s"], s["sensors"]) for s in samples] == [
        (0.004, "perfect"), (0.002, "perfect"), (0.004, "gps"), (0.002, "gps")]
    gains = _gain_sets(problem, 2)
    ref = ScalarEvaluator(problem, 1).evaluate(gains, samples)
    with VectorEvaluator(problem, 2, accel=accel) as ev:
        got = ev.evaluate(gains, samples)
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=0.0)
    plain = ScalarEvaluator(problem, 1).evaluate(gains, [dict(s, sensors="perfect") for s in samples])
    assert np.array_equal(ref[:, :2], plain[:, :2]) and not np.array_equal(ref[:, 2:], plain[:, 2:])


def test_a_design_flown_alone():
    """One gain set × one sample (the engine's N = 1 case, flown as two): still the scalar's row."""
    problem, settings = _problem("pttsmm", duration_s=1.0)
    samples = sampling.draw(settings["sample"], 1, seed=7)
    gains = _gain_sets(problem, 1)
    ref = ScalarEvaluator(problem, 1).evaluate(gains, samples)
    np.testing.assert_allclose(VectorEvaluator(problem, 1).evaluate(gains, samples), ref, rtol=1e-9, atol=0.0)


def test_engine_choice():
    torque, _ = _problem("ptfsmc")
    attitude, _ = _problem("ptfsmc", output="attitude")
    assert unsupported(torque) is None and unsupported(attitude) is None
    assert resolve_engine(torque, "auto") == ("vector", "tune: vector evaluator (batched simulator)")
    assert resolve_engine(attitude, "auto") == ("vector", "tune: vector evaluator (batched simulator)")
    assert resolve_engine(torque, "scalar")[0] == "scalar"
    name, msg = resolve_engine(torque, "auto", width=2)  # PTFSMC's per-alpha batches of the default sample
    assert name == "scalar" and "batches of 2 flights" in msg
    assert resolve_engine(torque, "vector", width=2)[0] == "vector"
    settings = load_tuning()
    assert batch_width(torque, settings, 2) == 2  # 4 samples at 2 periods; alpha is tuned
    pid, _ = _problem("pid")
    assert batch_width(pid, dict(settings, optimiser={"popsize": 40, "sigma0": 0.1}), 2) == 80
    assert isinstance(make_evaluator(torque, "vector", 1), VectorEvaluator)
    assert isinstance(make_evaluator(torque, "scalar", 1), ScalarEvaluator)
    gl = _problem("ptfsmc")[0]
    gl = type(gl)(**{**gl.__dict__, "fractional_method": "gl"})
    with pytest.raises(ConfigError, match="--engine vector cannot fly fractional method 'gl'"):
        resolve_engine(gl, "vector")
    with pytest.raises(ConfigError, match="--engine 'gpu' is not allowed"):
        resolve_engine(torque, "gpu")


def test_cli_runs_the_vector_evaluator_when_asked(tmp_path, capsys):
    import yaml

    from quadfo_mav.cli import main

    tiny = tmp_path / "tiny.yaml"  # 3 s flights at 5 / 10 ms, one generation of 4
    tiny.write_text(yaml.safe_dump({
        "flight": {"duration_s": 3.0, "dt_s": 0.005, "control_dt_s": 0.01, "autopilot_attitude_dt_s": 0.005},
        "held_out": {"size": 2, "duration_s": 3.0, "dt_s": 0.005, "control_dt_s": 0.01},
        "sample": {"size": 2, "control_dt_s": [0.01, 0.005]}, "optimiser": {"popsize": 4, "sigma0": 0.2}}))
    out = tmp_path / "t"
    assert main(["tune", "--controller", "pttsmm", "--budget", "5", "--tuning", str(tiny), "--engine", "vector",
                 "--accel", "numpy", "--out", str(out)]) == 0
    assert "tune: vector evaluator (batched simulator), 1 worker(s)" in capsys.readouterr().err
    prov = yaml.safe_load((out / "preset.yaml").read_text())["provenance"]
    assert prov["engine"] == "vector" and prov["evaluations"] == 5
