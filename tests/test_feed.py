"""The jerk-limited feed profile: it never exceeds F, the acceleration or the jerk limit."""

from __future__ import annotations

import numpy as np
import pytest

from cnc_ilc.gcode import parse_text, read_program
from cnc_ilc.reference.feed import build_reference

from .conftest import SAMPLES


def _check_profile(ref_c, F, cfg):
    Ts = cfg.feed.servo_period
    s = ref_c.s
    v = np.diff(s) / Ts
    a = np.diff(s, 2) / Ts**2
    j = np.diff(s, 3) / Ts**3
    A, J = ref_c.plan.A, ref_c.plan.J
    assert s[0] == 0.0
    assert s[-1] == pytest.approx(ref_c.spline.length, abs=1e-12)
    assert np.all(v >= -1e-12)
    assert v.max() <= F * (1 + 1e-9)
    assert np.abs(a).max() <= A * (1 + 1e-6)
    assert np.abs(j).max() <= J * (1 + 1e-6)
    # at rest at both ends: the first and last steps are at most what the
    # jerk limit allows in one servo period from rest
    assert v[0] <= J * Ts**2
    assert v[-1] <= J * Ts**2
    # every axis within its velocity and acceleration limit (finite differences)
    vq = np.abs(np.diff(ref_c.q, axis=0)).max(axis=0) / Ts
    aq = np.abs(np.diff(ref_c.q, 2, axis=0)).max(axis=0) / Ts**2
    for k, ax in enumerate(cfg.axes):
        assert vq[k] <= ax.vmax * 1.001, ax.name
        assert aq[k] <= ax.amax * 1.001, ax.name


@pytest.mark.parametrize(("name", "F"), [("saddle", 1000), ("butterfly", 1500)])
def test_samples_profile_within_limits(cfg, machine, name, F):
    prog = read_program(SAMPLES / f"{name}.nc", cfg.kinematics.axes)
    ref = build_reference(prog, cfg, machine)
    assert len(ref.contours) == 1
    c = ref.contours[0]
    _check_profile(c, F / 60.0, cfg)
    # the programmed feed is reached on the saddle (nothing else limits it there)
    if name == "saddle":
        assert (np.diff(c.s) / cfg.feed.servo_period).max() > 0.99 * F / 60


def test_sharp_corner_slows_down(cfg, machine):
    # a right-angle corner at 6000 mm/min: the reference stops there (issue 21), within every limit
    lines = ["G21 G90 G94", "G0 X0 Y0 Z0 B20 C0", "G1 X20 F6000"]
    lines += [f"X20 Y{y:g}" for y in (0.2, 0.5, 1, 20)]
    prog = parse_text("\n".join(lines) + "\nM30\n", "corner.nc", cfg.kinematics.axes)
    ref = build_reference(prog, cfg, machine)
    c = ref.contours[0]
    _check_profile(c, 100.0, cfg)


def test_inverse_time_blocks_take_their_time(cfg, machine):
    # G93: each block takes 60/F s; the knots are reached at those times
    text = "\n".join([
        "G21 G90 G94", "G0 X0 Y0 Z0 B20 C0", "G93",
        "G1 X1 F120", "X3 F60", "X4 F60", "X6 F30", "G94", "M30"]) + "\n"
    prog = parse_text(text, "g93.nc", cfg.kinematics.axes)
    ref = build_reference(prog, cfg, machine)
    c = ref.contours[0]
    T = np.cumsum([0, 0.5, 1.0, 1.0, 2.0])
    t_at_knots = np.interp(c.spline.s_knots, c.s, c.t)
    np.testing.assert_allclose(t_at_knots[1:-1], T[1:-1], atol=cfg.feed.servo_period)
    assert c.duration == pytest.approx(4.5, abs=cfg.feed.servo_period)
    assert not ref.warnings


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("win", [5, 21, 29])
def test_shared_edge_fit_is_savgol_filter(seed, win):
    from scipy.signal import savgol_filter

    from cnc_ilc.reference.feed import _sg_derivs

    rng = np.random.default_rng(seed)
    q = np.cumsum(rng.normal(size=(int(rng.integers(win, 800)), 5)), axis=0)
    h = float(rng.uniform(0.01, 0.05))
    got = _sg_derivs(q, win, h)
    half = win // 2
    for k in range(3):
        ref = savgol_filter(q, win, 3, deriv=k + 1, delta=h, axis=0, mode="interp")
        # the edges: the same fit, bit for bit; inside, the unit-step kernel over h**k (last bits)
        assert np.array_equal(got[k][:half], ref[:half]), k
        assert np.array_equal(got[k][-half:], ref[-half:]), k
        np.testing.assert_allclose(got[k], ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize("seed", [0, 1])
def test_row_reductions_are_numpys_bit_for_bit(seed):
    from cnc_ilc.rows import row_min, row_norm

    rng = np.random.default_rng(seed)
    for d in (3, 5):
        x = rng.normal(size=(5000, d)) * np.exp(5 * rng.normal(size=(5000, d)))
        assert np.array_equal(row_norm(x), np.linalg.norm(x, axis=1))
        x[7, d - 1] = np.nan
        x[9, 0] = -np.inf
        assert np.array_equal(row_min(x), np.min(x, axis=1), equal_nan=True)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_ppoly_is_scipys_bit_for_bit(seed):
    from scipy.interpolate import CubicHermiteSpline

    from cnc_ilc.reference.spline import ppoly

    rng = np.random.default_rng(seed)
    x = np.concatenate([[0.0], np.cumsum(rng.uniform(0.01, 1.0, 400))])
    f = CubicHermiteSpline(x, np.cumsum(rng.uniform(0.0, 1.0, 401)), rng.uniform(0.5, 2.0, 401))
    for xq in (np.sort(rng.uniform(0.0, x[-1], 3000)), rng.uniform(0.0, x[-1], 3000), x):
        assert np.array_equal(ppoly(f, xq), f(xq))


@pytest.mark.parametrize("seed", [0, 1])
def test_difference_peaks_are_numpys_where_bit_for_bit(seed):
    from cnc_ilc.reference.feed import _keep_difference_peaks

    rng = np.random.default_rng(seed)
    q = np.cumsum(rng.normal(size=(700, 5)), axis=0)
    d1 = rng.normal(size=(700, 5)) * 2.0
    g = np.gradient(q, 0.03, axis=0)
    want = np.where(np.abs(d1) >= np.abs(g), d1, g)
    _keep_difference_peaks(d1, q, 0.03)
    assert np.array_equal(d1, want)
