"""The reader: each line is lexed into words, the words are checked against the modal groups, and
the line's codes are executed in LinuxCNC's order of execution by one handler per code family
against a :class:`ModalState`. New codes are a row of ``CODES``, not a branch of a long function.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import GcodeError
from ..notices import Notice
from ..units import DEG, is_rotary
from . import curves
from .model import PATH_STOP, Block, CompactBlocks, Contour, Program

INCH = 25.4

_WORD = re.compile(r"([A-Z])([-+]?(?:\d+\.?\d*|\.\d+))")
_AXIS_LETTERS = "XYZABCUVW"
#: words other than G, M and axes, and the codes that use each (a word nothing on its line uses
#: is an error, as in LinuxCNC)
_PARAM_WORDS = "FNSTHDPQRIJKL"


# --------------------------------------------------------------------------- lexing
def strip_comments(line: str, path: str, no: int) -> str:
    """The line without its ``( )`` and ``;`` comments."""
    if "(" not in line and ";" not in line:
        if ")" in line:
            raise GcodeError(path, no, "')' without '('")
        return line
    out = []
    depth = 0
    for ch in line:
        if depth:
            if ch == ")":
                depth = 0
            elif ch == "(":
                raise GcodeError(path, no, "nested comment '(' is not supported")
            continue
        if ch == "(":
            depth = 1
        elif ch == ";":
            break
        else:
            out.append(ch)
    if depth:
        raise GcodeError(path, no, "unclosed comment '('")
    return "".join(out)


@dataclass
class Words:
    """The words of one line: G and M codes (canonical names ``G1``, ``G90.1``, ``M3``), axis words
    (raw numbers, program units) and the other words by letter."""

    g: list[str] = field(default_factory=list)
    m: list[str] = field(default_factory=list)
    axes: dict[str, float] = field(default_factory=dict)
    params: dict[str, float] = field(default_factory=dict)
    used: set[str] = field(default_factory=set)
    raw: dict[str, str] = field(default_factory=dict)      # parameter words as written

    def take(self, letter: str) -> float | None:
        """The value of a parameter word, marking it used."""
        if letter in self.params:
            self.used.add(letter)
            return self.params[letter]
        return None


def _code_name(letter: str, value: str) -> str:
    v = float(value)
    return f"{letter}{v:g}" if abs(v - round(v)) > 1e-9 else f"{letter}{round(v)}"


def lex(compact: str, axes: tuple[str, ...], path: str, no: int) -> Words:
    """Split a comment-free, space-free, upper-case line into :class:`Words`."""
    w = Words()
    end = 0
    for mt in _WORD.finditer(compact):
        if mt.start() != end:
            break
        letter, val = mt.group(1), mt.group(2)
        end = mt.end()
        if letter == "G":
            w.g.append(_code_name("G", val))
        elif letter == "M":
            w.m.append(_code_name("M", val))
        elif letter in _AXIS_LETTERS:
            if letter not in axes:
                raise GcodeError(path, no, f"axis word {letter} is not supported: the machine "
                                           f"has axes {''.join(axes)}")
            if letter in w.axes:
                raise GcodeError(path, no, f"axis word {letter} given twice")
            w.axes[letter] = float(val)
        elif letter in _PARAM_WORDS:
            if letter in w.params:
                raise GcodeError(path, no, f"word {letter} given twice")
            w.params[letter] = float(val)
            w.raw[letter] = val
        else:
            raise GcodeError(path, no, f"word {letter} is not supported")
    if end != len(compact):
        raise GcodeError(path, no, f"malformed word at {compact[end:end + 12]!r}")
    return w


# --------------------------------------------------------------------------- modal state
@dataclass
class ModalState:
    """The interpreter's state between lines (LinuxCNC's modal groups and current position).

    ``pos`` is in program coordinates, mm and rad; ``feed`` in mm/s (G94) or 1/s (G93).
    """

    pos: list[float]
    motion: str | None = None          # G0 G1 G2 G3 G5
    plane: str = "G17"
    units_mm: bool = True
    absolute: bool = True
    arc_absolute: bool = False         # G90.1 (else G91.1, the default)
    inverse_time: bool = False
    feed: float = float("nan")
    path_control: str = "G64"          # LinuxCNC's start-up mode
    #: the blending tolerance in effect, mm: PATH_STOP (G61, G61.1), 0 (G64 without P: LinuxCNC's
    #: rule), P in mm (G64 P), or PATH_UNSET (no mode set: the config's ``feed.path_tolerance_mm``)
    path_tol_mm: float = float("nan")
    #: (block index, path_tol_mm) at each change of path control, in block order
    path_modes: list = field(default_factory=list)
    work_offset: str = "G54"
    tool: int | None = None
    length_offset: float | None = None
    spindle: str | None = None
    ended: bool = False
    g5_last: tuple[float, float] | None = None   # the previous G05's end control offset (P, Q)
    g5_before: str | None = None       # the motion mode a G05 line found (G05 is not modal in LinuxCNC 2.9)
    nurbs: list | None = None          # an open G05.2 block: control points (x, y, weight), mm
    nurbs_order: int = 3
    f_word: str | None = None          # the last F word as written (the writer restores it)

    def scale(self, letter: str) -> float:
        """Factor from a word's program unit to mm or rad."""
        return DEG if is_rotary(letter) else (1.0 if self.units_mm else INCH)

    def record(self) -> dict:
        return {"work_offset": self.work_offset, "tool": self.tool, "length_offset": self.length_offset,
                "spindle": self.spindle, "path_control": self.path_control}


