"""``feed.planner: linuxcnc``: LinuxCNC 2.9's trajectory planner restated (issue 22, part 3).

What it must do without LinuxCNC: a straight move is LinuxCNC's trapezoid, exact stop reaches each
corner, G64 P blends stay within P, motion's joint interpolator is its 1-4-1 way point, and what it
does not restate is refused in one line. That it commands what LinuxCNC commands is tested against
LinuxCNC itself in ``test_linuxcnc.py``.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from cnc_ilc.cli import main
from cnc_ilc.config import load_config
from cnc_ilc.errors import ConfigError, GcodeError
from cnc_ilc.gcode import read_program
from cnc_ilc.linuxcnc.canon import _interpolated, predict

from .conftest import SAMPLES, three_axis_config

SQUARE = "G21 G90 G94\n{mode}\nG1 X10 Y0 F1000\nX10 Y10\nX0 Y10\nX0 Y0\nM2\n"
CORNERS = np.array([[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0], [0, 0, 0]], float)


@pytest.fixture(scope="module")
def xyz3(tmp_path_factory):
    """bc5's X, Y, Z on a three-axis machine (X, Y: 500 mm/s, 2000 mm/s²), noise off."""
    return three_axis_config(tmp_path_factory.mktemp("xyz3"))


def _predict(cfg_path, text, tmp_path, name="p.ngc"):
    cfg = load_config(str(cfg_path))
    p = tmp_path / name
    p.write_text(text)
    return predict(read_program(p, cfg.kinematics.axes), cfg), cfg


