"""The per-tick record of a flight: one flat row of floats per answered state sample.

Rows go into one ``array('d')`` (no Python object per tick survives the tick: nothing for the garbage collector
to walk in a long flight, which kept the latency tail low), and come out as named numpy arrays for
``ticks.npz`` and the :class:`~quadfo_mav.timeseries.TimeSeries` of the run directory.
"""
from __future__ import annotations

import math
import struct
from array import array

import numpy as np

_NAN = math.nan
_NO_REF = (_NAN,) * 10
"""ref_pos, ref_vel, ref_acc, ref_yaw of a tick without a reference."""
_NO_COMMAND = (_NAN,) * 7 + (0.0,) + (_NAN,) * 12
"""thrust, torque, euler_sp, saturation (0), ctrl_error, sigma of a tick without a controller step."""
_PAD = tuple((_NAN,) * (5 - k) for k in range(6))
"""NaN padding of a setpoint of k values to the record's 5."""

COLUMNS: tuple[tuple[str, int], ...] = (
    ("t_vehicle_s", 1), ("stamp_us", 1), ("phase", 1), ("stream", 1), ("t_scenario_s", 1),
    ("pos_nwu_m", 3), ("vel_nwu_m_s", 3), ("euler_rad", 3), ("euler_rate_rad_s", 3),
    ("ref_pos_nwu_m", 3), ("ref_vel_nwu_m_s", 3), ("ref_acc_nwu_m_s2", 3), ("ref_yaw_rad", 1),
    ("thrust_n", 1), ("torque_flu_nm", 3), ("euler_sp_rad", 3), ("saturation", 1),
    ("ctrl_error", 6), ("sigma", 6), ("setpoint", 5), ("hover_thrust", 1), ("position_age_s", 1),
)
"""(name, width) of each field of a row, in order. ``setpoint`` holds the normalised values sent: q (4) and
thrust for SET_ATTITUDE_TARGET, controls 0..3 (then NaN) for SET_ACTUATOR_CONTROL_TARGET."""
WIDTH = sum(w for _, w in COLUMNS)
_ROW = struct.Struct(f"{WIDTH}d")
"""One row as the array stores it (native doubles)."""
_INT_FIELDS = {"stamp_us": np.int64, "phase": np.int16, "stream": np.int8, "saturation": np.int64}


class TickRecorder:
    def __init__(self) -> None:
        self._data = array("d")
        self.rows = 0

    def __len__(self) -> int:
        return self.rows

    def append(self, state, stamp_us: int, phase: int, stream: int, t_scenario_s: float, ref, co,
               setpoint: tuple, hover: float, position_age_s: float) -> None:
        r = _NO_REF if ref is None else (*ref.pos_nwu_m, *ref.vel_nwu_m_s, *ref.acc_nwu_m_s2, ref.yaw_rad)
        if co is None:
            c = _NO_COMMAND
        else:
            cmd = co.command
            c = (cmd.thrust_n, *cmd.torque_flu_nm, *cmd.euler_sp_rad, cmd.saturation, *co.error, *co.sigma)
        # packed by one Struct (the integers converted there): a third of the cost of extend() on a tuple, which
        # parses every item on its own (every tick)
        self._data.frombytes(_ROW.pack(state.t_s, stamp_us, phase, stream, t_scenario_s,
                                       *state.pos_nwu_m, *state.vel_nwu_m_s, *state.euler_rad, *state.euler_rate_rad_s,
                                       *r, *c, *setpoint[:5], *_PAD[min(len(setpoint), 5)], hover, position_age_s))
        self.rows += 1

    def arrays(self) -> dict[str, np.ndarray]:
        a = np.frombuffer(self._data, dtype=np.float64).reshape(self.rows, WIDTH) if self.rows else np.zeros((0, WIDTH))
        out: dict[str, np.ndarray] = {}
        i = 0
        for name, w in COLUMNS:
            col = a[:, i] if w == 1 else a[:, i:i + w]
            out[name] = col.astype(_INT_FIELDS[name]) if name in _INT_FIELDS else col.copy()
            i += w
        return out
