"""Programs read through LinuxCNC's own interpreter (issue 23): ``gcode.interpreter: linuxcnc``,
compared with LinuxCNC's reading of every program its package ships, and the native reader where
it differed from LinuxCNC 2.9. Under CI=true these must run; elsewhere they are skipped when
LinuxCNC is missing, with one line saying why. They start no LinuxCNC (only its interpreter), so
they may run beside the LinuxCNC tests."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from cnc_ilc.cli import main
from cnc_ilc.config import load_config

from .conftest import SAMPLES, require_linuxcnc

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import lcnc_corpus  # noqa: E402

OWORD = SAMPLES / "oword-pocket.ngc"


@pytest.fixture(scope="module")
def interp():
    """LinuxCNC's interpreter is here: or the test is skipped (a failure under CI=true)."""
    from cnc_ilc.linuxcnc.interp import interpreter_missing

    require_linuxcnc(interpreter_missing(), "LinuxCNC's interpreter")


@pytest.fixture(scope="module")
def corpus(interp):
    """Every program of LinuxCNC's package, read by LinuxCNC, by ``--interpreter linuxcnc`` (and
    inspected) and by the native reader."""
    return lcnc_corpus.survey()


def _lc(*sets):
    return load_config(None, ("gcode.interpreter=linuxcnc", *sets))


def _ok(res):
    assert res.exit_code == 0, res.stderr
    return res


def _one_line_error(res, pattern):
    assert res.exit_code == 2, res.stdout
    assert res.stderr.count("\n") == 1, res.stderr
    assert re.search(pattern, res.stderr), res.stderr


# --------------------------------------------------------------------------- the package's programs
def test_every_program_linuxcnc_accepts_on_a_cncilc_machine_reads_and_inspects_as_linuxcnc_reads_it(corpus):
    """Measured: 192 programs, LinuxCNC accepts 127, 36 move, 35 on a cncilc machine; all but the 3
    that rigid-tap or cut threads in a cycle (G33.1, G76: the preview module crashes on them; refused
    in one line) agree to < 2e-12 mm and 2e-12 relative, and inspect (threading.ngc's G33 moves
    among them)."""
    on = [r for r in corpus if r.machine]
    assert len(on) >= 30                                     # the package's programs are there
    for r in on:
        rd = r.linuxcnc
        if "spindle-synchronised" in rd.error:
            assert re.fullmatch(r"\S+:\d+: LinuxCNC: G(33\.1|76) is spindle-synchronised motion, which cncilc "
                                r"cannot run \(it has no spindle\) and LinuxCNC's preview module crashes on",
                                rd.error), rd.error
            continue
        assert rd.error == "", (r.file, rd.error)
        assert rd.moves == r.moves, r.file
        assert rd.end_err is not None, r.file
        assert rd.end_err <= lcnc_corpus.END_TOL, (r.file, rd.end_err)
        assert rd.length_rel <= lcnc_corpus.LENGTH_TOL, (r.file, rd.length_rel)
        assert rd.inspects, r.file
    assert sum("spindle-synchronised" in r.linuxcnc.error for r in on) <= 3


def test_where_both_read_a_program_the_native_reader_agrees_with_linuxcnc(corpus):
    """Measured: the native reader reads 8 of the 35 (it refuses O-words, parameters, cutter
    compensation, offsets, canned cycles, each naming `--interpreter linuxcnc`); all 8 agree."""
    both = [r for r in corpus if r.machine and not r.native.error]
    assert len(both) >= 5
    for r in both:
        assert r.native.agrees, (r.file, r.native)
    hinted = [r for r in corpus if r.machine and r.native.error and not r.linuxcnc.error]
    assert hinted
    assert all("`--interpreter linuxcnc` reads it" in r.native.error for r in hinted)


def test_the_readme_table_is_the_survey(corpus):
    """The G-code page's corpus table is what scripts/lcnc_corpus.py --readme writes from this survey."""
    text = (ROOT / "docs" / "gcode.md").read_text()
    got = text.split("<!-- corpus:begin -->\n", 1)[1].split("\n<!-- corpus:end -->", 1)[0]
    assert got == lcnc_corpus.table(corpus)


