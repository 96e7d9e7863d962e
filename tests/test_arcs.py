"""G02/G03 arcs, G05 cubics, G04 dwells, path control and G28/G30: the reference follows the true
curve, and a hand-written 3-axis program agrees with an independent G-code library."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from cnc_ilc.cli import main
from cnc_ilc.config import load_config
from cnc_ilc.gcode import parse_text, read_program
from cnc_ilc.machine.kinematics import Machine
from cnc_ilc.reference.feed import build_reference

from .conftest import CONFIGS

MILL3 = Path(__file__).parent / "programs" / "mill3.ngc"


@pytest.fixture(scope="module")
def mill():
    cfg = load_config(CONFIGS / "micromill.yaml")
    return cfg, Machine(cfg.kinematics)


def _contour(text, mill, k=0):
    cfg, machine = mill
    prog = parse_text(text, "t.nc", cfg.kinematics.axes)
    return prog, build_reference(prog, cfg, machine).contours[k]


def _to_polyline(P, dense):
    """Distance (N,) of points P to the polyline ``dense`` (M, 2): over the segments at the nearest vertices."""
    from scipy.spatial import cKDTree

    _, nn = cKDTree(dense).query(P, k=4)              # several: a closed curve has two ends at one point
    out = np.full(len(P), np.inf)
    for j0 in (*(nn.T - 1), *nn.T):
        j0 = np.clip(j0, 0, len(dense) - 2)
        a, b = dense[j0], dense[j0 + 1]
        t = np.clip(np.einsum("ij,ij->i", P - a, b - a) / np.einsum("ij,ij->i", b - a, b - a), 0, 1)
        out = np.minimum(out, np.linalg.norm(P - (a + t[:, None] * (b - a)), axis=1))
    return out


def test_a_helix_has_its_analytic_length(mill):
    # the saddle-length check's twin: 3 turns of radius 10 mm falling 3 mm, by G02 P3
    _, c = _contour("G21 G90 G17\nG0 X10 Y0 Z0\nG2 X10 Y0 Z-3 I-10 J0 P3 F600\nM30\n", mill)
    assert c.spline.length == pytest.approx(3 * math.hypot(2 * math.pi * 10, 1.0), abs=1e-6)
    assert np.abs(np.hypot(c.P[:, 0], c.P[:, 1]) - 10.0).max() < 1e-6          # on the cylinder
    assert c.P[:, 2].min() == pytest.approx(-3.0, abs=1e-9)


@pytest.mark.parametrize(("plane", "start", "words", "axes_ij"), [
    ("G17", "X10 Y0 Z0", "X0 Y10 I-10 J0", (0, 1)),
    ("G18", "X0 Y0 Z10", "Z0 X10 K-10 I0", (2, 0)),
    ("G19", "X0 Y10 Z0", "Y0 Z10 J-10 K0", (1, 2)),
])
def test_g03_turns_counter_clockwise_in_every_plane(mill, plane, start, words, axes_ij):
    # a quarter circle from the first axis to the second, seen from the normal's + side (LinuxCNC)
    _, c = _contour(f"G21 G90 {plane}\nG0 {start}\nG3 {words} F600\nM30\n", mill)
    a, b = axes_ij
    assert c.spline.length == pytest.approx(math.pi * 5, abs=1e-6)
    assert np.abs(np.hypot(c.P[:, a], c.P[:, b]) - 10.0).max() < 1e-6
    mid = c.P[len(c.P) // 2]
    assert mid[a] > 6
    assert mid[b] > 6
    _, cw = _contour(f"G21 G90 {plane}\nG0 {start}\nG2 {words} F600\nM30\n", mill)
    assert cw.spline.length == pytest.approx(math.pi * 15, abs=1e-6)   # G02: the other way round


def test_r_format_takes_the_short_arc_for_positive_r(mill):
    _, short = _contour("G21 G90\nG0 X10 Y0 Z0\nG3 X0 Y10 R10 F600\nM30\n", mill)
    _, long = _contour("G21 G90\nG0 X10 Y0 Z0\nG3 X0 Y10 R-10 F600\nM30\n", mill)
    assert short.spline.length == pytest.approx(math.pi * 5, abs=1e-6)
    assert long.spline.length == pytest.approx(math.pi * 15, abs=1e-6)
    assert np.abs(np.hypot(long.P[:, 0] - 10, long.P[:, 1] - 10) - 10).max() < 1e-6


def test_absolute_centres_equal_incremental_ones_and_full_circles(mill):
    _, inc = _contour("G21 G90 G91.1\nG0 X12 Y2 Z0\nG3 X12 Y2 I-10 J0 F600\nM30\n", mill)
    _, ab = _contour("G21 G90 G90.1\nG0 X12 Y2 Z0\nG3 X12 Y2 I2 J2 F600\nM30\n", mill)
    assert inc.spline.length == pytest.approx(2 * math.pi * 10, abs=1e-6)
    np.testing.assert_allclose(ab.P, inc.P, atol=1e-12)
    _, two = _contour("G21 G90\nG0 X12 Y2 Z0\nG3 X12 Y2 I-10 J0 P2 F600\nM30\n", mill)
    assert two.spline.length == pytest.approx(4 * math.pi * 10, abs=1e-6)


def test_inch_arcs_are_scaled(mill):
    _, c = _contour("G20 G90\nG0 X1 Y0 Z0\nG3 X0 Y1 I-1 J0 F20\nM30\n", mill)
    assert c.spline.length == pytest.approx(math.pi * 25.4 / 2, abs=1e-6)


def test_a_g05_cubic_follows_the_bezier_an_independent_evaluation_gives(mill):
    from scipy.interpolate import BPoly

    prog, c = _contour("G21 G90 G17\nG0 X0 Y0 Z0\nG5 X20 Y0 I5 J10 P-5 Q10 F600\nG5 X40 Y0 P-5 Q-10\nM30\n",
                       mill)
    # first cubic: control points (0,0) (5,10) (15,10) (20,0); the second mirrors P Q: (25,-10) (35,-10)
    ctrl = [np.array([[0, 0], [5, 10], [15, 10], [20, 0]], float),
            np.array([[20, 0], [25, -10], [35, -10], [40, 0]], float)]
    dense = np.vstack([BPoly(cp[:, None, :], [0.0, 1.0])(np.linspace(0, 1, 200001)) for cp in ctrl])
    assert _to_polyline(c.P[:, :2], dense).max() < 2e-5        # 20 nm, at the join of the two cubics
    assert c.P[-1, 0] == pytest.approx(40.0, abs=1e-9)
    assert len(prog.contours) == 1


def test_a_dwell_ends_the_contour_and_adds_its_time(mill):
    cfg, machine = mill
    base = "G21 G90\nG0 X0 Y0 Z0\nG1 X10 F600\n{}G1 X20\nM30\n"
    a = parse_text(base.format(""), "a.nc", cfg.kinematics.axes)
    b = parse_text(base.format("G4 P1.5\n"), "b.nc", cfg.kinematics.axes)
    assert len(a.contours) == 1
    assert len(b.contours) == 2
    ta = build_reference(a, cfg, machine).cycle_time_s
    tb = build_reference(b, cfg, machine).cycle_time_s
    assert tb - ta > 1.5                       # the dwell, plus a stop and a start
    assert b.dwell_s == 1.5


def test_path_control_is_recorded(mill):
    cfg, _ = mill
    p = parse_text("G21 G64 P0.01 Q0.005\nG0 X0\nG1 X1 F100\nM30\n", "t.nc", cfg.kinematics.axes)
    assert p.state["path_control"] == "G64 P0.01 Q0.005"
    assert parse_text("G61.1\nM30\n", "t.nc", cfg.kinematics.axes).state["path_control"] == "G61.1"


def test_g28_goes_home_through_its_intermediate_point(mill):
    cfg, _ = mill
    home = (1.0, 2.0, 3.0)
    ax = cfg.kinematics.axes
    p = parse_text("G21 G90\nG0 X5 Y6 Z7\nG28 G91 Z0\nG90\nG28 X10\nG28\nM30\n", "t.nc", ax, home=home)
    b1, b2, b3 = (p.blocks[i] for i in (2, 4, 5))
    assert b1.motion == "rapid"
    assert b1.target == (5.0, 6.0, 3.0)
    assert b1.via == ()
    assert b2.via == ((10.0, 6.0, 3.0),)
    assert b2.target == (1.0, 6.0, 3.0)
    assert b3.target == home                                                       # no words: all axes
    assert len(p.contours) == 0


def test_g28_and_home_come_from_the_config(runner, tmp_path):
    p = tmp_path / "h.nc"
    p.write_text("G21 G90\nG0 X5 Y6 Z7\nG28\nM30\n")
    d = json.loads(runner.invoke(main, ["inspect", str(p), "-c", str(CONFIGS / "micromill.yaml"),
                                        "--set", "home.Z_mm=-20", "--json"]).stdout)
    assert d["axis_min"]["Z"] == -20.0


def test_mill3_agrees_with_pygcode(mill):
    """A 3-axis program with arcs, a helix, G4, G64 P0.01, M6 and a trailing G28 G91 Z0: its feed
    path length and extents against pygcode's interpretation (arcs linearised to 0.1 nm)."""
    pygcode = pytest.importorskip("pygcode")
    from pygcode.transform import ArcLinearizeInside, linearize_arc

    cfg, machine = mill
    machine_ = pygcode.Machine()
    length, pts = 0.0, []
    for raw in MILL3.read_text().splitlines():
        if raw.strip() in ("%", "") or raw.startswith("G28") or raw.startswith("M30"):
            continue
        line = pygcode.Line(raw)
        start = np.array([machine_.pos.X, machine_.pos.Y, machine_.pos.Z], float)
        arcs = [g for g in line.block.gcodes if isinstance(g, pygcode.GCodeArcMove)]
        feeds = [g for g in line.block.gcodes if isinstance(g, pygcode.GCodeLinearMove)]
        if arcs:
            seg = [start]
            for lin in linearize_arc(arcs[0], machine_.pos, plane=machine_.mode.plane_selection,
                                     method_class=ArcLinearizeInside, dist_mode=machine_.mode.distance,
                                     arc_dist_mode=machine_.mode.arc_ijk_distance,
                                     max_error=1e-7, decimal_places=12):
                seg.append(np.array([lin.X if lin.X is not None else seg[-1][0],
                                     lin.Y if lin.Y is not None else seg[-1][1],
                                     lin.Z if lin.Z is not None else seg[-1][2]], float))
            seg = np.array(seg)
            length += float(np.sum(np.linalg.norm(np.diff(seg, axis=0), axis=1)))
            pts.append(seg)
        machine_.process_block(line.block)
        end = np.array([machine_.pos.X, machine_.pos.Y, machine_.pos.Z], float)
        if feeds:
            length += float(np.linalg.norm(end - start))
        pts.append(end[None, :])
    pts = np.vstack(pts)
    prog = read_program(MILL3, cfg.kinematics.axes)
    ref = build_reference(prog, cfg, machine)
    assert ref.tip_path_length_mm == pytest.approx(length, abs=1e-5)
    q = np.vstack([c.q for c in ref.contours])
    # extents: the reference's own overshoot at the helix-to-line corner is 1.2 µm in Z
    np.testing.assert_allclose(q.min(axis=0), pts.min(axis=0), atol=2e-3)
    np.testing.assert_allclose(q.max(axis=0), pts.max(axis=0), atol=2e-3)
    assert prog.state["path_control"] == "G64 P0.01"
    assert prog.blocks[-3].target[2] == 0.0                  # G28 G91 Z0 went to home Z


