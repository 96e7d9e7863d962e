"""Where a contour's reference breaks at a corner, and how: an exact stop or a blend (issue 21).

A C2 spline through every programmed point is right for the dense points of a smooth curve
([Z] §1.1.2) and wrong at a corner, where it swings off the programmed path. Where a spline
through the points would leave the programmed polyline by more than the tolerance in effect,
:func:`corner_breaks` breaks the reference at the corner's knot; :func:`corner_plan` then decides,
from the path control of the block that arrives there (as LinuxCNC's planner gives each segment
the termination condition current when it is queued):

- G61, G61.1 (exact path / exact stop): the reference stops at the corner;
- G64 P‹tol›: a :class:`~cnc_ilc.reference.path.CornerBlend` that leaves the programmed lines by at most
  ‹tol›, reaching at most half of either line (LinuxCNC 2.9 ``blendmath.c``: ``BLEND_DIST_FRACTION``)
  and with the tolerance at most a quarter of either line (``tc.c``: ``tcFindBlendTolerance``);
- G64 without P: LinuxCNC's rule for a zero tolerance, a quarter of the shorter line
  (``tcFindBlendTolerance``: "zero tolerance = no tolerance");
- no mode set: as G64 P‹``feed.path_tolerance_mm``›;
- a turn of :data:`REVERSAL_DEG` or more (the path goes back on itself): a stop in every mode, as
  no blend within the lines can turn it.

The tool axis is treated the same way: a span whose spline swings the tool axis away from the
programmed orientations by more than ``feed.path_tolerance_deg`` breaks too, and a blend blends
the axis over the same stretch.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass, field

import numba
import numpy as np

from ..gcode.model import PATH_STOP
from .path import BlendedPath, CornerBlend, JoinedPath, Window, blend_reach
from .spline import PathSpline, bern

#: a knot where the programmed tool-tip path turns by more than this (deg) may be a corner
CORNER_MIN_DEG = 0.5
#: if it turns by more than this many times the smaller turn of its two neighbours: a smooth curve's
#: points turn by about as much as their neighbours (the butterfly's sharpest, 23.8°, beside 22° and
#: 19.6°), a corner's neighbours by little (a zig-zag's step-over: 90° beside 0° and 90°)
CORNER_RATIO = 2.0
#: or if it and both its neighbours turn by more than this (deg): a polygon's vertices (the square's
#: 90°, 90°, 90°), not the dense points of a curve
CORNER_PAIR_DEG = 20.0
#: a span whose spline leaves the polyline by this many times the tolerance breaks at its sharpest
#: nearby knot however gently it turns (a parabola or end cubic through uneven chords can bulge by
#: millimetres; the butterfly's sharpest span is 2.6 times the tolerance)
BULGE_FACTOR = 4.0
#: a knot whose two chords differ by more than this factor may be a corner too, however gently it
#: turns: a spline through chords of uneven length overshoots (boat-xyzbc.ngc's 1.34 mm passes beside
#: 0.008 mm moves that turn the table, the tip by 0.03 mm and the tool axis by 2°); the dense points
#: of a smooth curve are evenly spaced (the saddle's and the butterfly's chords within 0.5 %)
UNEVEN_RATIO = 5.0
#: a piece of fewer spans than this between breaks is no smooth curve's dense points: where its
#: spline leaves the polyline by more than the tolerance it breaks at the nearest knot, however
#: gently that knot turns (a parabola through three nearly collinear points of uneven chords bulges)
FEW_KNOTS = 4
#: a corner knot turning by more than this (deg) always breaks the reference: through denser points
#: the spline keeps near such a turn but its curvature there is beyond what the feed limits see
#: (the derivatives are fitted over DERIV_WINDOW_MM)
CORNER_BREAK_DEG = 45.0
#: but only between chords of at least this (mm): a learned program's knots, down to 0.5 µm apart,
#: wiggle by tens of degrees at the µm scale (its spline follows them within a fraction of the
#: tolerance; the boat's 0.007 mm moves between passes are corners)
CORNER_BREAK_MIN_MM = 0.002
#: a turn of this much (deg) or more stops the reference in every mode: the path goes back on itself
REVERSAL_DEG = 178.0
#: rounds of the corner search: each breaks, in every span still beyond the tolerance, its sharpest
#: knot nearby
CORNER_ROUNDS = 12
#: spline samples per span in the corner search
CORNER_SUB = 8
#: a span breaks where its sampled deviation passes this share of the tolerance: CORNER_SUB samples
#: can miss a span's peak by a few per cent (boat-xyzbc.ngc: 0.01002 mm measured finely, under 0.01
#: at the search's samples)
DETECT_SHARE = 0.9
#: LinuxCNC's share of a line a blend may take (``BLEND_DIST_FRACTION``) and the tolerance's largest
#: share of a line (``tcFindBlendTolerance``'s ``tolerance_ratio``)
BLEND_DIST_FRACTION = 0.5
TOLERANCE_RATIO = 0.25


def turn_deg(P: np.ndarray) -> np.ndarray:
    """The programmed tool-tip path's turn (deg) at each knot of P (M, 3); 0 at both ends."""
    d = np.diff(P, axis=0)
    u = d / np.maximum(np.linalg.norm(d, axis=1), 1e-300)[:, None]
    c = np.clip(np.einsum("ij,ij->i", u[:-1], u[1:]), -1.0, 1.0)
    return np.concatenate([[0.0], np.degrees(np.arccos(c)), [0.0]])


