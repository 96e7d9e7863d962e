"""Corners (issue 21): where the reference stops or blends, against analytic figures, and a seeded
property test over random polylines."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cnc_ilc.cli import main
from cnc_ilc.config import load_config
from cnc_ilc.gcode import parse_text, read_program
from cnc_ilc.machine.kinematics import Machine
from cnc_ilc.reference.corners import PATH_STOP, corner_path, corner_plan, effective_tolerance, turn_deg
from cnc_ilc.reference.feed import build_reference
from cnc_ilc.reference.path import BLEND_DEV, BlendedPath, CornerBlend, blend_reach
from cnc_ilc.run.report import path_deviation

from .conftest import CONFIGS, SAMPLES
from .conftest import ok as _ok

SQUARE = "G21 G90 G94{mode}\nG0 X0 Y0 Z0\nG1 X10 Y0 F1000\nX10 Y10\nX0 Y10\nX0 Y0\nM2\n"


@pytest.fixture(scope="module")
def mill():
    cfg = load_config(CONFIGS / "micromill.yaml")
    return cfg, Machine(cfg.kinematics)


def _ref(text, cfg, machine, name="t.nc"):
    prog = parse_text(text, name, cfg.kinematics.axes)
    return prog, build_reference(prog, cfg, machine, check=False)


def _inspect(runner, tmp_path, text, config="micromill.yaml"):
    p = tmp_path / "p.nc"
    p.write_text(text)
    res = _ok(runner.invoke(main, ["inspect", str(p), "-c", str(CONFIGS / config), "--json"]))
    return json.loads(res.stdout)


def _line_distance(X, a, b):
    d = b - a
    t = np.clip((X - a) @ d / (d @ d), 0.0, 1.0)
    return np.linalg.norm(X - (a + t[:, None] * d), axis=1)


# --------------------------------------------------------------------------- the square
@pytest.mark.parametrize("mode", [" G61", " G61.1"])
def test_the_square_under_exact_stop_is_its_four_sides(runner, tmp_path, mode):
    """G61 / G61.1: 40.000 ± 0.001 mm, X and Y in [0, 10] ± 0.001 mm, on the sides, no warning."""
    d = _inspect(runner, tmp_path, SQUARE.format(mode=mode))
    assert d["tip_path_length_mm"] == pytest.approx(40.0, abs=1e-3)
    for ax in ("X", "Y"):
        assert -1e-3 <= d["axis_min"][ax] <= d["axis_max"][ax] <= 10.0 + 1e-3
    assert d["reference_deviation_mm"] <= 1e-9
    assert d["warnings"] == []


def test_the_reference_stops_at_each_corner_under_g61(mill):
    """At each corner the reference is at the corner, at rest: one servo period's step is at most
    what the jerk limit allows from rest."""
    cfg, machine = mill
    _, ref = _ref(SQUARE.format(mode=" G61"), cfg, machine)
    c = ref.contours[0]
    Ts = cfg.feed.servo_period
    for corner in np.array([[10.0, 0, 0], [10, 10, 0], [0, 10, 0]]):
        i = int(np.argmin(np.linalg.norm(c.P - corner, axis=1)))
        assert np.linalg.norm(c.P[i] - corner) < 1e-9
        v = np.linalg.norm(np.diff(c.P[max(i - 1, 0):i + 2], axis=0), axis=1) / Ts
        assert v.max() <= c.plan.J * Ts ** 2 * 1.001


@pytest.mark.parametrize("mode", [" G64 P0.01", ""])
def test_the_square_blended_within_p_is_shorter_and_within_p(runner, tmp_path, mode):
    """G64 P0.01, and a program that sets no mode (as G64 P‹feed.path_tolerance_mm› = 0.01): the
    deviation is at most 0.01 mm, the path at most 40 mm, and the axes within their limits."""
    d = _inspect(runner, tmp_path, SQUARE.format(mode=mode))
    assert d["reference_deviation_mm"] <= 0.01
    assert d["reference_deviation_mm"] > 0.009        # it blends: a stop would be 0
    assert d["tip_path_length_mm"] <= 40.0
    assert d["warnings"] == []


def test_no_mode_is_g64_with_the_configured_tolerance(mill):
    cfg, machine = mill
    a = _ref(SQUARE.format(mode=""), cfg, machine)[1].contours[0]
    b = _ref(SQUARE.format(mode=" G64 P0.01"), cfg, machine)[1].contours[0]
    np.testing.assert_array_equal(a.P, b.P)


# --------------------------------------------------------------------------- analytic corners
def _two_lines(turn_deg_, p_mm="0.01", feed=6000, length=10.0):
    t = np.radians(turn_deg_)
    end = np.array([length, 0.0, 0.0]) + length * np.array([np.cos(t), np.sin(t), 0.0])
    text = (f"G21 G90 G94 G64 P{p_mm}\nG0 X0 Y0 Z0\nG1 X{length:g} Y0 F{feed}\n"
            f"X{end[0]:.12f} Y{end[1]:.12f}\nM2\n")
    return text, np.array([length, 0.0, 0.0]), end


@pytest.mark.parametrize("turn", [90.0, 170.0])
def test_a_g64_blend_leaves_the_lines_by_exactly_p(turn):
    """A corner of two 10 mm lines turning by 90° and by 170° under G64 P0.01: the blend starts
    and ends on the lines at d = P / (23/96 · sin turn) from the corner (the quintic Bézier's
    midpoint is 23 d/96 (e1 + e2) from it), its midpoint is P from the lines, and nothing of the
    path is farther than P; the path is shorter than the lines by the corner it cuts."""
    t = np.radians(turn)
    corner = np.array([10.0, 0, 0])
    e1, e2 = np.array([-1.0, 0, 0]), np.array([np.cos(t), np.sin(t), 0.0])
    P = np.array([np.zeros(3), corner, corner + 10.0 * e2])
    cp = corner_plan(P, None, np.full(3, 0.01), 0.01)
    assert cp.breaks == [0, 1, 2]
    assert cp.stops == [False]
    path = corner_path(P, None, cp, "t.nc", 1)
    assert isinstance(path, BlendedPath)
    blend = path.segs[1]
    assert isinstance(blend, CornerBlend)
    d = 0.01 / (BLEND_DEV * np.sin(t))
    assert d == pytest.approx(blend_reach(0.01, t), rel=1e-12)
    np.testing.assert_allclose(blend.cp[0], corner + d * e1, atol=1e-9)
    np.testing.assert_allclose(blend.cp[-1], corner + d * e2, atol=1e-9)
    mid = blend.at(np.array([blend.length / 2]))[0]
    dist = min(_line_distance(mid, P[0], corner)[0], _line_distance(mid, corner, P[2])[0])
    assert dist == pytest.approx(0.01, rel=1e-6)
    X = path.at(np.linspace(0, path.length, 20001))[0]
    dev = np.minimum(_line_distance(X, P[0], corner), _line_distance(X, corner, P[2]))
    assert dev.max() <= 0.01 * (1 + 1e-9)
    assert 20.0 - 2 * d < path.length < 20.0
    assert path.length - (20.0 - 2 * d) == pytest.approx(blend.length, rel=1e-9)


def test_the_reference_passes_a_blended_corner_without_stopping(mill):
    """The 90° corner at F1000 on micromill: the reference moves through the blend's middle."""
    cfg, machine = mill
    _, ref = _ref("G21 G90 G94 G64 P0.01\nG0 X0 Y0 Z0\nG1 X10 Y0 F1000\nX10 Y10\nM2\n", cfg, machine)
    c = ref.contours[0]
    assert isinstance(c.spline, BlendedPath)
    s_mid = c.spline.s_knots[1]
    i = int(np.argmin(np.abs(c.s - s_mid)))
    v = (c.s[i + 1] - c.s[i - 1]) / (2 * cfg.feed.servo_period)
    assert v > 1.0                                          # mm/s: no stop


