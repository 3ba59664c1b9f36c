"""quadfo-mav tune: the declared search space, normalisation, the objective, a tiny tune, resume, the preset."""
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from quadfo_mav.cli import main
from quadfo_mav.config import ConfigError, load_overrides, load_vehicle
from quadfo_mav.controllers import CONTROLLERS, GAIN_SCHEMAS, build_controller, load_gains
from quadfo_mav.tuning import objective, tuner
from quadfo_mav.tuning.evaluate import ScalarEvaluator
from quadfo_mav.tuning.session import TuneArgs, make_problem, tune_one
from quadfo_mav.tuning.settings import load_tuning
from quadfo_mav.tuning.space import apply, denormalise, load_space, normalise, parse_space, start_values

ROOT = Path(__file__).resolve().parent.parent
TINY = {  # a flight of 3 s at 5 ms / 10 ms: tens of ms per flight
    "flight": {"duration_s": 3.0, "dt_s": 0.005, "control_dt_s": 0.01, "autopilot_attitude_dt_s": 0.005},
    "held_out": {"size": 2, "duration_s": 3.0, "dt_s": 0.005, "control_dt_s": 0.01},
    "sample": {"size": 2, "control_dt_s": []},
    "optimiser": {"popsize": 4, "sigma0": 0.2},
}


@pytest.fixture
def tiny(tmp_path):
    p = tmp_path / "tiny.yaml"
    p.write_text(yaml.safe_dump(TINY))
    return p


@pytest.mark.parametrize("name", CONTROLLERS)
@pytest.mark.parametrize("output", ["torque", "attitude"])
def test_bundled_spaces_are_valid_and_contain_today_s_gains(name, output):
    space = load_space(name, output)
    gains = load_gains(name, output=output)
    start = start_values(gains, space, name)
    assert len(space) >= 6 and set(start) == {p.key for p in space}
    if output == "attitude":
        assert {p.path[0] for p in space} <= {"position", "velocity"}


def _entry(**kw):
    return [dict({"key": "position.Tc", "lo": 0.5, "hi": 5.0, "scale": "log"}, **kw)]


@pytest.mark.parametrize("bad, match", [
    (_entry(key="position.nope"), r"'tuning.torque\[0\].key' = 'position.nope'"),
    (_entry(key="position.h"), "not a numeric gain"),                      # 'auto' or a vector: not tunable
    (_entry(lo=-1.0), r"'tuning.torque\[0\].lo' = -1.0 .*in \(0, 10000\] s"),  # outside the schema's range
    (_entry(lo=5.0, hi=0.5), r"'tuning.torque\[0\].hi' = 0.5 .*> lo"),
    (_entry(scale="exp"), r"'tuning.torque\[0\].scale' = 'exp'"),
    (_entry() + _entry(), "declared twice"),
    (_entry(key="position.alpha", lo=0.0, hi=0.5, scale="linear"), r"\.lo' = 0.0"),  # alpha in (0, 1)
    ([{"key": "position.Tc", "lo": 0.5}], r"missing key .tuning.torque\[0\].hi."),
    ([dict(_entry()[0], unit="s")], r"unknown key .tuning.torque\[0\].unit."),
    ([], "non-empty list"),
])
def test_declaration_errors_name_file_key_value_and_range(bad, match):
    with pytest.raises(ConfigError, match=match) as e:
        parse_space(bad, GAIN_SCHEMAS["ptfsmc"], "config/controllers/ptfsmc.yaml", "tuning.torque")
    assert str(e.value).startswith("config/controllers/ptfsmc.yaml: ")


def test_vector_gains_need_indices_and_log_needs_positive_lo():
    pid = GAIN_SCHEMAS["pid"]
    with pytest.raises(ConfigError, match="needs element indices"):
        parse_space([{"key": "velocity.p", "lo": 0.1, "hi": 1, "scale": "log"}], pid, "f", "tuning.torque")
    with pytest.raises(ConfigError, match="log scale needs lo > 0"):
        parse_space([{"key": "velocity.d[2]", "lo": 0.0, "hi": 1, "scale": "log"}], pid, "f", "tuning.torque")
    with pytest.raises(ConfigError, match="declared twice"):
        parse_space([{"key": "velocity.p[0,1]", "lo": 0.1, "hi": 1, "scale": "log"},
                     {"key": "velocity.p[1]", "lo": 0.1, "hi": 1, "scale": "log"}], pid, "f", "tuning.torque")