def effective_tolerance(P: np.ndarray, code: np.ndarray, default_mm: float) -> np.ndarray:
    """The blending tolerance in effect (M,), mm, at each knot of P (M, 3), from the path-control
    codes of the blocks arriving there (``code`` (M,): NaN none set, -1 exact stop, 0 G64 without P,
    else P): the default where none is set or the reference stops (a stop's corners are found as
    the default's are), a quarter of the shorter adjacent line for G64 without P, else P."""
    chord = np.linalg.norm(np.diff(P, axis=0), axis=1)
    short = np.minimum(np.concatenate([chord[:1], chord]), np.concatenate([chord, chord[-1:]]))
    tol = np.where(np.isnan(code) | (code < 0), default_mm, code)
    return np.where(code == 0, TOLERANCE_RATIO * short, tol)


def piece_splines(P, O, breaks, path: str, line0: int, ori_at=None):
    """The splines through the knots between consecutive ``breaks``. A piece of fewer than
    FEW_KNOTS knots (lines between corners) takes its tool axis from ``ori_at(j, t)`` where given:
    the programmed interpolation of the orientation, as the controller makes it."""
    out = []
    for a, b in itertools.pairwise(breaks):
        f = functools.partial(_offset_axis, ori_at, a) if ori_at is not None and O is not None \
            and b - a < FEW_KNOTS else None
        out.append(PathSpline.through(P[a:b + 1], None if O is None else O[a:b + 1], path, line0, f))
    return out


def _offset_axis(ori_at, a: int, j, t):
    """``ori_at`` of a piece whose first span is the contour's span a."""
    return ori_at(a + np.asarray(j), t)


def _foot(X, A, D):
    """Fractions t (...) of the feet of points X (..., 3) on the segments A + t D (broadcast), and
    the points' distances (...) from them."""
    t = np.clip(np.sum((X - A) * D, axis=-1) / np.maximum(np.sum(D * D, axis=-1), 1e-300), 0, 1)
    return t, np.linalg.norm(X - (A + t[..., None] * D), axis=-1)


def _seg_distance(X, A, D):
    """Distance (...) of points X (..., 3) from the segments A + t D, t in [0, 1]."""
    return _foot(X, A, D)[1]


def span_deviation(P: np.ndarray, O: np.ndarray | None, pieces, breaks, ori_at=None):
    """Per span (M-1,): the largest distance (mm) of the pieces' spline from the programmed
    polyline P (its chord and the neighbouring two), and the largest angle (rad) of its tool axis
    from the programmed orientations (the chords between the unit axes O (M, 3); or, where
    ``ori_at`` gives the programmed interpolation, from that at the same fraction of the span, as
    the tool axis where the tip is), at CORNER_SUB points inside the span."""
    M = len(P)
    dev, dev_o = np.zeros(M - 1), np.zeros(M - 1)
    t = (np.arange(CORNER_SUB) + 0.5) / CORNER_SUB
    P = np.ascontiguousarray(P, float)
    Oc = None if O is None else np.ascontiguousarray(O, float)
    for pc, a in zip(pieces, breaks[:-1], strict=False):
        n = len(pc.u_knots) - 1
        if n < 2:
            continue                 # one span: the line itself
        u = (pc.u_knots[:-1, None] + np.diff(pc.u_knots)[:, None] * t[None, :]).ravel()
        X = bern(pc.pos, u).reshape(n, CORNER_SUB, 3)
        Y = None if O is None else bern(pc.ori, u).reshape(n, CORNER_SUB, 3)
        if Y is not None:
            Y = Y / np.linalg.norm(Y, axis=2)[..., None]
        dev[a:a + n] = _chords_distance(X, P, a)
        if Y is not None and ori_at is not None:   # the programmed axis where the tip is: at the same fraction
            jj = np.arange(a, a + n)
            Q = ori_at(np.repeat(jj, CORNER_SUB), np.tile(t, n)).reshape(n, CORNER_SUB, 3)
            dev_o[a:a + n] = np.linalg.norm(Y - Q, axis=2).max(axis=1)
        elif Y is not None:          # the chord between unit vectors: the angle to second order
            dev_o[a:a + n] = _chords_distance(Y, Oc, a)
    return dev, dev_o


