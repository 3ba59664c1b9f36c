"""`quadfo-mav sim` and `quadfo-mav report`: run directories, determinism, one-line errors, batch mode."""
import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("quadfo_mav.controllers")  # (being written alongside; the CLI needs it)

from quadfo_mav.cli import main
from quadfo_mav.commands.sim import SimProgress
from quadfo_mav.progress import progress
from quadfo_mav.report import FIGURES
from quadfo_mav.timeseries import TimeSeries

ROOT = Path(__file__).resolve().parent.parent
ALL = ("ptfsmc", "pttsmm", "pid")


def sim(tmp_path, *extra, name="run"):
    out = tmp_path / name
    rc = main(["sim", "--out", str(out), *extra])
    return rc, out


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """All three controllers, 3 s of the paper scenario (enough for every file and figure)."""
    out = tmp_path_factory.mktemp("sim") / "run"
    assert main(["sim", "--duration", "3", "--out", str(out)]) == 0
    return out


def test_run_directory_is_complete(run_dir):
    names = {p.name for p in run_dir.iterdir()}
    expected = {"metrics.json", "config.yaml", "report.md", "timing.json"} | {f for f, _ in FIGURES}
    expected |= {f"timeseries-{c}.npz" for c in ALL}
    assert expected <= names, expected - names
    doc = json.loads((run_dir / "metrics.json").read_text())
    assert doc["schema"] == "quadfo-mav/metrics/1" and list(doc["controllers"]) == list(ALL)
    assert doc["run"]["scenario"] == "paper" and doc["run"]["duration_s"] == 3.0 and doc["run"]["dt_s"] == 0.001
    for c in ALL:
        m = doc["controllers"][c]
        assert m["samples"] == 3001 and m["diverged_at_s"] is None
        for ch in ("x", "y", "z", "phi", "theta", "psi"):
            for key in ("rmse", "iae", "ise", "itae", "max_abs_err", "settling_s", "settling_abs_s", "overshoot",
                        "sigma_settling_s"):
                assert key in m[ch], (c, ch, key)
            assert len(m[ch]["settling_s"]) == 1  # one step (t = 0) in 3 s
        for sig in ("thrust", "tau_phi", "tau_theta", "tau_psi"):
            assert set(m[sig]) == {"effort", "total_variation"}
        assert "any" in m["saturation_s"]
    cfg = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert set(cfg) == {"sim", "vehicle", "scenario", "controllers", "land_detector", "sensors"}
    assert cfg["vehicle"]["mass_kg"] == 2.0 and set(cfg["controllers"]) == set(ALL)
    assert cfg["scenario"]["reference"]["waypoints"][0]["pos_nwu_m"] == [0.6, 0.6, 0.6]
    s = TimeSeries.load_npz(run_dir / "timeseries-ptfsmc.npz")
    assert len(s) == 3001 and s.meta["controller"] == "ptfsmc" and np.isfinite(s.pos_nwu_m).all()
    report = (run_dir / "report.md").read_text()
    assert "Which of the paper's claims held" in report and "fig03_positions.png" in report
    timing = json.loads((run_dir / "timing.json").read_text())
    assert all(timing[c]["real_time_factor"] > 0 for c in ALL)


def test_summary_table_printed(run_dir, tmp_path, capsys):
    rc, _ = sim(tmp_path, "--controller", "pid", "--duration", "1", "--no-plots")
    out = capsys.readouterr()
    assert rc == 0 and "RMSE x" in out.out and "pid" in out.out and "run directory" in out.out
    # stderr is not a terminal: no bar, one line at the end (simulated s, wall s, rate = real-time factor)
    [line] = out.err.splitlines()
    assert line.startswith("pid: 1/1 sim s in ") and "sim s/s" in line


def test_same_seed_same_metrics_bytes(tmp_path):
    args = ("--duration", "2", "--no-plots", "--seed", "7")
    assert sim(tmp_path, *args, name="a")[0] == 0
    assert sim(tmp_path, *args, name="b")[0] == 0
    a, b = (tmp_path / n / "metrics.json" for n in "ab")
    assert a.read_bytes() == b.read_bytes()
    assert (tmp_path / "a" / "config.yaml").read_bytes() == (tmp_path / "b" / "config.yaml").read_bytes()


def test_report_command_redraws_and_recomputes(run_dir, tmp_path, capsys):
    out = tmp_path / "again"
    assert main(["report", str(run_dir), "--out", str(out), "--recompute"]) == 0
    assert (out / "report.md").exists() and (out / "fig10_path_3d.png").exists()
    # Recomputed from the stored series: the same document as the simulation wrote.
    assert (out / "metrics.json").read_bytes() == (run_dir / "metrics.json").read_bytes()
    assert "report:" in capsys.readouterr().out


