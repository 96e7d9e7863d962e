"""Logs of a controller whose timing is not cncilc's (issue 22, part 1): samples placed on the
program by position, the approach and idle time trimmed, coverage and program-line checks."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from cnc_ilc.cli import main

from .conftest import SAMPLES

SADDLE = str(SAMPLES / "saddle.nc")
AXES = ("X", "Y", "Z", "B", "C")
REF = [f"{a}_ref_{'deg' if a in 'BC' else 'mm'}" for a in AXES]
ACT = [f"{a}_act_{'deg' if a in 'BC' else 'mm'}" for a in AXES]
#: the slow machine: cncilc's plan stretched 2.6 × (LinuxCNC's sample machine's limits did that)
SLOW_PCT = 100.0 / 2.6


@pytest.fixture(scope="module")
def slow(tmp_path_factory):
    """The saddle run at 1/2.6 of its feed: the run's own figures, and its trace's columns."""
    d = tmp_path_factory.mktemp("slow")
    trace = d / "slow.csv"
    res = CliRunner().invoke(main, ["run", SADDLE, "--feed-override", f"{SLOW_PCT:.6f}", "--trace", str(trace),
                                    "--quiet", "--json"])
    assert res.exit_code == 0, res.stderr
    data = np.genfromtxt(trace, delimiter=",", names=True)
    return json.loads(res.stdout), data


def _controller_log(path, data, lines=None, idle=300):
    """A log as a controller writes it: t_s, [program_line,] commanded and actual joints, with an
    approach from 5 mm above the start, idle time before and after, and a retract (no contour
    column, nothing of cncilc's timing)."""
    ref = np.column_stack([data[c] for c in REF])
    act = np.column_stack([data[c] for c in ACT])
    up = np.array([0, 0, 5.0, 0, 0])
    ramp = np.linspace(0.0, 1.0, 200)[:, None]
    pre_r = np.vstack([np.repeat(ref[:1] + up, idle, 0), ref[:1] + up * (1 - ramp), np.repeat(ref[:1], idle, 0)])
    pre_a = np.vstack([np.repeat(act[:1] + up, idle, 0), act[:1] + up * (1 - ramp), np.repeat(act[:1], idle, 0)])
    post_r = np.vstack([np.repeat(ref[-1:], idle, 0), ref[-1:] + up * ramp])
    post_a = np.vstack([np.repeat(act[-1:], idle, 0), act[-1:] + up * ramp])
    R, A = np.vstack([pre_r, ref, post_r]), np.vstack([pre_a, act, post_a])
    cols = ["t_s", *REF, *ACT]
    body = [np.arange(len(R)) * 0.002, *R.T, *A.T]          # bc5's 2 ms servo period
    if lines is not None:
        ln = np.concatenate([np.full(len(pre_r), lines[0]), lines, np.full(len(post_r), lines[-1] + 1)])
        cols.insert(1, "program_line")
        body.insert(1, ln)
    np.savetxt(path, np.column_stack(body), delimiter=",", header=",".join(cols), comments="",
               fmt=["%.6f"] + (["%d"] if lines is not None else []) + ["%.9f"] * 10)
    return path


def _sample_lines(program, data):
    """The program line of the block each trace sample is in (by its reference arc length)."""
    from cnc_ilc.config import load_config
    from cnc_ilc.gcode import read_program
    from cnc_ilc.machine.kinematics import Machine
    from cnc_ilc.reference.feed import build_reference

    cfg = load_config(None)
    prog = read_program(program, cfg.kinematics.axes)
    c = build_reference(prog, cfg, Machine(cfg.kinematics)).contours[0]
    span = np.clip(c.spline.block_of(data["s_mm"]), 0, len(c.knot_block) - 2)
    return np.array([prog.blocks[b].line_no for b in c.knot_block[1:]])[span]


def _log_json(*args):
    res = CliRunner().invoke(main, ["run", *args, "--json"])
    assert res.exit_code == 0, res.stderr
    return json.loads(res.stdout)


def test_a_log_at_another_timing_is_measured_by_position(slow, tmp_path):
    """Issue 22: a log 2.6 × slower than cncilc's plan, with an approach, idle time and a retract,
    measures within 5 % of the figures the same run gives from its own commanded columns."""
    own, data = slow
    log = _controller_log(tmp_path / "ctl.csv", data)
    got = _log_json(SADDLE, "--log", str(log))
    for key in ("eps_p_rms_um", "eps_o_rms_rad", "eps_o_max_rad"):
        assert got[key] == pytest.approx(own[key], rel=0.05), key
    # the MAX is a 0.3 mm wide spike (s = 200.56 mm), sampled here at cncilc's samples, 2.6 × apart
    # from the slow run's own: measured 2.63 against 2.79 um
    assert got["eps_p_max_um"] == pytest.approx(own["eps_p_max_um"], rel=0.10)
    # the actual positions alone (no commanded columns): placed by their own projection
    act_only = tmp_path / "act.csv"
    lines = log.read_text().splitlines()
    keep = [0] + [lines[0].split(",").index(c) for c in ACT]
    act_only.write_text("\n".join(",".join(ln.split(",")[i] for i in keep) for ln in lines) + "\n")
    got = _log_json(SADDLE, "--log", str(act_only))
    assert got["eps_p_rms_um"] == pytest.approx(own["eps_p_rms_um"], rel=0.05)


def test_a_log_of_cncilcs_own_timing_is_still_aligned_in_time(tmp_path):
    trace = tmp_path / "t.csv"
    sim = _log_json(SADDLE, "--trace", str(trace), "--quiet")
    got = _log_json(SADDLE, "--log", str(trace))
    assert got["eps_p_rms_um"] == pytest.approx(sim["eps_p_rms_um"], rel=1e-8)
    assert got["samples"] == sim["samples"]


def test_a_log_of_another_program_is_refused_with_the_fraction_covered(tmp_path):
    trace = tmp_path / "b.csv"
    assert CliRunner().invoke(main, ["run", str(SAMPLES / "butterfly.nc"), "--trace", str(trace),
                                     "--quiet"]).exit_code == 0
    res = CliRunner().invoke(main, ["run", SADDLE, "--log", str(trace)])
    assert res.exit_code == 2
    assert "the log covers" in res.stderr
    assert "a log of another program" in res.stderr
    assert res.stderr.count("\n") == 1
    assert "Traceback" not in res.stderr


def test_program_lines_place_the_rows_and_refuse_a_log_of_another_iteration(slow, tmp_path):
    """A log with the controller's program-line column: measured as without it; given as the log
    of a compensated program (iteration 1, whose lines differ), refused in one line."""
    own, data = slow
    log = _controller_log(tmp_path / "lines.csv", data, _sample_lines(SADDLE, data))
    got = _log_json(SADDLE, "--log", str(log))
    assert got["eps_p_rms_um"] == pytest.approx(own["eps_p_rms_um"], rel=0.05)
    out = tmp_path / "c"
    assert CliRunner().invoke(main, ["compensate", SADDLE, "--iters", "1", "--out-dir", str(out),
                                     "--quiet"]).exit_code == 0
    nxt = tmp_path / "next.nc"
    res = CliRunner().invoke(main, ["learn", SADDLE, "--current", str(out / "saddle.iter1.nc"), "--log", str(log),
                                    "-o", str(nxt)])
    assert res.exit_code == 2
    assert "program lines do not belong to" in res.stderr
    assert res.stderr.count("\n") == 1
    assert not nxt.exists()


def test_a_report_from_a_log_has_no_simulated_controller_line(slow, tmp_path):
    _, data = slow
    log = _controller_log(tmp_path / "ctl.csv", data)
    res = CliRunner().invoke(main, ["run", SADDLE, "--log", str(log)])
    assert res.exit_code == 0, res.stderr
    assert "eps_p [um]" in res.stdout
    assert "saturated drive" not in res.stdout
    assert "controller " not in res.stdout
    sim = CliRunner().invoke(main, ["run", SADDLE])
    assert "saturated drive" in sim.stdout
    got = _log_json(SADDLE, "--log", str(log))
    assert "controller" not in got
    assert "saturated_samples" not in got
    assert got["measured_from"] == "log"
    # the log's time along the contour (its commanded path from start to end), not cncilc's plan
    moving = float(np.count_nonzero(data["s_mm"] < data["s_mm"].max()) * 0.002)
    assert got["cycle_time_s"] == pytest.approx(moving, rel=0.01)
    assert got["cycle_time_s"] > 2.4 * _log_json(SADDLE)["cycle_time_s"]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_placement_is_monotone_and_on_the_path(seed):
    """Seeded: tips along a reference with noise, pauses and a time warp are placed in order,
    within the tolerance, covering the path."""
    from types import SimpleNamespace

    from cnc_ilc.contour.logs import place_on_path

    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 100.0, 5001)
    P = np.column_stack([s, 10 * np.sin(s / 7.0), np.zeros_like(s)])
    warp = np.cumsum(rng.uniform(0.0, 2.0, 9000))
    warp = 100.0 * warp / warp[-1]
    X = np.column_stack([warp, 10 * np.sin(warp / 7.0), rng.normal(0, 1e-3, len(warp))])
    up = np.array([0.0, 0.0, 3.0])
    X = np.vstack([X[:1] + up, X, X[-1:] + up])      # off the path at both ends
    pl = place_on_path(X, SimpleNamespace(P=P, s=s), 0.01)
    assert np.all(np.diff(pl.s_mm) > 0)
    assert np.all(np.diff(pl.rows) > 0)
    assert pl.covered > 0.99
    assert 0 not in pl.rows
    assert len(X) - 1 not in pl.rows
    assert np.max(np.abs(pl.s_mm - np.interp(X[pl.rows, 0], P[:, 0], s))) < 0.05


def test_a_closed_contour_is_placed_from_its_start_though_the_approach_meets_its_end_first():
    """The butterfly on LinuxCNC: its path ends where it starts, and the approach rapid comes in
    along the path's last stretch, so the first log sample near the path is near its end. The walk
    must start where the machine reaches the start point (before: 3.3 % covered, refused)."""
    from types import SimpleNamespace

    from cnc_ilc.contour.logs import place_on_path

    a = np.linspace(0.0, 2 * np.pi, 4001)
    P = np.column_stack([10 * np.cos(a), 10 * np.sin(a), np.zeros_like(a)])   # closed, start = end
    s = 10 * a
    # the approach: along the circle's last 0.2 rad (just outside it, 5 um), then once around
    b = np.linspace(2 * np.pi - 0.2, 2 * np.pi, 300)
    app = np.column_stack([10.005 * np.cos(b), 10.005 * np.sin(b), np.zeros_like(b)])
    X = np.vstack([app, P[::2]])
    pl = place_on_path(X, SimpleNamespace(P=P, s=s), 0.01)
    assert pl.covered > 0.99
    assert pl.s_mm[0] < 0.05
    assert pl.rows[0] >= len(app) - 1