def test_space_errors_from_a_config_file_and_out_of_bounds_start():
    with pytest.raises(ConfigError, match="unknown key 'tuning.rates'"):
        load_space("pid", "torque", {"tuning": {"rates": []}})
    with pytest.raises(ConfigError, match="starting value of 'position.Tc' = 50 lies outside"):
        start_values(load_gains("pttsmm", {"position": {"Tc": 50.0}}), load_space("pttsmm", "torque"), "pttsmm")


@pytest.mark.parametrize("name", CONTROLLERS)
def test_normalisation_round_trip(name):
    space = load_space(name, "torque")
    rng = np.random.default_rng(1)
    for _ in range(50):
        u = rng.uniform(0, 1, len(space))
        g = denormalise(space, u)
        assert all(p.lo <= g[p.key] <= p.hi for p in space)
        # values are rounded to 5 significant digits; in u that is at most ~1e-4 of the range
        assert np.allclose(normalise(space, g), u, atol=2e-4)
        assert denormalise(space, normalise(space, g)) == g
    ends = denormalise(space, np.zeros(len(space))), denormalise(space, np.ones(len(space)))
    assert [ends[0][p.key] for p in space] == [p.lo for p in space]
    assert [ends[1][p.key] for p in space] == [p.hi for p in space]
    # the gains a gain set makes are valid for the controller
    build_controller(name, load_vehicle(), 0.01, gains=apply(load_gains(name), space, ends[1]))


def test_vector_group_sets_each_element():
    space = load_space("pid", "torque")
    g = apply(load_gains("pid"), space, dict(start_values(load_gains("pid"), space, "pid"), **{"velocity.p[0,1]": 3.0}))
    assert tuple(g["velocity"]["p"]) == (3.0, 3.0, 6.1514)  # z: pid.yaml's


def test_robust_scores_and_penalties():
    obj = load_tuning()["objective"]
    costs = np.array([[1.0, 2.0, 3.0, 4.0]])
    assert objective.robust_score(costs, dict(obj, robust="cvar", cvar_level=0.5))[0] == 3.5
    assert objective.robust_score(costs, dict(obj, robust="worst"))[0] == 4.0
    assert objective.robust_score(costs, dict(obj, robust="mean"))[0] == 2.5
    assert objective.robust_score(costs, dict(obj, robust="cvar", cvar_level=0.99))[0] == 4.0
    row = np.zeros(len(objective.METRICS))
    c = objective.COL
    row[c["duration_s"]] = row[c["flown_s"]] = 10.0
    row[c["iae_pos"]] = 1.0
    good = objective.flight_costs(row, obj)
    assert good == pytest.approx(obj["weights"]["iae_pos"] * 0.1)
    early, late = row.copy(), row.copy()
    early[c["diverged"]] = late[c["diverged"]] = 1.0
    early[c["flown_s"]], late[c["flown_s"]] = 2.0, 8.0
    assert objective.flight_costs(early, obj) > objective.flight_costs(late, obj) > obj["divergence_penalty"] > good
    far = row.copy()
    far[c["max_pos_err_m"]] = obj["excursion_m"] * 2
    assert objective.flight_costs(far, obj) > obj["divergence_penalty"]


def test_attitude_output_flies_behind_the_autopilot_attitude_loop(tiny):
    s = load_tuning(tiny)
    p = make_problem(TuneArgs("pttsmm", "attitude"), s)
    ctrl = p.build(start_values(p.gains, p.space, "pttsmm"))
    assert ctrl.outer_every == 2 and ctrl.outer.dt_s == 0.01 and ctrl.dt_s == 0.005
    m = p.evaluate_one(start_values(p.gains, p.space, "pttsmm"), [dict(mass=1, inertia=1, motor_time_constant=1,
                       disturbance=1, initial_error_m=0, initial_error_dir_rad=0, sensor_noise=0, seed=0)])
    assert m[0, objective.COL["diverged"]] == 0 and m[0, objective.COL["max_pos_err_m"]] < 1.0