@pytest.mark.parametrize("args, words", [
    (["--controller", "lqr"], ["unknown controller 'lqr'", "ptfsmc"]),
    (["--dt", "0"], ["--dt", "'0'", "(0, 0.01]"]),
    (["--dt", "fast"], ["--dt", "'fast'"]),
    (["--dt", "0.5"], ["--dt", "(0, 0.01]"]),
    (["--duration", "-1"], ["--duration", "'-1'"]),
    (["--control-dt", "0.0015"], ["control period", "multiple"]),
    (["--seed", "-3"], ["--seed", "'-3'"]),
    (["--scenario", "nope"], ["no scenarios named 'nope'"]),
    (["--fractional-method", "magic"], ["fractional method 'magic'"]),
    (["--config", "/nonexistent/c.yaml"], ["no such configuration file"]),
    (["--runs", "2", "--vary", "weight=1:2"], ["--vary", "weight", "mass"]),
    (["--runs", "0"], ["--runs", "'0'"]),
    (["--vary", "mass=0.9:1.1"], ["--vary needs --runs"]),
])
def test_bad_input_is_one_clear_line(tmp_path, capsys, args, words):
    rc, out = sim(tmp_path, *args)
    err = capsys.readouterr().err
    assert rc != 0
    assert len(err.strip().splitlines()) == 1, err
    for w in words:
        assert w in err, err
    assert not (out / "metrics.json").exists()


def test_bad_config_file_names_the_key(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("scenario:\n  reference: {waypoints: [{t_s: -2, pos_nwu_m: [0, 0, 1]}]}\n")
    rc, _ = sim(tmp_path, "--config", str(cfg))
    err = capsys.readouterr().err
    assert rc == 2 and "waypoints[0].t_s" in err and "-2" in err and len(err.strip().splitlines()) == 1


def test_real_process_exit_code():
    p = subprocess.run([sys.executable, "-m", "quadfo_mav.cli", "sim", "--dt", "-1"], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and p.stderr.strip().count("\n") == 0 and "--dt" in p.stderr


def test_config_override_reaches_the_run(tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("vehicle: {mass_kg: 2.2}\nscenario: {disturbance_scale: 0.0}\n")
    rc, out = sim(tmp_path, "--config", str(cfg), "--controller", "pid", "--duration", "1", "--no-plots")
    assert rc == 0
    c = yaml.safe_load((out / "config.yaml").read_text())
    assert c["vehicle"]["mass_kg"] == 2.2 and c["scenario"]["disturbance_scale"] == 0.0
    assert np.all(TimeSeries.load_npz(out / "timeseries-pid.npz").disturbance == 0.0)


def test_progress_bar_on_a_terminal():
    class Tty(io.StringIO):
        def isatty(self):
            return True

    s = Tty()
    with progress(total=80.0, unit="sim s", desc="ptfsmc", stream=s) as bar:
        cb = SimProgress(bar, 80.0)
        cb(0, 80001)
        cb(40000, 80001)
        assert bar.n == 40.0
        cb(80001, 80001)
        assert bar.n == 80.0
    text = s.getvalue()
    assert "\r" in text and "ptfsmc" in text and "80/80" in text and "sim s/s" in text


def test_batch_mode(tmp_path, capsys):
    args = ["--controller", "pid", "--duration", "1", "--runs", "3", "--vary", "mass=0.8:1.2",
            "--vary", "initial_error=0:0.2", "--vary", "disturbance=0:2", "--jobs", "2"]
    rc, out = sim(tmp_path, *args, name="b1")
    assert rc == 0
    rows = (out / "batch.csv").read_text().splitlines()
    assert len(rows) == 4 and rows[0].startswith(
        "run,controller,mass,inertia,motor_time_constant,disturbance,initial_error,initial_error_dir_rad,noise_seed,")
    summary = json.loads((out / "summary.json").read_text())["summary"]["pid"]
    assert summary["runs"] == 3 and summary["metrics"]["rmse_x"]["worst"] is not None
    doc = json.loads((out / "batch.json").read_text())
    masses = [r["sample"]["mass"] for r in doc["runs"]]
    assert all(0.8 <= v <= 1.2 for v in masses) and len(set(masses)) == 3
    assert "diverged" in capsys.readouterr().out
    # Same seed, one worker: the same samples and metrics (independent of the number of workers).
    rc, out2 = sim(tmp_path, *args[:-1], "1", name="b2")
    assert rc == 0 and (out2 / "batch.csv").read_bytes() == (out / "batch.csv").read_bytes()


def test_fractional_method_reaches_the_controller(tmp_path):
    rc, out = sim(tmp_path, "--controller", "ptfsmc", "--fractional-method", "oustaloup", "--duration", "0.5",
                  "--no-plots")
    assert rc == 0
    c = yaml.safe_load((out / "config.yaml").read_text())
    assert c["sim"]["fractional_method"] == "oustaloup" and c["controllers"]["ptfsmc"]["fractional_method"] == "oustaloup"
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["run"]["fractional_method"] == "oustaloup"