@dataclass
class Line:
    """One line being executed: its words and what its handlers produce."""

    no: int
    raw: str
    words: Words
    codes: list[str] = field(default_factory=list)
    motion: str | None = None          # "rapid" / "feed" / None
    target: tuple[float, ...] | None = None
    via: list[tuple[float, ...]] = field(default_factory=list)
    dwell_s: float = 0.0
    machine_coords: bool = False       # G53 on this line
    arc: tuple | None = None           # a G02/G03: (plane, centre (2,), rotation), see Block.arc


@dataclass(frozen=True)
class Ctx:
    """What handlers need beyond the state: the file, the machine's axes and its home position."""

    path: str
    axes: tuple[str, ...]
    home: tuple[float, ...]

    def err(self, line: Line, msg: str) -> GcodeError:
        return GcodeError(self.path, line.no, msg)


Handler = Callable[[ModalState, Line, Ctx, str], None]


# --------------------------------------------------------------------------- handlers
def _set_feed_mode(st: ModalState, ln: Line, ctx: Ctx, code: str) -> None:
    st.inverse_time = code == "G93"
    st.feed = float("nan")


def _set_units(st: ModalState, ln: Line, ctx: Ctx, code: str) -> None:
    st.units_mm = code == "G21"


def _set_plane(st: ModalState, ln: Line, ctx: Ctx, code: str) -> None:
    st.plane = code


def _set_distance(st: ModalState, ln: Line, ctx: Ctx, code: str) -> None:
    st.absolute = code == "G90"


def _set_arc_distance(st: ModalState, ln: Line, ctx: Ctx, code: str) -> None:
    st.arc_absolute = code == "G90.1"


def _set_work_offset(st: ModalState, ln: Line, ctx: Ctx, code: str) -> None:
    st.work_offset = code


def _set_length_offset(st: ModalState, ln: Line, ctx: Ctx, code: str) -> None:
    """G43 Hn: the length of tool n applies (no H: the tool selected by T); G49: none."""
    if code == "G49":
        st.length_offset = None
        return
    h = ln.words.take("H")
    if h is not None and (h < 0 or abs(h - round(h)) > 1e-9):
        raise ctx.err(ln, f"G43 H{h:g}: H must be a tool number")
    st.length_offset = float(round(h)) if h is not None else (float(st.tool) if st.tool is not None else None)


def _set_path_control(st: ModalState, ln: Line, ctx: Ctx, code: str) -> None:
    if code == "G64":
        p, q = ln.words.take("P"), ln.words.take("Q")
        if p is not None and p < 0:
            raise ctx.err(ln, f"G64 P{p:g}: the blending tolerance must not be negative")
        st.path_control = "G64" + (f" P{p:g}" if p is not None else "") + (f" Q{q:g}" if q is not None else "")
        tol = 0.0 if p is None else p * st.scale("X")     # P in program units (G20: inch)
    else:
        st.path_control = code
        tol = PATH_STOP
    st.path_tol_mm = tol
    st.path_modes.append((ln.no - 1, tol))   # one block per source line


def _record(st: ModalState, ln: Line, ctx: Ctx, code: str) -> None:
    """Codes that only need recording (G40 cutter compensation off, G80 canned cycle off)."""


def _dwell(st: ModalState, ln: Line, ctx: Ctx, code: str) -> None:
    p = ln.words.take("P")
    if p is None or p < 0:
        raise ctx.err(ln, "G04 dwell needs P, the time in seconds (P >= 0)")
    ln.dwell_s = p


def _set_motion(st: ModalState, ln: Line, ctx: Ctx, code: str) -> None:
    if code == "G5":
        st.g5_before = st.motion if st.motion != "G5" else st.g5_before
    st.motion = code


def _nurbs_open(st: ModalState, ln: Line, ctx: Ctx, code: str) -> None:
    """G05.2 (LinuxCNC): open a NURBS block; the current point is its first control point (weight
    P of a G05.2 line without X Y, else 1), L its order (default 3)."""
    if st.plane != "G17":
        raise ctx.err(ln, f"G05.2 NURBS is only defined in the G17 plane (the plane is {st.plane})")
    order = ln.words.take("L")
    if st.nurbs is None:
        ix, iy = ctx.axes.index("X"), ctx.axes.index("Y")
        st.nurbs = [(st.pos[ix], st.pos[iy], 1.0)]
        st.nurbs_order = 3
    if order is not None:
        if order < 2 or abs(order - round(order)) > 1e-9:
            raise ctx.err(ln, f"G05.2 order L{order:g} must be a whole number >= 2")
        st.nurbs_order = round(order)
    if not ln.words.axes:
        p = ln.words.take("P")
        if p is not None:
            st.nurbs[0] = (*st.nurbs[0][:2], _weight(p, ln, ctx))
    st.motion = "G5.2"