def test_mill3_inspects_runs_and_compensates(runner, tmp_path):
    cfg = str(CONFIGS / "micromill.yaml")
    d = json.loads(runner.invoke(main, ["inspect", str(MILL3), "-c", cfg, "--json"]).stdout)
    assert d["contours"] == 3
    assert d["tip_path_length_mm"] == pytest.approx(166.7018, abs=1e-3)
    res = runner.invoke(main, ["run", str(MILL3), "-c", cfg, "--json", "--quiet"])
    assert res.exit_code == 0, res.stderr
    assert json.loads(res.stdout)["eps_p_max_um"] > 0
    res = runner.invoke(main, ["compensate", str(MILL3), "-c", cfg, "--iters", "3", "--out-dir", str(tmp_path),
                               "--json", "--quiet"])
    assert res.exit_code == 0, res.stderr
    out = json.loads(res.stdout)
    rms = [it["eps_p_rms_um"] for it in out["iterations"]]
    assert rms[-1] < 0.5 * rms[0]
    text = Path(out["outputs"][-1]).read_text()
    body = [ln for ln in text.splitlines() if not ln.startswith("(")]
    assert not any(ln.startswith(("G2 ", "G3 ")) for ln in body)        # learned arcs are G01 knots
    assert "G4 P0.5" in body
    assert "G28 G91 Z0" in body