@numba.njit(cache=True)
def _chords_distance(X, P, a):  # pragma: no cover - compiled
    """Per span i of a piece starting at knot ``a``: the largest over its points X[i] (n, S, 3) of
    the distance to the nearest of the chords a+i−1, a+i, a+i+1 of the polyline P (M, 3).

    Compiled (three numpy passes over every point were a third of building a learned program's
    reference), in numpy's operations and order (:func:`_foot`: the dot products summed left to
    right, the foot clipped to the chord), so that the figures are its bits
    (``tests/test_corners.py`` compares the two)."""
    n, S = X.shape[0], X.shape[1]
    M = P.shape[0]
    out = np.empty(n)
    for i in range(n):
        worst = 0.0
        for k in range(S):
            best = np.inf
            for off in (-1, 0, 1):
                j = min(max(a + i + off, 0), M - 2)
                d0, d1, d2 = P[j + 1, 0] - P[j, 0], P[j + 1, 1] - P[j, 1], P[j + 1, 2] - P[j, 2]
                x0, x1, x2 = X[i, k, 0] - P[j, 0], X[i, k, 1] - P[j, 1], X[i, k, 2] - P[j, 2]
                num = x0 * d0 + x1 * d1 + x2 * d2
                den = max(d0 * d0 + d1 * d1 + d2 * d2, 1e-300)
                tt = min(max(num / den, 0.0), 1.0)
                e0 = X[i, k, 0] - (P[j, 0] + tt * d0)
                e1 = X[i, k, 1] - (P[j, 1] + tt * d1)
                e2 = X[i, k, 2] - (P[j, 2] + tt * d2)
                dist = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
                if dist < best:
                    best = dist
            if best > worst:
                worst = best
        out[i] = worst
    return out


def _sharp(turn: np.ndarray, uneven: np.ndarray, breaks) -> np.ndarray:
    """Which knots (M,) may be corners, given their turns (deg), whether their chords are uneven,
    and the ``breaks`` so far: a break ends its pieces, so its neighbours' turns are compared with
    the straight ends of their piece."""
    tz = turn.copy()
    tz[list(breaks)[1:-1]] = 0.0
    # a contour's ends have no turn: the knot beside an end compares with its other neighbour only
    before = np.concatenate([[np.inf], tz[:-1]])
    after = np.concatenate([tz[1:], [np.inf]])
    before[1:2] = np.inf
    after[-2:-1] = np.inf
    side = np.minimum(before, after)
    side = np.where(np.isinf(side), 0.0, side)
    return (((turn > CORNER_MIN_DEG) & (turn > CORNER_RATIO * side)) | (np.minimum(turn, side) > CORNER_PAIR_DEG)
            | uneven)


def _uneven(P: np.ndarray) -> np.ndarray:
    """Knots (M,) whose two chords differ in length by more than UNEVEN_RATIO (False at both ends)."""
    ch = np.linalg.norm(np.diff(P, axis=0), axis=1)
    r = np.maximum(ch[1:], ch[:-1]) / np.maximum(np.minimum(ch[1:], ch[:-1]), 1e-300)
    return np.concatenate([[False], r > UNEVEN_RATIO, [False]])


def corner_breaks(P: np.ndarray, O: np.ndarray | None, tol_mm, tol_rad: float = np.inf,
                  path: str = "", line0: int = 0, ori_at=None) -> list[int]:
    """The knots (indices into P (M, 3), both ends included) where a contour's reference breaks:
    see :func:`_corner_search`."""
    return _corner_search(P, O, tol_mm, tol_rad, path, line0, ori_at)[0]


