"""Test tools shipped with the package (importable by tests and usable by hand).

- :mod:`.impair` -- :class:`ImpairmentRelay`: a seeded asyncio UDP relay that drops, delays, jitters,
  duplicates, reorders, corrupts and cuts datagrams between a controller and a vehicle.
"""
