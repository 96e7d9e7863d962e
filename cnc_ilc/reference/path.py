"""Paths made of pieces: the reference of a contour with corners (issue 21).

A contour whose programmed points turn at a corner is not one spline through them all
(:mod:`cnc_ilc.reference.corners` finds where): it is :class:`PathSpline` pieces between its corners,

- joined end to end where the reference stops (G61, G61.1, a reversal): :class:`JoinedPath`,
  whose pieces are each planned from rest to rest;
- joined by a corner blend where it does not (G64): :class:`BlendedPath`, the pieces trimmed
  where a :class:`CornerBlend` takes over, and planned as one.

All of them have :class:`PathSpline`'s interface: ``at(s)``, ``block_of(s)``, ``s_knots`` (the arc
length at each programmed knot), ``length``, ``knot_points`` (the programmed tips) and ``ori``
(None when the path has no tool axis). Arc lengths are mm, tips mm in workpiece frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import PchipInterpolator

from ..rows import row_norm
from .spline import PathSpline

#: Bernstein coefficients of degree 5
_BINOM5 = np.array([1.0, 5.0, 10.0, 10.0, 5.0, 1.0])
#: intervals of a blend's arc-length table (Simpson's rule on each)
BLEND_TABLE = 256


def bezier5(cp: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Points (N, 3) of the quintic Bézier curve with control points ``cp`` (6, 3) at ``u`` (N,) in [0, 1]."""
    u = np.asarray(u, float)[:, None]
    i = np.arange(6)[None, :]
    w = _BINOM5[None, :] * u**i * (1.0 - u) ** (5 - i)
    return w @ cp


def _bezier5_speed(cp: np.ndarray, u: np.ndarray) -> np.ndarray:
    """|dB/du| (N,) of :func:`bezier5`: 5 × the quartic Bézier of the control-point differences."""
    d = np.diff(cp, axis=0)                                  # (5, 3)
    u = np.asarray(u, float)[:, None]
    i = np.arange(5)[None, :]
    w = np.array([1.0, 4.0, 6.0, 4.0, 1.0])[None, :] * u**i * (1.0 - u) ** (4 - i)
    return 5.0 * row_norm(w @ d)


#: how far along the legs (× d) a blend's inner control points sit: P1, P2 at 1/3 and 2/3 of d
#: from the trim points, on the tangents, so that the curve meets the legs with zero curvature
BLEND_INNER = (1.0 / 3.0, 2.0 / 3.0)
#: a symmetric blend of two lines with its ends at d from the corner leaves the lines by
#: BLEND_DEV · d · sin(turn): its midpoint, (P0 + 5 P1 + 10 P2 + 10 P3 + 5 P4 + P5)/32, is
#: 23 d/96 (e1 + e2) from the corner, where e1, e2 are the legs' unit vectors
BLEND_DEV = 23.0 / 96.0


def blend_reach(tol_mm: float, turn_rad: float) -> float:
    """The distance d (mm) from the corner along each line at which a :class:`CornerBlend` of two
    lines turning by ``turn_rad`` starts and ends so that it leaves the lines by ``tol_mm``
    (inverse of :data:`BLEND_DEV`); infinite for a turn of 0 or π."""
    s = np.sin(turn_rad)
    return float(tol_mm / (BLEND_DEV * s)) if s > 0 else float("inf")


@dataclass(frozen=True)
class CornerBlend:
    """A quintic Bézier corner blend of the tool tip, with a tool axis blended the same way.

    The tip starts at ``cp[0]`` tangent to the piece it leaves and ends at ``cp[5]`` tangent to the
    piece it joins, with zero curvature at both ends (``cp[0:3]`` and ``cp[3:6]`` on the tangent
    lines). Departure from LinuxCNC 2.9's tangent arc (``blendmath.c``): the arc's curvature jumps
    from 0 to 1/R where it meets the lines, a step of acceleration a servo follows with an error
    spike; this curve's curvature is continuous, with the same tolerance and the same reach along
    the lines. The tool axis runs through the quintic Bézier of ``co`` (6, 3) (built on the
    programmed orientations' chords in the same way), normalised.

    Attributes
    ----------
    cp : ndarray (6, 3), mm — tip control points, workpiece frame.
    co : ndarray (6, 3) or None — tool-axis control points.
    length : float, mm
    """

    cp: np.ndarray
    co: np.ndarray | None
    length: float
    u_of_s: PchipInterpolator

    @classmethod
    def build(cls, cp: np.ndarray, co: np.ndarray | None) -> CornerBlend:
        u = np.linspace(0.0, 1.0, 2 * BLEND_TABLE + 1)
        v = _bezier5_speed(cp, u)
        seg = (v[0:-1:2] + 4.0 * v[1::2] + v[2::2]) * (u[2] - u[0]) / 6.0   # Simpson per interval
        s = np.concatenate([[0.0], np.cumsum(seg)])
        return cls(cp, co, float(s[-1]), PchipInterpolator(s, u[::2]))

    def at(self, s: np.ndarray):
        u = np.clip(self.u_of_s(np.clip(s, 0.0, self.length)), 0.0, 1.0)
        P = bezier5(self.cp, u)
        if self.co is None:
            return P, None
        O = bezier5(self.co, u)
        return P, O / row_norm(O)[:, None]