def _weight(p: float, ln: Line, ctx: Ctx) -> float:
    if p <= 0:
        raise ctx.err(ln, f"NURBS weight P{p:g} must be positive")
    return p


def _nurbs_close(st: ModalState, ln: Line, ctx: Ctx, code: str) -> None:
    """G05.3: close the NURBS block; the curve is this line's feed move."""
    if st.nurbs is None:
        raise ctx.err(ln, "G05.3 without an open G05.2 block")
    pts, order = st.nurbs, st.nurbs_order
    st.nurbs, st.motion = None, None
    if len(pts) < order:
        raise ctx.err(ln, f"a G05.2 NURBS of order {order} needs at least {order} control points "
                          f"(it has {len(pts)}, the start included)")
    _need_feed(st, ln, ctx)
    ctrl = np.array(pts, float)
    samples = curves.nurbs_points(ctrl[:, :2], ctrl[:, 2], order)
    ix, iy = ctx.axes.index("X"), ctx.axes.index("Y")
    rows = np.tile(np.array(st.pos, float), (len(samples), 1))
    rows[:, ix], rows[:, iy] = samples[:, 0], samples[:, 1]
    ln.motion, ln.target = "feed", tuple(rows[-1].tolist())
    ln.via = [tuple(r_) for r_ in rows[:-1].tolist()]


def _nurbs_point(st: ModalState, ln: Line, ctx: Ctx) -> None:
    """A control point of an open G05.2 block (X Y, weight P): no motion until G05.3."""
    extra = [a for a in ln.words.axes if a not in "XY"]
    if extra:
        raise ctx.err(ln, f"a G05.2 NURBS moves X and Y only (axis word {extra[0]})")
    x, y = _axis_target(st, ln, ctx)[ctx.axes.index("X")], _axis_target(st, ln, ctx)[ctx.axes.index("Y")]
    p = ln.words.take("P")
    st.nurbs.append((x, y, 1.0 if p is None else _weight(p, ln, ctx)))
    ln.words.axes = {}


def _machine_coords(st: ModalState, ln: Line, ctx: Ctx, code: str) -> None:
    ln.machine_coords = True


def _home(st: ModalState, ln: Line, ctx: Ctx, code: str) -> None:
    """G28/G30: a rapid to the intermediate point the axis words give (in the distance mode in
    effect), then a rapid to ``home`` of the named axes (of every axis with no axis words)."""
    mid = _axis_target(st, ln, ctx)
    named = set(ln.words.axes) or set(ctx.axes)
    end = tuple(ctx.home[i] if a in named else mid[i] for i, a in enumerate(ctx.axes))
    ln.motion, ln.target = "rapid", end
    ln.via = [mid] if mid not in (tuple(st.pos), end) else []
    ln.words.axes = {}                  # consumed: no motion mode move on this line


@dataclass(frozen=True)
class Code:
    """A G code cncilc reads: its modal group (None for non-modal), execution order, handler."""

    group: str | None
    order: int
    handler: Handler


#: every accepted G code; the order is LinuxCNC's order of execution within a line
CODES: dict[str, Code] = {
    "G93": Code("feed rate mode", 1, _set_feed_mode), "G94": Code("feed rate mode", 1, _set_feed_mode),
    "G4": Code(None, 10, _dwell),
    "G17": Code("plane", 11, _set_plane), "G18": Code("plane", 11, _set_plane),
    "G19": Code("plane", 11, _set_plane),
    "G20": Code("units", 12, _set_units), "G21": Code("units", 12, _set_units),
    "G40": Code("cutter compensation", 13, _record),
    "G43": Code("tool length offset", 14, _set_length_offset),
    "G49": Code("tool length offset", 14, _set_length_offset),
    **{f"G{n}": Code("coordinate system", 15, _set_work_offset) for n in range(54, 60)},
    "G61": Code("path control", 16, _set_path_control), "G61.1": Code("path control", 16, _set_path_control),
    "G64": Code("path control", 16, _set_path_control),
    "G90": Code("distance mode", 17, _set_distance), "G91": Code("distance mode", 17, _set_distance),
    "G90.1": Code("arc distance mode", 17, _set_arc_distance),
    "G91.1": Code("arc distance mode", 17, _set_arc_distance),
    "G28": Code("non-modal", 19, _home), "G30": Code("non-modal", 19, _home),
    "G53": Code("non-modal", 19, _machine_coords),
    "G80": Code("motion", 20, _record),
    **{g: Code("motion", 20, _set_motion) for g in ("G0", "G1", "G2", "G3", "G5")},
    "G5.2": Code("motion", 20, _nurbs_open), "G5.3": Code("motion", 20, _nurbs_close),
}

