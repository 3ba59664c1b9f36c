"""`quadfo-mav sim --runs N`: the batched engine (default) and `--engine scalar` write the same results."""
import json

import pytest

from quadfo_mav.cli import main


def test_vector_and_scalar_engines_write_the_same_batch(tmp_path):
    args = ["--controller", "ptfsmc", "--controller", "pttsmm", "--duration", "1.5", "--runs", "3",
            "--vary", "mass=0.8:1.2", "--vary", "inertia=0.9:1.1", "--vary", "initial_error=0:0.2",
            "--vary", "disturbance=0:1.5", "--jobs", "2"]
    outs = {}
    for engine in ("vector", "scalar"):
        out = tmp_path / engine
        assert main(["sim", "--out", str(out), *args, "--engine", engine]) == 0
        outs[engine] = out
    assert (outs["vector"] / "batch.csv").read_bytes() == (outs["scalar"] / "batch.csv").read_bytes()
    v, s = (json.loads((outs[e] / "batch.json").read_text()) for e in ("vector", "scalar"))
    assert v["runs"] == s["runs"]
    assert (outs["vector"] / "summary.json").read_bytes() == (outs["scalar"] / "summary.json").read_bytes()


@pytest.mark.parametrize("extra", [["--sensors", "gps", "--controller", "pttsmm"],
                                   ["--sensors", "mocap", "--controller", "pid"],
                                   ["--output", "attitude", "--control-dt", "0.002", "--controller", "ptfsmc"]])
def test_sensing_and_attitude_output_campaigns_are_vector_by_default(tmp_path, extra):
    """--sensors gps / mocap and --output attitude campaigns: the batched engine by default, the scalar one's
    results."""
    args = ["--duration", "1.0", "--runs", "3", "--vary", "mass=0.8:1.2", "--vary", "initial_error=0:0.2",
            "--vary", "disturbance=0:1.5", "--jobs", "1", *extra]
    outs = {}
    for engine in (None, "scalar"):
        out = tmp_path / str(engine)
        assert main(["sim", "--out", str(out), *args, *(["--engine", engine] if engine else [])]) == 0
        outs[engine] = out
    timing = json.loads((outs[None] / "timing.json").read_text())
    assert timing["engine"] == "vector"
    assert (outs[None] / "batch.csv").read_bytes() == (outs["scalar"] / "batch.csv").read_bytes()
    assert (outs[None] / "summary.json").read_bytes() == (outs["scalar"] / "summary.json").read_bytes()


def test_unknown_engine_is_one_clear_line(tmp_path, capsys):
    rc = main(["sim", "--out", str(tmp_path / "x"), "--controller", "pid", "--duration", "0.1", "--runs", "1",
               "--engine", "gpu"])
    assert rc != 0
    assert "--engine 'gpu'" in capsys.readouterr().err


def test_a_copied_ptfsmc_flies_like_the_original():
    """batch mode (--engine scalar) deep-copies its prototype controller per run: the operator banks' views
    of their state must survive the copy (they did not: every PTFSMC run of a batch flew a broken bank)."""
    import copy
    import pickle

    import numpy as np

    from quadfo_mav.experiment import prepare

    exp = prepare(controllers=["ptfsmc"], duration_s=0.5)
    ref = exp.run("ptfsmc", controller=exp.build("ptfsmc")).series
    for method in ("sumexp", "oustaloup"):
        exp.fractional_method = method
        ref = exp.run("ptfsmc", controller=exp.build("ptfsmc")).series
        for clone in (copy.deepcopy, lambda c: pickle.loads(pickle.dumps(c))):
            try:
                c = clone(exp.build("ptfsmc"))
            except (pickle.PicklingError, AttributeError, TypeError):
                continue  # (controllers holding closures do not pickle; deepcopy is what batch mode uses)
            got = exp.run("ptfsmc", controller=c).series
            assert np.array_equal(got.torque_flu_nm, ref.torque_flu_nm), method


def test_the_default_engine_is_scalar_only_for_operators_without_a_batched_form():
    from quadfo_mav.batch import default_engine
    from quadfo_mav.experiment import prepare

    assert default_engine(prepare(controllers=["ptfsmc"], output="attitude", sensors="gps")) == "vector"
    assert default_engine(prepare(controllers=["ptfsmc"], fractional_method="gl")) == "scalar"
    assert default_engine(prepare(controllers=["pid"], fractional_method="gl")) == "vector"
