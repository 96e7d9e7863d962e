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


#: halvings of a tracking step that would make its G93 program too fast for the axes (then the
#: program is kept as it is)
TIME_BASE_HALVINGS = 6


def _update(state, run_c, cfg, alpha, ctx=None):
    return tracking_update(state, run_c, alpha, cfg.ilc.q_cutoff_hz, cfg.feed.servo_period)


def _update_g93(state, run_c, cfg, alpha, ctx=None):
    """The tracking step, scaled down until its G93 program keeps the original time base.

    A G93 program whose blocks ask an axis for more than its velocity or acceleration limit is
    slowed by the controller (and by cncilc's planner, with a notice), which loses the time base
    the law learns on: on the butterfly, iteration 6's program asked C for 1.10 × its acceleration
    at a body notch and its run jumped from 1.04 to 6.57 µm RMS. The step is halved until the
    program keeps its feeds, up to :data:`TIME_BASE_HALVINGS` times; if none does, the program is
    kept unchanged. A program K that was slowed already has no time base to keep, and its step is
    taken whole. Departure from [L]: [L] does not say how its tracking ILC met the axis limits.
    """
    new = _update(state, run_c, cfg, alpha, ctx)
    if ctx is None or not _slowed(new, ctx, cfg):
        return new
    if _slowed(state, ctx, cfg):        # program K was slowed already: no time base to keep
        return new
    dq = new.q - state.q
    for j in range(1, TIME_BASE_HALVINGS + 1):
        new = ContourState(state.P, state.O, state.q + 0.5**j * dq)
        if not _slowed(new, ctx, cfg):
            return new
    return state


def _slowed(st: ContourState, ctx, cfg) -> bool:
    """Would the G93 program of ``st`` be slowed to honour the axis limits? (A program that breaks a
    travel or clamp limit is not: the law's text refuses it, naming the iteration.)"""
    from ..errors import LimitError
    from ..feed import contour_plan

    try:
        text = tracking_contour_text(ctx.job, ctx.original, st, cfg, ctx.machine, "tracking", keep_time=True)
    except LimitError:
        return False
    plan = contour_plan(ctx.job_with(text), ctx.k, cfg, ctx.machine)      # the plan alone: no sampling
    return plan is not None and any(w.kind == "feed" for w in plan.warnings)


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
