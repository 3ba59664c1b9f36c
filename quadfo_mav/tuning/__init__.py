"""``quadfo-mav tune``: robust gain tuning of a controller for a vehicle by CMA-ES over Monte-Carlo flights.

Modules: :mod:`.space` (the declared gains, bounds, scales; normalisation), :mod:`.settings`
(``config/tuning.yaml``), :mod:`.sample` (the Monte-Carlo sample), :mod:`.objective` (metrics → cost → robust
score), :mod:`.evaluate` (the evaluator seam and its scalar implementation), :mod:`.tuner` (CMA-ES with
checkpoints), :mod:`.session` (one tune or an equal-effort comparison, and its files). See docs/tuning.md.
"""