def _bad_start(tmp_path):
    """PID with a far too soft position and velocity loop: the vehicle lags the steps."""
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(yaml.safe_dump({"pid": {"position": {"p": [0.25, 0.25, 0.25]},
                                           "velocity": {"p": [0.4, 0.4, 0.6], "i": [0.06, 0.06, 0.12]}}}))
    return cfg


def test_tiny_tune_improves_on_a_bad_start_and_its_preset_loads(tmp_path, tiny, capsys):
    out = tmp_path / "t"
    rc = main(["tune", "--controller", "pid", "--output", "attitude", "--budget", "21", "--config",
               str(_bad_start(tmp_path)), "--tuning", str(tiny), "--out", str(out)])
    assert rc == 0
    facts = yaml.safe_load((out / "preset.yaml").read_text())["provenance"]
    assert facts["evaluations"] == 21 and facts["generations"] == 5 and facts["budget"] == 21
    assert facts["best_score"] < 0.85 * facts["start_score"]
    ho = facts["held_out"]
    assert ho["tuned"]["score"] < ho["start"]["score"] and ho["tuned_beats_start"]
    for f in ("report.md", "convergence.png", "heldout.json", "history.json", "state.pkl"):
        assert (out / f).stat().st_size > 0
    assert "beat the starting gains" in (out / "report.md").read_text()
    # the preset is a --config file: it reproduces the tuned gains ...
    ov = load_overrides(out / "preset.yaml")
    g = load_gains("pid", ov["pid"], output="attitude")
    space = load_space("pid", "attitude")
    assert start_values(g, space, "pid") == facts["tuned_gains"]
    # ... and sim flies it
    assert main(["sim", "--config", str(out / "preset.yaml"), "--controller", "pid", "--duration", "1",
                 "--dt", "0.005", "--no-plots", "--out", str(tmp_path / "sim")]) == 0
    assert json.loads((tmp_path / "sim" / "metrics.json").read_text())


def test_attitude_output_preset_for_another_vehicle_loads(tmp_path, tiny):
    out = tmp_path / "sih"
    sih = str(ROOT / "config" / "vehicles" / "px4_sih.yaml")
    facts = tune_one(TuneArgs("ptfsmc", "attitude", vehicle_file=sih, tuning_file=str(tiny), budget=1, out=out))
    assert facts["evaluations"] == 1 and facts["best_score"] == facts["start_score"]
    ov = load_overrides(out / "preset.yaml")
    assert load_vehicle(overrides=ov["vehicle"]) == load_vehicle(sih)
    att = load_gains("ptfsmc", ov["ptfsmc"], output="attitude")
    assert att == load_gains("ptfsmc", output="attitude")       # budget 1: the starting gains
    assert load_gains("ptfsmc", ov["ptfsmc"]) == load_gains("ptfsmc")  # torque output untouched


class _Killed(Exception):
    pass


class _DiesAfter:
    """Evaluates like the scalar engine, then dies (as a kill would) during its n-th batch."""

    def __init__(self, inner, n):
        self.inner, self.n = inner, n

    def evaluate(self, gain_sets, samples):
        self.n -= 1
        if self.n < 0:
            raise _Killed
        return self.inner.evaluate(gain_sets, samples)


def test_a_killed_tune_resumes_from_its_last_generation_and_ends_as_an_unbroken_one(tmp_path, tiny):
    args = dict(controller="pttsmm", tuning_file=str(tiny), budget=13)
    ref = tune_one(TuneArgs(**args, out=tmp_path / "ref"), held_out=False)

    out = tmp_path / "killed"
    with pytest.raises(_Killed):  # dies in its third batch: the start and one generation are saved
        tune_one(TuneArgs(**args, out=out), held_out=False,
                 evaluator_factory=lambda p: _DiesAfter(ScalarEvaluator(p), 2))
    saved = json.loads((out / tuner.HISTORY).read_text())
    assert saved["evaluations"] == 5 and len(saved["generations"]) == 1
    (out / (tuner.STATE + ".tmp")).write_bytes(b"half a checkpoint")  # a kill during a write leaves this
    resumed = tune_one(TuneArgs(**args, out=out), held_out=False)
    assert resumed["evaluations"] == ref["evaluations"] == 13
    assert resumed["tuned_gains"] == ref["tuned_gains"] and resumed["best_score"] == ref["best_score"]
    assert json.loads((out / tuner.HISTORY).read_text())["generations"] == \
        json.loads((tmp_path / "ref" / tuner.HISTORY).read_text())["generations"]
    # another tune's directory is refused, not overwritten
    with pytest.raises(ConfigError, match="holds a tune with other settings"):
        tune_one(TuneArgs(**dict(args, controller="pid"), out=out), held_out=False)


