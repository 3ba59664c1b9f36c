"""Which implementation of the batched simulator flies: ``--accel auto|numpy|numba`` of ``sim`` and ``tune``.

- ``numpy``: :func:`quadfo_mav.vector.engine.simulate_flights`, the default install's path and the reference;
- ``numba``: :func:`quadfo_mav.vector.jit_engine.simulate_flights_jit` (the ``fast`` extra), the same flights
  compiled, each flight with its own fractional orders in one batch;
- ``auto``: numba where it is installed and can fly the flights (torque output, perfect sensing), else numpy.

Both give the same flights (tests/test_vector_jit.py), so the choice is not part of a campaign's identity: a
campaign started with one resumes with the other.
"""
from __future__ import annotations

from typing import Any, Callable, Sequence

ACCELS = ("auto", "numpy", "numba")


def numba_available() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def resolve_accel(name: str | None, controllers: Sequence[Any] = (), sensors=None) -> tuple[str, str]:
    """(``numpy`` or ``numba``, one line saying which flies and why) for ``--accel name``, the controllers
    (built, as they will fly: attitude output wrapped) and the sensing regime (a SensorConfig or None);
    ConfigError for a name not in :data:`ACCELS` or numba asked for and not possible (attitude output, the
    mocap and gps regimes: the compiled path does not cover them, auto then picks numpy and says why)."""
    from ..config import ConfigError

    name = name or "auto"
    if name not in ACCELS:
        raise ConfigError(f"--accel {name!r} is not allowed: expected one of {', '.join(ACCELS)}")
    if name == "numpy":
        return "numpy", "batched simulator: NumPy"
    if not numba_available():
        if name == "numba":
            raise ConfigError("--accel numba needs numba: pip install 'quadfo-mav[fast]' (or use --accel numpy)")
        return "numpy", "batched simulator: NumPy (numba is not installed: pip install 'quadfo-mav[fast]')"
    from .jit_engine import unsupported_reason

    why = unsupported_reason(controllers, sensors=sensors)
    if why:
        if name == "numba":
            raise ConfigError(f"--accel numba cannot fly {why}: use --accel numpy")
        return "numpy", f"batched simulator: NumPy (the numba path cannot fly {why})"
    return "numba", "batched simulator: numba (compiled)"


def flights_function(accel: str) -> Callable:
    """simulate_flights of the resolved ``accel`` ('numpy' or 'numba')."""
    if accel == "numba":
        from .jit_engine import simulate_flights_jit

        return simulate_flights_jit
    from .engine import simulate_flights

    return simulate_flights
