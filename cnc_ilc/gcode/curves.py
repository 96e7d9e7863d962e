"""The curves of G02/G03 arcs and G05 cubic splines, sampled finely enough that cncilc's quintic
reference spline through the samples is the curve itself (to about a nanometre).

Arcs follow LinuxCNC's rules (``interp_arc.cc``): the centre by I J K offsets (incremental from the
start under G91.1, absolute under G90.1) or by R (positive: the arc of at most 180°, negative: the
longer one); start = end is a full circle; P turns adds P − 1 full turns; the axis normal to the
plane and every other axis move linearly with the angle (a helix). An end radius that differs
from the start radius by more than LinuxCNC's tolerance (0.005 mm; 0.0005 in under G20) is an
error; a smaller difference becomes a spiral, the radius moving linearly with the angle, as there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: sagitta of the chords between arc samples, mm: the quintic spline through samples this close
#: follows the arc to well under a nanometre
ARC_SAGITTA_MM = 5e-4
#: fewest samples per arc, and per full turn at most this angle between samples
ARC_MIN_SPANS = 4
ARC_MAX_STEP_RAD = math.radians(5.0)
#: most samples per arc (a 10 m radius would otherwise ask for millions)
ARC_MAX_SPANS = 20_000
#: G05 samples per mm of control polygon: the quintic through them is within ~10 nm of the cubic,
#: and within 0.05 µm at a join of two G05s (where the cubic's curvature jumps and the C2 spline cannot)
G5_STEP_MM = 0.1
#: LinuxCNC's TOLERANCE_MM / TOLERANCE_INCH: start and end radii may differ by this, mm
RADIUS_TOL_MM = 0.005
RADIUS_TOL_INCH_MM = 0.0005 * 25.4

#: plane -> (first axis, second axis, normal axis); (first, second, normal) is right-handed, so
#: that G03 turns counter-clockwise seen from the normal's positive side
PLANES = {"G17": ("X", "Y", "Z"), "G18": ("Z", "X", "Y"), "G19": ("Y", "Z", "X")}
#: the centre-offset word of each axis
OFFSET_WORD = {"X": "I", "Y": "J", "Z": "K"}


class ArcError(ValueError):
    """An arc that cannot be drawn (the reader adds the file and line)."""


@dataclass(frozen=True)
class ArcSpec:
    """One G02/G03 block, in mm inside the plane.

    ``start``, ``end`` : (2,) in-plane coordinates (first, second axis), mm.
    ``center`` : (2,) or None; ``radius`` : R word (mm, signed) or None.
    ``cw`` : G02; ``turns`` : P (≥ 1).
    """

    start: tuple[float, float]
    end: tuple[float, float]
    center: tuple[float, float] | None
    radius: float | None
    cw: bool
    turns: int = 1
    tol_mm: float = RADIUS_TOL_MM


def _center_from_radius(a: ArcSpec) -> np.ndarray:
    s, e = np.array(a.start), np.array(a.end)
    d = e - s
    chord = float(np.hypot(*d))
    r = abs(a.radius)
    if chord < 1e-12:
        raise ArcError("an R-format arc cannot be a full circle (start = end); give I J K")
    half = chord / 2.0
    if r < half - a.tol_mm:
        raise ArcError(f"arc radius R{a.radius:g} mm is less than half the chord ({half:.4f} mm)")
    h = math.sqrt(max(r * r - half * half, 0.0))
    left = np.array([-d[1], d[0]]) / chord           # left of the chord direction
    # the short arc (R > 0) turns about a centre on its inside: left for G03, right for G02
    side = 1.0 if (a.radius > 0) != a.cw else -1.0
    return (s + e) / 2.0 + side * h * left


def arc_angles(a: ArcSpec) -> tuple[np.ndarray, float, float, float, float]:
    """Centre (2,), start angle, signed sweep (rad; negative for G02), start and end radius (mm)."""
    c = np.array(a.center, float) if a.center is not None else _center_from_radius(a)
    s, e = np.array(a.start) - c, np.array(a.end) - c
    r0, r1 = float(np.hypot(*s)), float(np.hypot(*e))
    if r0 < 1e-9 or r1 < 1e-9:
        raise ArcError("arc of zero radius (the centre is at its start or end)")
    if abs(r1 - r0) > a.tol_mm:
        raise ArcError(f"radius to end of arc differs from radius to start: start radius {r0:.4f} mm, "
                       f"end radius {r1:.4f} mm (tolerance {a.tol_mm:g} mm)")
    t0 = math.atan2(s[1], s[0])
    t1 = math.atan2(e[1], e[0])
    if a.cw:
        sweep = -((t0 - t1) % (2 * math.pi))
        if sweep == 0.0:
            sweep = -2 * math.pi
        sweep -= 2 * math.pi * (a.turns - 1)
    else:
        sweep = (t1 - t0) % (2 * math.pi)
        if sweep == 0.0:
            sweep = 2 * math.pi
        sweep += 2 * math.pi * (a.turns - 1)
    return c, t0, sweep, r0, r1


def arc_points(a: ArcSpec) -> tuple[np.ndarray, np.ndarray]:
    """In-plane samples (N, 2) of the arc after its start (the last is the end, exactly) and the
    fraction (N,) of the sweep at each, for the axes that move linearly along it."""
    c, t0, sweep, r0, r1 = arc_angles(a)
    r = max(r0, r1)
    step = 2.0 * math.acos(max(1.0 - ARC_SAGITTA_MM / r, -1.0)) if r > ARC_SAGITTA_MM else math.pi / 2
    step = min(step, ARC_MAX_STEP_RAD)
    n = int(min(max(math.ceil(abs(sweep) / step), ARC_MIN_SPANS), ARC_MAX_SPANS))
    # graded at both ends (1/8, 1/4, 1/2 of a step): where the arc meets a line its curvature jumps,
    # which the C2 reference spline can only smooth over about a knot spacing
    grade = np.array([0.125, 0.25, 0.5]) / n
    f = np.unique(np.concatenate([grade, np.arange(1, n + 1) / n, 1.0 - grade]))
    th = t0 + sweep * f
    rr = r0 + (r1 - r0) * f
    pts = c + rr[:, None] * np.column_stack([np.cos(th), np.sin(th)])
    pts[-1] = a.end
    return pts, f


def helix_rows(start, end, i0: int, i1: int, spec: ArcSpec) -> tuple[tuple[float, float], np.ndarray]:
    """An arc as a move of every axis: its centre (first, second in-plane coordinate, mm) and the
    sampled points (N, n) after ``start`` (n,) up to ``end`` (n,) (the last row is ``end``, exactly),
    the plane's axes ``i0``, ``i1`` on the arc and every other axis linear in the angle (a helix).

    Raises
    ------
    ArcError
        As :func:`arc_angles`."""
    pts, frac = arc_points(spec)
    c2 = arc_angles(spec)[0]
    s, e = np.asarray(start, float), np.asarray(end, float)
    rows = s + frac[:, None] * (e - s)
    rows[:, i0], rows[:, i1] = pts[:, 0], pts[:, 1]
    rows[-1] = e
    return (float(c2[0]), float(c2[1])), rows


def _graded(u: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Parameters u (sorted, in (0, 1]) with samples added at 1/8, 1/4 and 1/2 of the local step on
    both sides of each parameter in ``at``: where the curve's curvature may jump (a join of two
    curves, a knot of a quadratic NURBS), which the C2 reference spline smooths over a knot spacing."""
    full = np.concatenate([[0.0], u])
    extra = []
    for a in at:
        i = int(np.clip(np.searchsorted(full, a), 1, len(full) - 1))
        h = full[i] - full[i - 1]
        extra.extend(a + f * h for f in (-0.5, -0.25, -0.125, 0.125, 0.25, 0.5))
    extra = [e for e in extra if 0.0 < e < 1.0]
    return np.unique(np.concatenate([u, extra]))


