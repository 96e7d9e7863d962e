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


@pytest.mark.parametrize("decimals", [0, 1, 2, 4, 8])
def test_compiled_numbers_are_pythons_at_ties_and_edges(decimals):
    """:func:`cnc_ilc.gcode.numbers.fixed_text` against Python's own formatting, word for word, where
    rounding is hardest: exact binary halves at the last decimal (k/2^j, which Python rounds to even),
    the doubles either side of each, values that round up to the next integer, tiny and negative
    zeros, and the largest the compiled loop takes; NaN and inf take Python's path."""
    from cnc_ilc.gcode.numbers import _python_text, fixed_text

    rng = np.random.default_rng(7 + decimals)
    halves = np.concatenate([np.arange(-4096, 4096) / 2.0 ** j for j in range(1, 12)])
    near = np.concatenate([np.nextafter(halves, np.inf), np.nextafter(halves, -np.inf)])
    up = np.array([1 - 0.5 * 10.0 ** -decimals, 9.5 * 10.0 ** -decimals, 99.99995, 0.99995, 1.5, 2.5])
    edge = np.array([0.0, -0.0, 1e-300, -1e-300, 5e-324, -4e-5, 2.0 ** 52 / 10.0 ** decimals * 0.999])
    wide = rng.normal(0, 1, 20000) * 10.0 ** rng.integers(-9, 7, 20000)
    v = np.concatenate([halves, near, up, -up, edge, wide])
    v = v[: len(v) // 2 * 2].reshape(-1, 2)
    assert fixed_text(v, "XC", decimals) == _python_text(v, "XC", decimals)
    assert _python_text(v[:3], "XC", decimals).split("\n") == [
        f"X{_fmt(a, decimals)} C{_fmt(b, decimals)}" for a, b in v[:3]]
    odd = np.array([[np.nan, 1.0], [np.inf, -np.inf], [1e300, 2.0]])
    assert fixed_text(odd, "XC", decimals) == _python_text(odd, "XC", decimals)


@pytest.mark.parametrize("text", ["", "\ufeff", "\n", "X1", "X1\n", "\ufeffX1\r\nY2\rZ3\n\n", "a\n\nb", "é\nX1\n"])
def test_a_file_is_read_in_blocks_as_line_by_line(tmp_path, text):
    """:func:`cnc_ilc.gcode.reader._file_lines` (a megabyte at a time; here 3 characters) gives the
    lines iterating over the file gave, BOM and newlines dropped."""
    from cnc_ilc.gcode.reader import _file_lines

    p = tmp_path / "p.nc"
    p.write_bytes(text.encode("utf-8"))
    with open(p, encoding="utf-8", newline=None) as fh:
        first = fh.readline()
        want = [ln.rstrip("\r\n") for ln in [first.lstrip("\ufeff"), *fh]]
    for size in (3, 1 << 20):
        with open(p, encoding="utf-8", newline=None) as fh:
            assert list(_file_lines(fh, size)) == want


def test_plain_lines_are_the_regular_expressions():
    """The compiled scan for lines of axis words alone accepts exactly what the reader's ``_PLAIN``
    does, on lines that are nearly plain (each a plain line with one character changed or added)."""
    from cnc_ilc.gcode.numbers import plain_lines
    from cnc_ilc.gcode.reader import _PLAIN

    rng = np.random.default_rng(3)
    base = ["X1.5 Y-2 Z.25", "  X10. C+3.0  ", "X1Y2", "B-0.0001", "X1.2.3", "X", "X.", "X-", " ", "",
            "x1", "X 1", "X1 .5", "Y2 G1", "X1;", "X1\tY2", "A9999999999.9999", "U.5V-.5W+5."]
    alphabet = list("XYZABCUVWFGx0123456789.-+ ;()é\t")
    lines = list(base)
    for _ in range(4000):
        ln = list(base[rng.integers(len(base))])
        k = int(rng.integers(len(ln) + 1))
        c = alphabet[rng.integers(len(alphabet))]
        if ln and rng.random() < 0.5:
            ln[min(k, len(ln) - 1)] = c
        else:
            ln.insert(k, c)
        lines.append("".join(ln))
    want = np.array([_PLAIN.fullmatch(ln) is not None for ln in lines])
    np.testing.assert_array_equal(plain_lines(lines), want)
    assert want.sum() > 500
    assert (~want).sum() > 500
    assert plain_lines(["X1\nY2"]) is None


@pytest.mark.parametrize("seed", range(6))
def test_the_writer_follows_plain_lines_as_line_by_line(seed):
    """The writer's copy of the original's modal state, stepped over a replaced contour's lines
    with plain lines unlexed (:func:`cnc_ilc.gcode.writer._follow_span`), is the state line-by-line
    following gives, at every cut of random spans (modal changes, G91, G93, inch, arcs, NURBS)."""
    from cnc_ilc.gcode.reader import Ctx, ModalState
    from cnc_ilc.gcode.writer import _follow, _follow_span

    rng = np.random.default_rng(100 + seed)
    prog = parse_text(_program(rng, 400), "t.nc", AX)
    blocks = list(prog.blocks)
    ctx = Ctx("t.nc", AX, (0.0,) * len(AX))
    one, span = ModalState([0.0] * len(AX)), ModalState([0.0] * len(AX))
    i = 0
    while i < len(blocks):
        j = min(len(blocks), i + int(rng.integers(1, 60)))
        for b in blocks[i:j]:
            _follow(one, b, ctx)
        _follow_span(span, blocks[i:j], ctx)
        assert repr(span) == repr(one), (i, j)
        i = j
    assert one.pos != [0.0] * len(AX)


@pytest.mark.parametrize("seed", range(4))
def test_compiled_plain_words_are_floats_and_long_ones_go_back(seed):
    """The compiled reading of plain words (Clinger's fast path) gives float()'s double, bit for
    bit, for up to 15 significant digits, and hands a longer number back (ok False)."""
    from cnc_ilc.gcode.numbers import plain_values

    rng = np.random.default_rng(seed)
    lut = reader._axis_columns(AX)
    for _ in range(300):
        ints, fracs = int(rng.integers(0, 9)), int(rng.integers(0, 12))
        digits = "".join(str(d) for d in rng.integers(0, 10, ints + fracs))
        word = (rng.choice(["", "-", "+"]) + (digits[:ints] or "0") + "." + digits[ints:]).rstrip()
        vals, given, ok = plain_values(f"X{word} Z1", lut, 1, len(AX))
        significant = len((digits[:ints] + digits[ints:]).lstrip("0"))
        assert ok == (significant <= 15), word
        if ok:
            assert given[0].tolist() == [True, False, True, False, False]
            assert vals[0, 0] == float(word), word
            assert np.signbit(vals[0, 0]) == np.signbit(float(word)), word


def test_a_program_of_long_numbers_reads_as_line_by_line(monkeypatch):
    rng = np.random.default_rng(7)
    lines = ["G21 G90 G94", "G0 X0 Y0 Z0 B0 C0", "G1 F1000"]
    lines += [f"X{v:.17f} Y-0.{k:018d} Z{v * 3:.4f}" for v, k in zip(rng.normal(0, 50, 60), range(60), strict=True)]
    fast, slow = _both("\n".join([*lines, "M30"]) + "\n", True, monkeypatch)
    _same(fast, slow)
