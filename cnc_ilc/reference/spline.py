"""The quintic reference spline of [Z] §1.1.2, and its arc-length reparameterisation.

Knot derivatives come from the cubic through four consecutive knots ([Z] eq 1),
the spans are quintic Hermite polynomials in the chord-length parameter
([Z] eq 2–3, evaluated as scipy ``BPoly`` Bernstein polynomials), which
makes the curve C2 at every knot.

End conditions (the document leaves them open): knots 0 and 1 take their
derivatives from the cubic through knots 0–3, the last knot from the cubic
through the last four; with fewer than four knots the polynomial through all of
them is used (a line for two knots, a parabola for three).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from scipy.interpolate import BPoly, CubicHermiteSpline

from ..errors import GcodeError
from ..rows import row_norm

#: Gauss–Legendre rule for the arc-length integral, per sub-interval (of at most _SUB_MM): 4 points
#: integrate a degree-7 polynomial exactly; against 6 points the saddle's length moved by 0.0 mm,
#: the butterfly's by 6e-14 mm and their joint references by 1e-11 mm at most (measured), for a
#: third fewer spline evaluations
_GL_X, _GL_W = np.polynomial.legendre.leggauss(4)
_SUB = 4        # least sub-intervals per span in the arc-length table
#: samples a span of a programmed tool-axis path (``PathSpline.through``'s ``ori_at``)
ORI_SUB = 16
_SUB_MM = 0.05  # longest sub-interval, mm: keeps the inverse map u(s) accurate to ~1e-9 relative


@numba.njit(cache=True, inline="always")
def _span(x, m, xq, n, i):  # pragma: no cover - compiled
    """The span (0..m-1) of breaks x that holds query xq[n]: ``searchsorted(x, v, "right") - 1``
    clipped, by walking on from span i when the queries increase, else by bisection."""
    v = xq[n]
    if n > 0 and v >= xq[n - 1]:
        while i < m - 1 and x[i + 1] <= v:
            i += 1
        return i
    i = np.searchsorted(x, v, side="right") - 1
    if i < 0:
        return 0
    if i > m - 1:
        return m - 1
    return i


@numba.njit(cache=True, error_model="numpy")
def _bern_eval(c, x, xq, out):  # pragma: no cover - compiled
    """Evaluate a piecewise Bernstein polynomial (scipy BPoly layout: c (k+1, m, d), breaks x (m+1,))
    at xq (N,), extrapolating with the end pieces as scipy does.

    Queries usually come in increasing order (a path sampled along s): the span is then found
    by walking on from the last one, and by bisection otherwise."""
    k = c.shape[0] - 1
    m = c.shape[1]
    d = c.shape[2]
    binom = np.ones(k + 1)
    for j in range(1, k + 1):
        binom[j] = binom[j - 1] * (k - j + 1) / j
    tp = np.empty(k + 1)
    sp = np.empty(k + 1)
    cb = np.empty((k + 1, d))
    i_last = -1
    i = 0
    for n in range(xq.shape[0]):
        v = xq[n]
        i = _span(x, m, xq, n, i)
        if i != i_last:
            for j in range(k + 1):
                for e in range(d):
                    cb[j, e] = c[j, i, e] * binom[j]
            i_last = i
        h = x[i + 1] - x[i]
        t = (v - x[i]) / h
        tp[0] = 1.0
        sp[0] = 1.0
        for j in range(1, k + 1):
            tp[j] = tp[j - 1] * t
            sp[j] = sp[j - 1] * (1.0 - t)
        for e in range(d):
            acc = 0.0
            for j in range(k + 1):
                acc += cb[j, e] * tp[j] * sp[k - j]
            out[n, e] = acc


def bern(poly: BPoly, xq) -> np.ndarray:
    """``poly(xq)`` for a vector-valued BPoly, compiled (scipy's loop is the slow part of a run)."""
    xq = np.ascontiguousarray(np.asarray(xq, float).ravel())
    out = np.empty((len(xq), poly.c.shape[2]))
    _bern_eval(np.ascontiguousarray(poly.c, float), np.ascontiguousarray(poly.x, float), xq, out)
    return out


@numba.njit(cache=True)
def _ppoly_eval(c, x, xq, out):  # pragma: no cover - compiled
    """Evaluate a scalar piecewise power-basis polynomial (scipy PPoly layout: c (k, m), breaks
    x (m+1,)) at xq (N,) in scipy's operations (the ascending sum c·z with z = (x − x_i)^kp), so
    that the result has its bits; span search as in :func:`_bern_eval`."""
    k = c.shape[0]
    m = c.shape[1]
    i = 0
    for n in range(xq.shape[0]):
        v = xq[n]
        i = _span(x, m, xq, n, i)
        s = v - x[i]
        res = 0.0
        z = 1.0
        for kp in range(k):
            res = res + c[k - kp - 1, i] * z
            if kp < k - 1:
                z *= s
        out[n] = res


def ppoly(poly, xq) -> np.ndarray:
    """``poly(xq)`` for a scalar scipy PPoly (a CubicHermiteSpline), compiled: bit for bit scipy's
    (a test pins it), a twentieth of the reference-building time less."""
    xq = np.ascontiguousarray(np.asarray(xq, float).ravel())
    out = np.empty(len(xq))
    _ppoly_eval(np.ascontiguousarray(poly.c, float), np.ascontiguousarray(poly.x, float), xq, out)
    return out


def knot_derivatives(u: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First and second derivatives at each knot from a local cubic fit, [Z] eq 1.

    Parameters
    ----------
    u : ndarray (M,)
        Strictly increasing knot parameters (cumulative chord length, mm).
    Y : ndarray (M, d)
        Knot values.

    Returns
    -------
    d1, d2 : ndarray (M, d)
        dY/du and d²Y/du² at each knot.
    """
    M = len(u)
    deg = min(3, M - 1)
    w = deg + 1
    i = np.arange(M)
    # stencil P_{i-2} .. P_{i+1}, clipped at the ends
    j0 = np.clip(i - 2, 0, M - w)
    idx = j0[:, None] + np.arange(w)[None, :]           # (M, w)
    scale = max(float(u[-1] - u[0]), 1e-300) / max(M - 1, 1)
    x = (u[idx] - u[:, None]) / scale                   # centred at the knot, O(1)
    V = x[:, :, None] ** np.arange(w)[None, None, :]    # (M, w, w)
    coef = np.linalg.solve(V, Y[idx])                   # (M, w, d): c0 + c1 x + c2 x² + ...
    d1 = coef[:, 1] / scale
    d2 = (2.0 * coef[:, 2] / scale**2) if w > 2 else np.zeros_like(d1)
    return d1, d2


def quintic_hermite(u: np.ndarray, y: np.ndarray, d1: np.ndarray, d2: np.ndarray) -> BPoly:
    """C2 quintic Hermite spline through values and 1st/2nd derivatives, [Z] eq 2–3.

    The same polynomial as ``BPoly.from_derivatives(u, [[y, d1, d2], ...])``
    (a test pins them together), with its Bernstein coefficients written down
    directly — scipy builds them one interval at a time in Python, 50× slower:
    on [0, h], c0 = y0, c1 = y0 + h y0'/5, c2 = y0 + 2h y0'/5 + h² y0''/20,
    and symmetrically from the right end.
    """
    h = np.diff(u)[:, None]
    y0, y1 = y[:-1], y[1:]
    c = np.empty((6, len(h), y.shape[1]))
    c[0] = y0
    c[1] = y0 + h * d1[:-1] / 5.0
    c[2] = y0 + 2.0 * h * d1[:-1] / 5.0 + h**2 * d2[:-1] / 20.0
    c[3] = y1 - 2.0 * h * d1[1:] / 5.0 + h**2 * d2[1:] / 20.0
    c[4] = y1 - h * d1[1:] / 5.0
    c[5] = y1
    return BPoly(c, u)


@dataclass(frozen=True)
class PathSpline:
    """C2 quintic tool-tip spline with a matching tool-axis interpolation.

    Attributes
    ----------
    u_knots : ndarray (M,), mm
        Chord-length parameter at the knots.
    s_knots : ndarray (M,), mm
        Arc length at the knots.
    length : float, mm
        Total arc length.
    """

    pos: BPoly
    ori: BPoly | None
    u_knots: np.ndarray
    s_knots: np.ndarray
    u_of_s: CubicHermiteSpline
    length: float

    @classmethod
    def through(cls, P: np.ndarray, O: np.ndarray | None = None, path: str = "",
                line_no: int = 0, ori_at=None) -> PathSpline:
        """Build the spline through knots.

        Parameters
        ----------
        P : ndarray (M, 3), mm
            Tool-tip knots, in workpiece frame; consecutive duplicates must be removed.
        O : ndarray (M, 3), optional
            Unit tool axes at the knots, in workpiece frame.
        ori_at : callable, optional
            ``ori_at(j, t)``: the programmed tool axis (N, 3) at fractions t (N,) of span j; the
            tool axis then follows it (sampled ORI_SUB times a span) instead of the spline through O.
        """
        P = np.asarray(P, float)
        chord = np.linalg.norm(np.diff(P, axis=0), axis=1)
        if P.shape[0] < 2 or np.any(chord <= 0):
            raise GcodeError(path, line_no, "contour needs at least two distinct tool-tip points")
        u = np.concatenate([[0.0], np.cumsum(chord)])
        both = O is not None and ori_at is None
        # the tip's and the axis's knots share their stencils: one solve of six columns (the same
        # bits as two of three with numpy's LAPACK here; a learned program's thousands of knots made
        # the two a tenth of a learning pass)
        d1, d2 = knot_derivatives(u, np.hstack([P, np.asarray(O, float)]) if both else P)
        pos = quintic_hermite(u, P, d1[:, :3], d2[:, :3])                 # [Z] eq 2–3
        ori = None
        if O is not None and ori_at is not None:
            t = np.arange(ORI_SUB) / ORI_SUB
            uf = np.concatenate([u[j] + chord[j] * t for j in range(len(chord))] + [u[-1:]])
            Of = np.vstack([ori_at(j, t) for j in range(len(chord))] + [np.asarray(O, float)[-1:]])
            e1, e2 = knot_derivatives(uf, Of)
            ori = quintic_hermite(uf, Of, e1, e2)
        elif both:
            ori = quintic_hermite(u, np.asarray(O, float), d1[:, 3:], d2[:, 3:])
        # arc-length table: Gauss–Legendre on sub-intervals of every span
        nsub = np.clip(np.ceil(chord / _SUB_MM).astype(int), _SUB, 512)
        span = np.repeat(np.arange(len(chord)), nsub)
        first = np.concatenate([[0], np.cumsum(nsub)[:-1]])
        frac = (np.arange(nsub.sum()) - first[span]) / nsub[span]
        ut = np.concatenate([u[span] + chord[span] * frac, [u[-1]]])
        a, b = ut[:-1], ut[1:]
        xq = (a[:, None] + b[:, None]) / 2 + (b - a)[:, None] / 2 * _GL_X[None, :]
        dpos = pos.derivative(1)
        speed = row_norm(bern(dpos, xq.ravel())).reshape(xq.shape)
        seg = (b - a) / 2 * (speed @ _GL_W)
        st = np.concatenate([[0.0], np.cumsum(seg)])
        sp_t = row_norm(bern(dpos, ut))
        if not np.all(sp_t > 1e-9 * max(float(u[-1]), 1.0)):
            # the spline stops dead where the path turns back on itself (Z up 2 mm, then down): its
            # arc length cannot be inverted there; a one-line refusal, not a traceback
            raise GcodeError(path, line_no, "the tool-tip path turns back on itself in this contour (a cusp); "
                                            "cncilc's path spline cannot follow it: end the contour there "
                                            "(a G04 dwell or a rapid) or round the turn")
        u_of_s = CubicHermiteSpline(st, ut, 1.0 / sp_t)
        s_knots = st[np.concatenate([first, [len(st) - 1]])]
        return cls(pos, ori, u, s_knots, u_of_s, float(st[-1]))

    def at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Tool tip (N, 3) mm and unit tool axis (N, 3) at arc lengths s (N,) mm."""
        u = ppoly(self.u_of_s, np.clip(s, 0.0, self.length))
        u = np.clip(u, 0.0, self.u_knots[-1])
        P = bern(self.pos, u)
        O = None
        if self.ori is not None:
            O = bern(self.ori, u)
            O = O / row_norm(O)[:, None]
        return P, O

    @property
    def knot_points(self) -> np.ndarray:
        """The tool tips (M, 3) mm at the knots: the programmed points the spline passes through."""
        return bern(self.pos, self.u_knots)

    def block_of(self, s: np.ndarray) -> np.ndarray:
        """Index (N,) of the span (block) that contains each arc length s."""
        return np.clip(np.searchsorted(self.s_knots, s, side="right") - 1, 0,
                       len(self.s_knots) - 2)

