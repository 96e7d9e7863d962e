"""Tracking-error ILC, [L]'s baseline: per axis, in time; written as G93 (or, to compare, G94)."""

from __future__ import annotations

import numpy as np

from ...reference.feed import G93_TOL
from ..learned import ContourState, tracking_contour_text, tracking_update
from .base import LearningLaw


def _state(o, c) -> ContourState:
    """Program K's joint reference at the original sample times (its G93 blocks keep that time base)."""
    K = len(o.t)
    q = c.q[:K] if len(c.q) >= K else np.vstack([c.q, np.repeat(c.q[-1:], K - len(c.q), 0)])
    return ContourState(o.P.copy(), o.O.copy(), q.copy())


#: bisections of a tracking step that would make its G93 program too fast for the axes: the step
#: kept is within 1/2**10 of the largest that needs no stretching (none: the program is kept as it is)
TIME_BASE_BISECTIONS = 10


def _update(state, run_c, cfg, alpha, ctx=None):
    return tracking_update(state, run_c, alpha, cfg.ilc.q_cutoff_hz, cfg.feed.servo_period)


def _update_g93(state, run_c, cfg, alpha, ctx=None):
    """The tracking step, scaled down until its G93 program keeps the original time base.

    A G93 program whose blocks ask an axis for more than its velocity or acceleration limit is
    slowed by the controller (and by cncilc's planner, with a notice), which loses the time base
    the law learns on: on the butterfly, iteration 6's program asked C for 1.10 × its acceleration
    at a body notch and its run jumped from 1.04 to 6.57 µm RMS. The step is scaled to the largest
    fraction (found by :data:`TIME_BASE_BISECTIONS` bisections) whose program asks no axis for more
    than :data:`LAW_RATIO` of its limits, or than program K does where that is more; if none does,
    the program is kept unchanged. A bisection, not halvings: the step kept then moves
    little when the program moves little (halving jumped from a whole step to half of it at the
    limit, issue 20). A program K that was slowed already has no time base to keep, and its step is
    taken whole. Departure from [L]: [L] does not say how its tracking ILC met the axis limits.
    """
    new = _update(state, run_c, cfg, alpha, ctx)
    if ctx is None:
        return new
    step = _ratio(new, ctx, cfg)
    if step <= LAW_RATIO:               # the usual case: one evaluation
        return new
    now = _ratio(state, ctx, cfg)
    if now > G93_TOL:                   # program K was stretched already: no time base to keep
        return new
    limit = max(LAW_RATIO, now)         # no worse than program K, where that is above LAW_RATIO
    if step <= limit:
        return new
    dq = new.q - state.q
    lo, hi = 0.0, 1.0                   # the fraction lo keeps the feeds (0: program K), hi does not
    for _ in range(TIME_BASE_BISECTIONS):
        mid = 0.5 * (lo + hi)
        if _ratio(ContourState(state.P, state.O, state.q + mid * dq), ctx, cfg) > limit:
            hi = mid
        else:
            lo = mid
    return state if lo == 0.0 else ContourState(state.P, state.O, state.q + lo * dq)


#: the law keeps its G93 programs within this factor of the axis limits: half-way to the planner's
#: G93_TOL (1.01), so that the rounding of the words as written (a few 1e-4 of the ratio) never
#: brings a program to be stretched, which would shift every later sample of its time base (1.0
#: left the butterfly's step no room at its body notch from iteration 5 on: 1.055 µm for good)
LAW_RATIO = 1.005


def _ratio(st: ContourState, ctx, cfg) -> float:
    """How far the G93 program of ``st`` asks an axis beyond its velocity or acceleration limit
    (:func:`~cnc_ilc.reference.feed.g93_peak_ratio`; 0 for a program that breaks a travel or clamp limit,
    which the law's text refuses, naming the iteration)."""
    from ...errors import LimitError
    from ...reference.feed import g93_peak_ratio

    try:
        text = tracking_contour_text(ctx.job, ctx.original, st, cfg, ctx.machine, "tracking", keep_time=True)
    except LimitError:
        return 0.0
    return g93_peak_ratio(ctx.job_with(text), ctx.k, cfg, ctx.machine)


def _text_g93(program, ref, st, cfg, machine, what):
    return tracking_contour_text(program, ref, st, cfg, machine, what, keep_time=True)


def _text_g94(program, ref, st, cfg, machine, what):
    return tracking_contour_text(program, ref, st, cfg, machine, what, keep_time=False)


TRACKING = LearningLaw(
    name="tracking", summary="tracking-error ILC per axis, in time, written as G93 to keep the time base",
    state=_state, update=_update_g93, text=_text_g93,
)
TRACKING_G94 = LearningLaw(
    name="tracking-g94", summary="tracking-error ILC written as G94 (the time base left to the controller), "
                                 "to compare",
    state=_state, update=_update, text=_text_g94,
)