#: codes refused with a reason
REFUSED = {
    "G5.1": "G05.1 quadratic spline",
    "G7": "G07 lathe diameter mode", "G8": "G08 lathe radius mode",
    "G10": "G10 offset setting", "G33": "G33 spindle-synchronised motion",
    "G38.2": "G38 probing", "G38.3": "G38 probing", "G38.4": "G38 probing", "G38.5": "G38 probing",
    "G41": "G41 cutter compensation", "G42": "G42 cutter compensation",
    "G41.1": "G41.1 cutter compensation", "G42.1": "G42.1 cutter compensation",
    "G92": "G92 coordinate offset", "G92.1": "G92.1 coordinate offset", "G92.2": "G92.2 coordinate offset",
    "G92.3": "G92.3 coordinate offset",
}
_CANNED = {f"G{n}" for n in (73, 74, 76, 81, 82, 83, 84, 85, 86, 87, 88, 89)}
#: M codes' modal groups (LinuxCNC): two of one group on a line are an error
M_GROUP = {"M0": "stopping", "M1": "stopping", "M2": "stopping", "M30": "stopping", "M60": "stopping",
           "M3": "spindle", "M4": "spindle", "M5": "spindle", "M7": "coolant", "M8": "coolant",
           "M9": "coolant", "M6": "tool change"}


def _check_codes(ln: Line, ctx: Ctx) -> list[str]:
    """The line's G codes in execution order, after refusing unknown codes and modal conflicts."""
    seen: dict[str, str] = {}
    for g in ln.words.g:
        if g in REFUSED:
            raise ctx.err(ln, f"{REFUSED[g]} is not supported")
        if g in _CANNED:
            raise ctx.err(ln, f"{g} canned cycle is not supported")
        if g not in CODES:
            raise ctx.err(ln, f"{g} is not supported")
        grp = CODES[g].group
        if grp is not None and grp in seen and seen[grp] != g:
            raise ctx.err(ln, f"{seen[grp]} and {g} are both in the {grp} modal group; a line may "
                              f"hold one of them")
        if grp is not None:
            seen[grp] = g
    for m in ln.words.m:
        grp = M_GROUP.get(m)
        if grp is not None and grp in seen and seen[grp] != m:
            raise ctx.err(ln, f"{seen[grp]} and {m} are both in the {grp} modal group; a line may "
                              f"hold one of them")
        if grp is not None:
            seen[grp] = m
    return sorted(ln.words.g, key=lambda g: CODES[g].order)


# --------------------------------------------------------------------------- motion
def _axis_target(st: ModalState, ln: Line, ctx: Ctx) -> tuple[float, ...]:
    """The position the line's axis words name (absolute, incremental or G53), mm and rad."""
    new = list(st.pos)
    for letter, v in ln.words.axes.items():
        i = ctx.axes.index(letter)
        val = v * st.scale(letter)
        new[i] = val if (st.absolute or ln.machine_coords) else st.pos[i] + val
    return tuple(new)


def _need_feed(st: ModalState, ln: Line, ctx: Ctx) -> None:
    if math.isnan(st.feed):
        raise ctx.err(ln, "G93 feed move without F" if st.inverse_time else "feed move with no F in effect")


def _move_linear(st: ModalState, ln: Line, ctx: Ctx) -> None:
    ln.motion = "rapid" if st.motion == "G0" else "feed"
    if ln.motion == "feed":
        _need_feed(st, ln, ctx)
    ln.target = _axis_target(st, ln, ctx)


def _plane_axes(st: ModalState, ln: Line, ctx: Ctx) -> tuple[int, int, str, str]:
    a0, a1, _normal = curves.PLANES[st.plane]
    if a0 not in ctx.axes or a1 not in ctx.axes:
        raise ctx.err(ln, f"an arc in {st.plane} needs axes {a0} and {a1}")
    return ctx.axes.index(a0), ctx.axes.index(a1), a0, a1


