"""The CMA-ES loop of ``quadfo-mav tune``, one generation per evaluator batch, checkpointed every generation.

CMA-ES (the ``cma`` package) searches the normalised coordinates of :mod:`.space` ([0, 1]^n, cma's own bound
handling) from the starting gains, with step ``sigma0``. Each generation's gain sets are flown over the same
Monte-Carlo sample (common random numbers: differences between gain sets are not sampling noise) and scored
with :func:`.objective.robust_score`; the starting gains are scored first, and count as one evaluation of the
budget. An evaluation is one gain set scored over the whole sample (``size`` flights). The run stops before a
generation that would exceed the budget.

Checkpoint: after every generation ``state.pkl`` (the pickled CMA state, numpy's global random state, which
cma samples from, and the evaluated history) is written to a temporary file and renamed over the old one, so a
run killed at any moment resumes from its last finished generation and continues exactly as it would have.
``history.json`` is the same history for people and plots.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import pickle
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..config import ConfigError
from .evaluate import Evaluator
from .objective import flight_costs, robust_score
from .space import Param, denormalise, normalise

STATE = "state.pkl"
HISTORY = "history.json"


def write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def fingerprint(identity: Mapping[str, Any]) -> str:
    """A short hash of everything that must match for a resume (not the budget, which may grow)."""
    return hashlib.sha256(json.dumps(identity, sort_keys=True, default=str).encode()).hexdigest()[:16]


@dataclass
class TuneState:
    identity: str
    es: Any
    np_random_state: Any
    start: dict[str, float]
    start_score: float
    evaluations: int = 0
    generations: list[dict[str, Any]] = field(default_factory=list)
    """Per generation: gain sets, scores, evaluations so far, best so far."""
    best: dict[str, Any] = field(default_factory=dict)
    """{"gains", "score", "evaluation"} of the best gain set evaluated (the start included)."""
    wall_s: float = 0.0

    def save(self, out: Path) -> None:
        write_atomic(out / STATE, pickle.dumps(self))
        hist = {"identity": self.identity, "start": self.start, "start_score": self.start_score,
                "evaluations": self.evaluations, "best": self.best, "wall_s": self.wall_s,
                "generations": self.generations}
        write_atomic(out / HISTORY, (json.dumps(hist, indent=1) + "\n").encode())


def load_state(out: Path, identity: str) -> TuneState | None:
    """The checkpoint of ``out`` (None when there is none); ConfigError when it is of another tune."""
    p = out / STATE
    if not p.exists():
        return None
    try:
        st = pickle.loads(p.read_bytes())  # noqa: S301 - our own checkpoint, in the user's own directory
    except Exception as e:  # a truncated or foreign file: say so instead of a traceback
        raise ConfigError(f"{p}: not a usable tune checkpoint ({type(e).__name__}); remove it to start afresh") from None
    if not isinstance(st, TuneState):
        raise ConfigError(f"{p}: not a tune checkpoint; remove it to start afresh")
    if st.identity != identity:
        raise ConfigError(f"{out}: holds a tune with other settings (controller, output, vehicle, gains, sample, "
                          "objective, flight or seed differ); use another --out, or the same arguments to resume")
    return st


def run(evaluator: Evaluator, space: Sequence[Param], start: Mapping[str, float], samples: Sequence[Mapping[str, Any]],
        objective: Mapping[str, Any], budget: int, seed: int, sigma0: float, popsize: int, out: Path,
        identity: str, on_generation: Callable[[TuneState, int], None] | None = None,
        clock: Callable[[], float] | None = None) -> TuneState:
    """Tune to ``budget`` evaluations (resuming ``out``'s checkpoint if any); the final state."""
    import time

    import cma

    now = clock or time.perf_counter
    t0 = now()
    st = load_state(out, identity)
    if st is None:
        m = evaluator.evaluate([dict(start)], samples)
        start_score = float(robust_score(flight_costs(m, objective), objective)[0])
        opts = {"bounds": [0.0, 1.0], "seed": int(seed) + 1, "verbose": -9, "verb_log": 0, "verb_disp": 0}
        if popsize:
            opts["popsize"] = int(popsize)
        es = cma.CMAEvolutionStrategy(normalise(space, start).tolist(), sigma0, opts)
        st = TuneState(identity, es, np.random.get_state(), dict(start), start_score, evaluations=1,
                       best={"gains": dict(start), "score": start_score, "evaluation": 0})
        st.wall_s = now() - t0
        st.save(out)
        if on_generation:
            on_generation(st, 1)
    else:
        np.random.set_state(st.np_random_state)
    base_wall = st.wall_s
    t0 = now()
    while st.evaluations + st.es.popsize <= budget:
        X = st.es.ask()
        gain_sets = [denormalise(space, x) for x in X]
        m = evaluator.evaluate(gain_sets, samples)
        scores = robust_score(flight_costs(m, objective), objective)
        st.es.tell(X, [float(s) if math.isfinite(s) else 1e12 for s in scores])
        k = int(np.argmin(scores))
        if scores[k] < st.best["score"]:
            st.best = {"gains": gain_sets[k], "score": float(scores[k]), "evaluation": st.evaluations + k}
        st.evaluations += len(X)
        st.generations.append({"generation": len(st.generations) + 1, "evaluations": st.evaluations,
                               "scores": [float(s) for s in scores], "gain_sets": gain_sets,
                               "best_score": st.best["score"], "sigma": float(st.es.sigma)})
        st.np_random_state = np.random.get_state()
        st.wall_s = base_wall + now() - t0
        st.save(out)
        if on_generation:
            on_generation(st, len(X))
    return st
