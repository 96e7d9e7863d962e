"""Particle-swarm optimisation, [Z] eq 34–36 with the Clerc–Kennedy constriction constants.

    V_k(i+1) = w V_k(i) + c1 r1 (pbest_k − X_k(i)) + c2 r2 (gbest − X_k(i))     (eq 34)
    X_k(i+1) = X_k(i) + V_k(i+1)                                                (eq 35–36)

w = 0.7298, c1 = c2 = 1.49618 (Clerc & Kennedy 2002, [Z] ref. 78; [Z] does not
print its constants). The search box is finite; a particle that leaves it is
put back on the boundary and its velocity component reversed ("bounced back",
[Z] §2.5). Seeded: the same seed gives the same swarm, bit for bit.

Written here rather than taken from a library (docs/design.md says why for each such piece):
pyswarms, the best-known one, was last released in 2021 and draws
from NumPy's global random state, so its runs cannot be seeded in isolation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

W = 0.7298
C1 = 1.49618
C2 = 1.49618


@dataclass(frozen=True)
class PsoResult:
    """Best position (D,), its cost, the best cost after each iteration (iters,), and the evaluations."""

    x: np.ndarray
    cost: float
    history: np.ndarray
    evaluations: int


def pso(cost: Callable[[np.ndarray], np.ndarray], lo: np.ndarray, hi: np.ndarray, swarm: int = 20,
        iters: int = 200, seed: int = 0) -> PsoResult:
    """Minimise ``cost`` over the box [lo, hi].

    Parameters
    ----------
    cost : callable
        Takes the swarm's positions (swarm, D) and returns their costs (swarm,).
    lo, hi : ndarray (D,)
        The finite search box.
    swarm, iters : int
        [Z] §2.5 uses 20 and 200.
    seed : int
        Seeds a private ``numpy.random.Generator``.
    """
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    rng = np.random.default_rng(seed)
    span = hi - lo
    X = lo + rng.random((swarm, len(lo))) * span
    V = (rng.random((swarm, len(lo))) - 0.5) * span * 0.2
    f = np.asarray(cost(X), float)
    pbest, pcost = X.copy(), f.copy()
    g = int(np.argmin(pcost))
    history = np.empty(iters)
    for i in range(iters):
        r1 = rng.random(X.shape)
        r2 = rng.random(X.shape)
        V = W * V + C1 * r1 * (pbest - X) + C2 * r2 * (pbest[g] - X)        # eq 34
        X = X + V                                                           # eq 35
        low, high = lo > X, hi < X                                          # bounced back
        X = np.where(low, lo, np.where(high, hi, X))
        V = np.where(low | high, -V, V)
        f = np.asarray(cost(X), float)
        better = f < pcost
        pbest[better] = X[better]
        pcost[better] = f[better]
        g = int(np.argmin(pcost))
        history[i] = pcost[g]
    return PsoResult(pbest[g].copy(), float(pcost[g]), history, swarm * (iters + 1))