def _move_arc(st: ModalState, ln: Line, ctx: Ctx) -> None:
    """G02/G03: the sampled arc as ``via`` points, every other axis linear in the angle."""
    _need_feed(st, ln, ctx)
    i0, i1, a0, a1 = _plane_axes(st, ln, ctx)
    w = ln.words
    off_words = (curves.OFFSET_WORD[a0], curves.OFFSET_WORD[a1])
    for letter in "IJK":
        if letter in w.params and letter not in off_words:
            raise ctx.err(ln, f"word {letter} is not an arc centre offset in {st.plane} (use "
                              f"{' and '.join(off_words)})")
    start = tuple(st.pos)
    end = _axis_target(st, ln, ctx)
    r = w.take("R")
    offs = [w.take(off_words[0]), w.take(off_words[1])]
    lin = 1.0 if st.units_mm else INCH
    if r is not None and any(o is not None for o in offs):
        raise ctx.err(ln, "an arc takes R or centre offsets, not both")
    if r is None and all(o is None for o in offs):
        raise ctx.err(ln, f"arc with neither R nor {' '.join(off_words)}")
    if r is not None:
        center = None
    elif st.arc_absolute:
        center = tuple(((offs[k] if offs[k] is not None else 0.0) * lin) for k in range(2))
    else:
        center = tuple(start[(i0, i1)[k]] + (offs[k] or 0.0) * lin for k in range(2))
    p = w.take("P")
    if p is not None and (p < 1 or abs(p - round(p)) > 1e-9):
        raise ctx.err(ln, f"arc turns P{p:g} must be a whole number >= 1")
    spec = curves.ArcSpec((start[i0], start[i1]), (end[i0], end[i1]), center,
                          None if r is None else r * lin, st.motion == "G2", round(p or 1),
                          curves.RADIUS_TOL_MM if st.units_mm else curves.RADIUS_TOL_INCH_MM)
    try:
        c2, rows = curves.helix_rows(start, end, i0, i1, spec)
    except curves.ArcError as exc:
        raise ctx.err(ln, str(exc)) from None
    ln.arc = (st.plane, c2, -spec.turns if spec.cw else spec.turns)
    ln.motion, ln.target = "feed", end
    ln.via = [tuple(r_) for r_ in rows[:-1].tolist()]


def _move_cubic(st: ModalState, ln: Line, ctx: Ctx) -> None:
    """G05 (LinuxCNC): a cubic Bézier in XY from the position to X Y, its control points at
    start + (I, J) and end + (P, Q); I J may be left out after a G05 (they mirror its P Q)."""
    _need_feed(st, ln, ctx)
    if st.plane != "G17":
        raise ctx.err(ln, f"G05 is only defined in the G17 plane (the plane is {st.plane})")
    extra = [a for a in ln.words.axes if a not in "XY"]
    if extra:
        raise ctx.err(ln, f"G05 moves X and Y only (axis word {extra[0]})")
    w = ln.words
    i, j, p, q = (w.take(k) for k in "IJPQ")
    if p is None or q is None:
        raise ctx.err(ln, "G05 needs both P and Q")
    if (i is None) != (j is None):
        raise ctx.err(ln, "G05 needs both I and J, or neither")
    lin = 1.0 if st.units_mm else INCH
    if i is None:
        if st.g5_last is None:
            raise ctx.err(ln, "G05 without I J must follow another G05")
        i, j = -st.g5_last[0] / lin, -st.g5_last[1] / lin
    ix, iy = ctx.axes.index("X"), ctx.axes.index("Y")
    start = tuple(st.pos)
    end = _axis_target(st, ln, ctx)
    p0 = (start[ix], start[iy])
    p3 = (end[ix], end[iy])
    p1 = (p0[0] + i * lin, p0[1] + j * lin)
    p2 = (p3[0] + p * lin, p3[1] + q * lin)
    pts = curves.cubic_points(p0, p1, p2, p3, curves.cubic_spans(p0, p1, p2, p3))
    rows = np.tile(np.array(start, float), (len(pts), 1))
    rows[:, ix], rows[:, iy] = pts[:, 0], pts[:, 1]
    rows[-1] = end
    st.g5_last = (p * lin, q * lin)
    ln.motion, ln.target = "feed", end
    ln.via = [tuple(r_) for r_ in rows[:-1].tolist()]


_MOVES = {"G0": _move_linear, "G1": _move_linear, "G2": _move_arc, "G3": _move_arc, "G5": _move_cubic,
          "G5.2": _nurbs_point}


def _set_feed_word(st: ModalState, ln: Line, ctx: Ctx) -> None:
    f = ln.words.take("F")
    if f is None:
        return
    if f <= 0:
        raise ctx.err(ln, f"feed F{f:g} must be positive")
    st.feed = f / 60.0 if st.inverse_time else f * (1.0 if st.units_mm else INCH) / 60.0
    st.f_word = "F" + ln.words.raw["F"]


