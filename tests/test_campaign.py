"""Campaigns: results stream to disk and resume after a kill, sharding does not change them, and a Dask
cluster gives the same tables as one machine."""
import io
import json
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from quadfo_mav import batch
from quadfo_mav.campaign_store import RESULTS, CampaignStore
from quadfo_mav.cli import main
from quadfo_mav.config import ConfigError
from quadfo_mav.experiment import prepare

ROOT = Path(__file__).resolve().parent.parent
RUNS = 12
ARGS = ["sim", "--controller", "pid", "--controller", "pttsmm", "--duration", "2", "--runs", str(RUNS),
        "--vary", "mass=0.8:1.2", "--vary", "disturbance=0:1.5", "--seed", "3"]
TABLES = ("batch.csv", "batch.json", "summary.json")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The campaign in this process, one flight after the other: the tables every other way must give."""
    out = tmp_path_factory.mktemp("campaign") / "ref"
    assert main([*ARGS, "--jobs", "1", "--out", str(out)]) == 0
    return {name: (out / name).read_bytes() for name in TABLES}


def _same_tables(out: Path, reference) -> None:
    for name in TABLES:
        assert (out / name).read_bytes() == reference[name], name


def _lines(path: Path) -> int:
    try:
        return path.read_bytes().count(b"\n")
    except FileNotFoundError:
        return 0


def _start(out: Path, *extra: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-m", "quadfo_mav.cli", *ARGS, "--out", str(out), *extra], cwd=ROOT,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _wait_for_lines(proc: subprocess.Popen, path: Path, n: int, timeout_s: float = 60.0) -> None:
    t_end = time.monotonic() + timeout_s
    while _lines(path) < n:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < t_end, "the campaign wrote no results"
        time.sleep(0.005)


def test_shards_and_workers_do_not_change_the_tables(tmp_path, reference):
    out = tmp_path / "pool"
    assert main([*ARGS, "--jobs", "2", "--shard-size", "5", "--out", str(out)]) == 0
    _same_tables(out, reference)
    rows = [json.loads(x) for x in (out / RESULTS).read_text().splitlines()]
    assert len(rows) == 2 * RUNS and len({(r["run"], r["controller"]) for r in rows}) == 2 * RUNS


def test_sigkill_then_resume_loses_nothing_and_counts_nothing_twice(tmp_path, reference):
    out = tmp_path / "killed"
    proc = _start(out, "--jobs", "2", "--shard-size", "1", "--accel", "numpy")  # numba: done before the kill
    _wait_for_lines(proc, out / RESULTS, 2)
    os.killpg(proc.pid, signal.SIGKILL)  # the driver and its workers, with no chance to clean up
    proc.wait(10)
    done = _lines(out / RESULTS)
    assert 2 <= done < 2 * RUNS, "the kill came after the campaign had finished: make it longer"
    assert not (out / "summary.json").exists()
    with open(out / RESULTS, "ab") as fh:  # as if the kill had cut a write short
        fh.write(b'{"run": 11, "controller": "pid", "sam')
    err = io.StringIO()
    exp = prepare(controllers=["pid", "pttsmm"], duration_s="2", seed=3)
    assert batch.run_batch(exp, RUNS, ["mass=0.8:1.2", "disturbance=0:1.5"], 2, out, stderr=err,
                           stdout=io.StringIO()) == 0
    text = err.getvalue()
    assert "dropped the cut-short last line" in text and f"{done} of {2 * RUNS} flights were done" in text
    _same_tables(out, reference)
    rows = [json.loads(x) for x in (out / RESULTS).read_text().splitlines()]
    assert len(rows) == 2 * RUNS  # the flights done before the kill were not flown again
    assert json.loads((out / "timing.json").read_text())["flown_now"] == 2 * RUNS - done


def test_ctrl_c_saves_exits_130_and_says_how_to_resume(tmp_path, reference):
    out = tmp_path / "interrupted"
    # --accel numpy: the compiled path flies these 24 short flights in about a second, before the signal lands
    proc = _start(out, "--jobs", "2", "--shard-size", "1", "--accel", "numpy")
    _wait_for_lines(proc, out / RESULTS, 1)
    os.kill(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)  # not a timing: a generous bound for a loaded machine
    assert proc.returncode == 130, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("quadfo-mav: interrupted: ") and f"of {2 * RUNS} flights are saved" in last
    command = last.split("resume with: ", 1)[1]
    assert command.startswith("quadfo-mav sim --runs 12 ") and f"--out {out}" in command
    saved = _lines(out / RESULTS)
    assert 1 <= saved < 2 * RUNS
    # the printed command resumes it
    assert main(shlex.split(command)[1:]) == 0
    _same_tables(out, reference)


def test_different_arguments_in_the_same_directory_are_refused(tmp_path, capsys):
    out = tmp_path / "c"
    base = ["sim", "--controller", "pid", "--duration", "0.5", "--runs", "2", "--jobs", "1", "--out", str(out)]
    assert main(base) == 0
    capsys.readouterr()
    assert main([*base, "--vary", "mass=0.9:1.1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "holds a campaign with different arguments" in err and "vary.mass" in err
    assert main([*base[:-2], "--seed", "5", "--out", str(out)]) == 2
    assert "experiment.sim.seed: 5 here, 0 in the directory" in capsys.readouterr().err
    # the same arguments with another executor are the same campaign
    assert main([*base[:-4], "--jobs", "2", "--out", str(out)]) == 0
    assert "all were done before" in capsys.readouterr().out


CAMPAIGN = {"runs": 1, "vary": {}, "engine": "scalar", "experiment": {"x": 1}}


def _row(run, controller="pid"):
    return {"run": run, "controller": controller, "sample": {"mass": 1.0}, "metrics": {"rmse": 0.1 * run}}


def test_store_keeps_complete_lines_only(tmp_path):
    with CampaignStore(tmp_path, CAMPAIGN, ["cmd"]) as s:
        assert s.append([_row(0), _row(1)]) == 2
        assert s.append([_row(1), _row(2)]) == 1  # recorded twice counts once
    with open(tmp_path / RESULTS, "a") as fh:
        fh.write(json.dumps(_row(0)) + "\n")  # a duplicate line on disk
        fh.write('{"run": 3, "contr')          # and a cut-short one
    with CampaignStore(tmp_path, CAMPAIGN, ["cmd"]) as s:
        assert s.dropped_partial_line and s.done() == {(0, "pid"), (1, "pid"), (2, "pid")}
        assert s.rows[(0, "pid")]["metrics"]["rmse"] == 0.0
        s.append([_row(3)])
    text = (tmp_path / RESULTS).read_text()
    assert text.endswith("\n") and all(json.loads(x) for x in text.splitlines())  # truncated before appending
    with CampaignStore(tmp_path, CAMPAIGN, ["cmd"]) as s:
        assert not s.dropped_partial_line and len(s.done()) == 4


def test_store_refuses_a_damaged_line_that_is_not_the_last(tmp_path):
    with CampaignStore(tmp_path, CAMPAIGN, ["cmd"]) as s:
        s.append([_row(0)])
    with open(tmp_path / RESULTS, "a") as fh:
        fh.write("garbage\n" + json.dumps(_row(1)) + "\n")
    with pytest.raises(ConfigError, match="line 2 is damaged"):
        CampaignStore(tmp_path, CAMPAIGN, ["cmd"]).open()


def test_shards_hold_one_controller():
    fl = batch.flights(["a", "b"], [{"m": 1}] * 5)
    sh = batch.shards(fl, 2)
    assert [len(s) for s in sh] == [2, 2, 1, 2, 2, 1]
    assert all(len({f["controller"] for f in s}) == 1 for s in sh)
    assert [f for s in sh for f in s] == fl


def test_dask_local_cluster_gives_the_same_tables(tmp_path, reference):
    distributed = pytest.importorskip("distributed")  # the 'test' extra installs it
    out = tmp_path / "dask"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  scheduler_port=0, protocol="tcp://") as cluster:
        assert main([*ARGS, "--scheduler", cluster.scheduler_address, "--shard-size", "4", "--out", str(out)]) == 0
    _same_tables(out, reference)
    assert "Dask scheduler tcp://" in json.loads((out / "timing.json").read_text())["where"]


def test_unreachable_scheduler_is_one_clear_line(tmp_path, capsys, monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr(batch, "DASK_CONNECT_TIMEOUT_S", 1.0)
    rc = main(["sim", "--controller", "pid", "--duration", "0.5", "--runs", "1", "--scheduler", "tcp://127.0.0.1:9",
               "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "cannot reach the Dask scheduler" in err


@pytest.mark.parametrize("args, words", [
    (["--jobs", "2"], ["--jobs needs --runs"]),
    (["--scheduler", "tcp://127.0.0.1:8786"], ["--scheduler needs --runs"]),
    (["--runs", "2", "--jobs", "2", "--scheduler", "tcp://127.0.0.1:8786"], ["exclude each other"]),
    (["--runs", "2", "--shard-size", "0"], ["--shard-size", "'0'"]),
])
def test_executor_options_are_checked(tmp_path, capsys, args, words):
    assert main(["sim", "--out", str(tmp_path / "x"), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and all(w in err for w in words), err
    assert not (tmp_path / "x").exists()


def test_each_run_has_its_own_noise_seed_whatever_varies():
    """One seed for every run would fly every run on the same noise (and the same gps estimator errors)."""
    plain = batch.sample({}, 50, 3)
    varied = batch.sample(batch.parse_vary(["mass=0.8:1.2", "sensors=perfect,gps"]), 50, 3)
    seeds = [s["noise_seed"] for s in plain]
    assert len(set(seeds)) == 50 and seeds == [s["noise_seed"] for s in varied]
    assert seeds != [s["noise_seed"] for s in batch.sample({}, 50, 4)]
    assert {s["sensors"] for s in varied} == {"perfect", "gps"} and all("sensors" not in s for s in plain)


def test_a_sampled_motor_time_constant_and_sensing_profile_reach_the_flight():
    exp = prepare(controllers=["pid"], duration_s="1", seed=3)
    s = batch.sample(batch.parse_vary(["motor_time_constant=1.5", "sensors=gps"]), 1, 3)[0]
    plant, _ = batch.perturbed(exp, s)
    assert plant.motor_time_constant_s == pytest.approx(1.5 * exp.vehicle.motor_time_constant_s)
    assert batch.sensors_of(exp, s).profile == "gps" and batch.sensors_of(exp, {}).profile == exp.sensor_profile


@pytest.mark.parametrize("item, says", [("sensors=perfect,lidar", "sensors takes a comma-separated list of perfect"),
                                        ("sensors=", "sensors takes a comma-separated list"),
                                        ("motor_time_constant=0:2", "motor_time_constant")])
def test_a_bad_vary_is_one_clear_error(item, says):
    with pytest.raises(ConfigError, match=says):
        batch.parse_vary([item])


def test_the_resume_command_gives_a_list_back_as_a_list(tmp_path):
    exp = prepare(controllers=["pid"], duration_s="1", seed=3)
    vary = batch.parse_vary(["sensors=gps,mocap", "mass=0.8:1.2"])
    cmd = batch.resume_command(exp, 4, vary, tmp_path, "vector")
    items = [cmd[i + 1] for i, a in enumerate(cmd) if a == "--vary"]
    assert items == ["mass=0.8:1.2", "sensors=gps,mocap"] and batch.parse_vary(items) == vary
