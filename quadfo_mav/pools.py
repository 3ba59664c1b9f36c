"""Stopping a process pool at once (Ctrl-C, a failed task): the one place that knows how.

Used by campaigns (:mod:`quadfo_mav.batch`) and by the tuner's evaluators (:mod:`quadfo_mav.tuning`).
"""
from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor


def stop_now(pool: ProcessPoolExecutor) -> None:
    """Cancel what is queued and end the workers now, without finishing the tasks they are running.

    ``ProcessPoolExecutor`` has a public way only from Python 3.14 (``terminate_workers``); before it,
    ``shutdown()`` forgets its worker processes, so they are taken first and then terminated and reaped."""
    stop = getattr(pool, "terminate_workers", None)
    if stop is not None:
        stop()
        return
    workers = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in workers:
        p.terminate()
    for p in workers:
        p.join(timeout=5)
