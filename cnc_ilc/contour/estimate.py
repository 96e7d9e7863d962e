"""Contour-error estimation: [L] §II, and the exact and tangent-line errors of [Z] §1.3.

[L] measures from each desired point P_d to the actual path:

1. the temporary search point P_a is the actual sample logged at the same
   servo tick as P_d; everything below stays within ``window_mm`` (2 mm) of
   actual arc length of it. The neighbourhood follows the path, not
   Euclidean space, so a path that comes back near itself ([L] Fig. 3)
   cannot lend its other branch;
2. the adaptive moving window n = ⌈|P_d P_a| / |P_a P_{a−1}|⌉ ≥ 1 samples
   either side of P_a, in which the nearest actual sample P_{a+j} is taken;
3. the foot point P_c on the two segments at P_{a+j}, by the corrected case
   analysis of seed-notes §2: project on both, keep projections inside their
   segment, take the nearer, else P_{a+j} itself ([L] eq 1–2);
   Refinement: a foot on any other segment of the neighbourhood of step 1
   that lies nearer is taken instead. It never changes a result where
   [L]'s two segments hold the nearest foot, and makes ε_p the exact
   distance to the local actual polyline (encoder steps and a settling axis
   can put the foot on a segment whose ends are not the nearest samples);
4. the tool axis at P_c by linear interpolation between the segment's axes,
   normalised ([L] eq 3 with its typo corrected), and ε_o = ∠(O_c, O_d)
   ([L] eq 4, computed as atan2(|O_c × O_d|, O_c · O_d), which keeps its
   accuracy at µrad angles where arccos does not).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from scipy.interpolate import PPoly

#: default cap of the adaptive window, mm of actual arc length either side
WINDOW_MM = 2.0


@dataclass
class ContourErrors:
    """Contour errors at each desired sample.

    Attributes
    ----------
    eps_p : ndarray (N,), mm — tool-tip position contour error |P_c − P_d|.
    eps_o : ndarray (N,), rad — tool-orientation contour error ∠(O_c, O_d).
    Pc : ndarray (N, 3), mm — foot points on the actual path, workpiece frame.
    Oc : ndarray (N, 3) — unit tool axes at the foot points.
    seg : ndarray (N,) — index of the actual sample starting the foot segment.
    r : ndarray (N,) — position of the foot on that segment, in [0, 1].
    """

    eps_p: np.ndarray
    eps_o: np.ndarray
    Pc: np.ndarray
    Oc: np.ndarray
    seg: np.ndarray
    r: np.ndarray

    def vectors(self, Pd: np.ndarray, Od: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Error vectors ε = x_c − x_d: position (N, 3) mm and axis (N, 3)."""
        return self.Pc - Pd, self.Oc - Od


@numba.njit(cache=True)
def _d2(Pd, k, Pa, j):  # pragma: no cover - compiled
    return (Pd[k, 0] - Pa[j, 0]) ** 2 + (Pd[k, 1] - Pa[j, 1]) ** 2 + (Pd[k, 2] - Pa[j, 2]) ** 2


@numba.njit(cache=True)
def _foot(Pd, k, Pa, s0, s1):  # pragma: no cover - compiled
    """Squared distance from P_d to segment s0–s1 and the foot parameter, clamped to [0, 1]."""
    ux = Pa[s1, 0] - Pa[s0, 0]
    uy = Pa[s1, 1] - Pa[s0, 1]
    uz = Pa[s1, 2] - Pa[s0, 2]
    L2 = ux * ux + uy * uy + uz * uz
    if L2 <= 0.0:
        return _d2(Pd, k, Pa, s0), 0.0
    t = ((Pd[k, 0] - Pa[s0, 0]) * ux + (Pd[k, 1] - Pa[s0, 1]) * uy
         + (Pd[k, 2] - Pa[s0, 2]) * uz) / L2
    if t < 0.0:
        t = 0.0
    elif t > 1.0:
        t = 1.0
    e = ((Pd[k, 0] - Pa[s0, 0] - t * ux) ** 2 + (Pd[k, 1] - Pa[s0, 1] - t * uy) ** 2
         + (Pd[k, 2] - Pa[s0, 2] - t * uz) ** 2)
    return e, t