# --------------------------------------------------------------------------- O-words, end to end
def test_an_oword_program_inspects_runs_and_compensates_through_linuxcnc(interp, tmp_path):
    """The pocket sample (a subroutine called in a while loop, # parameters): read by LinuxCNC,
    run, learned. Measured: eps_p RMS 0.701 -> 0.124 um in 3 iterations (82.3 %)."""
    r = CliRunner()
    ins = json.loads(_ok(r.invoke(main, ["inspect", str(OWORD), "--interpreter", "linuxcnc", "--json"])).stdout)
    assert (ins["motion_blocks"], ins["contours"], ins["warnings"]) == (21, 1, [])
    # the wall: 2 x (4 x 28 mm sides + 4 quarter circles of 6 mm) + the 3 mm step down, 2 mm plunge
    wall = 4 * 28 + 2 * np.pi * 6
    from cnc_ilc.gcode.programs import read

    assert read(OWORD, _lc()).feed_length_mm() == pytest.approx(2 * wall + 3 + 7, rel=1e-12)
    run = json.loads(_ok(r.invoke(main, ["run", str(OWORD), "--interpreter", "linuxcnc", "--json",
                                         "--quiet"])).stdout)
    out = tmp_path / "ow"
    comp = json.loads(_ok(r.invoke(main, ["compensate", str(OWORD), "--interpreter", "linuxcnc", "--iters", "3",
                                          "--out-dir", str(out), "--json", "--quiet"])).stdout)
    rms = [it["eps_p_rms_um"] for it in comp["iterations"]]
    assert rms[0] == pytest.approx(run["eps_p_rms_um"], rel=1e-9)
    assert rms[-1] <= 0.3 * rms[0]
    text = (out / "oword-pocket.iter1.nc").read_text()
    assert "read by LinuxCNC's interpreter" in text
    assert f"source: {OWORD}" in text
    assert "#" not in text                                           # flattened
    assert not re.search(r"^\s*o\d", text, re.M | re.I)
    # `run` of the learned program measures it against the original, as compensate did
    it1 = json.loads(_ok(r.invoke(main, ["run", str(out / "oword-pocket.iter1.nc"), "--interpreter", "linuxcnc",
                                         "--json", "--quiet"])).stdout)
    assert it1["eps_p_rms_um"] == pytest.approx(rms[1], rel=1e-6)


def test_learning_through_linuxcnc_equals_learning_on_the_same_path_written_flat(interp, tmp_path):
    """The O-word program and its flattened twin (cncilc's writer, no learned contour) learn alike."""
    from cnc_ilc.gcode import render_program
    from cnc_ilc.gcode.programs import read
    from cnc_ilc.ilc.compensate import compensate

    flat = tmp_path / "flat.ngc"
    flat.write_text(render_program(read(OWORD, _lc()), {}, ["flat twin"], 4))
    a = compensate(str(OWORD), _lc(), iters=2, out_dir=tmp_path / "a")
    b = compensate(str(flat), load_config(None), iters=2, out_dir=tmp_path / "b")
    assert len(a.iterations) == len(b.iterations) == 3
    for x, y in zip(a.iterations, b.iterations, strict=True):
        assert x.metrics.eps_p_rms_um == pytest.approx(y.metrics.eps_p_rms_um, rel=1e-6)
        assert x.metrics.eps_o_rms_rad == pytest.approx(y.metrics.eps_o_rms_rad, rel=1e-6, abs=1e-12)


# --------------------------------------------------------------------------- what LinuxCNC's reading holds
def _write(tmp_path, name, text) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_units_offsets_and_cutter_compensation_are_applied_as_linuxcnc_applies_them(interp, tmp_path):
    """G20, G92, G10 L2 with a rotation, G41: cncilc's blocks are LinuxCNC's moves (scripts/lcnc_reference)."""
    from cnc_ilc.gcode.programs import read

    p = _write(tmp_path, "off.ngc", "G20 G90 G17\nG10 L2 P1 X1 Y0.5 R30\nG54\nG0 X0 Y0 Z0.1\nG92 X0.2\n"
                                    "G1 X1 Y0 F20\nG3 X1 Y1 I0 J0.5\nG92.1\nG40 G1 X2 Y1\nG41 D1 G1 X2.5 Y2\n"
                                    "X3 Y2\nG40 G1 X3 Y3\nG10 L2 P1 X0 Y0 R0\nM2\n")
    cfg = load_config(None, ("gcode.interpreter=linuxcnc", "tools.1.length_mm=0"))
    ref = lcnc_corpus.reference(p, cfg.tools)
    assert ref["error"] == ""
    prog = read(p, cfg)
    got = lcnc_corpus.program_moves(prog)
    want = np.array([m[1:] for m in ref["moves"]])
    assert got.shape == want.shape
    assert np.abs(got - want).max() <= 1e-9
    assert prog.feed_length_mm() == pytest.approx(ref["feed_mm"], rel=1e-12)
    assert got[0, 0] == pytest.approx(25.4 * 1.0, abs=1e-9)        # G54 X1 in (rotated about its origin)