def _dist_to_polyline(P: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Distance (N,) of points P (N, 3) from the polyline through C (M, 3)."""
    best = np.full(len(P), np.inf)
    for a, b in itertools.pairwise(C):
        d = b - a
        t = np.clip((P - a) @ d / (d @ d), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(P - (a + t[:, None] * d), axis=1))
    return best


def test_a_straight_move_is_linuxcncs_trapezoid(xyz3, tmp_path):
    """G1 X10 F1000 from rest to rest: the speed never passes F (16.67 mm/s), the acceleration
    never passes X's 2000 mm/s² (tcUpdateDistFromAccel's trapezoidal integration of a velocity
    held to maxaccel), the move ends exactly at X10, and takes the continuous trapezoid's time
    L/v + v/a = 0.60833 s to within three servo periods (LinuxCNC's discrete end)."""
    pr, cfg = _predict(xyz3, "G21 G90 G94\nG61\nG1 X10 F1000\nM2\n", tmp_path)
    Ts = cfg.feed.servo_period
    x = pr.q[:, 0]
    v = np.diff(np.concatenate([[0.0], x])) / Ts
    a = np.diff(v) / Ts
    assert v.max() <= 1000 / 60 * (1 + 1e-9)
    assert np.abs(a).max() <= 2000 * (1 + 1e-9)
    assert v.max() > 1000 / 60 * (1 - 1e-6)                  # it cruises at F
    assert x[-1] == pytest.approx(10.0, abs=1e-12)
    assert np.all(pr.q[:, 1:] == 0.0)
    T = 10 / (1000 / 60) + (1000 / 60) / 2000
    assert abs(pr.cycle_time_s - T) <= 3 * Ts, pr.cycle_time_s


@pytest.mark.parametrize("mode", ["G61", "G61.1"])
def test_exact_stop_reaches_every_corner(xyz3, tmp_path, mode):
    """G61 (LinuxCNC's exact path) and G61.1 (exact stop): the planner stops at each corner and
    starts the next line from rest the period after; the joints, through motion's 1-4-1
    interpolator, pass within a sixth of the last step in and the first step out (each at most
    a·Ts²/2 = 4 µm) of the corner, as
    LinuxCNC's motor-pos-cmd do, and never leave the programmed lines by more."""
    pr, _ = _predict(xyz3, SQUARE.format(mode=mode), tmp_path)
    step = 2000 * 0.002 ** 2 / 2
    for c in CORNERS[1:]:
        assert np.linalg.norm(pr.q - c, axis=1).min() <= step / 3 + 1e-12, c
    assert _dist_to_polyline(pr.q, CORNERS).max() <= step / 3 + 1e-12
    assert np.linalg.norm(pr.q[-1] - CORNERS[-1]) < 1e-12


def test_a_g64_p_blend_stays_within_p_and_keeps_moving(xyz3, tmp_path):
    """G64 P0.01: LinuxCNC's blend arcs (tpCreateLineLineBlend) cut each inner corner by no more
    than P, the motion does not stop there, and the square takes less time than under G61."""
    pr, cfg = _predict(xyz3, SQUARE.format(mode="G64 P0.01"), tmp_path)
    stop, _ = _predict(xyz3, SQUARE.format(mode="G61"), tmp_path, "s.ngc")
    dev = _dist_to_polyline(pr.q, CORNERS)
    assert dev.max() <= 0.01 + 1e-9
    assert dev.max() > 0.001                                  # the corners are cut, not stopped at
    Ts = cfg.feed.servo_period
    for c in CORNERS[1:4]:
        k = int(np.argmin(np.linalg.norm(pr.q - c, axis=1)))
        assert np.linalg.norm(pr.q[k + 1] - pr.q[k]) / Ts > 1.0, c     # mm/s at the corner
    assert pr.cycle_time_s < stop.cycle_time_s


def test_motions_joint_interpolator_is_the_1_4_1_way_point():
    """cubic.c at interpolation rate 1: each output is (x0 + 4 x1 + x2) / 6 of the planner's last
    points, so a step of the planner reaches the joints as 1/6, 5/6, 1."""
    out = _interpolated(np.ones((1, 9)), np.zeros(9))
    assert np.allclose(out[:, 0], [1 / 6, 5 / 6, 1.0], rtol=0, atol=1e-15)


def test_arcs_follow_linuxcncs_circle(xyz3, tmp_path):
    """A G3 quarter circle R10 at F600 between tangent G1s under G64: every commanded point of the
    arc lies on the circle but for motion's 1-4-1 way point, which sits inside it by r·θ²/6 with θ
    = F·Ts/r the angle of a period (6.7 nm); the tangent joins do not stop."""
    text = "G21 G90 G94\nG64\nG1 X0 Y-10 F600\nX10\nG3 X20 Y0 I0 J10\nG1 Y10\nM2\n"
    pr, cfg = _predict(xyz3, text, tmp_path)
    on_arc = (pr.q[:, 0] > 10 + 1e-6) & (pr.q[:, 1] < -1e-6)
    r = np.hypot(pr.q[on_arc, 0] - 10, pr.q[on_arc, 1])
    theta = 10.0 * cfg.feed.servo_period / 10.0
    assert on_arc.sum() > 50
    assert r.max() <= 10 + 1e-9
    assert r.min() >= 10 - 10 * theta ** 2 / 6 - 1e-9
    k = int(np.argmin(np.linalg.norm(pr.q - [20, 0, 0], axis=1)))
    assert np.linalg.norm(pr.q[k + 1] - pr.q[k]) / cfg.feed.servo_period > 5.0


def test_what_is_not_restated_is_refused_in_one_line(xyz3, tmp_path):
    cfg = load_config(str(xyz3))
    p = tmp_path / "corner.ngc"                               # a line meeting an arc at 90° under G64
    p.write_text("G21 G90 G94\nG64\nG1 X10 Y0 F600\nG3 X20 Y0 I5 J0\nM2\n")
    with pytest.raises(GcodeError, match=r"corner.ngc:4: .*blend arc between a line and an arc"):
        predict(read_program(p, cfg.kinematics.axes), cfg)
    g5 = tmp_path / "g5.ngc"
    g5.write_text("G21 G90 G94\nG1 X1 F600\nG5 I1 J1 P-1 Q1 X5 Y5\nM2\n")
    with pytest.raises(GcodeError, match=r"g5.ngc:3: .*G5 and NURBS"):
        predict(read_program(g5, cfg.kinematics.axes), cfg)
    trt = load_config("configs/xyzbc-trt.yaml")
    with pytest.raises(ConfigError, match="in tcp coordinates"):
        predict(read_program(p, trt.kinematics.axes, "tcp"), trt)
    with pytest.raises(ConfigError, match=r"feed.planner: 'lcnc' is not allowed; one of cncilc, linuxcnc"):
        load_config(str(xyz3), ["feed.planner=lcnc"])


def test_run_and_predict_with_the_linuxcnc_planner(xyz3, tmp_path):
    """``run --set feed.planner=linuxcnc`` simulates the whole program on LinuxCNC's commands and
    says so; ``linuxcnc predict`` writes them as LinuxCNC's log columns, and the two agree on the
    cycle time."""
    sq = tmp_path / "sq.ngc"
    sq.write_text(SQUARE.format(mode="G61"))
    res = CliRunner().invoke(main, ["run", str(sq), "-c", str(xyz3), "--set", "feed.planner=linuxcnc", "--json"])
    assert res.exit_code == 0, res.stderr
    got = json.loads(res.stdout)
    assert got["planner"] == "linuxcnc"
    text = CliRunner().invoke(main, ["run", str(sq), "-c", str(xyz3), "--set", "feed.planner=linuxcnc"])
    assert "linuxcnc's planner" in text.stdout
    out = tmp_path / "pred.csv"
    res = CliRunner().invoke(main, ["linuxcnc", "predict", str(sq), "-c", str(xyz3), "-o", str(out), "--json"])
    assert res.exit_code == 0, res.stderr
    d = np.genfromtxt(out, delimiter=",", names=True)
    assert d.dtype.names == ("t_s", "program_line", "X_ref_mm", "Y_ref_mm", "Z_ref_mm")
    assert sorted(set(d["program_line"].astype(int)) - {0}) == [3, 4, 5, 6]
    # the run's cycle time runs from the first contour sample to the last; the prediction's from
    # the first move to the settled end: within two servo periods
    assert abs(got["cycle_time_s"] - json.loads(res.stdout)["cycle_time_s"]) <= 2 * 0.002 + 1e-9


def test_compensate_learns_on_the_predicted_linuxcnc(xyz3, tmp_path):
    """compensate with feed.planner: linuxcnc runs every iteration as LinuxCNC would (the same
    one-step interface as --linuxcnc): ε_p RMS falls at every iteration on the G61.1 square with
    the learned path reduced to 0.05 µm (measured 0.952, 0.790, 0.614, 0.516 µm); with the
    controller default of 0.5 µm it falls to 0.547 at iteration 2 and rises to 0.792 at 3 (an XY
    square is not re-timed by LinuxCNC, and the coarser knots cost it; the guard stops such a run).
    Under G61 (exact path) LinuxCNC joins the learned program's nearly collinear blocks by its kink
    rule and stops at the others, and the same law diverges at iteration 2 (0.951, 0.758, 0.863):
    LinuxCNC's own behaviour, left as measured."""
    sq = tmp_path / "sq.ngc"
    sq.write_text(SQUARE.format(mode="G61.1"))
    res = CliRunner().invoke(main, ["compensate", str(sq), "-c", str(xyz3), "--set", "feed.planner=linuxcnc",
                                    "--set", "ilc.controller_reduce_tol_um=0.05",
                                    "--set", "ilc.controller_reduce_tol_o_rad=5e-7",
                                    "--iters", "3", "--out-dir", str(tmp_path / "c"), "--quiet", "--json"])
    assert res.exit_code == 0, res.stderr
    rms = [it["eps_p_rms_um"] for it in json.loads(res.stdout)["iterations"]]
    assert len(rms) == 4
    assert all(b < a for a, b in itertools.pairwise(rms)), rms
    assert not math.isnan(rms[-1])


def test_a_rapid_along_the_path_is_not_taken_for_the_contour(tmp_path):
    """The saddle twice: between the laps a G0 turns C back a whole turn, which carries the tool
    tip along the saddle's own path. The predicted run's log is placed by its program lines first
    (LinuxCNC's motion.program-line), so the rapid is not taken for the second contour (by position
    alone it was, and the line check refused the run). Both laps measure alike: the same path, each
    started from rest after its approach (measured 3.315 and 3.04 µm RMS)."""
    from cnc_ilc.machine.kinematics import Machine
    from cnc_ilc.run.simulate import run_program

    from .conftest import saddle_contours

    cfg = load_config(None, ["feed.planner=linuxcnc", "sim.noise.enabled=false"])
    prog = read_program(saddle_contours(tmp_path / "s2.nc", 2), cfg.kinematics.axes)
    res = run_program(prog, cfg, Machine(cfg.kinematics))
    rms = [float(np.sqrt(np.mean((c.err.eps_p[:c.n_des] * 1e3) ** 2))) for c in res.contours]
    assert len(rms) == 2
    assert 0.5 < rms[1] / rms[0] < 2.0, rms


def test_learning_from_runs_that_include_the_approach_learns_the_contour_start(tmp_path):
    """LinuxCNC ends the approach rapid with its exact stop and starts the contour the next period,
    the axes still 22 µm behind: the first samples carry the run's ε_p MAX. Learning from such runs
    (ilc.start: auto) learns the start (a rapid to the learned start is written before the
    contour), and reduces the learned path to ilc.controller_reduce_tol_* (0.5 µm: LinuxCNC re-times
    denser programs). On the predicted LinuxCNC, the saddle, sILC, three learned runs (knots kept,
    ilc.knots: auto): ε_p MAX 21.93 → 2.14 µm, RMS 3.315 → 0.526 µm (84.1 %: issue 22 asks 80 %);
    with the start fixed 19.38 and 1.088 µm. cncilc's own simulator starts contours settled, and its
    learned programs keep the original start (no rapid written)."""
    out, fixed = tmp_path / "a", tmp_path / "f"
    base = ["compensate", str(SAMPLES / "saddle.nc"), "--set", "feed.planner=linuxcnc", "--set",
            "sim.noise.enabled=false", "--iters", "3", "--quiet", "--json"]
    res = CliRunner().invoke(main, [*base, "--out-dir", str(out)])
    assert res.exit_code == 0, res.stderr
    its = json.loads(res.stdout)["iterations"]
    res = CliRunner().invoke(main, [*base, "--out-dir", str(fixed), "--set", "ilc.start=fixed"])
    assert res.exit_code == 0, res.stderr
    its_fixed = json.loads(res.stdout)["iterations"]
    mx, rms = [it["eps_p_max_um"] for it in its], [it["eps_p_rms_um"] for it in its]
    assert mx[-1] < 0.3 * mx[0], mx
    assert rms[-1] <= 0.2 * rms[0], rms
    assert rms[-1] < its_fixed[-1]["eps_p_rms_um"], (rms, its_fixed)
    assert its_fixed[-1]["eps_p_max_um"] > 0.8 * mx[0]          # a fixed start keeps the transient
    assert "(cncilc: learned contour start)" in (out / "saddle.iter1.nc").read_text()
    assert "learned contour start" not in (fixed / "saddle.iter1.nc").read_text()
    sim = tmp_path / "s"
    res = CliRunner().invoke(main, ["compensate", str(SAMPLES / "saddle.nc"), "--iters", "1", "--quiet",
                                    "--out-dir", str(sim)])
    assert res.exit_code == 0, res.stderr
    assert "learned contour start" not in (sim / "saddle.iter1.nc").read_text()
    with pytest.raises(ConfigError, match=r"ilc.start: 'free' is not allowed; one of auto, fixed, learned"):
        load_config(None, ["ilc.start=free"])


def test_model_silc_can_take_the_predicted_linuxcnc_as_its_model(tmp_path):
    """model-silc with feed.planner: linuxcnc runs its inner iterations on whole programs through
    LinuxCNC's planner restated (the blocks it would write, re-timed as LinuxCNC re-times them):
    with an exact model, the first run (γ₀ = 1) removes most of the error. The model's baseline
    at iteration 0 is the original's own blocks, and of the inner iterations (which LinuxCNC's
    re-timing keeps from contracting) the nearest the target is taken; its knots are placed at
    the first inner iteration and kept by the others and by the next programs (ilc.knots: auto).
    Measured, noise off: ε_p RMS 3.315 → 0.562 → 0.577 → 0.499 µm on the predicted LinuxCNC (85.0 %;
    knots placed anew 0.659 → 0.676 → 0.608, 81.7 %; before the baseline and nearest-iteration
    changes 3.315 → 1.902 → 1.349 → 1.159, 65.0 %; issue 22 asks 90 %, not met). The second run does
    not gain."""
    res = CliRunner().invoke(main, ["compensate", str(SAMPLES / "saddle.nc"), "--set", "feed.planner=linuxcnc",
                                    "--set", "sim.noise.enabled=false", "--method", "model-silc", "--iters", "3",
                                    "--quiet", "--json", "--out-dir", str(tmp_path / "m")])
    assert res.exit_code == 0, res.stderr
    rms = [it["eps_p_rms_um"] for it in json.loads(res.stdout)["iterations"]]
    assert len(rms) == 4
    assert rms[1] <= 0.3 * rms[0], rms          # an exact model: the first run removes most of it
    assert rms[-1] <= 0.25 * rms[0], rms


def _feed_points(path: Path) -> np.ndarray:
    """The X Y Z words (M, 3) of a program's feed moves, program coordinates."""
    prog = read_program(path, load_config(None).kinematics.axes)
    return np.array([prog.blocks[j].target[:3] for c in prog.contours for j in c.blocks])


def test_programs_learned_on_a_controller_keep_their_knots(tmp_path):
    """A controller times each block by its length and its corners (LinuxCNC clamps a block's
    speed by its length, and a parabolic blend by sqrt(a L)), so knots placed anew from every
    learned path re-time every learned run, and the error it then leaves does not repeat. Learning
    from a controller's runs (ilc.knots: auto) keeps program K's knots for program K+1, each moved
    by its correction: programs 2 and 3 have program 1's blocks, moved by the micrometres the law
    moves them. On the predicted LinuxCNC, the saddle, sILC, three learned runs, noise off: ε_o RMS
    falls by the 80 % issue 22 asks (measured 1.643e-4 → 3.19e-5 rad, 80.6 %; knots placed anew
    3.52e-5, 78.6 %), ε_p RMS too (83.9 %; placed 82.8 %)."""
    base = ["compensate", str(SAMPLES / "saddle.nc"), "--set", "feed.planner=linuxcnc", "--set",
            "sim.noise.enabled=false", "--iters", "3", "--quiet", "--json"]
    its = {}
    for mode in ("auto", "placed"):
        res = CliRunner().invoke(main, [*base, "--out-dir", str(tmp_path / mode), "--set", f"ilc.knots={mode}"])
        assert res.exit_code == 0, res.stderr
        its[mode] = json.loads(res.stdout)["iterations"]
    ro = [it["eps_o_rms_rad"] for it in its["auto"]]
    rp = [it["eps_p_rms_um"] for it in its["auto"]]
    assert ro[-1] <= 0.2 * ro[0], ro
    assert rp[-1] <= 0.2 * rp[0], rp
    assert ro[-1] < its["placed"][-1]["eps_o_rms_rad"], (ro, its["placed"])
    for k in (2, 3):
        one, later = (_feed_points(tmp_path / "auto" / f"saddle.iter{j}.nc") for j in (1, k))
        assert abs(len(later) - len(one)) <= 0.02 * len(one), (k, len(one), len(later))   # a split or merge
        kept = np.mean(_gap_um(one, later) < 10.0)        # program 1's blocks, moved by micrometres
        one, later = (_feed_points(tmp_path / "placed" / f"saddle.iter{j}.nc") for j in (1, k))
        anew = np.mean(_gap_um(one, later) < 10.0)
        assert kept >= 0.99 > 0.5 >= anew, (k, kept, anew)
    head = (tmp_path / "auto" / "saddle.iter2.nc").read_text()
    assert "knots: program 1's kept, each moved by its correction, ilc.knots kept" in head
    assert "knots: polyline within 0.5 um" in (tmp_path / "auto" / "saddle.iter1.nc").read_text()
    assert "knots: polyline within" in (tmp_path / "placed" / "saddle.iter2.nc").read_text()
    with pytest.raises(ConfigError, match=r"ilc.knots: 'fixed' is not allowed; one of auto, placed, kept"):
        load_config(None, ["ilc.knots=fixed"])



def _gap_um(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Each point of ``a`` (M, 3) mm to the nearest of ``b``, µm."""
    from scipy.spatial import cKDTree

    return 1e3 * cKDTree(b).query(a)[0]