def _corner_search(P: np.ndarray, O: np.ndarray | None, tol_mm, tol_rad: float = np.inf,
                   path: str = "", line0: int = 0, ori_at=None) -> tuple[list[int], tuple | None]:
    """The knots (indices into P (M, 3), both ends included) where a contour's reference breaks,
    and the splines between them when the search built them last (else None): the path's own.

    Where a spline through the programmed points would leave the programmed polyline by more than
    ``tol_mm`` (scalar, or (M,) per knot: a span takes the smaller of its ends'), or swing the tool
    axis from the programmed orientations O (M, 3) by more than ``tol_rad``, the sharpest knot near
    each such span becomes a break (one turning by more than CORNER_MIN_DEG, and CORNER_RATIO times
    its gentler neighbour or beside another such turn), and the pieces are searched again,
    CORNER_ROUNDS times at most. Dense points of a smooth curve turn by far less at each knot and
    are never broken.
    """
    M = len(P)
    breaks = [0, M - 1]
    turn = turn_deg(P)
    uneven = _uneven(P) if M > 2 else np.zeros(M, bool)
    sharp = _sharp(turn, uneven, breaks)
    if M < 3 or (not sharp.any() and M > 2 * FEW_KNOTS):
        return breaks, None    # no corner among many points: a smooth curve's, splined without a search
    tol = np.broadcast_to(np.asarray(tol_mm, float), (M,))
    tol_span = DETECT_SHARE * np.minimum(tol[:-1], tol[1:])
    tol_rad = DETECT_SHARE * tol_rad
    # a sharp knot turning by more than CORNER_BREAK_DEG between chords of CORNER_BREAK_MIN_MM or
    # more breaks whatever the spline's deviation, and a reversal always (no spline turns back)
    ch = np.linalg.norm(np.diff(P, axis=0), axis=1)
    short = np.concatenate([[0.0], np.minimum(ch[:-1], ch[1:]), [0.0]])
    forced = (sharp & (turn > CORNER_BREAK_DEG) & (short >= CORNER_BREAK_MIN_MM)) | (turn >= REVERSAL_DEG)
    breaks = sorted({0, M - 1, *np.nonzero(forced)[0].tolist()})
    pieces = None
    for _ in range(CORNER_ROUNDS):
        pieces = piece_splines(P, O, breaks, path, line0, ori_at)
        dev, dev_o = span_deviation(P, O, pieces, breaks, ori_at)
        have = set(breaks)
        sharp = _sharp(turn, uneven, breaks)
        new = set()
        # knots in each span's piece: a piece of a few points is no smooth curve's dense points
        b = np.asarray(breaks)
        piece = np.searchsorted(b, np.arange(M - 1), side="right") - 1
        few = (b[piece + 1] - b[piece]) < FEW_KNOTS
        for j in np.nonzero((dev > tol_span) | (dev_o > tol_rad))[0]:
            near = [k for k in (j - 1, j, j + 1, j + 2) if 0 < k < M - 1 and sharp[k] and k not in have]
            if not near and (few[j] or dev[j] > BULGE_FACTOR * tol_span[j]):   # beyond any corner's reach
                near = [k for k in (j - 1, j, j + 1, j + 2) if 0 < k < M - 1 and k not in have]
            if near:
                new.add(max(near, key=lambda k: (turn[k], -k)))
        if not new:
            return breaks, tuple(pieces)
        breaks = sorted(have | new)
    return breaks, None


@dataclass(frozen=True)
class CornerPlan:
    """How a contour's reference breaks: ``breaks`` (knot indices, both ends included), and at
    each interior one whether it ``stops`` and, if not, the blend's reach ``reach_mm`` along
    either line (mm) and its tolerance ``tol_mm``."""

    breaks: list
    stops: list
    reach_mm: list
    tol_mm: list
    knot_tol_mm: np.ndarray | None = None     # (M,) the tolerance in effect at each knot
    #: the splines between consecutive ``breaks`` if the corner search built them (the path's own
    #: pieces: built once, not again for the path); None: built where needed
    pieces: tuple | None = field(default=None, compare=False, repr=False)

    def stopping_at(self, corners) -> CornerPlan:
        """The same plan with a stop at each of ``corners`` (knot indices) instead of a blend."""
        stops = [s or c in corners for c, s in zip(self.breaks[1:-1], self.stops, strict=True)]
        reach = [0.0 if s else d for s, d in zip(stops, self.reach_mm, strict=True)]
        return CornerPlan(self.breaks, stops, reach, self.tol_mm, self.knot_tol_mm, self.pieces)

    @property
    def sections(self) -> list[tuple[int, int]]:
        """Knot ranges (a, b) travelled without a stop."""
        at = [self.breaks[0]] + [c for c, s in zip(self.breaks[1:-1], self.stops, strict=True) if s]
        return list(itertools.pairwise([*at, self.breaks[-1]]))


