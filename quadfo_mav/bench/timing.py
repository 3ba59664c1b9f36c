"""Repeat, median and spread; process memory; the machine's load. Shared by every bench section.

A figure is never one timing: a block of ``items`` operations is timed ``repeats`` times and the figure is
the median of the per-item times, reported with its spread (min, max, quartiles) and its sample count, so
that a reader can tell a quiet measurement from a noisy one. Wall-clock time is the headline (it is what a
flight or a campaign waits for); the thread's CPU time over the same blocks is kept beside it, because on
a shared machine the two differ by the time the process spent waiting for a core.

The garbage collector is left enabled, as it is in a real run.
"""
from __future__ import annotations

import math
import os
import resource
import statistics
import time
from dataclasses import dataclass
from typing import Callable, Sequence


def quantile(sorted_values: Sequence[float], q: float) -> float:
    """Linear-interpolation quantile (numpy's default) of already sorted values."""
    n = len(sorted_values)
    if n == 0:
        raise ValueError("no values")
    pos = q * (n - 1)
    lo = math.floor(pos)
    hi = min(lo + 1, n - 1)
    return sorted_values[lo] + (sorted_values[hi] - sorted_values[lo]) * (pos - lo)


def spread(values: Sequence[float], digits: int = 4) -> dict:
    """Median and spread of a list of measurements (already in the unit wanted)."""
    v = sorted(float(x) for x in values)
    med = statistics.median(v)
    q1, q3 = quantile(v, 0.25), quantile(v, 0.75)
    out = {
        "median": _round(med, digits),
        "min": _round(v[0], digits),
        "max": _round(v[-1], digits),
        "q1": _round(q1, digits),
        "q3": _round(q3, digits),
        "n": len(v),
    }
    if med > 0:
        out["iqr_pct"] = _round(100.0 * (q3 - q1) / med, 3)
    return out


def _round(x: float, digits: int) -> float:
    """``x`` to ``digits`` significant digits (JSON stays readable; timings carry no more)."""
    if x == 0 or not math.isfinite(x):
        return x
    return round(x, digits - 1 - int(math.floor(math.log10(abs(x)))))


@dataclass
class Timing:
    """Per-item times of ``repeats`` timed blocks of ``items`` operations each, in seconds."""

    wall_s: list[float]
    cpu_s: list[float]
    items: int
    what: str

    def per_item_us(self) -> list[float]:
        return [w / self.items * 1e6 for w in self.wall_s]

    @property
    def median_us(self) -> float:
        return statistics.median(self.per_item_us())

    def summary(self, unit: str = "us", scale: float = 1.0) -> dict:
        """The record every figure carries: what was measured, on how many samples, median and spread."""
        wall = spread([x * scale for x in self.per_item_us()])
        cpu = spread([c / self.items * 1e6 * scale for c in self.cpu_s])
        return {
            "what": self.what,
            "unit": unit,
            "repeats": len(self.wall_s),
            "items_per_repeat": self.items,
            "samples": len(self.wall_s) * self.items,
            "wall": wall,
            "cpu": cpu,
        }


def time_blocks(block: Callable[[], object], items: int, repeats: int, what: str,
                setup: Callable[[], object] | None = None, warmup: int = 1) -> Timing:
    """Time ``block()`` (which performs ``items`` operations) ``repeats`` times after ``warmup`` untimed runs.

    ``setup`` (untimed) runs before every block, e.g. to reset the state the block consumes.
    """
    if items < 1 or repeats < 1:
        raise ValueError("items and repeats must be >= 1")
    for _ in range(warmup):
        if setup is not None:
            setup()
        block()
    wall, cpu = [], []
    pc, tt = time.perf_counter, time.thread_time
    for _ in range(repeats):
        if setup is not None:
            setup()
        c0, w0 = tt(), pc()
        block()
        w1, c1 = pc(), tt()
        wall.append(w1 - w0)
        cpu.append(c1 - c0)
    return Timing(wall, cpu, items, what)


def items_for(block_of: Callable[[int], Callable[[], object]], target_s: float, start: int = 16,
              limit: int = 1 << 22) -> int:
    """How many operations make one timed block last about ``target_s`` (doubling, like timeit's autorange)."""
    n = start
    while n < limit:
        fn = block_of(n)
        t0 = time.perf_counter()
        fn()
        dt = time.perf_counter() - t0
        if dt >= target_s:
            return n
        n = n * 2 if dt < target_s / 4 else max(n + 1, int(n * target_s / max(dt, 1e-9)))
    return limit


def timer_overhead_ns(repeats: int = 2001) -> float:
    """Median cost of one perf_counter() call pair, to judge per-call timings against."""
    pc = time.perf_counter_ns
    d = []
    for _ in range(repeats):
        a = pc()
        b = pc()
        d.append(b - a)
    return float(statistics.median(d))


# --- memory ---------------------------------------------------------------------------------------------

def _status_kb(field: str) -> float | None:
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return float(line.split()[1])
    except OSError:
        return None
    return None


def rss_mb() -> float:
    """Resident set size now (VmRSS), MiB; falls back to the peak where /proc is missing."""
    kb = _status_kb("VmRSS")
    return kb / 1024.0 if kb is not None else peak_rss_mb()


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far (VmHWM, or getrusage's ru_maxrss), MiB."""
    kb = _status_kb("VmHWM")
    if kb is None:
        kb = float(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)  # KiB on Linux
    return kb / 1024.0


def cpu_s_with_children() -> float:
    """CPU seconds (user + system) of this process and of its children that have ended."""
    me, ch = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + ch.ru_utime + ch.ru_stime


# --- machine --------------------------------------------------------------------------------------------

def machine() -> dict:
    """What the figures were measured on, and how busy it was."""
    import platform

    import numpy

    info = {
        "python": platform.python_version(),
        "implementation": platform.python_implementation(),
        "numpy": numpy.__version__,
        "cpus": os.cpu_count(),
        "platform": platform.platform(),
        "processor": _cpu_model(),
    }
    try:
        info["affinity_cpus"] = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        pass
    return info


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.processor() or "unknown"


def load_average() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):
        return None