def test_a_large_p_is_held_to_linuxcncs_shares_of_the_lines(mill):
    """G64 P5 on two 10 mm lines at 90°: the tolerance is at most a quarter of either line
    (2.5 mm, tc.c tcFindBlendTolerance) and the blend reaches at most half of either (5 mm,
    BLEND_DIST_FRACTION); G64 without P is that quarter."""
    _cfg, _m = mill
    P = np.array([[0.0, 0, 0], [10, 0, 0], [10, 10, 0]])
    for code in (5.0, 0.0):
        cp = corner_plan(P, None, np.full(3, code), 0.01)
        assert cp.breaks == [0, 1, 2]
        assert cp.tol_mm == [2.5]
        assert cp.reach_mm == [pytest.approx(min(blend_reach(2.5, np.pi / 2), 5.0))]
    assert effective_tolerance(P, np.array([np.nan, 0.0, np.nan]), 0.01)[1] == 2.5


def test_g61_in_the_program_stops_only_where_it_is_in_effect(mill):
    """A corner takes the mode of the block that arrives at it."""
    cfg, machine = mill
    text = ("G21 G90 G94\nG0 X0 Y0 Z0\nG1 X10 Y0 F1000\nG61\nX10 Y10\nG64 P0.01\nX0 Y10\nX0 Y0\nM2\n")
    prog = parse_text(text, "m.nc", cfg.kinematics.axes)
    assert list(prog.path_tolerance_at([2, 4, 6, 7])) == [pytest.approx(np.nan, nan_ok=True), PATH_STOP, 0.01, 0.01]
    c = build_reference(prog, cfg, machine, check=False).contours[0]
    near = [float(np.min(np.linalg.norm(c.P - k, axis=1))) for k in ([10.0, 0, 0], [10, 10, 0], [0, 10, 0])]
    assert near[0] > 1e-3          # blended (no mode: the default tolerance)
    assert near[1] < 1e-9          # arrived at under G61: an exact stop
    assert near[2] > 1e-3          # G64 P0.01