def _execute(st: ModalState, ln: Line, ctx: Ctx) -> None:
    """Run a line's words against the state in LinuxCNC's order of execution."""
    w = ln.words
    gs = _check_codes(ln, ctx)
    ln.codes = list(w.g)
    ordered = [g for g in gs if CODES[g].order < 2]
    for g in ordered:                                   # feed rate mode, then F
        CODES[g].handler(st, ln, ctx, g)
    _set_feed_word(st, ln, ctx)
    for letter in "STN":
        w.take(letter)
    if w.params.get("T") is not None:
        st.tool = int(w.params["T"])
    for m in w.m:
        ln.codes.append(m)
        if m in ("M2", "M30"):
            st.ended = True
        elif m in ("M3", "M4", "M5"):
            st.spindle = m
    if st.nurbs is not None and any(CODES[g].group == "motion" and g not in ("G5.2", "G5.3") for g in gs):
        raise ctx.err(ln, "a motion code inside a G05.2 NURBS block (close it with G05.3)")
    for g in gs:
        if CODES[g].order >= 2:
            CODES[g].handler(st, ln, ctx, g)
    if ln.machine_coords and st.motion != "G0" and w.axes:
        raise ctx.err(ln, "G53 is only supported on a rapid (G00)")
    if w.axes:
        if st.motion is None:
            raise ctx.err(ln, "axis words with no motion mode (G00/G01) in effect")
        _MOVES[st.motion](st, ln, ctx)           # (in a G05.2 block: a control point, no motion)
    elif any(g in ("G2", "G3") for g in w.g) and any(k in w.params for k in "IJKR"):
        _MOVES[st.motion](st, ln, ctx)           # a full circle by its centre alone, as LinuxCNC draws it
    elif any(g in ("G0", "G1") for g in w.g) and not ln.machine_coords:
        _MOVES[st.motion](st, ln, ctx)           # a move to where it is: LinuxCNC 2.9 moves on a G0 or G1
    unused = sorted(set(w.params) - w.used - set("STN"))
    if unused:
        raise ctx.err(ln, f"word {unused[0]} is not used by any code on this line")
    if ln.motion == "feed" and st.motion != "G5":
        st.g5_last = None
    if st.motion == "G5":                        # G05 is not modal in LinuxCNC 2.9 (measured with rs274):
        st.motion = st.g5_before                 # the next line of axis words moves as before it
    if ln.target is not None:
        st.pos = list(ln.target)


# --------------------------------------------------------------------------- programs
def parse_text(text, path: str, axes: tuple[str, ...], coords: str = "axis",
               compact_blocks: bool = False, home: tuple[float, ...] | None = None) -> Program:
    """Parse G-code text (or an iterable of lines) into a :class:`Program`.

    Parameters
    ----------
    text : str or iterable of str
    path : str
        Name used in messages.
    axes : tuple of str
        The machine's axis letters.
    coords : {"axis", "tcp"}
        Reading of X Y Z.
    compact_blocks : bool
        Keep the blocks as :class:`CompactBlocks`, for a program that is simulated but never
        rendered.
    home : tuple of float, mm and rad, optional
        Where G28/G30 go (the config's ``home``); zeros by default.

    Raises
    ------
    GcodeError
        With file, line number and construct, for malformed or unsupported input.
    """
    if coords not in ("axis", "tcp"):
        raise ValueError(coords)
    ctx = Ctx(path, tuple(axes), tuple(home) if home is not None else (0.0,) * len(axes))
    st = ModalState([0.0] * len(axes))
    blocks = CompactBlocks(len(axes)) if compact_blocks else []
    lines = text.splitlines() if isinstance(text, str) else text
    iteration = 0
    percent = False
    for item in _runs(lines, st):
        if isinstance(item, list):
            read_plain(st, item, ctx, blocks)
            continue
        no, raw = item
        k = header_iteration(raw) if no <= HEADER_LINES else None
        iteration = iteration if k is None else k
        percent = percent or (not st.ended and raw.strip() == "%")
        blocks.append(read_line(st, no, raw, ctx))
    contours = split_contours(blocks, len(axes), compact_blocks)
    warn = () if (percent or st.ended) else (Notice("program", f"{path}: neither '%' nor M2/M30 ends the program: "
                                                               "LinuxCNC refuses it (File ended with no percent "
                                                               "sign or program end)"),)
    return Program(path, tuple(axes), coords, blocks if compact_blocks else tuple(blocks), contours,
                   st.record(), iteration, tuple(st.path_modes), warnings=warn)


#: how many leading lines of a program hold cncilc's header
HEADER_LINES = 12
_ITERATION = re.compile(r"cncilc [^:]*: compensated program, iteration (\d+)")


def header_iteration(line: str) -> int | None:
    """K from a line of cncilc's header "cncilc …: compensated program, iteration K …" (else None)."""
    m = _ITERATION.search(line) if "compensated program" in line else None
    return int(m.group(1)) if m else None


#: a line of axis words alone, upper case, as cncilc writes a polyline's blocks
_PLAIN = re.compile(r"(?: *[XYZABCUVW][-+]?(?:\d+\.?\d*|\.\d+))+ *")
#: the axis letters of a plain line blanked: its numbers, space-separated
_LETTERS_OUT = str.maketrans(dict.fromkeys("XYZABCUVW", " "))
#: how many plain lines are read together at most (bounds the memory of a batch; 4096 gave the same peak)
PLAIN_BATCH = 1024


def plain_state(st: ModalState) -> bool:
    """Whether a line of axis words alone is a G01 feed move to absolute coordinates (G90, G94, no
    NURBS block open, an F in effect) here: then :func:`read_plain` reads such lines together."""
    return (st.motion == "G1" and st.absolute and not st.inverse_time and st.nurbs is None
            and not st.ended and not math.isnan(st.feed))