def corner_plan(P: np.ndarray, O: np.ndarray | None, code: np.ndarray, default_mm: float,
                tol_rad: float = np.inf, path: str = "", line0: int = 0, ori_at=None) -> CornerPlan:
    """:class:`CornerPlan` of a contour's knots P (M, 3), O (M, 3) or None, under the path-control
    codes ``code`` (M,) of the blocks arriving at each knot (see :func:`effective_tolerance`);
    ``ori_at(j, t)`` the programmed tool axis at fractions t of spans j (see :func:`piece_splines`)."""
    eff = effective_tolerance(P, code, default_mm)
    breaks, pieces = _corner_search(P, O, eff, tol_rad, path, line0, ori_at)
    turn = np.radians(turn_deg(P))
    chord = np.linalg.norm(np.diff(P, axis=0), axis=1)
    stops, reach, tols = [], [], []
    for c in breaks[1:-1]:
        L1, L2 = chord[c - 1], chord[c]
        T = min(eff[c], eff[c + 1], TOLERANCE_RATIO * L1, TOLERANCE_RATIO * L2)
        stop = bool(code[c] == PATH_STOP) or turn[c] >= np.radians(REVERSAL_DEG)
        stops.append(stop)
        reach.append(0.0 if stop else min(blend_reach(T, turn[c]), BLEND_DIST_FRACTION * min(L1, L2)))
        tols.append(T)
    return CornerPlan(list(breaks), stops, reach, tols, eff, pieces)


def _tangent(piece, s: float) -> np.ndarray:
    """Unit tangent of ``piece`` at arc length s (a central difference inside it)."""
    h = min(1e-4, piece.length * 1e-3)
    a, b = max(s - h, 0.0), min(s + h, piece.length)
    X = piece.at(np.array([a, b]))[0]
    d = X[1] - X[0]
    return d / np.linalg.norm(d)


def _blend(pa: PathSpline, pb: PathSpline, d: float, o_corner) -> CornerBlend:
    """The :class:`CornerBlend` from piece ``pa``, d mm before its end, to ``pb``, d mm after its start."""
    PA, OA = pa.at(np.array([pa.length - d]))
    PB, OB = pb.at(np.array([d]))
    tA = _tangent(pa, pa.length - d)
    tB = _tangent(pb, d)
    f1, f2 = 1.0 / 3.0, 2.0 / 3.0
    cp = np.array([PA[0], PA[0] + f1 * d * tA, PA[0] + f2 * d * tA,
                   PB[0] - f2 * d * tB, PB[0] - f1 * d * tB, PB[0]])
    co = None
    if OA is not None:
        oc = np.asarray(o_corner, float)
        co = np.array([OA[0], oc + f2 * (OA[0] - oc), oc + f1 * (OA[0] - oc),
                       oc + f1 * (OB[0] - oc), oc + f2 * (OB[0] - oc), OB[0]])
    return CornerBlend.build(cp, co)


#: samples of a blend checked against its corner's two lines, and the rounds of shrinking a blend
#: that leaves them by more than its tolerance (beside a curved piece its legs are not the lines).
#: The tool axis' worst angle sits where the tip's foot reaches the corner, a kink between samples:
#: on the boat 33 samples let a blend pass that its servo samples put at 0.112° (tolerance 0.1°);
#: 65 gave 0.107°, 129 and 257 0.0992°, whatever the arc-length rule (measured)
BLEND_CHECK = 257
BLEND_ROUNDS = 6