@dataclass(frozen=True)
class Window:
    """The part [lo, hi] (mm of its arc length) of a :class:`PathSpline` piece."""

    piece: PathSpline
    lo: float
    hi: float

    @property
    def length(self) -> float:
        return self.hi - self.lo

    def at(self, s: np.ndarray):
        return self.piece.at(np.clip(s, 0.0, self.length) + self.lo)


def _at_segments(segs, off: np.ndarray, s: np.ndarray, has_ori: bool):
    """Tips (N, 3) and axes of segments ``segs`` laid end to end from arc lengths ``off``."""
    s = np.atleast_1d(np.asarray(s, float))
    i = np.clip(np.searchsorted(off, s, side="right") - 1, 0, len(segs) - 1)
    P = np.empty((len(s), 3))
    O = np.empty((len(s), 3)) if has_ori else None
    order = np.argsort(i, kind="stable")
    ks, first = np.unique(i[order], return_index=True)
    for k, a, b in zip(ks, first, np.append(first[1:], len(s)), strict=True):
        m = order[a:b]
        Pk, Ok = segs[k].at(s[m] - off[k])
        P[m] = Pk
        if has_ori:
            O[m] = Ok
    return P, O


class _Composite:
    """What :class:`JoinedPath` and :class:`BlendedPath` share."""

    s_knots: np.ndarray
    length: float
    knot_points: np.ndarray
    ori: object

    def block_of(self, s: np.ndarray) -> np.ndarray:
        """Index (N,) of the span (block) that contains each arc length s."""
        return np.clip(np.searchsorted(self.s_knots, s, side="right") - 1, 0, len(self.s_knots) - 2)


@dataclass(frozen=True)
class BlendedPath(_Composite):
    """Pieces of a contour joined by corner blends, travelled without a stop.

    ``segs`` alternate :class:`Window` (a piece, its ends trimmed where blends take over) and
    :class:`CornerBlend`; ``seg_off`` (n+1,) mm the arc length at each segment's start. A corner's
    knot sits at its blend's middle in ``s_knots``: the first half of the blend belongs to the block
    that arrives at the corner, the second to the one that leaves it.
    """

    segs: tuple
    seg_off: np.ndarray
    s_knots: np.ndarray
    length: float
    knot_points: np.ndarray
    ori: object
    #: each blend's corner: (s0, s1) mm of the blend and the programmed corner (3,) mm it rounds
    corners: tuple = ()

    def at(self, s: np.ndarray):
        """Tool tip (N, 3) mm and unit tool axis (N, 3) at arc lengths s (N,) mm."""
        return _at_segments(self.segs, self.seg_off, s, self.ori is not None)

    @property
    def fine_ranges(self) -> list[tuple[float, float]]:
        """The arc-length ranges (mm) of the blends: features shorter than the feed planner's grid,
        whose curvature it measures on a grid of their own."""
        return [(float(o), float(o + g.length)) for g, o in zip(self.segs, self.seg_off, strict=True)
                if isinstance(g, CornerBlend)]


@dataclass(frozen=True)
class JoinedPath(_Composite):
    """Paths joined end to end at corners where the reference stops, planned each from rest to
    rest. ``s_off`` (n+1,) mm is the arc length at each piece's start (the last: the whole length);
    ``s_knots`` the joined knots' arc lengths.
    """

    pieces: tuple
    s_off: np.ndarray
    s_knots: np.ndarray
    length: float
    knot_points: np.ndarray
    ori: object

    @classmethod
    def join(cls, pieces) -> JoinedPath:
        s_off = np.concatenate([[0.0], np.cumsum([p.length for p in pieces])])
        s_knots = np.concatenate([pieces[0].s_knots] + [p.s_knots[1:] + s_off[i + 1]
                                                         for i, p in enumerate(pieces[1:])])
        pts = np.vstack([pieces[0].knot_points] + [p.knot_points[1:] for p in pieces[1:]])
        return cls(tuple(pieces), s_off, s_knots, float(s_off[-1]), pts, pieces[0].ori)

    def at(self, s: np.ndarray):
        """Tool tip (N, 3) mm and unit tool axis (N, 3) at arc lengths s (N,) mm."""
        return _at_segments(self.pieces, self.s_off, s, self.ori is not None)

    @property
    def corners(self) -> tuple:
        """The pieces' :attr:`BlendedPath.corners`, in this path's arc length."""
        return tuple((a + o, b + o, c) for p, o in zip(self.pieces, self.s_off, strict=False)
                     for a, b, c in getattr(p, "corners", ()))

    @property
    def fine_ranges(self) -> list[tuple[float, float]]:
        """The pieces' :attr:`BlendedPath.fine_ranges`, in this path's arc length."""
        return [(a + o, b + o) for p, o in zip(self.pieces, self.s_off, strict=False)
                for a, b in getattr(p, "fine_ranges", ())]