def test_tools_come_from_the_config_and_an_unknown_length_is_refused(interp, tmp_path):
    """T1 M6 G43 H1 with the config's tools: the block's tool is 1 and Z the tip's (LinuxCNC's
    Z after G43 without a Z move is the programmed Z minus the length)."""
    from cnc_ilc.gcode.programs import read

    p = _write(tmp_path, "t.ngc", "G21\nT1 M6\nG43 H1\nG0 X1 Y2\nG1 X3 F100\nG43.1 Z7\nG1 X4\nM2\n")
    cfg = _lc("tools.1.length_mm=12.5", "tools.2.length_mm=30")
    r = CliRunner().invoke(main, ["inspect", str(p), "-c", "configs/micromill.yaml", "--interpreter", "linuxcnc",
                                  "--set", "tools.1.length_mm=12.5"])
    _one_line_error(r, rf"^cncilc: error: {re.escape(str(p))}:6: LinuxCNC: a tool length offset of 7 mm, which no "
                       r"tool of the config's tools table has \(it lists T1 12.5 mm\)$")
    p.write_text("G21\nT1 M6\nG43 H1\nG0 X1 Y2\nG1 X3 F100\nT2 M6 G43 H2\nG1 X4\nM2\n")
    prog = read(p, cfg)
    assert [(b.tool, b.target[2]) for b in prog.blocks] == [(1, -12.5), (1, -12.5), (2, -12.5)]


def test_linuxcncs_errors_are_one_line_with_file_and_line(interp, tmp_path):
    r = CliRunner()
    bad = _write(tmp_path, "bad.ngc", "G21\nG0 X1\nG1 X2 Q5 F100\nM2\n")
    _one_line_error(r.invoke(main, ["inspect", str(bad), "--interpreter", "linuxcnc"]),
                    rf"^cncilc: error: {re.escape(str(bad))}:3: LinuxCNC: Q word with no G5, G10")
    thread = _write(tmp_path, "thr.ngc", "G21\nG0 X1 Z1\nG76 P0.05 Z-1 I-.075 J0.008 K0.045 Q29.5 L2 E0.045\nM2\n")
    _one_line_error(r.invoke(main, ["run", str(thread), "--interpreter", "linuxcnc"]),
                    rf"{re.escape(str(thread))}:3: LinuxCNC: G76 is spindle-synchronised motion")
    uvw = _write(tmp_path, "u.ngc", "G21\nG1 U3 F100\nM2\n")
    _one_line_error(r.invoke(main, ["inspect", str(uvw), "--interpreter", "linuxcnc"]),
                    r":2: LinuxCNC: Bad character 'u' used$")       # the axis mask: bc5 has no U
    noend = _write(tmp_path, "noend.ngc", "G21\nG1 X1 F100\n")
    _one_line_error(r.invoke(main, ["inspect", str(noend), "--interpreter", "linuxcnc"]),
                    r":3: LinuxCNC: File ended with no percent sign or program end$")


def test_g33_inspects_at_its_f_and_nothing_runs_it(interp, tmp_path):
    """A G33 (spindle-synchronised) move: its path read, its lines kept, inspect warns in one line;
    run, compensate and learn refuse it at its first line, writing nothing. A G1 after it is not
    taken for G33 (the module's state comes a block late), nor a G1 in a subroutine."""
    from cnc_ilc.gcode.programs import read

    r = CliRunner()
    src = ("G21 G90 G94\nS500 M3\nG0 X0 Y0 Z5\nG1 Z0 F100\nG33 Z-4 K1\nG1 X2\n"
           "o<pass> sub\nG1 X3 Z-4\no<pass> endsub\no<pass> call\nG33 Z0 K[0.5*2]\nG0 Z5\nM2\n")
    p = _write(tmp_path, "thread.ngc", src)
    prog = read(p, _lc())
    assert prog.synced_lines == (5, 11)
    assert [(b.line_no, "G33" in b.codes) for b in prog.blocks if b.motion == "feed"] == [
        (4, False), (5, True), (6, False), (8, False), (11, True)]
    assert [b.target[2] for b in prog.blocks if b.line_no in (5, 11)] == [-4.0, 0.0]
    assert prog.feed_length_mm() == pytest.approx(5 + 4 + 2 + 1 + 4, rel=1e-12)
    got = json.loads(_ok(r.invoke(main, ["inspect", str(p), "--interpreter", "linuxcnc", "--json"])).stdout)
    assert [w for w in got["warnings"] if "G33" in w] == [
        f"{p}:5: G33 (spindle-synchronised, on 2 line(s)) is read at the F in effect, as AXIS previews it: its "
        "feed is the spindle's (S × K), which cncilc does not have, so run, compensate and learn refuse it"]
    pattern = rf"^cncilc: error: {re.escape(str(p))}:5: G33 is spindle-synchronised motion .*; `cncilc inspect` reads"
    out = tmp_path / "out"
    for args in (["run", str(p)], ["compensate", str(p), "--iters", "1", "--out-dir", str(out)]):
        _one_line_error(r.invoke(main, [*args, "--interpreter", "linuxcnc"]), pattern)
    assert not out.exists()
    _one_line_error(r.invoke(main, ["inspect", str(p)]), r":5: .*; `--interpreter linuxcnc` reads it$")


