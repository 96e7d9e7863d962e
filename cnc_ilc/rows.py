"""Row-wise reductions of (N, d) arrays with small d, compiled.

numpy reduces along a short last axis (the 3 or 5 columns of a path or a joint
trajectory) an order of magnitude slower than along a long one; these loops
give the same bits: a row's sum is taken left to right as numpy does for
fewer than eight terms, and a minimum does not depend on the order.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def _norm(x, out):  # pragma: no cover - compiled
    for i in range(x.shape[0]):
        acc = 0.0
        for j in range(x.shape[1]):
            acc += x[i, j] * x[i, j]
        out[i] = np.sqrt(acc)


@numba.njit(cache=True)
def _min(x, out):  # pragma: no cover - compiled
    for i in range(x.shape[0]):
        m = x[i, 0]
        for j in range(1, x.shape[1]):
            v = x[i, j]
            if v < m or v != v:
                m = v
            if m != m:
                break
        out[i] = m


def row_norm(x: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(x, axis=1)`` of x (N, d), d < 8."""
    x = np.ascontiguousarray(x, float)
    out = np.empty(x.shape[0])
    _norm(x, out)
    return out


def row_min(x: np.ndarray) -> np.ndarray:
    """``np.min(x, axis=1)`` of x (N, d), NaN propagating."""
    x = np.ascontiguousarray(x, float)
    out = np.empty(x.shape[0])
    _min(x, out)
    return out


def row_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (N,) rad between the unit rows of a and b (N, 3)."""
    return np.arccos(np.clip(np.einsum("ij,ij->i", a, b), -1.0, 1.0))