@pytest.mark.parametrize("order", [3, 4])
def test_a_g05_2_nurbs_follows_geomdls_evaluation(mill, order):
    # LinuxCNC's example block: the current point is the first control point; weights P, order L
    geomdl = pytest.importorskip("geomdl")
    from geomdl import NURBS, utilities

    ctrl = [[0, 0], [0, 10], [20, 20], [20, 0], [0, 0]]
    w = [1, 1, 1, 1, 2]
    text = (f"G21 G90 G17\nG0 X0 Y0 Z0\nF600\nG5.2 X0 Y10 P1 L{order}\nX20 Y20 P1\nX20 Y0 P1\nX0 Y0 P2\n"
            "G5.3\nM30\n")
    prog, c = _contour(text, mill)
    curve = NURBS.Curve()
    curve.degree = order - 1
    curve.ctrlpts = ctrl
    curve.weights = w
    curve.knotvector = utilities.generate_knot_vector(order - 1, len(ctrl))
    dense = np.array(curve.evaluate_list(list(np.linspace(0, 1, 200001))))
    assert _to_polyline(c.P[:, :2], dense).max() < 2e-5        # 20 nm
    assert geomdl is not None
    assert len(prog.contours) == 1
    assert [b.motion for b in prog.blocks[3:8]] == [None, None, None, None, "feed"]   # moves at G05.3