def test_m428_switches_to_tcp_as_the_sample_configs_do(interp, tmp_path):
    """M428 (TCP kinematics) is accepted on a program read in tcp coordinates, refused in axis ones."""
    from cnc_ilc.gcode.programs import read

    p = _write(tmp_path, "tcp.ngc", "G21\nM428\nG0 X0 Y0 Z10 B0 C0\nG1 X5 F100\nM429\nM2\n")
    cfg = load_config(str(ROOT / "configs/xyzbc-trt.yaml"), ("gcode.interpreter=linuxcnc",))
    assert read(p, cfg, coords="tcp").motion_blocks == 1
    r = CliRunner().invoke(main, ["inspect", str(p), "-c", "configs/xyzbc-trt.yaml", "--interpreter", "linuxcnc",
                                  "--coords", "axis"])
    _one_line_error(r, r":3: LinuxCNC: M428/M430 switched LinuxCNC to TCP kinematics: read the program with "
                       r"--coords tcp$")


# --------------------------------------------------------------------------- the native reader, as LinuxCNC 2.9
def test_native_errors_say_when_linuxcncs_interpreter_reads_the_program(interp):
    r = CliRunner().invoke(main, ["inspect", str(OWORD)])
    _one_line_error(r, r"oword-pocket.ngc:6: '#' parameters are not supported; `--interpreter linuxcnc` reads it$")


def test_native_warns_of_a_file_linuxcnc_refuses_and_moves_on_a_bare_g0(tmp_path):
    """No '%' and no M2/M30: a warning (LinuxCNC refuses such a file). A G0 with no axis words is a
    move to where the axes are, as in LinuxCNC 2.9 (it ends a contour)."""
    from cnc_ilc.gcode import read_program

    p = _write(tmp_path, "a.ngc", "G21 G90\nG0 X1\nG1 X2 F100\nG0\nG1 X3\n")
    prog = read_program(p, ("X", "Y", "Z"))
    assert [w.kind for w in prog.warnings] == ["program"]
    assert "LinuxCNC refuses it" in prog.warnings[0]
    assert [b.motion for b in prog.blocks] == [None, "rapid", "feed", "rapid", "feed"]
    assert len(prog.contours) == 2
    res = CliRunner().invoke(main, ["inspect", str(p), "-c", "configs/micromill.yaml", "--json"])
    assert any("neither '%' nor M2/M30" in w for w in json.loads(_ok(res).stdout)["warnings"])
    p.write_text("%\nG21 G90\nG0 X1\nG1 X2 F100\n%\n")
    assert read_program(p, ("X", "Y", "Z")).warnings == ()


def test_a_cam_program_with_g93_reads_alike_through_both_readers(interp):
    """boat-xyzbc (G93 and G94, 15 contours): LinuxCNC's reading is the native one, block for block
    (targets to 1e-9 mm and rad, feeds to 1e-12 relative; measured 0 and 4e-16). Under G93 the
    interpreter sends length × F, from which F comes back."""
    from cnc_ilc.gcode.programs import read

    boat = Path("../shared/gcode-wild/boat-xyzbc.ngc")
    if not boat.is_file():
        pytest.skip("../shared/gcode-wild/boat-xyzbc.ngc is not here")
    cfgs = [load_config(str(ROOT / "configs/xyzbc-trt.yaml"), (f"gcode.interpreter={i}",))
            for i in ("native", "linuxcnc")]
    nat, lc = (read(boat, c) for c in cfgs)
    a, b = ([x for x in p.blocks if x.motion] for p in (nat, lc))
    assert len(a) == len(b) > 1000
    assert len(nat.contours) == len(lc.contours) == 15
    assert np.abs(np.array([x.target for x in a]) - np.array([x.target for x in b])).max() <= 1e-9
    assert [x.inverse_time for x in a] == [x.inverse_time for x in b]
    assert any(x.inverse_time for x in a)
    fa, fb = (np.array([x.feed for x in blocks if x.motion == "feed"]) for blocks in (a, b))
    np.testing.assert_allclose(fb, fa, rtol=1e-12)