#: lines looked at together for plain ones (:func:`~cnc_ilc.gcode.numbers.plain_lines`)
PLAIN_CHUNK = 4096


def _runs(lines, st: ModalState):
    """The lines numbered from 1, each as (line number, line), except that consecutive lines of axis
    words alone met in :func:`plain_state` come as one list of them (at most :data:`PLAIN_BATCH`).
    Lazy: the state is asked when a line is reached, after the lines before it were read. Which
    lines are plain is found a chunk at a time (:data:`PLAIN_CHUNK` lines)."""
    from .numbers import plain_lines

    it = iter(lines)
    no = 0
    while chunk := list(itertools.islice(it, PLAIN_CHUNK)):
        plain = plain_lines(chunk)
        if plain is None:                              # an iterable of lines that holds newlines
            plain = np.array([_PLAIN.fullmatch(ln) is not None for ln in chunk])
        # where each run of plain lines ends (the next line that is not plain, or the chunk's end)
        ends = np.append(np.flatnonzero(~plain), len(chunk))
        end_of = ends[np.searchsorted(ends, np.arange(len(chunk)))]
        i = 0
        while i < len(chunk):
            if not (plain[i] and plain_state(st)):
                yield no + i + 1, chunk[i]
                i += 1
                continue
            j = min(int(end_of[i]), i + PLAIN_BATCH)
            yield list(zip(range(no + i + 1, no + j + 1), chunk[i:j], strict=True))
            i = j
        no += len(chunk)


def read_plain(st: ModalState, run: list[tuple[int, str]], ctx: Ctx, blocks) -> None:
    """Read consecutive lines of axis words alone (``run``: (line number, line), each matching
    :data:`_PLAIN`, in :func:`plain_state`) into ``blocks``, vectorised: the same blocks and state as
    :func:`read_line` on each (``tests/test_fast_io.py`` compares them). Reading back a compensated
    program, tens of thousands of such lines, spent its time lexing them one by one.
    """
    from .numbers import plain_values

    text = "\n".join(raw for _, raw in run)
    n, m = len(ctx.axes), len(run)
    lut = _axis_columns(ctx.axes)
    vals, given, ok = plain_values(text, lut, m, n)      # compiled: most of reading a learned program
    scale = np.array([st.scale(a) for a in ctx.axes])
    if ok:
        vals = vals * scale                               # the words not given are not read below
    else:                                                 # a long number, or a word to refuse
        buf = np.frombuffer(text.encode("ascii"), dtype=np.uint8)
        at = np.flatnonzero((buf >= 65) & (buf <= 90))    # each word's letter
        row = np.cumsum(buf == 10)[at]                    # its line in the run
        col = lut[buf[at]]
        if (col < 0).any() or np.bincount(row * n + np.maximum(col, 0), minlength=m * n).max() > 1:
            for no, raw in run:                           # a word the machine lacks, or one given twice:
                blocks.append(read_line(st, no, raw, ctx))   # the full reading names it
            return
        given = np.zeros((m, n), bool)
        given[row, col] = True
        vals = np.zeros((m, n))
        vals[row, col] = np.fromstring(text.translate(_LETTERS_OUT), sep=" ") * scale[col]  # as float() reads them
    last = np.maximum.accumulate(np.where(given, np.arange(m)[:, None], -1), axis=0)
    q = np.where(last >= 0, vals[np.maximum(last, 0), np.arange(n)], np.asarray(st.pos, float))
    tool = int(st.length_offset or 0)
    nos = [no for no, _ in run]
    if isinstance(blocks, CompactBlocks):
        blocks.extend_feeds(nos, q, st.feed, tool)
    else:
        blocks.extend(Block(no, raw, "feed", tuple(t), st.feed, False, (), (), 0.0, tool, None)
                      for (no, raw), t in zip(run, q.tolist(), strict=True))
    plain_moved(st, q[-1].tolist())


def plain_moved(st: ModalState, pos: list[float]) -> None:
    """What lines of axis words alone, read in :func:`plain_state`, do to the modal state: the
    position moves to the last one's target, and no G05 precedes the next line."""
    st.g5_last = None
    st.pos = pos


def _axis_columns(axes: tuple[str, ...]) -> np.ndarray:
    """A byte → axis column table (-1: not one of the machine's axes)."""
    lut = np.full(256, -1, dtype=np.int64)
    for j, a in enumerate(axes):
        lut[ord(a)] = j
    return lut


