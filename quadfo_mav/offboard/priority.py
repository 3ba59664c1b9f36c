"""Real-time scheduling of the client's event loop, opt-in (``control.realtime_priority`` in config/offboard.yaml).

On a companion computer that does other work, the free-running loop's latency tail is the time a datagram waits
for a core, not the client's own work: at load 3.4–3.8 on the 2-core reference machine the telemetry → setpoint
p99 was 5.7 ms under the normal scheduler and 0.70 ms under ``SCHED_FIFO`` (docs/performance.md). PX4 runs its
Linux modules the same way. The policy applies to the calling thread (the one that runs the event loop);
processes started from it (a SITL started by the bench) get the normal policy back (``SCHED_RESET_ON_FORK``).
Setting it needs ``CAP_SYS_NICE``; when it cannot be set the run is refused with the reason, never flown
without it. Linux rate-limits real-time threads (``kernel.sched_rt_runtime_us``, 95 % by default), so a
busy loop cannot lock up the machine, but a lockstep flight against the embedded SITL does keep one core busy.
"""
from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

from ..config import ConfigError

KEY = "control.realtime_priority"


@contextlib.contextmanager
def realtime(priority: int) -> Iterator[None]:
    """Run the block under ``SCHED_FIFO`` at ``priority`` (1–99); 0 leaves the scheduler alone.

    Raises ConfigError naming the key when the policy cannot be set; restores the previous policy on exit.
    """
    if priority == 0:
        yield
        return
    if not hasattr(os, "sched_setscheduler") or not hasattr(os, "SCHED_FIFO"):
        raise ConfigError(f"key '{KEY}' = {priority} is not allowed here: this system has no SCHED_FIFO "
                          "(Linux only); set it to 0")
    old_policy, old_param = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(priority))
    except OSError as e:
        raise ConfigError(f"key '{KEY}' = {priority} cannot be applied: {e.strerror} (SCHED_FIFO needs "
                          "CAP_SYS_NICE: run as root or grant the interpreter cap_sys_nice; or set it to 0)") from None
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            os.sched_setscheduler(0, old_policy & ~os.SCHED_RESET_ON_FORK, old_param)
