"""The batched simulator: N flights advanced together as arrays (issue 12).

:func:`~quadfo_mav.vector.engine.simulate_flights` flies one controller kind (PTFSMC, PTTSMM or the cascade
PID) on N vehicles at once, each with its own plant parameters, start, disturbance scale, sensing, noise seed
and controller gains, through one scenario. The scalar :func:`quadfo_mav.simulate.simulate` is the reference;
``tests/test_vector_engine.py`` checks every flight against it.
"""
from .engine import FlightsResult, simulate_flights

__all__ = ["simulate_flights", "FlightsResult"]