def test_a_reversal_stops_and_turns_back(mill, runner, tmp_path):
    """Two moves that reverse (Z up 2, down 2): a stop at Z2, no traceback, the path 4 mm."""
    cfg, machine = mill
    _, ref = _ref("G21 G90 G94\nG0 X10 Y0 Z0\nG1 F1000 Z2\nG1 Z0\nM2\n", cfg, machine)
    c = ref.contours[0]
    assert c.spline.length == pytest.approx(4.0, abs=1e-9)
    assert c.P[:, 2].max() == pytest.approx(2.0, abs=1e-9)
    d = _inspect(runner, tmp_path, "G21 G90 G94\nG0 X10 Y0 Z0\nG1 F1000 Z2\nG1 Z0\nM2\n")
    assert d["reference_deviation_mm"] < 1e-9


def test_the_inch_p_is_read_in_inches(mill):
    cfg, _ = mill
    prog = parse_text("G20 G90 G94 G64 P0.001\nG0 X0 Y0 Z0\nG1 X1 F10\nM2\n", "i.nc", cfg.kinematics.axes)
    assert prog.path_modes == ((0, pytest.approx(0.0254)),)


def test_a_negative_p_is_a_one_line_error(runner, tmp_path):
    p = tmp_path / "n.nc"
    p.write_text("G21 G90 G94 G64 P-1\nG0 X0 Y0 Z0\nG1 X1 F10\nM2\n")
    res = runner.invoke(main, ["inspect", str(p), "-c", str(CONFIGS / "micromill.yaml")])
    assert res.exit_code == 2
    assert "n.nc:1" in res.output
    assert "must not be negative" in res.output
    assert "Traceback" not in res.output


