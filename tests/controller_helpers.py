"""Closed-loop helpers shared by the controller tests: the paper's disturbance profile and a full-plant step."""
import math

import numpy as np

from quadfo_mav.config import load_vehicle
from quadfo_mav.controllers import build_controller
from quadfo_mav.model import allocate
from quadfo_mav.plant import NO_DISTURBANCE, Plant
from quadfo_mav.state import Reference

P = load_vehicle()
DT = 1e-3


def paper_disturbance(t):
    """SPEC §7, eq. 50 (reconstructed signs)."""
    return (
        0.0 if t < 10 else 0.3,
        0.2 if t < 20 else (-0.2 if t < 50 else 0.2),
        0.0 if t < 10 else (0.2 if t < 40 else -0.3),
        0.5 * math.sin(0.5 * t) if t < 40 else 0.0,
        0.0 if t < 10 else (0.5 * math.cos(t) if t < 40 else 0.5 * math.cos(0.2 * t) + math.cos(0.3 * t) + 0.4),
        0.5 * math.sin(0.7 * t) if t < 10 else (0.0 if t < 40 else 0.5 * math.sin(0.1 * t) + 1.0),
    )


def fly_step(name, T=15.0, **kw):
    """0 → (0.6, 0.6, 0.6) from rest on the ground, no disturbance, full Plant at 1 ms."""
    ctrl = build_controller(name, P, DT, **kw)
    plant = Plant(P)
    x = plant.initial_state()
    n = int(round(T / DT))
    log = np.zeros((n, 8))
    for k in range(n):
        t = k * DT
        s = plant.to_vehicle_state(t, x)
        out = ctrl.update(s, Reference(t, (0.6, 0.6, 0.6), yaw_rad=0.001))
        cmd = out.command
        w, _ = allocate(P, cmd.thrust_n, cmd.torque_flu_nm)
        log[k] = (t, x[6], x[8], x[10], x[0], x[2], x[4], cmd.saturation)
        x = plant.step(x, w, NO_DISTURBANCE, DT)
    return log


def step_metrics(log):
    e = log[:, 1:4] - 0.6
    outside = np.flatnonzero((np.abs(e) > 0.01).any(axis=1))
    settle = (outside[-1] + 1) * DT
    return settle, (log[:, 1:4] - 0.6).max(), np.abs(e[-1000:]).max(), np.abs(log[:, 4:6]).max(), \
        np.abs(log[1000:, 6] - 0.001).max(), (log[:, 7] > 0).mean()


STEPS = ((0.0, (0.6, 0.6, 0.6)), (10.0, (0.3, 0.6, 0.6)), (20.0, (0.3, 0.3, 0.6)), (30.0, (0.6, 0.3, 0.6)),
         (40.0, (0.6, 0.6, 0.6)), (50.0, (0.6, 0.6, 0.0)))
"""SPEC §7, Table 3: (time, position reference)."""


def fly_paper(ctrl, T):
    """The paper scenario (steps of Table 3, disturbances of eq. 50) for T s: arrays t, position error (n, 3),
    saturation flags."""
    plant = Plant(P)
    x = plant.initial_state()
    n = int(round(T / DT))
    t = np.arange(n) * DT
    err, sat = np.zeros((n, 3)), np.zeros(n, dtype=int)
    for k in range(n):
        ref_pos = [p for ts, p in STEPS if t[k] >= ts][-1]
        out = ctrl.update(plant.to_vehicle_state(t[k], x), Reference(t[k], ref_pos, yaw_rad=0.001))
        w, _ = allocate(P, out.command.thrust_n, out.command.torque_flu_nm)
        err[k] = (x[6] - ref_pos[0], x[8] - ref_pos[1], x[10] - ref_pos[2])
        sat[k] = out.command.saturation
        x = plant.step(x, w, paper_disturbance(t[k]), DT)
    return t, err, sat