def cubic_points(p0, p1, p2, p3, n: int) -> np.ndarray:
    """Samples of the cubic Bézier p0..p3 (in-plane, mm), about n of them after u = 0, graded at
    both ends (G05: where one G05 meets the next, the curvature jumps)."""
    u = _graded(np.arange(1, n + 1) / n, (0.0, 1.0))[:, None]
    p0, p1, p2, p3 = (np.asarray(p, float) for p in (p0, p1, p2, p3))
    return ((1 - u) ** 3 * p0 + 3 * (1 - u) ** 2 * u * p1 + 3 * (1 - u) * u**2 * p2 + u**3 * p3)


def cubic_spans(p0, p1, p2, p3) -> int:
    """Samples for a G05 cubic: one per ``G5_STEP_MM`` of its control polygon (at least 8)."""
    poly = sum(math.dist(a, b) for a, b in ((p0, p1), (p1, p2), (p2, p3)))
    return int(min(max(math.ceil(poly / G5_STEP_MM), 8), ARC_MAX_SPANS))


def nurbs_points(ctrl: np.ndarray, weights: np.ndarray, order: int) -> np.ndarray:
    """Samples (N, 2) after the start of LinuxCNC's G05.2 NURBS (clamped uniform knots, the given
    order = degree + 1), spaced about ``G5_STEP_MM`` along the curve; the last is the last control
    point."""
    from scipy.interpolate import BSpline

    ctrl = np.asarray(ctrl, float)
    w = np.asarray(weights, float)
    n, k = len(ctrl), order - 1
    inner = np.arange(1, n - k) / (n - k)
    t = np.concatenate([np.zeros(k + 1), inner, np.ones(k + 1)])
    curve = BSpline(t, np.column_stack([ctrl * w[:, None], w]), k)

    def at(u):
        h = curve(u)
        return h[:, :2] / h[:, 2:]

    poly = float(np.sum(np.linalg.norm(np.diff(ctrl, axis=0), axis=1)))
    m = int(min(max(math.ceil(poly / G5_STEP_MM), 8), ARC_MAX_SPANS))
    u = np.linspace(0.0, 1.0, 8 * m + 1)
    p = at(u)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    us = np.interp(np.linspace(0.0, s[-1], m + 1)[1:], s, u)       # about even steps along the curve
    us = _graded(us, np.concatenate([[0.0, 1.0], inner if k < 3 else []]))   # C1 knots of a quadratic
    out = at(us)
    out[-1] = ctrl[-1]
    return out