def _blend_deviation(bl: CornerBlend, P3, O3, c: int, ori_at):
    """How far blend ``bl`` leaves the corner's two programmed lines P3 (3, 3): the tip (mm), and its
    tool axis from the programmed one at the tip's foot (rad; 0 without axes): ``ori_at`` where
    given, else the normalised chord between the programmed axes O3 (3, 3)."""
    X, Y = bl.at(np.linspace(0.0, bl.length, BLEND_CHECK))
    t1, d1 = _foot(X, P3[0], P3[1] - P3[0])
    t2, d2 = _foot(X, P3[1], P3[2] - P3[1])
    dev = float(np.minimum(d1, d2).max())
    if Y is None:
        return dev, 0.0
    first = d1 <= d2
    if ori_at is not None:
        Q = np.where(first[:, None], ori_at(np.full(len(X), c - 1), t1), ori_at(np.full(len(X), c), t2))
    else:
        Q = np.where(first[:, None], O3[0] + t1[:, None] * (O3[1] - O3[0]), O3[1] + t2[:, None] * (O3[2] - O3[1]))
        Q = Q / np.linalg.norm(Q, axis=1)[:, None]
    return dev, float(np.arccos(np.clip(np.einsum("ij,ij->i", Y, Q), -1.0, 1.0)).max())


def _fitted_blend(pa, pb, d: float, tol: float, tol_rad: float, P3: np.ndarray, O3, c: int,
                  ori_at) -> tuple[float, CornerBlend]:
    """The blend at the corner P3[1] (knot c) between the programmed lines P3[0]–P3[1]–P3[2], its
    reach shrunk until it leaves the lines by at most ``tol`` mm and the programmed tool axis by at
    most ``tol_rad``: (reach mm, blend)."""
    for _ in range(BLEND_ROUNDS):
        bl = _blend(pa, pb, d, None if O3 is None else O3[1])
        dev, dev_o = _blend_deviation(bl, P3, O3, c, ori_at)
        if dev <= tol and dev_o <= tol_rad:
            break
        d *= 0.99 * min(tol / max(dev, 1e-300), tol_rad / max(dev_o, 1e-300), 1.0)
    return d, bl


def blended_section(P, O, a: int, b: int, plan: CornerPlan, path: str, line0: int, ori_at=None,
                    tol_rad: float = np.inf):
    """The path of knots a..b (a section of ``plan`` travelled without a stop): the spline through
    them, or a :class:`~cnc_ilc.reference.path.BlendedPath` of pieces and blends at the plan's corners."""
    inner = [(c, d, t) for c, s, d, t in zip(plan.breaks[1:-1], plan.stops, plan.reach_mm, plan.tol_mm,
                                             strict=True) if a < c < b and not s]
    cuts = [a] + [c for c, _, _ in inner] + [b]
    i = plan.breaks.index(a) if plan.pieces is not None and a in plan.breaks else -1
    if i >= 0 and plan.breaks[i:i + len(cuts)] == cuts:
        pieces = list(plan.pieces[i:i + len(cuts) - 1])   # the search's splines (a section's cuts are its breaks)
    else:
        pieces = piece_splines(P, O, cuts, path, line0, ori_at)
    if not inner:
        return pieces[0]
    fitted = [_fitted_blend(pieces[i], pieces[i + 1], d, t, tol_rad, P[c - 1:c + 2],
                            None if O is None else O[c - 1:c + 2], c, ori_at)
              for i, (c, d, t) in enumerate(inner)]
    reach = [0.0] + [d for d, _ in fitted] + [0.0]
    segs, off, s_knots, corners = [], [0.0], [0.0], []
    for i, pc in enumerate(pieces):
        w = Window(pc, reach[i], pc.length - reach[i + 1])
        base = off[-1]
        segs.append(w)
        off.append(base + w.length)
        s_knots.extend((pc.s_knots[1:-1] - w.lo + base).tolist())
        if i < len(fitted):
            bl = fitted[i][1]
            segs.append(bl)
            s_knots.append(off[-1] + 0.5 * bl.length)
            corners.append((off[-1], off[-1] + bl.length, np.asarray(P[cuts[i + 1]], float)))
            off.append(off[-1] + bl.length)
    s_knots.append(off[-1])
    return BlendedPath(tuple(segs), np.array(off[:-1]), np.array(s_knots), float(off[-1]),
                       np.asarray(P[a:b + 1], float), pieces[0].ori, tuple(corners))


def corner_path(P, O, plan: CornerPlan, path: str, line0: int, ori_at=None, tol_rad: float = np.inf):
    """The whole contour's path under ``plan``: one section's path, or a
    :class:`~cnc_ilc.reference.path.JoinedPath` of sections that stop where they meet; each blend within the
    plan's tolerance of the tip and ``tol_rad`` of the programmed tool axis."""
    secs = [blended_section(P, O, a, b, plan, path, line0, ori_at, tol_rad) for a, b in plan.sections]
    return secs[0] if len(secs) == 1 else JoinedPath.join(secs)