# --------------------------------------------------------------------------- smooth paths
def test_smooth_curves_are_not_broken():
    """The saddle's and the butterfly's evenly spaced points turn gently: no break, the reference is
    the one spline through them (the saddle's length as before: 266.3668 mm)."""
    from cnc_ilc.reference.feed import _contour_path

    cfg = load_config(None)
    machine = Machine(cfg.kinematics)
    for name in ("saddle", "butterfly"):
        prog = read_program(SAMPLES / f"{name}.nc", cfg.kinematics.axes)
        ck, cp, _path = _contour_path(prog, 0, cfg, machine)
        assert cp.breaks == [0, len(ck.P) - 1]
    ref = build_reference(read_program(SAMPLES / "saddle.nc", cfg.kinematics.axes), cfg, machine)
    assert ref.tip_path_length_mm == pytest.approx(266.3668, abs=1e-4)


# --------------------------------------------------------------------------- property
def _random_polyline(rng):
    """3 to 8 points: lines of 0.3–15 mm, each turning by 0–20° or 20–175° (equally likely) about a
    random axis, in 3-D; feed 100–3000 mm/min."""
    n = int(rng.integers(2, 8))
    p, d = np.zeros(3), rng.normal(size=3)
    d /= np.linalg.norm(d)
    pts = [p.copy()]
    for _ in range(n):
        turn = np.radians(rng.choice([rng.uniform(0, 20), rng.uniform(20, 175)]))
        a = rng.normal(size=3)
        a -= (a @ d) * d
        a /= np.linalg.norm(a)
        d = np.cos(turn) * d + np.sin(turn) * a
        p = p + rng.uniform(0.3, 15.0) * d
        pts.append(p.copy())
    return np.array(pts) + 20.0, int(rng.integers(100, 3000))


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_polylines_stay_within_the_tolerance(mill, seed):
    """Seeded: 40 random polylines with random corners per seed; the reference never leaves the
    programmed path by more than the tolerance (0.01 mm), and never is longer than it."""
    cfg, machine = mill
    rng = np.random.default_rng(seed)
    for _ in range(40):
        pts, feed = _random_polyline(rng)
        text = "\n".join(["G21 G90 G94", "G0 X{:.4f} Y{:.4f} Z{:.4f}".format(*tuple(pts[0])), f"G1 F{feed}"]
                         + ["X{:.4f} Y{:.4f} Z{:.4f}".format(*tuple(q)) for q in pts[1:]] + ["M2"])
        prog, ref = _ref(text, cfg, machine)
        c = ref.contours[0]
        assert path_deviation(c, prog.coords, machine).mm <= cfg.feed.path_tolerance
        P = np.array([[float(w[1:]) for w in ln.split()] for ln in text.splitlines()[3:-1]])
        programmed = np.linalg.norm(np.diff(np.vstack([pts[:1], P]), axis=0), axis=1).sum()
        assert c.spline.length <= programmed + 1e-6


def test_turns_are_measured_in_degrees():
    P = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    np.testing.assert_allclose(turn_deg(P), [0, 90, 90, 0])


def test_feed_corners_spline_is_the_one_spline_through_every_point(mill):
    """``feed.corners: spline``: the reference before corners, the square's 44.56 mm from X −2.517 mm."""
    cfg = load_config(CONFIGS / "micromill.yaml", ["feed.corners=spline"])
    _, ref = _ref(SQUARE.format(mode=" G61"), cfg, Machine(cfg.kinematics))
    assert ref.tip_path_length_mm == pytest.approx(44.56, abs=0.01)
    assert ref.contours[0].P[:, 0].min() == pytest.approx(-2.517, abs=1e-3)