def test_bad_command_lines_give_one_line(tmp_path, capsys):
    assert main(["tune", "--controller", "lqr", "--out", str(tmp_path)]) == 2
    assert "--controller 'lqr' is not allowed" in capsys.readouterr().err
    assert main(["tune", "--controller", "pid", "--budget", "0", "--out", str(tmp_path)]) == 2
    assert main(["tune", "--controller", "pid", "--output", "rates", "--out", str(tmp_path)]) == 2
    bad = tmp_path / "t.yaml"
    bad.write_text("objective: {robust: median}\n")
    assert main(["tune", "--controller", "pid", "--tuning", str(bad), "--out", str(tmp_path)]) == 2
    assert "key 'objective.robust' = 'median'" in capsys.readouterr().err


def test_sim_flies_attitude_output_behind_the_autopilot_loop(tmp_path):
    from quadfo_mav.experiment import prepare

    exp = prepare(controllers=["pttsmm"], duration_s=1.0, dt_s=0.002, control_dt_s=0.004, output="attitude")
    ctrl = exp.build("pttsmm")
    assert ctrl.outer_every == 2 and ctrl.inner.dt_s == 0.002
    assert exp.gains["pttsmm"] == load_gains("pttsmm", output="attitude")
    assert exp.run("pttsmm").diverged_at_s is None
    assert main(["sim", "--output", "attitude", "--controller", "pid", "--duration", "1", "--dt", "0.002",
                 "--control-dt", "0.004", "--no-plots", "--out", str(tmp_path / "s")]) == 0
    assert json.loads((tmp_path / "s" / "metrics.json").read_text())["run"]["output"] == "attitude"


def test_ctrl_c_stops_workers_keeps_the_checkpoint_and_the_run_resumes(tmp_path, tiny):
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "c"
    cmd = [sys.executable, "-m", "quadfo_mav.cli", "tune", "--controller", "pttsmm", "--budget", "400", "--jobs", "2",
           "--tuning", str(tiny), "--out", str(out)]
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True, env=env,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        h = out / tuner.HISTORY
        if h.exists() and json.loads(h.read_text())["generations"]:
            break
        time.sleep(0.1)
    os.killpg(p.pid, signal.SIGINT)  # Ctrl-C reaches the whole process group, workers included
    _, err = p.communicate(timeout=30)
    assert p.returncode == 130, err
    assert b"run the same command again to resume" in err
    saved = json.loads((out / tuner.HISTORY).read_text())
    assert 5 <= saved["evaluations"] < 400
    # resumed with a smaller budget it ends at once, at what was saved; it is the same tune
    st = tuner.load_state(out, saved["identity"])
    assert st is not None and st.evaluations == saved["evaluations"]


def test_samples_cycle_through_the_controller_rates_and_each_is_flown_at_its_own(tiny):
    s = load_tuning(tiny)
    s["sample"]["control_dt_s"] = (0.01, 0.005)
    from quadfo_mav.tuning import sample as sampling

    draw = sampling.draw(s["sample"], 3, 0)
    assert [d["control_dt_s"] for d in draw] == [0.01, 0.005, 0.01]
    p = make_problem(TuneArgs("pid"), s)
    built = []
    real_build = p.build
    object.__setattr__(p, "build", lambda g, cdt=None: built.append(cdt) or real_build(g, cdt))
    m = p.evaluate_one(start_values(p.gains, p.space, "pid"), draw)
    assert built == [0.01, 0.005] and np.all(m[:, objective.COL["diverged"]] == 0)
    with pytest.raises(ConfigError, match=r"'sample.control_dt_s' = 0.003 .*multiple of flight.dt_s"):
        bad = Path(str(tiny) + ".bad.yaml")
        bad.write_text(yaml.safe_dump({**TINY, "sample": {"control_dt_s": [0.003]}}))
        load_tuning(bad)
