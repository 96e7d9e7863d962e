"""Tracking-error ILC, [L]'s baseline: per axis, in time; written as G93 (or, to compare, G94)."""

from __future__ import annotations

import numpy as np

from ..ilc import ContourState, tracking_contour_text, tracking_update
from .base import LearningLaw


def _state(o, c) -> ContourState:
    """Program K's joint reference at the original sample times (its G93 blocks keep that time base)."""
    K = len(o.t)
    q = c.q[:K] if len(c.q) >= K else np.vstack([c.q, np.repeat(c.q[-1:], K - len(c.q), 0)])
    return ContourState(o.P.copy(), o.O.copy(), q.copy())


def _update(state, run_c, cfg, alpha, ctx=None):
    return tracking_update(state, run_c, alpha, cfg.ilc.q_cutoff_hz, cfg.feed.servo_period)


def _text_g93(program, ref, st, cfg, machine, what):
    return tracking_contour_text(program, ref, st, cfg, machine, what, keep_time=True)


def _text_g94(program, ref, st, cfg, machine, what):
    return tracking_contour_text(program, ref, st, cfg, machine, what, keep_time=False)


TRACKING = LearningLaw(
    name="tracking", summary="tracking-error ILC per axis, in time, written as G93 to keep the time base",
    state=_state, update=_update, text=_text_g93,
)
TRACKING_G94 = LearningLaw(
    name="tracking-g94", summary="tracking-error ILC written as G94 (the time base left to the controller), "
                                 "to compare",
    state=_state, update=_update, text=_text_g94,
)