# --------------------------------------------------------------------------- learning at corners
def test_learning_on_the_blended_square_falls_every_iteration(mill, tmp_path):
    """The square with G64 blends (no mode): a learned program writes each blended corner as the
    programmed corner moved with its lines (the mean correction where the blend meets them), with
    no knot within the blend's reach, so the controller blends it again with the same tolerance.
    ε_p RMS falls at every iteration (measured 0.458, 0.365, 0.340, 0.330 µm: the blend's own shape
    cannot be commanded, only its corner)."""
    from cnc_ilc.ilc.compensate import compensate

    cfg, _ = mill
    p = tmp_path / "sq.nc"
    p.write_text(SQUARE.format(mode=""))
    res = compensate(str(p), cfg, iters=3, out_dir=tmp_path / "out")
    r = [it.metrics.eps_p_rms_um for it in res.iterations]
    assert len(r) == 4
    assert r[3] < r[2] < r[1] < r[0]
    # the learned program keeps the three corners and blends them as the original does
    learned = read_program(res.outputs[0], cfg.kinematics.axes)
    from cnc_ilc.reference.feed import _contour_path
    _ck, cp, _ = _contour_path(learned, 0, cfg, mill[1])
    assert sum(1 for s in cp.stops if not s) == 3


def test_learning_on_the_square_with_exact_stops_falls_every_iteration(mill, tmp_path):
    """G61: measured 0.302, 0.130, 0.076, 0.050 µm (silc)."""
    from cnc_ilc.ilc.compensate import compensate

    cfg, _ = mill
    p = tmp_path / "sq61.nc"
    p.write_text(SQUARE.format(mode=" G61"))
    res = compensate(str(p), cfg, iters=3, out_dir=tmp_path / "out")
    r = [it.metrics.eps_p_rms_um for it in res.iterations]
    assert r[3] < r[2] < r[1] < r[0]
    assert r[3] < 0.5 * r[0]


def test_the_model_law_keeps_the_stops_of_a_g61_square(mill, tmp_path):
    """model-silc's knots come 0.5 µm apart where the reference creeps into a stop; without a
    clearance around the stop corner the learned program's corners were hidden among them, not
    stopped, and its run rose to 7.6 µm. With it: measured 0.302, 0.026, 0.024, 0.026 µm, and every
    learned program stops at the three corners."""
    from cnc_ilc.ilc.compensate import compensate
    from cnc_ilc.reference.feed import _contour_path

    cfg, machine = mill
    p = tmp_path / "sq61.nc"
    p.write_text(SQUARE.format(mode=" G61"))
    res = compensate(str(p), cfg, method="model-silc", iters=2, out_dir=tmp_path / "out")
    r = [it.metrics.eps_p_rms_um for it in res.iterations]
    assert max(r[1:]) < 0.2 * r[0]
    for out in res.outputs:
        _ck, cp, _ = _contour_path(read_program(out, cfg.kinematics.axes), 0, cfg, machine)
        assert sum(cp.stops) == 3, out


POCKET = ("G21 G90 G94 G17\nG0 X3 Y0 Z0\nG1 X27 F{f}\nG3 X30 Y3 R3\nG1 Y15\nG3 X25 Y20 R5\nG1 X5\n"
          "G3 X0 Y15 R5\nG1 Y3\nG3 X3 Y0 R3\nM2\n")


@pytest.mark.parametrize("feed", [1000, 3000])
def test_a_pocket_with_tangent_arcs_keeps_its_limits_and_learns(runner, tmp_path, feed):
    """A 30 × 20 mm pocket with R3 and R5 arcs tangent to its sides: every axis within its
    acceleration limit, no saturated servo period, and ε_p RMS falls at every iteration."""
    from cnc_ilc.ilc.compensate import compensate

    d = _inspect(runner, tmp_path, POCKET.format(f=feed))
    assert d["warnings"] == []
    cfg = load_config(CONFIGS / "micromill.yaml")
    for ax in cfg.axes[:2]:
        assert d["peak_acceleration"][ax.name] <= ax.amax * (1 + 1e-6)
    p = tmp_path / "pocket.nc"
    p.write_text(POCKET.format(f=feed))
    res = compensate(str(p), cfg, iters=3, out_dir=tmp_path / "out")
    r = [it.metrics.eps_p_rms_um for it in res.iterations]
    assert r[3] < r[2] < r[1] < r[0]
    assert all(it.metrics["saturated_samples"] == 0 for it in res.iterations)


