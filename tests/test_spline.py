"""The quintic reference spline of [Z] §1.1.2: interpolation, C2 continuity, arc length."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import BPoly

from cnc_ilc.errors import GcodeError
from cnc_ilc.reference.spline import PathSpline, knot_derivatives


def _random_knots(rng, n=40):
    # a smooth random space curve, sampled at uneven chord steps
    t = np.linspace(0, 2 * np.pi, n) + rng.uniform(-0.3, 0.3, n) * 2 * np.pi / n
    a = rng.normal(0, 1, (3, 3))
    P = np.column_stack([np.cos(t), np.sin(t), np.cos(2 * t)]) @ a * 20
    O = np.column_stack([0.2 * np.cos(t), 0.2 * np.sin(t), np.ones(n)])
    return P, O / np.linalg.norm(O, axis=1)[:, None]


def test_cubic_fit_is_exact_on_cubics():
    # [Z] eq 1: the 4-knot cubic reproduces any cubic exactly
    u = np.cumsum(np.r_[0, np.random.default_rng(0).uniform(0.5, 2, 9)])
    Y = np.column_stack([1 + 2 * u - u**2 + 0.3 * u**3, -u**3])
    d1, d2 = knot_derivatives(u, Y)
    np.testing.assert_allclose(d1, np.column_stack([2 - 2 * u + 0.9 * u**2, -3 * u**2]),
                               rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(d2, np.column_stack([-2 + 1.8 * u, -6 * u]), rtol=1e-9, atol=1e-8)


@pytest.mark.parametrize("seed", range(5))
def test_interpolates_and_is_c2(seed):
    P, O = _random_knots(np.random.default_rng(seed))
    sp = PathSpline.through(P, O)
    u = sp.u_knots
    np.testing.assert_allclose(sp.pos(u), P, atol=1e-9)
    np.testing.assert_allclose(sp.ori(u), O, atol=1e-9)
    # value, 1st and 2nd derivative from the left span (its end) and from the
    # right span (its start) agree at every inner knot, for position and axis
    for poly in (sp.pos, sp.ori):
        assert poly.c.shape[0] == 6  # quintic spans, [Z] eq 2
        xs = poly.x
        for d in range(3):
            g = poly.derivative(d) if d else poly
            right = g(xs[1:-1])                      # BPoly picks the span starting there
            left = np.array([BPoly(g.c[:, i:i + 1], xs[i:i + 2])(xs[i + 1])
                             for i in range(len(xs) - 2)])
            np.testing.assert_allclose(left, right, rtol=1e-9, atol=1e-9)


def test_quintic_hermite_is_scipys_from_derivatives():
    from cnc_ilc.reference.spline import quintic_hermite

    rng = np.random.default_rng(3)
    u = np.cumsum(np.r_[0, rng.uniform(0.1, 2, 12)])
    y, d1, d2 = (rng.normal(size=(13, 3)) for _ in range(3))
    ours = quintic_hermite(u, y, d1, d2)
    ref = BPoly.from_derivatives(u, np.stack([y, d1, d2], axis=1))
    x = np.linspace(u[0], u[-1], 997)
    for d in range(3):
        np.testing.assert_allclose(ours.derivative(d)(x) if d else ours(x),
                                   ref.derivative(d)(x) if d else ref(x), rtol=1e-10, atol=1e-10)


def test_straight_line_exact_length():
    P = np.outer(np.r_[0, 0.3, 1.7, 2.0, 4.5, 7.0], [3.0, -4.0, 12.0])  # |dir| = 13
    sp = PathSpline.through(P)
    assert sp.length == pytest.approx(7.0 * 13.0, rel=1e-12)
    Ps, _ = sp.at(np.linspace(0, sp.length, 50))
    np.testing.assert_allclose(np.linalg.norm(np.diff(Ps, axis=0), axis=1), sp.length / 49,
                               rtol=1e-9)


def test_circle_exact_length():
    R = 40.0
    t = np.linspace(0, 2 * np.pi, 721)
    P = np.column_stack([R * np.cos(t), R * np.sin(t), np.zeros_like(t)])
    sp = PathSpline.through(P)
    assert sp.length == pytest.approx(2 * np.pi * R, rel=1e-6)


@pytest.mark.parametrize("seed", range(3))
def test_arc_length_parameter_is_accurate(seed):
    P, O = _random_knots(np.random.default_rng(seed + 10), 60)
    sp = PathSpline.through(P, O)
    # independent arc length: dense composite Simpson over the chord parameter
    u = np.linspace(0, sp.u_knots[-1], 400_001)
    speed = np.linalg.norm(sp.pos.derivative(1)(u), axis=1)
    h = u[1] - u[0]
    s_true = np.concatenate([[0.0], np.cumsum((speed[1:] + speed[:-1]) / 2 * h)])
    assert sp.length == pytest.approx(s_true[-1], rel=1e-6)
    # the map s -> u hits the right place: relative error of s below 1e-6
    probe = np.linspace(0, s_true[-1], 997)
    u_true = np.interp(probe, s_true, u)
    s_back = np.interp(sp.u_of_s(probe), u, s_true)
    assert np.abs(s_back - probe).max() / sp.length < 1e-6
    _, Os = sp.at(probe)
    np.testing.assert_allclose(np.linalg.norm(Os, axis=1), 1.0, atol=1e-12)
    assert np.abs(sp.u_of_s(probe) - u_true).max() < 1e-6 * sp.length


def test_rejects_repeated_knots():
    with pytest.raises(GcodeError):
        PathSpline.through(np.array([[0, 0, 0], [1, 0, 0], [1, 0, 0.0]]))


@pytest.mark.parametrize("seed", [0, 1])
def test_compiled_bernstein_matches_scipy_in_any_query_order(seed):
    # sorted queries walk from span to span, unsorted ones bisect: the same bits either way
    from cnc_ilc.reference.spline import bern

    rng = np.random.default_rng(seed)
    x = np.concatenate([[0.0], np.cumsum(rng.uniform(0.1, 1.0, 40))])
    poly = BPoly(rng.normal(size=(6, 40, 3)), x)
    srt = np.sort(np.concatenate([rng.uniform(-0.5, x[-1] + 0.5, 5000), x]))   # and on the breaks
    a = bern(poly, srt)
    np.testing.assert_allclose(a, poly(srt), rtol=1e-12, atol=1e-9)
    perm = rng.permutation(len(srt))
    assert np.array_equal(bern(poly, srt[perm]), a[perm])


@pytest.mark.parametrize("seed", range(3))
def test_the_tip_and_axis_solved_together_are_each_solved_alone(seed):
    # PathSpline.through solves the tip's and the axis's knot derivatives as six columns of one
    # system per stencil; each column is the three-column solve's (LAPACK's rounding aside)
    P, O = _random_knots(np.random.default_rng(seed))
    u = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    d1, d2 = knot_derivatives(u, np.hstack([P, O]))
    for cols, Y in ((slice(0, 3), P), (slice(3, 6), O)):
        e1, e2 = knot_derivatives(u, Y)
        np.testing.assert_allclose(d1[:, cols], e1, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(d2[:, cols], e2, rtol=1e-13, atol=1e-12)