def test_path_control_and_inverse_time_on_the_moving_line_read_as_the_native_reader_reads_them(interp, tmp_path):
    """The preview module reports modes a line late; G61, G64 P, G93 on the moving line itself are
    taken from that line: every motion block has the native reader's tolerance, feed and G93 flag."""
    from cnc_ilc.gcode.programs import read

    p = _write(tmp_path, "pm.ngc", "G21 G90\nG0 X0 Y0\nG61 G1 X10 F1000\nG64 P0.01 G1 Y10\nX0\n"
                                   "G93 G1 X5 F60\nG94 G1 X0 F500\nG20 G64 P0.001 G1 X0.1\nM2\n")
    cfgs = [load_config("configs/micromill.yaml", (f"gcode.interpreter={i}",)) for i in ("native", "linuxcnc")]
    progs = [read(p, c) for c in cfgs]
    moving = [[i for i, b in enumerate(q.blocks) if b.motion] for q in progs]
    tol = [q.path_tolerance_at(m) for q, m in zip(progs, moving, strict=True)]
    np.testing.assert_array_equal(tol[0], tol[1])                 # NaN: no mode set yet
    tol = tol[1].tolist()
    assert tol[1:4] == [-1.0, 0.01, 0.01]
    assert tol[-1] == pytest.approx(0.0254)
    feeds = [[(round(q.blocks[i].feed, 12), q.blocks[i].inverse_time) for i in m[1:]]
             for q, m in zip(progs, moving, strict=True)]
    assert feeds[0] == feeds[1]
    assert (1.0, True) in feeds[1]


def test_curves_after_an_arc_keep_the_arcs_end_and_lie_on_the_native_readers_cubic(interp, tmp_path):
    """The preview module cuts G5 / G5.2 curves into chords at the Z of the last straight move, stale
    after an arc (a preview bug): cncilc keeps the position reached. The chords' ends lie on the
    cubic Bézier the native reader draws for the same G5 (start, start + (I, J), end + (P, Q), end),
    at the module's parameters, to 1e-9 mm."""
    from cnc_ilc.gcode.programs import read

    p = _write(tmp_path, "curves.ngc", "G21 G90\nG0 X0 Y0 Z0\nG1 Z-1 F100\nG2 X10 Y0 Z-2 I5 J0\n"
                                       "G5.2 X10 Y0 P1 L3\nX15 Y5 P1\nX20 Y0 P1\nG5.3\nG5 X30 Y0 I2 J2 P2 Q-2\nM2\n")
    prog = read(p, load_config("configs/micromill.yaml", ("gcode.interpreter=linuxcnc",)))
    curve = [b for b in prog.blocks if b.line_no in (8, 9)]
    assert len(curve) > 10
    assert {b.target[2] for b in curve} == {-2.0}
    p0, p1, p2, p3 = (np.array(v, float) for v in ((20, 0), (22, 2), (32, -2), (30, 0)))   # end + (P, Q)
    def bez(u):
        return (1 - u) ** 3 * p0 + 3 * (1 - u) ** 2 * u * p1 + 3 * (1 - u) * u ** 2 * p2 + u ** 3 * p3

    g5 = np.array([b.target[:2] for b in curve if b.line_no == 9])
    n = len(g5)                                # the module's 15 chords per control point, uniform in u
    assert n == 4 * 15
    np.testing.assert_allclose(g5, [bez(j / n) for j in range(1, n + 1)], rtol=0, atol=1e-9)


def test_learn_from_a_log_of_an_oword_program_writes_it_flattened(interp, tmp_path):
    """`learn --interpreter linuxcnc` from a trace of the O-word program: the next program is the
    flattened one, and `run` of it measures against the O-word original."""
    r = CliRunner()
    log, nxt = tmp_path / "t.csv", tmp_path / "next.nc"
    _ok(r.invoke(main, ["run", str(OWORD), "--interpreter", "linuxcnc", "--trace", str(log), "--quiet"]))
    out = _ok(r.invoke(main, ["learn", str(OWORD), "--current", str(OWORD), "--log", str(log), "--interpreter",
                              "linuxcnc", "-o", str(nxt), "--json"]))
    before = json.loads(out.stdout)["eps_p_rms_um"]
    text = nxt.read_text()
    assert "written flattened" in text
    assert "#<" not in text
    after = json.loads(_ok(r.invoke(main, ["run", str(nxt), "--interpreter", "linuxcnc", "--json",
                                           "--quiet"])).stdout)
    assert after["measured_against"] == str(OWORD)
    assert after["eps_p_rms_um"] < 0.7 * before
