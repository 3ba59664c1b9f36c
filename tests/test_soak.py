"""Soak (``-m slow``, outside the default run): one hour of simulated flight in lockstep.

    python -m pytest -m slow tests/test_soak.py -s                # 1 h simulated (~16 min wall here)
    QUADFO_SOAK_S=600 python -m pytest -m slow tests/test_soak.py -s   # a shorter soak

``quadfo-mav`` flies a generated scenario against its embedded lockstep SITL: the four Table 3 positions
cycled every 10 s with minimum-jerk transitions, and a sinusoidal disturbance on every channel for the whole
run. While it flies, the process's RSS and CPU time are sampled every 0.5 s. Then:

- flat memory: the RSS growth over the middle 80 % of the flight, minus what the per-tick record the run
  directory is built from must hold (``ticks.npz`` uncompressed: the record grows by design), stays under
  ``LEAK_MB``;
- no drift of the control rate: every tick is one control period after the previous one in vehicle time
  (none skipped or decimated, late in the run as early), and the CPU time per simulated second late in the
  run (80-90 %) is within 25 % of that early on (5-15 %): no cost that grows with the flight's length (CPU
  time, not wall time, so that other load on the machine does not count);
- the tlog replays identically: ``quadfo-mav replay RUN`` re-feeds the recorded vehicle messages through a
  fresh controller and finds every setpoint bit for bit.

Figures are printed and, with ``QUADFO_ROBUSTNESS_OUT=DIR``, written to ``DIR/soak.json``.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import pytest
import yaml

pytestmark = pytest.mark.slow

SOAK_S = float(os.environ.get("QUADFO_SOAK_S", "3600"))
LEAK_MB = 50.0
POSITIONS = [[0.6, 0.6, 0.6], [0.3, 0.6, 0.6], [0.3, 0.3, 0.6], [0.6, 0.3, 0.6]]


def soak_scenario(duration: float) -> dict:
    d = float(duration)
    return {
        "name": "soak",
        "description": "soak: Table 3 positions cycled every 10 s, min-jerk transitions, a sinusoid on every channel",
        "duration_s": d,
        "start": {"pos_nwu_m": [0.0, 0.0, 0.0], "yaw_rad": 0.0},
        "reference": {"transition": "min_jerk", "transition_s": 2.0, "yaw_rad": 0.001,
                      "waypoints": [{"t_s": float(t), "pos_nwu_m": POSITIONS[(t // 10) % 4]}
                                    for t in range(0, int(d) - 5, 10)]},
        "disturbance_scale": 1.0,
        "disturbance": {
            "x": [{"from_s": 0.0, "to_s": d, "sin": [[0.2, 0.3]]}],
            "y": [{"from_s": 0.0, "to_s": d, "cos": [[0.2, 0.2]]}],
            "z": [{"from_s": 0.0, "to_s": d, "offset": 0.1}],
            "phi": [{"from_s": 0.0, "to_s": d, "sin": [[0.3, 0.5]]}],
            "theta": [{"from_s": 0.0, "to_s": d, "cos": [[0.3, 0.7]]}],
            "psi": [{"from_s": 0.0, "to_s": d, "sin": [[0.2, 0.1]]}],
        },
    }


def _cmd() -> list[str]:
    exe = shutil.which("quadfo-mav")
    return [exe] if exe else [sys.executable, "-m", "quadfo_mav.cli"]


def _cpu_s(pid: int) -> float | None:
    try:
        f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def _rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def report(request, figures: dict) -> None:
    capman = request.config.pluginmanager.getplugin("capturemanager")
    with capman.global_and_fixture_disabled():
        print("\nsoak: " + json.dumps(figures, indent=1))
    out = os.environ.get("QUADFO_ROBUSTNESS_OUT")
    if out:
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / "soak.json").write_text(json.dumps(figures, indent=1))


def test_soak_lockstep(tmp_path, request):
    import numpy as np

    from quadfo_mav.mavlink.tlog import read_tlog

    scn = tmp_path / "soak.yaml"
    scn.write_text(yaml.safe_dump(soak_scenario(SOAK_S), sort_keys=False))
    run = tmp_path / "run"
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONWARNINGS="ignore")
    t0 = time.monotonic()
    p = subprocess.Popen(_cmd() + ["--scenario", str(scn), "--out", str(run), "--quiet"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path)
    samples: list[tuple[float, float]] = []
    cpu: list[tuple[float, float]] = []  # (time.time(), CPU seconds of the process)

    def sample():
        while p.poll() is None:
            r, c = _rss_mb(p.pid), _cpu_s(p.pid)
            if r is not None:
                samples.append((time.monotonic() - t0, r))
            if c is not None:
                cpu.append((time.time(), c))
            time.sleep(0.5)

    th = threading.Thread(target=sample, daemon=True)
    th.start()
    so, se = p.communicate(timeout=SOAK_S * 2 + 1800)
    th.join(5)
    wall = time.monotonic() - t0
    assert p.returncode == 0, se[-1000:]
    summary = json.loads((run / "summary.json").read_text())
    ticks = np.load(run / "ticks.npz")
    stamps = ticks["stamp_us"]
    phase_fly = ticks["t_scenario_s"] >= 0
    fly_stamps = stamps[phase_fly] if phase_fly.any() else stamps
    d = np.diff(fly_stamps)
    period_us = int(np.median(d))
    record_mb = sum(ticks[k].nbytes for k in ticks.files) / 2**20

    # the flight phase in wall time, from the tlog (wall stamps) and the vehicle stamps it carries
    recs = [(r.t_us / 1e6, r.msg.time_boot_ms) for r in read_tlog(run / "flight.tlog")
            if r.msg is not None and r.msg.get_type() == "ATTITUDE"]
    tw = np.array([w for w, _ in recs])
    tv = np.array([v for _, v in recs]) / 1000.0
    n = len(tw)
    a, b = slice(n // 20, n // 10), slice(n - n // 10, n - n // 20)
    wall_first = (tw[a][-1] - tw[a][0]) / (tv[a][-1] - tv[a][0])
    wall_last = (tw[b][-1] - tw[b][0]) / (tv[b][-1] - tv[b][0])
    # CPU seconds per simulated second (robust to other load on the machine), early vs late in the flight
    cw = np.array([w for w, _ in cpu])
    cc = np.array([c for _, c in cpu])
    sim_at = np.interp(cw, tw, tv)

    def cpu_cost(v0, v1):
        k = (sim_at >= v0) & (sim_at <= v1)
        return (cc[k][-1] - cc[k][0]) / (sim_at[k][-1] - sim_at[k][0]) if k.sum() >= 3 else float("nan")

    span = tv[-1] - tv[0]
    cost_first = cpu_cost(tv[0] + 0.05 * span, tv[0] + 0.15 * span)
    cost_last = cpu_cost(tv[0] + 0.80 * span, tv[0] + 0.90 * span)

    # memory over the middle 80 % of the flight (start/end: controller build, report and plots)
    fly0 = summary["phases_wall_s"]["FLY"]
    fly1 = summary["phases_wall_s"].get("LAND", wall)
    lo, hi = fly0 + 0.1 * (fly1 - fly0), fly0 + 0.9 * (fly1 - fly0)
    mid = [(t, r) for t, r in samples if lo <= t <= hi]
    growth = mid[-1][1] - mid[0][1] if len(mid) >= 2 else float("nan")
    expected = record_mb * 0.8  # the record kept for the run directory, for that 80 %
    rep = subprocess.run(_cmd() + ["replay", str(run)], capture_output=True, text=True, env=env, cwd=tmp_path,
                         timeout=SOAK_S + 1800)

    figures = {
        "simulated_s": SOAK_S, "wall_s": round(wall, 1), "real_time_factor": summary.get("real_time_factor"),
        "ticks": int(len(stamps)), "period_us": period_us,
        "ticks_off_period": int(np.count_nonzero(d != period_us)),
        "rss_mb_start_mid_end": [round(mid[0][1], 1), round(mid[len(mid) // 2][1], 1), round(mid[-1][1], 1)] if mid else None,
        "rss_peak_mb": round(max(r for _t, r in samples), 1) if samples else None,
        "rss_growth_mid80_mb": round(growth, 1), "record_mb_total": round(record_mb, 1),
        "leak_estimate_mb": round(growth - expected, 1),
        "cpu_per_sim_s_first": round(cost_first, 4), "cpu_per_sim_s_last": round(cost_last, 4),
        "wall_per_sim_s_first": round(wall_first, 4), "wall_per_sim_s_last": round(wall_last, 4),
        "telemetry_counters": summary.get("telemetry_counters"), "latency": summary.get("latency"),
        "replay": (rep.stdout + rep.stderr).strip().splitlines()[-1:] if (rep.stdout + rep.stderr).strip() else [],
        "replay_rc": rep.returncode,
        "phases_wall_s": {k: round(v, 1) for k, v in summary.get("phases_wall_s", {}).items()},
        # (s since start, RSS MB) about every 10 s: where the memory goes (flight, then report and plots)
        "rss_trace": [(round(t, 1), round(r, 1)) for t, r in samples[::20]],
    }
    report(request, figures)
    assert figures["ticks_off_period"] == 0, "ticks not one control period apart"
    assert summary.get("telemetry_counters", {}).get("ticks_decimated", 0) <= 1
    if not (cost_first == cost_first and cost_last == cost_last):  # NaN: a run too short for 3 CPU samples a window
        warnings.warn("soak too short to compare the CPU cost early and late (QUADFO_SOAK_S >= 600 does)")
    else:
        assert cost_last <= 1.25 * cost_first, "the loop gets slower as the flight gets longer"
    assert growth - expected < LEAK_MB, f"RSS grew {growth:.0f} MB beyond the {expected:.0f} MB of the record"
    assert rep.returncode == 0 and "identical" in rep.stdout + rep.stderr, rep.stdout[-500:] + rep.stderr[-500:]