@pytest.mark.parametrize(("text", "needle"), [
    ("G18\nG5.2 X1 Z1 L3\n", "G05.2 NURBS is only defined in the G17 plane"),
    ("G5.2 X1 Y1 L3\nG1 X2\n", "a motion code inside a G05.2 NURBS block"),
    ("G5.2 X1 Y1 L4\nG5.3\n", "needs at least 4 control points"),
    ("G5.2 X1 Y1 Z1\n", "a G05.2 NURBS moves X and Y only"),
    ("G5.3\n", "G05.3 without an open G05.2 block"),
    ("G5.2 X1 Y1 P0\n", "NURBS weight P0 must be positive"),
])
def test_nurbs_refusals(mill, text, needle):
    from cnc_ilc.errors import GcodeError

    cfg, _ = mill
    with pytest.raises(GcodeError, match=needle):
        parse_text("G21 G90 G17\nG0 X0 Y0 Z0\nF600\n" + text + "M30\n", "t.nc", cfg.kinematics.axes)


def test_a_full_circle_by_its_centre_alone_as_linuxcnc_draws_it(mill):
    """`g17 g02 i.5 j.5` (LinuxCNC's 3dtest.ngc): no end-point words, so the arc ends where it
    starts, a full turn of radius √0.5 about start + (0.5, 0.5): the tip path is 2π√0.5 mm long,
    every sample on that circle; an R-format arc still needs its end point."""
    from cnc_ilc.errors import GcodeError

    _prog, c = _contour("G21 G90 G94\nG1 X0 Y0 Z0 F600\nG17 G02 I.5 J.5\nM2\n", mill)
    r = math.sqrt(0.5)
    assert c.spline.length == pytest.approx(2 * math.pi * r, rel=1e-4)
    d = np.hypot(c.P[:, 0] - 0.5, c.P[:, 1] - 0.5)
    assert np.abs(d - r).max() < 1e-3
    with pytest.raises(GcodeError, match="R-format arc cannot be a full circle"):
        _contour("G21 G90 G94\nG1 X0 Y0 Z0 F600\nG2 R1\nM2\n", mill)


def test_g05_is_not_modal_the_next_axis_words_move_as_before_it(mill):
    """LinuxCNC 2.9 (measured with rs274): after a G05 line, a line of axis words moves in the
    motion mode in effect before the G05 (here G01: a straight line from (5, 5) to (6, 6)); two G05
    lines in a row still mirror the first's P Q for the second's I J."""
    prog, _c = _contour("G21 G90 G94\nG1 X1 Y0 Z0 F600\nG5 I1 J1 P-1 Q1 X5 Y5\nX6 Y6\nM2\n", mill)
    last = prog.blocks[3]
    assert last.motion == "feed"
    assert last.via == ()
    assert last.target[:2] == (6.0, 6.0)
    _prog, c2 = _contour("G21 G90 G17\nG0 X0 Y0 Z0\nG5 X20 Y0 I5 J10 P-5 Q10 F600\nG5 X40 Y0 P-5 Q-10\nM30\n",
                         mill)
    assert c2.spline.length > 40.0
