"""Contour-error estimation: [Z] worked example, brute force, the Fig. 3 branch, orientation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cnc_ilc.contour.estimate import estimate, exact_error_span, exact_error_to_spline, tangent_error
from cnc_ilc.reference.spline import PathSpline

# [Z] eq 8: plane quintic span, power basis A..F (highest power first)
Z_COEF = np.array([[-0.0040146, 0.031059], [-0.0027863, -0.10998], [0.00740748, 0.152731],
                   [0.05596339, 0.146529], [0.87860363, -0.57768], [1.32, -8.16]])
Z_D = np.array([1.938, -8.454])
Z_Q = np.array([1.831, -8.370])


def test_zhao_worked_example():
    # [Z] eq 10 prints 0.0468 and eq 11 0.0517; from the printed (rounded)
    # coefficients they recompute to 0.0472 and 0.0512 (seed-notes §2)
    eps, _ = exact_error_span(Z_COEF, Z_Q, 0.0268, 1.0370)
    e = tangent_error(Z_COEF, Z_D, Z_Q, 0.0268, 1.0370)
    assert eps == pytest.approx(0.0472, abs=1e-3)
    assert e == pytest.approx(0.0512, abs=1e-3)
    assert abs(eps - 0.0468) < 1e-3
    assert abs(e - 0.0517) < 1e-3
    assert e > eps      # the tangent line overestimates here, as [Z] says


def test_exact_error_to_spline_vs_dense_sampling():
    rng = np.random.default_rng(5)
    t = np.linspace(0, 2 * np.pi, 80)
    P = np.column_stack([30 * np.cos(t), 20 * np.sin(t), 5 * np.sin(3 * t)])
    sp = PathSpline.through(P)
    dense, _ = sp.at(np.linspace(0, sp.length, 400_001))
    Q = sp.at(rng.uniform(0, sp.length, 40))[0] + rng.normal(0, 0.05, (40, 3))
    got = exact_error_to_spline(sp, Q)
    brute = np.array([np.min(np.linalg.norm(dense - q, axis=1)) for q in Q])
    np.testing.assert_allclose(got, brute, atol=2e-6)
    assert np.all(got <= brute + 1e-12)


def _seg_dist(p, A, B):
    """Exact distance from p to each segment A[i]–B[i]."""
    u = B - A
    L2 = np.einsum("ij,ij->i", u, u)
    t = np.clip(np.einsum("ij,ij->i", p - A, u) / np.where(L2 > 0, L2, 1), 0, 1)
    return np.linalg.norm(A + t[:, None] * u - p, axis=1)


def _random_case(seed, n=3000):
    """A random smooth space curve (a wobbly helix: curvature bounded, no hairpins),
    and an actual path that lags it by 0–3 samples with a smooth 20 µm-scale wobble."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0, 1, n)
    turns = rng.uniform(0.5, 2.0)
    kr, kz = rng.integers(1, 5, 2)
    ar, az = rng.uniform(0, 8), rng.uniform(0, 15)
    ph = rng.uniform(0, 2 * np.pi, 2)

    def curve(x):
        R = 30 + ar * np.sin(2 * np.pi * kr * x + ph[0])
        a = 2 * np.pi * turns * x
        return np.column_stack([R * np.cos(a), R * np.sin(a), az * np.sin(2 * np.pi * kz * x + ph[1])])

    Pd = curve(s)
    lag = rng.uniform(0, 3) / n
    wob = rng.normal(0, 1, 3)
    Pa = curve(np.clip(s - lag, 0, 1)) + 0.02 * np.outer(np.sin(7 * np.pi * s), wob)
    return Pd, Pa


@pytest.mark.parametrize("seed", range(8))
def test_estimator_matches_brute_force(seed):
    Pd, Pa = _random_case(seed)
    O = np.tile([0.0, 0.0, 1.0], (len(Pd), 1))
    err = estimate(Pd, O, Pa, O)
    sa = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(Pa, axis=0), axis=1))])
    brute = np.empty(len(Pd))
    for k in range(len(Pd)):
        sel = np.nonzero(np.abs(sa[:-1] - sa[k]) <= 2.0)[0]
        brute[k] = _seg_dist(Pd[k], Pa[sel], Pa[sel + 1]).min()
    tol = np.maximum(0.01 * brute, 1e-6)
    assert np.all(np.abs(err.eps_p - brute) <= tol)


