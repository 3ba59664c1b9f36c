"""A controller flown with attitude output, in-process: its attitude setpoint and thrust go to an autopilot's
attitude loop instead of its own torque law.

This is what ``--output attitude`` (SET_ATTITUDE_TARGET) flies on PX4 or the bundled SITL, without MAVLink:
the outer controller (PTFSMC, PTTSMM or the cascade PID) runs every ``outer_every`` calls and its
``euler_sp_rad`` and ``thrust_n`` are held in between; the autopilot's attitude P + rate PID
(:class:`~quadfo_mav.controllers.pid.AttitudeLoop`, PX4's gains of ``config/controllers/pid.yaml``, as the
SITL's :mod:`sitl.flight_control` uses them) runs at every call and produces the torques. The outer
controller's torques are discarded, as on the real link, and so is its torque-saturation flag (the flags of
the command are the outer loop's tilt, thrust and vertical ones and the autopilot loop's torque one). Not modelled: the thrust normalisation of the link
(the thrust in N is handed on as is) and the link's delay.
"""
from __future__ import annotations

from ..state import SAT_TORQUE, Command, ControlOutput, Reference, VehicleState
from .pid import AttitudeLoop

__all__ = ["AutopilotAttitude"]


class AutopilotAttitude:
    """``outer`` (any controller, stepped at ``outer_every`` × ``inner.dt_s``) behind ``inner`` (the autopilot's
    attitude loop, stepped at every :meth:`update`). Same interface as the controllers."""

    def __init__(self, outer, inner: AttitudeLoop, outer_every: int = 1):
        if outer_every < 1:
            raise ValueError(f"outer_every = {outer_every!r} must be >= 1")
        self.outer, self.inner, self.outer_every = outer, inner, int(outer_every)
        self.name = f"{outer.name}+autopilot_attitude"
        self.dt_s = inner.dt_s
        self.reset()

    def reset(self) -> None:
        self.outer.reset()
        self.inner.reset()
        self._k = 0
        self._held: ControlOutput | None = None

    def reset_integrals(self) -> None:
        self.outer.reset_integrals()
        self.inner.reset_integrals()

    def update(self, state: VehicleState, ref: Reference) -> ControlOutput:
        if self._k % self.outer_every == 0 or self._held is None:
            self._held = self.outer.update(state, ref)
        self._k += 1
        out = self._held
        sp: Command = out.command
        # the outer controller's own torque law is not flown: its torque saturation is not this command's
        cmd = self.inner.update(state, sp.euler_sp_rad, sp.thrust_n, ref.yaw_rate_rad_s, sp.saturation & ~SAT_TORQUE)
        return ControlOutput(cmd, out.error, out.sigma)