@pytest.mark.parametrize("method", ["silc", "model-silc"])
def test_learned_programs_of_a_smooth_curve_have_no_corners(tmp_path, method):
    """A learned program's knots (down to 0.5 µm apart for model-silc) wiggle at the µm scale near
    the start; its reference is still the one spline, as the original's (a stop there took the
    butterfly's model-silc from 0.234 to 0.278 µm at iteration 3)."""
    from cnc_ilc.ilc.compensate import compensate
    from cnc_ilc.reference.feed import _contour_path

    cfg = load_config(None)
    machine = Machine(cfg.kinematics)
    res = compensate(str(SAMPLES / "butterfly.nc"), cfg, method=method, iters=2, out_dir=tmp_path)
    for out in res.outputs:
        prog = read_program(out, cfg.kinematics.axes)
        ck, cp, _ = _contour_path(prog, 0, cfg, machine)
        assert cp.breaks == [0, len(ck.P) - 1], out


# --------------------------------------------------------------------------- real programs
#: every program of ../shared/gcode-wild and tests/programs, with the machine it is for
REAL = {"boat-xyzbc.ngc": ("xyzbc-trt.yaml", "tcp"), "mill3.ngc": ("micromill.yaml", None)}


def _programmed_length(prog, machine) -> float:
    """The feed moves' programmed length (mm): the polyline of their tool tips (arcs as sampled)."""
    from cnc_ilc.machine.kinematics import program_to_pose

    total = 0.0
    for k in range(len(prog.contours)):
        q = prog.contour_knot_data(k)[0]
        P = program_to_pose(prog, machine, q)[0]
        total += float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum())
    return total


def test_every_real_program_stays_within_its_tolerances():
    """boat-xyzbc.ngc (tcp, xyzbc-trt) and mill3.ngc: the reference within the tolerance in effect
    of the programmed path (0.01 mm; the boat measured 0.0099 mm and 0.099°, 46.42 mm and 9.04° on
    the one spline), and its feed path within 0.5 % of the programmed length (the boat 1925.82 mm;
    LinuxCNC 1926)."""
    from cnc_ilc.run.report import inspect_program

    from .conftest import wild

    found = ({p.name for p in wild("boat-xyzbc.ngc").parent.glob("*.ngc")}
             | {p.name for p in (SAMPLES.parent / "tests" / "programs").glob("*.ngc")})
    assert found == set(REAL), "map every program to its machine"
    for name, (config, coords) in REAL.items():
        path = wild(name) if name.startswith("boat") else SAMPLES.parent / "tests" / "programs" / name
        cfg = load_config(CONFIGS / config)
        machine = Machine(cfg.kinematics)
        prog = read_program(path, cfg.kinematics.axes, coords or cfg.coords)
        rep = inspect_program(prog, cfg)
        assert rep.reference_deviation_mm <= cfg.feed.path_tolerance, name
        assert np.radians(rep.reference_deviation_deg) <= cfg.feed.path_tolerance_o, name
        assert not [w for w in rep.warnings if "leaves the programmed" in w], name
        programmed = _programmed_length(prog, machine)
        assert abs(rep.tip_path_length_mm - programmed) <= 0.005 * programmed, name


