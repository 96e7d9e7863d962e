"""The G-code reader and writer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cnc_ilc.errors import GcodeError, OutputError
from cnc_ilc.gcode import ContourText, parse_text, read_program, render_program
from cnc_ilc.io import write_atomic

from .conftest import wild

AX = ("X", "Y", "Z", "B", "C")


def test_modal_continuation_comments_spaces_case():
    text = """%
(header comment)
g21 g90 g94 ; trailing comment
G0 X1 Y2 Z3 B0 C0
G1 X  16.339 F1200 (inline) Y2.5
x17 ; modal G1, lower case
N40 Y3.0 Z 4
M30
%
"""
    p = parse_text(text, "t.nc", AX)
    feeds = [b for b in p.blocks if b.motion == "feed"]
    assert [b.line_no for b in feeds] == [5, 6, 7]
    assert feeds[0].target[:3] == (16.339, 2.5, 3.0)
    assert feeds[2].target[:3] == (17.0, 3.0, 4.0)
    assert feeds[1].feed == pytest.approx(20.0)   # 1200 mm/min in mm/s
    assert len(p.contours) == 1
    assert p.contours[0].start[:3] == (1.0, 2.0, 3.0)
    assert p.rapid_blocks == 1
    assert p.motion_blocks == 3


def test_units_incremental_and_degrees():
    text = "G20 G91 G94\nG0 X1 B90\nG1 X1 Y-1 C45 F10\nG90 G21\nG1 X5\nM2\nG1 X99\n"
    p = parse_text(text, "t.nc", AX)
    b = [x for x in p.blocks if x.motion]
    assert b[0].target[0] == pytest.approx(25.4)
    assert b[0].target[3] == pytest.approx(math.pi / 2)
    assert b[1].target[:2] == pytest.approx((50.8, -25.4))
    assert b[1].target[4] == pytest.approx(math.pi / 4)
    assert b[1].feed == pytest.approx(10 * 25.4 / 60)
    assert b[2].target[0] == 5.0
    assert len(b) == 3                      # the line after M2 is not read


def test_inverse_time_needs_f_on_every_block():
    good = "G0 X0 Y0 Z0\nG93\nG1 X1 F60\nX2 F30\nG94\n"
    p = parse_text(good, "t.nc", AX)
    f = [b.feed for b in p.blocks if b.motion == "feed"]
    assert f == pytest.approx([1.0, 0.5])
    assert all(b.inverse_time for b in p.blocks
                                                 if b.motion == "feed")
    with pytest.raises(GcodeError, match=r"t.nc:4: G93 feed move without F"):
        parse_text("G0 X0\nG93\nG1 X1 F60\nX2\n", "t.nc", AX)


def test_contours_split_at_rapids():
    text = "G0 X0\nG1 X1 F100\nX2\nG0 Z5\nX10\nG1 X11\nX12\nX13\n"
    p = parse_text(text, "t.nc", AX)
    assert [c.blocks for c in p.contours] == [(1, 2), (5, 6, 7)]
    assert p.contours[1].start[0] == 10.0


@pytest.mark.parametrize(("line", "needle"), [
    ("G2 X1 Y1 I2 J0 F100", "radius to end of arc differs from radius to start: start radius 2.0000 mm, "
                            "end radius 1.4142 mm"),
    ("G03 X1 Y1 R0.5 F100", "arc radius R0.5 mm is less than half the chord (0.7071 mm)"),
    ("G3 X0 Y0 R1 F100", "an R-format arc cannot be a full circle"),
    ("G18 G2 X1 Z1 I1 J0 F100", "word J is not an arc centre offset in G18 (use K and I)"),
    ("G2 X1 Y1 R1 I1 F100", "an arc takes R or centre offsets, not both"),
    ("G2 X1 Y1 F100", "arc with neither R nor I J"),
    ("G2 X2 Y0 I1 P0 F100", "arc turns P0 must be a whole number >= 1"),
    ("G5.1 X1 Y1 I0 J1", "G05.1 quadratic spline is not supported"),
    ("G18 G5.2 X1 Z1 P1 L3", "G05.2 NURBS is only defined in the G17 plane"),
    ("G18 G5 X1 I0 J1 P0 Q1 F100", "G05 is only defined in the G17 plane"),
    ("G05 P10000", "word P is not used by any code on this line"),
    ("G4", "G04 dwell needs P"),
    ("G1 X1 R2 F100", "word R is not used by any code on this line"),
    ("G92 X0", "G92 coordinate offset is not supported"),
    ("G10 L2 P1 X0", "G10 offset setting is not supported"),
    ("G81 X1 Y1 Z-1 R1", "G81 canned cycle is not supported"),
    ("G83 X1 Y1 Z-1 R1 Q1", "G83 canned cycle is not supported"),
    ("O100 sub", "O-word subroutines are not supported"),
    ("#1 = 5", "'#' parameters are not supported"),
    ("G1 X[#1+2]", "'#' parameters are not supported"),
    ("G1 A10", "axis word A is not supported: the machine has axes XYZBC"),
    ("G1 U3", "axis word U is not supported"),
    ("G41 D1", "G41 cutter compensation is not supported"),
    ("G1 X1 Y$", "malformed word"),
    ("G53 G1 X1", "G53 is only supported on a rapid"),
])
def test_refusals_name_file_line_construct(line, needle):
    text = f"G21 G90\nG0 X0 Y0 Z0\n{line}\nM30\n"
    with pytest.raises(GcodeError) as ei:
        parse_text(text, "prog.nc", AX)
    msg = str(ei.value)
    assert msg.startswith("prog.nc:3: ")
    assert needle in msg
    assert "\n" not in msg


def test_boat_reads_in_tcp_mode():
    p = read_program(wild("boat-xyzbc.ngc"), AX, "tcp")
    assert p.coords == "tcp"
    assert p.motion_blocks == 1720
    assert len(p.contours) == 15
    assert p.state["tool"] == 1
    assert p.state["work_offset"] == "G54"
    first = p.blocks[p.contours[0].blocks[0]]
    assert first.inverse_time
    assert first.feed == pytest.approx(67.8035 / 60)
    assert first.target[:3] == (-34.988, -2.0, -1.404)


def test_written_program_reads_back(tmp_path):
    src = "%\n(orig)\nG21 G90 G94 G54\nM3 S1000\nG0 X0 Y0 Z5 B10 C0\nG1 X1 F600\nX2 Y1\n" \
          "G0 Z20\nG1 X3 F300\nM5\nM30\n%\n"
    p = parse_text(src, "o.nc", AX)
    rng = np.random.default_rng(0)
    q = np.column_stack([np.linspace(0.1, 2, 7), rng.uniform(-1, 1, 7), np.full(7, 5.0),
                         np.full(7, 0.2), np.linspace(0, 0.1, 7)])
    rep = {0: ContourText(q, np.full(7, 10.0), False)}
    text = render_program(p, rep, ["made by a test", "config sha256 abc"], 4)
    out = write_atomic(tmp_path / "w.nc", text)
    back = read_program(out, AX)
    assert text.startswith("%\n( made by a test )\n( config sha256 abc )\n(orig)\nG21 G90 G94")
    assert text.rstrip().endswith("M5\nM30\n%")
    assert len(back.contours) == 2
    got, f, inv = back.contour_knots(0)
    np.testing.assert_allclose(got[1:], q, atol=0.5e-4 * math.pi / 180 + 0.5e-4)
    assert f == pytest.approx(10.0)
    assert not inv.any()
    # the untouched contour and the rapids are kept verbatim
    np.testing.assert_allclose(back.contour_knots(1)[0], p.contour_knots(1)[0])


def test_write_atomic_never_overwrites_input(tmp_path):
    src = tmp_path / "in.nc"
    src.write_text("G0 X0\n")
    with pytest.raises(OutputError, match="refusing to overwrite an input file"):
        write_atomic(src, "G0 X1\n", protect=(src,))
    assert src.read_text() == "G0 X0\n"
    assert not list(tmp_path.glob(".*tmp"))


def test_inch_program_is_written_in_inch(tmp_path):
    src = "G20 G90 G94\nG0 X0 Y0 Z1 B10 C0\nG1 X1 F20\nX2 Y0.5\nM30\n"
    p = parse_text(src, "in.nc", AX)
    q = np.array([[25.4 * 1.5, 2.54, 25.4, 0.2, 0.0], [50.8, 12.7, 25.4, 0.2, 0.01]])
    text = render_program(p, {0: ContourText(q, np.full(2, 10.0), False)}, ["t"], 4)
    assert "G1 X1.5 Y0.1 Z1. B11.4592 C0. F23.622" in text     # inch, inch/min, degrees
    back = parse_text(text, "out.nc", AX).contour_knots(0)
    np.testing.assert_allclose(back[0][1:], q, atol=0.5e-4 * 25.4 + 1e-6)
    np.testing.assert_allclose(back[1], 10.0, rtol=1e-4)
