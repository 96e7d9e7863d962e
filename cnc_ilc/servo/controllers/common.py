"""Compiled helpers shared by the contouring controllers."""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def zoh_velocity(enc, enc_prev, u_prev, b, Ts):  # pragma: no cover - compiled
    """Velocity at the sample from two encoder readings and the last drive command.

    For the double integrator ẍ = b u under a zero-order hold,
    x_k − x_{k−1} = Ts v_{k−1} + Ts² b u / 2 and v_k = v_{k−1} + Ts b u, so
    v_k = (x_k − x_{k−1}) / Ts + Ts b u / 2: exact on the nominal model, where
    the plain backward difference lags half a period.
    """
    return (enc - enc_prev) / Ts + 0.5 * Ts * b * u_prev


@numba.njit(cache=True)
def clip(u, lim):  # pragma: no cover - compiled
    if u > lim:
        return lim
    if u < -lim:
        return -lim
    return u


@numba.njit(cache=True)
def sign(x):  # pragma: no cover - compiled
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


def lowpass_coef(cutoff_hz: float, Ts: float) -> float:
    """Coefficient a of the first-order low-pass y += a (x − y) at period Ts (1: no filter)."""
    if cutoff_hz <= 0.0:
        return 1.0
    return float(1.0 - np.exp(-2.0 * np.pi * cutoff_hz * Ts))