def _span_deviation_numpy(P, O, pieces, breaks, ori_at=None):
    """The corner search's span deviation as numpy computed it before it was compiled (the reference
    of :func:`test_the_compiled_span_deviation_is_numpys_bit_for_bit`)."""
    from cnc_ilc.reference.corners import CORNER_SUB, _seg_distance
    from cnc_ilc.reference.spline import bern

    M = len(P)
    dev, dev_o = np.zeros(M - 1), np.zeros(M - 1)
    t = (np.arange(CORNER_SUB) + 0.5) / CORNER_SUB
    for pc, a in zip(pieces, breaks[:-1], strict=False):
        n = len(pc.u_knots) - 1
        if n < 2:
            continue
        u = (pc.u_knots[:-1, None] + np.diff(pc.u_knots)[:, None] * t[None, :]).ravel()
        X = bern(pc.pos, u).reshape(n, CORNER_SUB, 3)
        Y = None if O is None else bern(pc.ori, u).reshape(n, CORNER_SUB, 3)
        if Y is not None:
            Y = Y / np.linalg.norm(Y, axis=2)[..., None]
        best, best_o = np.full((n, CORNER_SUB), np.inf), np.full((n, CORNER_SUB), np.inf)
        for off in (-1, 0, 1):
            j = np.clip(np.arange(a, a + n) + off, 0, M - 2)
            best = np.minimum(best, _seg_distance(X, P[j][:, None, :], (P[j + 1] - P[j])[:, None, :]))
            if Y is not None and ori_at is not None:
                if off == 0:
                    jj = np.arange(a, a + n)
                    Q = ori_at(np.repeat(jj, CORNER_SUB), np.tile(t, n)).reshape(n, CORNER_SUB, 3)
                    best_o = np.linalg.norm(Y - Q, axis=2)
            elif Y is not None:
                best_o = np.minimum(best_o, _seg_distance(Y, O[j][:, None, :], (O[j + 1] - O[j])[:, None, :]))
        dev[a:a + n] = best.max(axis=1)
        if Y is not None:
            dev_o[a:a + n] = best_o.max(axis=1)
    return dev, dev_o


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_compiled_span_deviation_is_numpys_bit_for_bit(seed):
    """The corner search's deviation of the spline from the programmed chords, compiled, against the
    numpy passes it replaced: equal to the bit on random polylines (uneven chords, tool axes that
    swing), so that no corner decision can change; the search then reuses its last splines for the
    path, and the path is the one built from scratch."""
    from cnc_ilc.reference.corners import _corner_search, piece_splines, span_deviation

    rng = np.random.default_rng(seed)
    M = 300
    step = rng.uniform(0.01, 1.0, (M, 1)) * rng.normal(0, 1, (M, 3))
    P = np.cumsum(step + np.array([0.3, 0.0, 0.0]), axis=0)
    O = np.column_stack([0.2 * np.sin(np.arange(M) / 7.0), rng.normal(0, 0.05, M), np.ones(M)])
    O /= np.linalg.norm(O, axis=1)[:, None]
    breaks = sorted({0, M - 1, *rng.choice(np.arange(1, M - 1), 12, replace=False).tolist()})
    pieces = piece_splines(P, O, breaks, "r.nc", 1)
    for o in (O, None):
        got, want = span_deviation(P, o, pieces, breaks), _span_deviation_numpy(P, o, pieces, breaks)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])
        assert got[0].max() > 0
    # a smooth helix in uneven chords with three kinks: the search runs, breaks at the kinks only,
    # and the splines it hands on are those built afresh through its breaks
    s = np.cumsum(rng.uniform(0.05, 0.3, M))
    H = np.column_stack([20 * np.cos(s / 20), 20 * np.sin(s / 20), 0.1 * s])
    for k in (80, 160, 240):
        H[k:] += np.array([0.0, 0.0, 2.0]) * (1 + seed)
    Oh = np.column_stack([0.2 * np.sin(np.arange(M) / 7.0), np.zeros(M), np.ones(M)])
    Oh /= np.linalg.norm(Oh, axis=1)[:, None]
    brk, reused = _corner_search(H, Oh, 0.01, 1e-3, "h.nc", 1)
    assert reused is not None
    assert 4 < len(brk) < 20
    fresh = piece_splines(H, Oh, brk, "h.nc", 1)
    assert len(fresh) == len(reused) == len(brk) - 1
    for a, b in zip(fresh, reused, strict=True):
        np.testing.assert_array_equal(a.pos.c, b.pos.c)
        np.testing.assert_array_equal(a.s_knots, b.s_knots)