#: segments per bounding sphere, the two levels of the refinement's block skipping
SPHERE_1 = 16
SPHERE_2 = 256


@numba.njit(cache=True)
def _spheres(Pa, B):  # pragma: no cover - compiled
    """Bounding spheres (centre (nb, 3), radius (nb,)) of the samples of each block of B segments
    (segments b·B … (b+1)·B − 1 use samples b·B … (b+1)·B), slightly inflated against rounding."""
    Na = Pa.shape[0]
    nb = max((Na - 1 + B - 1) // B, 1)
    c = np.zeros((nb, 3))
    r = np.zeros(nb)
    for b in range(nb):
        i0 = b * B
        i1 = min((b + 1) * B, Na - 1)
        for i in range(i0, i1 + 1):
            for d in range(3):
                c[b, d] += Pa[i, d]
        for d in range(3):
            c[b, d] /= i1 - i0 + 1
        m = 0.0
        for i in range(i0, i1 + 1):
            e = (Pa[i, 0] - c[b, 0]) ** 2 + (Pa[i, 1] - c[b, 1]) ** 2 + (Pa[i, 2] - c[b, 2]) ** 2
            if e > m:
                m = e
        r[b] = np.sqrt(m) * (1.0 + 1e-12) + 1e-12
    return c, r


@numba.njit(cache=True)
def _beyond(Pd, k, c, r, b, D):  # pragma: no cover - compiled
    """True if every point of block b is farther than D from P_d (its bounding sphere is)."""
    lim = D + r[b]
    return (Pd[k, 0] - c[b, 0]) ** 2 + (Pd[k, 1] - c[b, 1]) ** 2 + (Pd[k, 2] - c[b, 2]) ** 2 > lim * lim


@numba.njit(cache=True)
def _estimate(Pd, Od, Pa, Oa, sa, segl, start, window_mm, fixed,
              out_p, out_o, Pc, Oc, seg, rr):  # pragma: no cover - compiled
    c1, r1 = _spheres(Pa, SPHERE_1)
    c2, r2 = _spheres(Pa, SPHERE_2)
    Nd = Pd.shape[0]
    Na = Pa.shape[0]
    for k in range(Nd):
        a = min(max(start[k], 0), Na - 1)
        # the arc-length neighbourhood of the synchronous sample: ±window_mm
        wlo = min(np.searchsorted(sa, sa[a] - window_mm), a)
        whi = max(np.searchsorted(sa, sa[a] + window_mm, side="right") - 1, a)
        # [L] §II.A: adaptive window n = ceil(|P_d P_a| / |P_a P_a-1|) around P_a
        b = a - 1 if a > 0 else min(a + 1, Na - 1)
        d = np.sqrt(_d2(Pd, k, Pa, a))
        step = np.sqrt((Pa[a, 0] - Pa[b, 0]) ** 2 + (Pa[a, 1] - Pa[b, 1]) ** 2
                       + (Pa[a, 2] - Pa[b, 2]) ** 2)
        n = Na if step <= 1e-300 else int(min(np.ceil(d / step), Na))
        if n < 1:
            n = 1
        if fixed[k] > 0:
            n = fixed[k]
        lo = max(a - n, wlo)
        hi = min(a + n, whi)
        best = a
        bd = np.inf
        for j in range(lo, hi + 1):              # nearest actual sample P_{a+j}
            e = _d2(Pd, k, Pa, j)
            if e < bd:
                bd = e
                best = j
        # foot point on the segments to the previous and next *distinct* samples
        # (a machine at rest logs one point many times); corrected case analysis
        pj = best - 1
        while pj >= 0 and segl[pj] == 0.0:
            pj -= 1
        nj = best + 1
        while nj < Na and segl[nj - 1] == 0.0:
            nj += 1
        fd = bd
        fs = best
        fe = best
        fr = 0.0
        for side in range(2):
            s0 = pj if side == 0 else best
            s1 = best if side == 0 else nj
            if s0 < 0 or s1 > Na - 1 or s0 == s1:
                continue
            e, t = _foot(Pd, k, Pa, s0, s1)
            if 0.0 < t < 1.0 and e < fd:         # the perpendicular foot is on this segment
                fd = e
                fs = s0
                fe = s1
                fr = t
        # refinement (beyond [L]): the exact distance to the neighbourhood's
        # polyline. A segment can only hold a nearer point if one of its ends is
        # within sqrt(fd) + length/2, so most are skipped. It changes nothing
        # where [L]'s two segments hold the foot; it differs where sub-µm jitter
        # (encoder steps, a settling axis) or a slow start puts the foot on a
        # segment whose ends are not the nearest samples.
        # Whole blocks of segments whose bounding sphere lies farther than the
        # best distance so far are skipped (two levels, SPHERE_1 and SPHERE_2
        # segments): the segments visited and the comparisons made are those of
        # the plain scan that would update the foot, so the result is the same
        # bit for bit, at a cost that no longer grows with the sample density.
        D = np.sqrt(fd)
        s0 = wlo
        while s0 < whi:
            if s0 % SPHERE_2 == 0 and s0 + SPHERE_2 <= whi:
                b = s0 // SPHERE_2
                if _beyond(Pd, k, c2, r2, b, D):
                    s0 += SPHERE_2
                    continue
            if s0 % SPHERE_1 == 0 and s0 + SPHERE_1 <= whi:
                b = s0 // SPHERE_1
                if _beyond(Pd, k, c1, r1, b, D):
                    s0 += SPHERE_1
                    continue
            lim = D + 0.5 * segl[s0]
            if segl[s0] > 0.0 and min(_d2(Pd, k, Pa, s0), _d2(Pd, k, Pa, s0 + 1)) < lim * lim:
                e, t = _foot(Pd, k, Pa, s0, s0 + 1)
                if e < fd:
                    fd = e
                    D = np.sqrt(fd)
                    fs = s0
                    fe = s0 + 1
                    fr = t
            s0 += 1
        for c in range(3):
            Pc[k, c] = Pa[fs, c] + fr * (Pa[fe, c] - Pa[fs, c])
        ox = Oa[fs, 0] + fr * (Oa[fe, 0] - Oa[fs, 0])   # [L] eq 3, corrected
        oy = Oa[fs, 1] + fr * (Oa[fe, 1] - Oa[fs, 1])
        oz = Oa[fs, 2] + fr * (Oa[fe, 2] - Oa[fs, 2])
        on = np.sqrt(ox * ox + oy * oy + oz * oz)
        ox /= on
        oy /= on
        oz /= on
        Oc[k, 0] = ox
        Oc[k, 1] = oy
        Oc[k, 2] = oz
        cxp = oy * Od[k, 2] - oz * Od[k, 1]
        cyp = oz * Od[k, 0] - ox * Od[k, 2]
        czp = ox * Od[k, 1] - oy * Od[k, 0]
        dot = ox * Od[k, 0] + oy * Od[k, 1] + oz * Od[k, 2]
        out_o[k] = np.arctan2(np.sqrt(cxp * cxp + cyp * cyp + czp * czp), dot)   # [L] eq 4
        out_p[k] = np.sqrt(fd)
        seg[k] = fs
        rr[k] = fr


def estimate(Pd: np.ndarray, Od: np.ndarray, Pa: np.ndarray, Oa: np.ndarray,
             start: np.ndarray | None = None, window_mm: float = WINDOW_MM,
             fixed_window: int | np.ndarray = 0) -> ContourErrors:
    """Contour errors of an actual path against desired samples, [L] §II.

    Parameters
    ----------
    Pd, Od : ndarray (N, 3)
        Desired tool tips (mm) and unit tool axes, workpiece frame.
    Pa, Oa : ndarray (M, 3)
        Actual tool tips (mm) and unit tool axes, workpiece frame, in path order.
    start : ndarray (N,) of int, optional
        Temporary search point for each desired sample; default the sample
        logged at the same servo tick (index k).
    window_mm : float
        Cap of the adaptive window, mm of actual arc length either side.
    fixed_window : int or ndarray (N,) of int
        Where > 0, a fixed window of this many samples either side replaces
        the adaptive one: used for desired points held after the path's end
        (the whole ``window_mm`` then applies), and to compare with [L] Fig. 3.
    """
    Pd = np.ascontiguousarray(Pd, float)
    Od = np.ascontiguousarray(Od, float)
    Pa = np.ascontiguousarray(Pa, float)
    Oa = np.ascontiguousarray(Oa, float)
    N = len(Pd)
    if start is None:
        start = np.arange(N)
    start = np.ascontiguousarray(start, np.int64)
    segl = np.linalg.norm(np.diff(Pa, axis=0), axis=1)
    sa = np.concatenate([[0.0], np.cumsum(segl)])
    ep = np.empty(N)
    eo = np.empty(N)
    Pc = np.empty((N, 3))
    Oc = np.empty((N, 3))
    seg = np.empty(N, np.int64)
    rr = np.empty(N)
    fixed = np.ascontiguousarray(np.broadcast_to(np.asarray(fixed_window, np.int64), (N,)))
    _estimate(Pd, Od, Pa, Oa, sa, segl, start, float(window_mm), fixed, ep, eo, Pc, Oc, seg, rr)
    return ContourErrors(ep, eo, Pc, Oc, seg, rr)


# --------------------------------------------------------------------------- [Z] §1.3
def exact_error_span(coef: np.ndarray, Q: np.ndarray, u0: float, u1: float) -> tuple[float, float]:
    """Exact distance from Q to one polynomial span, [Z] eq 9.

    Minimises D(u)² = |x(u) − Q|² on [u0, u1]: its derivative is a polynomial
    (degree 9 for a quintic), whose real roots in the interval and the two
    ends are the candidates.

    Parameters
    ----------
    coef : ndarray (deg+1, d)
        Power-basis coefficients, highest power first (A, B, C, D, E, F of [Z] eq 2).
    Q : ndarray (d,)
        The point.
    u0, u1 : float
        The parameter interval.

    Returns
    -------
    dist, u : float
        The minimum distance and where it is reached.
    """
    coef = np.asarray(coef, float)
    polys = [np.poly1d(coef[:, c] - (np.r_[np.zeros(len(coef) - 1), Q[c]])) for c in range(coef.shape[1])]
    D2 = sum((p * p for p in polys), np.poly1d([0.0]))
    cand = [u0, u1]
    for r in D2.deriv().roots:
        if abs(r.imag) < 1e-9 and u0 <= r.real <= u1:
            cand.append(r.real)
    vals = [D2(u) for u in cand]
    i = int(np.argmin(vals))
    return float(np.sqrt(max(vals[i], 0.0))), float(cand[i])


def tangent_error(coef: np.ndarray, D: np.ndarray, Q: np.ndarray, u0: float, u1: float) -> float:
    """Tangent-line estimate, [Z] eq 11: distance from Q to the tangent at D.

    D is located on the span by :func:`exact_error_span` (its foot parameter).
    """
    _, uD = exact_error_span(coef, D, u0, u1)
    deriv = np.array([np.polyval(np.polyder(coef[:, c]), uD) for c in range(coef.shape[1])])
    t = deriv / np.linalg.norm(deriv)
    w = np.asarray(Q, float) - np.asarray(D, float)
    return float(np.linalg.norm(w - (w @ t) * t))


def exact_error_to_spline(spline, Q: np.ndarray) -> np.ndarray:
    """Exact distance (N,) mm from points Q (N, 3) to a :class:`PathSpline`, [Z] eq 9.

    The candidate spans are the two at the nearest knot and their
    neighbours; each is minimised exactly by polynomial roots.
    """
    from scipy.spatial import cKDTree

    pp = PPoly.from_bernstein_basis(spline.pos)
    x = pp.x
    knots = spline.pos(x)
    tree = cKDTree(knots)
    _, idx = tree.query(Q)
    out = np.empty(len(Q))
    nspan = len(x) - 1
    for k, (q, i) in enumerate(zip(np.asarray(Q, float), idx, strict=False)):
        best = np.inf
        for sp in range(max(i - 2, 0), min(i + 2, nspan)):
            # PPoly coefficients are in (u − x_sp), highest power first
            d, _ = exact_error_span(pp.c[:, sp, :], q, 0.0, x[sp + 1] - x[sp])
            best = min(best, d)
        out[k] = best
    return out