def read_line(st: ModalState, no: int, raw: str, ctx: Ctx) -> Block:
    """Read one line into a :class:`Block` (the state moves on): lexed into words, executed in
    LinuxCNC's order."""
    if st.ended:
        return Block(no, raw, None, tuple(st.pos))
    body = strip_comments(raw, ctx.path, no)
    compact = "".join(body.split()).upper()
    if compact in ("", "%"):
        return Block(no, raw, None, tuple(st.pos))
    if compact.startswith("/"):
        raise GcodeError(ctx.path, no, "block delete '/' is not supported")
    if "#" in compact:
        raise GcodeError(ctx.path, no, "'#' parameters are not supported")
    if compact.startswith("O"):
        raise GcodeError(ctx.path, no, "O-word subroutines are not supported")
    ln = Line(no, raw, lex(compact, ctx.axes, ctx.path, no))
    _execute(st, ln, ctx)
    feed = ln.motion == "feed"
    b = Block(no, raw, ln.motion, tuple(st.pos), st.feed if feed else float("nan"),
              st.inverse_time if feed else False, tuple(ln.codes), tuple(ln.via), ln.dwell_s,
              int(st.length_offset or 0), ln.arc)
    if feed and st.inverse_time:
        st.feed = float("nan")            # G93: F is required on every feed move
    return b


def split_contours(blocks, n_axes: int, compact: bool) -> tuple[Contour, ...]:
    """Maximal runs of feed moves; a rapid, a dwell (G04) or a homing move ends one."""
    if isinstance(blocks, CompactBlocks):
        return _split_arrays(*blocks.split_arrays())
    contours = []
    run: list[int] = []
    start = approach = None
    prev_target = (0.0,) * n_axes
    move_from = None                      # where the last position-changing block started
    for i, b in enumerate(blocks):
        if b.motion == "feed":
            if not run:
                start, approach = prev_target, move_from
            run.append(i)
        elif (b.motion == "rapid" or b.dwell_s > 0) and run:
            contours.append(Contour(start, _indices(run, compact), approach))
            run = []
        if b.target != prev_target:
            move_from = prev_target
        prev_target = b.target
    if run:
        contours.append(Contour(start, _indices(run, compact), approach))
    return tuple(contours)


def _split_arrays(kind: np.ndarray, targets: np.ndarray, dwells: np.ndarray) -> tuple[Contour, ...]:
    """:func:`split_contours` from a compact program's arrays (kind (N,) of
    :data:`~cnc_ilc.gcode.model.MOTIONS` indices, targets (N, n), the indices of the blocks that
    dwell), vectorised, without a copy of the targets."""
    n = targets.shape[1]
    moved = np.any(targets[1:] != targets[:-1], axis=1)           # views: no copy of the targets
    changed = np.flatnonzero(np.r_[np.any(targets[:1] != 0.0), moved])   # blocks that moved

    def before(i: int) -> tuple[float, ...]:                     # the target before block i
        return tuple(targets[i - 1].tolist()) if i > 0 else (0.0,) * n

    feeds = np.flatnonzero(kind == 2)
    if not len(feeds):
        return ()
    ends = kind == 1                                             # a rapid or a dwell closes a contour
    ends[dwells] = True
    group = np.cumsum(ends)[feeds]
    first = np.flatnonzero(np.r_[True, group[1:] != group[:-1]])
    out = []
    for a, b in zip(first, [*first[1:], len(feeds)], strict=True):
        i0 = int(feeds[a])
        j = np.searchsorted(changed, i0) - 1                     # the last block before i0 that moved
        approach = None if j < 0 else before(int(changed[j]))
        out.append(Contour(before(i0), feeds[a:b].astype(np.int64), approach))
    return tuple(out)


def _indices(run: list[int], compact: bool):
    """A contour's block indices: a tuple, or a compact int array for a compact program."""
    return np.array(run, dtype=np.int64) if compact else tuple(run)


def _file_lines(fh, size: int = 1 << 20):
    """The lines of a text file opened with universal newlines, without their newlines, read a
    megabyte at a time (a generator a line was a tenth of reading a learned program); a leading
    BOM dropped. An empty file is one empty line, as iterating over it line by line gave."""
    carry, first, lines = "", True, 0
    while block := fh.read(size):
        if first:
            block, first = block.lstrip("\ufeff"), False
        parts = (carry + block).split("\n")
        carry = parts.pop()
        lines += len(parts)
        yield from parts
    if carry or not lines:
        yield carry


def read_program(path: str | Path, axes: tuple[str, ...], coords: str = "axis", compact: bool = False,
                 home: tuple[float, ...] | None = None) -> Program:
    """Read and parse a G-code file; see :func:`parse_text` (``compact`` reads it line by line)."""
    p = Path(path)
    try:
        if compact:
            with open(p, encoding="utf-8", errors="strict", newline=None) as fh:
                return parse_text(_file_lines(fh), str(p), axes, coords, compact_blocks=True, home=home)
        text = p.read_text(encoding="utf-8", errors="strict")
    except UnicodeDecodeError:
        raise GcodeError(str(p), 0, "file is not UTF-8/ASCII text") from None
    except OSError as exc:
        raise GcodeError(str(p), 0, f"cannot read ({exc.strerror})") from None
    return parse_text(text.lstrip("\ufeff"), str(p), axes, coords, home=home)   # a BOM is not G-code
