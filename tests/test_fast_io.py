"""The vectorised paths of reading and writing programs give what the line-by-line paths give.

Reading back a compensated program (tens of thousands of lines of axis words alone) and writing a
learned contour are done in batches (:func:`cnc_ilc.gcode.reader.read_plain`,
:func:`cnc_ilc.gcode.writer.format_moves`, the compact program's arrays); each is compared here, on
seeded random programs and values, with the one-line-at-a-time reading or formatting it replaces.
"""

from __future__ import annotations

import numpy as np
import pytest

import cnc_ilc.gcode.reader as reader
from cnc_ilc.errors import GcodeError
from cnc_ilc.gcode import parse_text
from cnc_ilc.gcode.writer import _fmt, _move_pieces, format_move, format_moves, format_numbers

AX = ("X", "Y", "Z", "B", "C")

#: lines that change the modal state between runs of plain lines, or are not plain themselves
MODAL = ["G91", "G90", "G20", "G21", "G0", "G1", "G1 F300", "F1500", "G93 G1 X1 F20\nY2 F30\nG94 F900",
         "M3 S1000", "G43 H2", "G49", "(a comment)", "X1 (comment)", "G4 P0.5", "x2 y3", "\tX1",
         "G64 P0.01", "G61", "G0 X0 Y0 Z5", "%", "G91 G2 X1 Y0 I0.5 J0\nG90 G1", "N10 X2", "G5.2 X0 Y0 P1 L3\n"
         "X1 Y1 P1\nX2 Y0 P1\nG5.3\nG1"]


def _number(rng) -> str:
    v = rng.normal(0, 80) * 10.0 ** rng.integers(-3, 2)
    form = rng.integers(0, 5)
    if form == 0:
        return f"{v:.{rng.integers(0, 6)}f}"
    if form == 1:
        return f"{int(v)}."                               # "12."
    if form == 2:
        return f"+{abs(v):.3f}"
    if form == 3:
        return f"{'-' if v < 0 else ''}.{rng.integers(0, 999):03d}"   # ".5", "-.25"
    return str(int(v))


def _plain(rng) -> str:
    letters = list(rng.permutation(AX)[: rng.integers(1, 6)])
    return (" " * int(rng.integers(0, 2))).join(f"{a}{_number(rng)}" for a in letters)


def _program(rng, n: int) -> str:
    lines = ["G21 G90 G94", "G0 X0 Y0 Z0 B0 C0", "G1 F1000"]
    for _ in range(n):
        r = rng.random()
        lines.append(rng.choice(MODAL) if r < 0.08 else _plain(rng))
    return "\n".join([*lines, "M30"]) + "\n"


def _both(text: str, compact: bool, monkeypatch):
    """The program as read with plain lines batched, and with every line read on its own."""
    def read():
        try:
            return parse_text(text, "t.nc", AX, compact_blocks=compact)
        except GcodeError as exc:
            return str(exc)
    fast = read()
    with monkeypatch.context() as m:
        m.setattr(reader, "plain_state", lambda st: False)
        slow = read()
    return fast, slow


def _same(a, b) -> None:
    if isinstance(a, str) or isinstance(b, str):
        assert a == b
        return
    assert repr(list(a.blocks)) == repr(list(b.blocks))          # repr: NaN feeds compare equal
    assert len(a.contours) == len(b.contours)
    for x, y in zip(a.contours, b.contours, strict=True):
        assert (x.start, x.approach_from) == (y.start, y.approach_from)
        assert list(x.blocks) == list(y.blocks)
    assert a.path_modes == b.path_modes
    assert a.state == b.state
    assert a.iteration == b.iteration


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("compact", [False, True])
def test_batched_plain_lines_read_as_line_by_line(seed, compact, monkeypatch):
    rng = np.random.default_rng(seed)
    monkeypatch.setattr(reader, "PLAIN_BATCH", int(rng.integers(1, 40)))   # batches end anywhere
    fast, slow = _both(_program(rng, 400), compact, monkeypatch)
    assert not isinstance(fast, str), fast
    _same(fast, slow)


@pytest.mark.parametrize("bad", ["X1 X2", "X1 A2", "Y1 U3", "X1 Y2 Z3 B4 C5 X6"])
def test_a_bad_plain_line_fails_as_line_by_line(bad, monkeypatch):
    lines = ["G21 G90 G94", "G1 F1000", "X1 Y1", "X2 Y2", bad, "X3", "M30"]
    fast, slow = _both("\n".join(lines) + "\n", True, monkeypatch)
    assert isinstance(fast, str)
    assert fast == slow
    assert "t.nc:5" in fast


def test_a_compact_program_splits_its_contours_as_a_full_one():
    text = "\n".join(["G21 G90 G94", "G0 X0 Y0 Z5", "G1 F600 Z0", "X1", "M8", "X2 Y1", "G4 P0.2", "X3",
                      "G0 Z5", "G0 X5", "G1 Z0", "Y4", "G0 Z5", "M30"]) + "\n"
    a = parse_text(text, "t.nc", AX)
    b = parse_text(text, "t.nc", AX, compact_blocks=True)        # no source text, no codes
    assert len(a.contours) == 3
    assert len(b.contours) == 3
    for x, y in zip(a.contours, b.contours, strict=True):
        assert (x.start, x.approach_from, list(x.blocks)) == (y.start, y.approach_from, list(y.blocks))
    for k in range(len(a.contours)):
        for x, y in zip(a.contour_knot_data(k), b.contour_knot_data(k), strict=True):
            np.testing.assert_array_equal(x, y)


def _values(rng, n: int) -> np.ndarray:
    """Values that stress formatting: ties at the last decimal, negative zeros, large and tiny."""
    v = rng.normal(0, 100, (n, 5)) * 10.0 ** rng.integers(-6, 3, (n, 5))
    v[rng.random((n, 5)) < 0.1] = -0.0
    v[rng.random((n, 5)) < 0.1] = -0.00004
    v[rng.random((n, 5)) < 0.1] = 0.00005
    v[rng.random((n, 5)) < 0.1] = np.round(v[rng.random((n, 5)) < 0.1].mean() if n else 0.0, 2)
    return v


@pytest.mark.parametrize("decimals", [0, 1, 4, 6])
@pytest.mark.parametrize("metric", [True, False])
def test_moves_formatted_together_as_one_by_one(decimals, metric):
    rng = np.random.default_rng(decimals * 2 + metric)
    q = _values(rng, 500)
    assert format_moves(AX, q, decimals, metric) == [format_move(AX, row, decimals, metric, prefix="") for row in q]
    # a replaced contour's blocks as the writer passes them on: F words where given, G1 on the first
    words = [None if j and rng.random() < 0.5 else f"F{j}" for j in range(len(q))]
    got = "\n".join(_move_pieces(AX, q, decimals, metric, words))
    want = [format_move(AX, row, decimals, metric, w, prefix="G1" if j == 0 else "")
            for j, (row, w) in enumerate(zip(q, words, strict=True))]
    assert got == "\n".join(want)
    f = q[:, 0] * 60.0
    assert format_numbers(f, decimals) == [_fmt(v, decimals) for v in f]
    assert format_moves(AX, q[:0], decimals, metric) == []
    assert format_numbers(f[:0], decimals) == []