def test_adaptive_window_avoids_the_wrong_branch():
    # [L] Fig. 3: a hairpin. The actual outgoing leg runs 40 µm off the
    # desired one; the returning leg passes only 20 µm from it.
    n = 2001
    x = np.linspace(0, 10, n)
    Pd = np.column_stack([x, np.zeros(n), np.zeros(n)])
    out = np.column_stack([x - 0.02, np.full(n, -0.040), np.zeros(n)])       # lags 0.02 mm
    back = np.column_stack([x[::-1], np.full(n, 0.020), np.zeros(n)])
    Pa = np.vstack([out, back])
    O = np.tile([0.0, 0.0, 1.0], (len(Pa), 1))
    adaptive = estimate(Pd, O[:n], Pa, O)
    fixed = estimate(Pd, O[:n], Pa, O, window_mm=1e9, fixed_window=len(Pa))
    mid = slice(200, 1800)
    np.testing.assert_allclose(adaptive.eps_p[mid], 0.040, atol=1e-9)
    assert np.all(fixed.eps_p[mid] < 0.0201)        # the fixed window took the other leg


def test_known_rotation_of_the_tool_axis():
    rng = np.random.default_rng(7)
    n = 500
    t = np.linspace(0, 1, n)
    P = np.column_stack([40 * np.cos(t), 40 * np.sin(t), np.zeros(n)])
    Od = np.column_stack([0.3 * np.cos(t), 0.1 * np.ones(n), np.ones(n)])
    Od /= np.linalg.norm(Od, axis=1)[:, None]
    delta = 2.5e-4
    axis = np.cross(Od, rng.normal(size=3))
    axis /= np.linalg.norm(axis, axis=1)[:, None]
    Oa = Rotation.from_rotvec(axis * delta).apply(Od)
    err = estimate(P, Od, P, Oa)
    np.testing.assert_allclose(err.eps_o, delta, rtol=1e-6)
    np.testing.assert_allclose(err.eps_p, 0.0, atol=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_dense_estimator_is_the_exact_window_minimum(seed):
    """At 2 µm spacing (a ±2 mm window of 2000 segments, most skipped by the bounding spheres), ε_p is
    the exact distance to the window's polyline; the small loops bring the path back near itself."""
    rng = np.random.default_rng(seed)
    n = 6000
    s = np.arange(n) * 0.002                                   # mm of arc, 2 µm apart
    r = rng.uniform(0.2, 0.4)                                  # loops of 1.3–2.5 mm: within the window
    a = s / r
    Pd = np.column_stack([r * np.cos(a) + 0.05 * s, r * np.sin(a), 0.01 * np.sin(3 * a)])
    a2 = (s - rng.uniform(0, 0.01)) / r
    Pa = np.column_stack([r * np.cos(a2) + 0.05 * s, r * np.sin(a2), 0.01 * np.sin(3 * a2)])
    Pa += 1e-4 * rng.standard_normal(Pa.shape)
    O = np.tile([0.0, 0.0, 1.0], (n, 1))
    err = estimate(Pd, O, Pa, O)
    sa = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(Pa, axis=0), axis=1))])
    brute = np.empty(n)
    for k in range(n):
        lo = min(np.searchsorted(sa, sa[k] - 2.0), k)
        hi = max(np.searchsorted(sa, sa[k] + 2.0, side="right") - 1, k)
        sel = np.arange(lo, max(hi, lo + 1))
        sel = sel[sel < n - 1]
        brute[k] = _seg_dist(Pd[k], Pa[sel], Pa[sel + 1]).min()
    np.testing.assert_allclose(err.eps_p, brute, rtol=1e-9, atol=1e-12)
