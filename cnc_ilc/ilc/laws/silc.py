"""sILC, the spatial law of [L] §III.E: corrections along the arc length, written as G94 blocks."""

from __future__ import annotations

from ...contour.estimate import estimate
from ..learned import ContourState, knots_on, silc_contour_text, silc_update
from .base import LearningLaw


def _state(o, c) -> ContourState:
    """For every original desired point, the nearest point of program K's reference path (and its
    tool axis): the path the controller was given, with any tangential re-timing removed; and
    where program K's knots are among the original's samples (for ``ilc.knots: kept``)."""
    from ...contour.measure import sync_index

    err = estimate(o.P, o.O, c.P, c.O, start=sync_index(o, c))
    return ContourState(err.Pc.copy(), err.Oc.copy(), o.q.copy(), knots_on(o, c, err.seg, err.r))


def _update(state, run_c, cfg, alpha, ctx=None):
    return silc_update(state, run_c, cfg, alpha)


SILC = LearningLaw(
    name="silc", summary="spatial ILC of the contour errors ([L] §III.E), written as G94 blocks",
    state=_state, update=_update, text=silc_contour_text, keeps_knots=True,
)
