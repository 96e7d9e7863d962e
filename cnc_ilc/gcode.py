"""Reading and writing the RS274/NGC subset that five-axis post-processors emit.

What each accepted code does in cncilc
--------------------------------------
G00        rapid positioning; ends a contour, never counted in contour error.
G01        feed move; consecutive feed moves form a contour.
G17        plane XY; recorded (it only affects arcs, which are refused).
G20 / G21  inch / mm: linear words and F are scaled to mm inside.
G40        cutter compensation off; recorded (compensation on, G41/G42, is refused).
G43 Hn     tool length offset on; recorded. X Y Z are taken as the tool tip: the
           controller applies the length, as a TCP or a G43 controller does.
G49        tool length offset off; recorded.
G53        (on a rapid only) machine coordinates for this block. cncilc assumes
           zero work offsets, so the target is read in the program's frame.
G54–G59    work offset selection; recorded, offsets assumed zero.
G61        exact path mode; recorded (it is what cncilc models).
G80        canned cycle cancel; recorded (canned cycles are refused).
G90 / G91  absolute / incremental distances.
G93 / G94  inverse-time feed (F = 1/min per block) / feed per minute.
F N S T    feed, line number, spindle speed, tool; M words are recorded, M2 and
           M30 end the program (lines after them are kept but not read).

Everything that would change the geometry in a way the reader does not model
is refused with one line naming file, line, construct: G02/G03 arcs, G05.x
splines, canned cycles, O-word subroutines, ``#`` parameters, G41/G42, G64
blending, G28/G30/G92, dwells and any axis word the machine does not have.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import os
import re
import tempfile
from array import array
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import GcodeError, OutputError

INCH = 25.4
DEG = math.pi / 180.0

_WORD = re.compile(r"([A-Z])([-+]?(?:\d+\.?\d*|\.\d+))")

_REFUSED_G = {
    2: "G02 circular interpolation", 3: "G03 circular interpolation",
    4: "G04 dwell", 10: "G10 offset setting", 28: "G28 reference return",
    30: "G30 reference return", 33: "G33 spindle-synchronised motion",
    38: "G38 probing", 41: "G41 cutter compensation", 42: "G42 cutter compensation",
    64: "G64 path blending", 92: "G92 coordinate offset",
}
_CANNED = {73, 74, 76, 81, 82, 83, 84, 85, 86, 87, 88, 89}
_STATE_G = {17, 18, 19, 20, 21, 40, 43, 49, 53, 54, 55, 56, 57, 58, 59, 61, 80, 90, 91, 93, 94}
_OTHER_WORDS = set("FNSTMHGDPQ")
#: the modal groups of the G codes read (LinuxCNC's G-code overview, "Modal Groups"): two codes of
#: one group on a line are an error there, and here
_G_GROUP = {0: "motion", 1: "motion", 17: "plane", 18: "plane", 19: "plane", 20: "units", 21: "units",
            40: "cutter compensation", 43: "tool length offset", 49: "tool length offset",
            54: "coordinate system", 55: "coordinate system", 56: "coordinate system",
            57: "coordinate system", 58: "coordinate system", 59: "coordinate system",
            61: "path control", 80: "motion", 90: "distance mode", 91: "distance mode",
            93: "feed rate mode", 94: "feed rate mode"}
_M_GROUP = {0: "stopping", 1: "stopping", 2: "stopping", 30: "stopping", 3: "spindle", 4: "spindle",
            5: "spindle", 7: "coolant", 8: "coolant", 9: "coolant"}


def _check_modal_groups(gs: list[float], ms: list[str], path: str, no: int) -> None:
    """Refuse two codes of one modal group on a line (``G90 G91``, ``G0 G1``, ``G93 G94``, ``M3 M5``)."""
    for table, letter, codes in ((_G_GROUP, "G", gs), (_M_GROUP, "M", [float(m) for m in ms])):
        seen: dict[str, str] = {}
        for c in codes:
            ci = round(c)
            group = table.get(ci) if abs(c - ci) < 1e-9 else None
            if group is None:
                continue
            name = f"{letter}{ci}"
            if group in seen and seen[group] != name:
                raise GcodeError(path, no, f"{seen[group]} and {name} are both in the {group} modal group; "
                                           f"a line may hold one of them")
            seen[group] = name


@dataclass(frozen=True, slots=True)
class Block:
    """One source line of a program, after parsing.

    Attributes
    ----------
    line_no : int
        1-based line number in the file.
    source : str
        The line as read (no newline).
    motion : str or None
        ``"rapid"``, ``"feed"`` or ``None`` when the line does not move.
    target : tuple of 5 float, mm and rad
        Absolute position after the line, in the program's coordinates (joint
        values in ``axis`` mode, tool tip in workpiece frame + angles in
        ``tcp`` mode). Equal to the previous position for a non-motion line.
    feed : float
        Feed of a feed move: mm/s (G94) or inverse time in 1/s (G93).
    inverse_time : bool
        The feed of this line is G93 inverse time.
    codes : tuple of str
        The G and M codes on the line, as recorded state (``"G43"``, ``"M3"``).
    """

    line_no: int
    source: str
    motion: str | None
    target: tuple[float, ...]
    feed: float = float("nan")
    inverse_time: bool = False
    codes: tuple[str, ...] = ()


_MOTIONS = (None, "rapid", "feed")


class CompactBlocks(Sequence):
    """A program's blocks kept as arrays — line numbers, motion, targets, feeds, G93 flags — without
    their source text or codes: what simulating and learning need of a program that is never
    rendered again (compensate's program K), at about 60 bytes a block instead of 450.

    Indexing gives a :class:`Block` built on the fly (``source`` empty, ``codes`` empty).
    """

    def __init__(self, n_axes: int):
        self._n = n_axes
        self._line = array("q")
        self._motion = array("b")
        self._target = array("d")
        self._feed = array("d")
        self._inv = array("b")

    def append(self, b: Block) -> None:
        self._line.append(b.line_no)
        self._motion.append(_MOTIONS.index(b.motion))
        self._target.extend(b.target)
        self._feed.append(b.feed)
        self._inv.append(1 if b.inverse_time else 0)

    def __len__(self) -> int:
        return len(self._line)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        if i < 0:
            i += len(self)
        n = self._n
        return Block(self._line[i], "", _MOTIONS[self._motion[i]], tuple(self._target[i * n:(i + 1) * n]),
                     self._feed[i], bool(self._inv[i]), ())

    def motion_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`Program.motion_arrays` straight from the arrays (no Block is built)."""
        kind = np.frombuffer(self._motion, dtype=np.int8)
        idx = np.flatnonzero(kind != 0)
        targets = np.frombuffer(self._target, dtype=float).reshape(-1, self._n)
        return idx, kind[idx].copy(), targets[idx]


@dataclass(frozen=True)
class Contour:
    """A maximal run of feed moves.

    ``start`` is the position before the first feed move (mm and rad, program
    coordinates); ``blocks`` are indices into :attr:`Program.blocks` of the
    feed moves, in order; ``span`` the first and last such index.
    """

    start: tuple[float, ...]
    blocks: tuple[int, ...]

    @property
    def span(self) -> tuple[int, int]:
        return self.blocks[0], self.blocks[-1]


@dataclass(frozen=True)
class Program:
    """A parsed G-code program: every line kept, motion made absolute, contours split.

    Attributes
    ----------
    path : str
    axes : tuple of str
        The machine's axis letters, e.g. ``("X","Y","Z","B","C")``.
    coords : str
        ``"axis"`` or ``"tcp"``: how X Y Z are to be read.
    blocks : tuple of Block
        One per source line.
    contours : tuple of Contour
    metric : bool
        The program's first unit code was G21 (or none was given).
    """

    path: str
    axes: tuple[str, ...]
    coords: str
    blocks: tuple[Block, ...]
    contours: tuple[Contour, ...]
    metric: bool = True
    state: dict = field(default_factory=dict, compare=False)

    @property
    def motion_blocks(self) -> int:
        return int(np.count_nonzero(self.motion_arrays()[1] == _MOTIONS.index("feed")))

    @property
    def rapid_blocks(self) -> int:
        return int(np.count_nonzero(self.motion_arrays()[1] == _MOTIONS.index("rapid")))

    def motion_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The motion blocks as arrays: their indices (B,) into :attr:`blocks`, their kind (B,)
        (1 rapid, 2 feed) and their targets (B, n), mm and rad, program coordinates."""
        if isinstance(self.blocks, CompactBlocks):
            return self.blocks.motion_arrays()
        idx = [i for i, b in enumerate(self.blocks) if b.motion is not None]
        kind = np.array([_MOTIONS.index(self.blocks[i].motion) for i in idx], dtype=np.int8)
        targets = np.array([self.blocks[i].target for i in idx], float).reshape(len(idx), len(self.axes))
        return np.array(idx, dtype=int), kind, targets

    def contour_knots(self, k: int):
        """Knots of contour k: ndarray (M+1, n) mm and rad, and feeds (M,) and G93 flags (M,)."""
        c = self.contours[k]
        q = np.array([c.start] + [self.blocks[i].target for i in c.blocks])
        f = np.array([self.blocks[i].feed for i in c.blocks])
        inv = np.array([self.blocks[i].inverse_time for i in c.blocks])
        return q, f, inv

    def with_feed_scale(self, factor: float) -> Program:
        """The same program with every feed scaled (a feed override; G93 blocks get shorter)."""
        from dataclasses import replace

        blocks = tuple(replace(b, feed=b.feed * factor) if b.motion == "feed" else b
                       for b in self.blocks)
        return replace(self, blocks=blocks)

    def __repr__(self) -> str:
        return (f"Program(path={self.path!r}, coords={self.coords!r}, lines={len(self.blocks)}, "
                f"feed_blocks={self.motion_blocks}, contours={len(self.contours)})")


def _strip_comments(line: str, path: str, no: int) -> str:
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


def parse_text(text: str, path: str, axes: tuple[str, ...], coords: str = "axis",
               compact_blocks: bool = False) -> Program:
    """Parse G-code text (``compact_blocks``: keep the blocks as :class:`CompactBlocks`, for a program
    that is simulated but never rendered).

    Parameters
    ----------
    text : str
        The program.
    path : str
        Name used in messages.
    axes : tuple of str
        The machine's axis letters (5).
    coords : {"axis", "tcp"}
        Reading of X Y Z.

    Raises
    ------
    GcodeError
        With file, line number and construct, for malformed or unsupported input.
    """
    if coords not in ("axis", "tcp"):
        raise ValueError(coords)
    rotary = {a for a in axes if a in "ABC"}
    pos = [0.0] * len(axes)
    idx = {a: i for i, a in enumerate(axes)}
    metric = None
    units_mm = True
    absolute = True
    inverse_time = False
    motion_mode = None
    feed = float("nan")          # mm/s for G94, 1/s for G93 (must be given per block)
    ended = False
    blocks = CompactBlocks(len(axes)) if compact_blocks else []
    state: dict = {"work_offset": "G54", "tool": None, "length_offset": None, "spindle": None}
    lines = text.splitlines() if isinstance(text, str) else text      # or an iterable of lines
    for no, raw in enumerate(lines, start=1):
        if ended:
            blocks.append(Block(no, raw, None, tuple(pos)))
            continue
        body = _strip_comments(raw, path, no)
        compact = "".join(body.split()).upper()
        if compact in ("", "%"):
            blocks.append(Block(no, raw, None, tuple(pos)))
            continue
        if compact.startswith("/"):
            raise GcodeError(path, no, "block delete '/' is not supported")
        if "#" in compact:
            raise GcodeError(path, no, "'#' parameters are not supported")
        if compact.startswith("O"):
            raise GcodeError(path, no, "O-word subroutines are not supported")
        words = []
        end = 0
        for m in _WORD.finditer(compact):
            if m.start() != end:
                break
            words.append((m.group(1), m.group(2)))
            end = m.end()
        if end != len(compact):
            bad = compact[end:end + 12]
            raise GcodeError(path, no, f"malformed word at {bad!r}")
        gs: list[float] = []
        ms: list[str] = []
        axis_words: dict[str, float] = {}
        other: dict[str, float] = {}
        arc_words: list[str] = []
        for letter, val in words:
            v = float(val)
            if letter == "G":
                gs.append(v)
            elif letter == "M":
                ms.append(val)
            elif letter in "XYZABCUVW":
                if letter not in idx:
                    raise GcodeError(path, no, f"axis word {letter} is not supported: the machine "
                                               f"has axes {''.join(axes)}")
                if letter in axis_words:
                    raise GcodeError(path, no, f"axis word {letter} given twice")
                axis_words[letter] = v
            elif letter in "IJKR":
                arc_words.append(letter)
            elif letter in "E":
                raise GcodeError(path, no, f"word {letter} is not supported")
            elif letter in _OTHER_WORDS:
                if letter in other:
                    raise GcodeError(path, no, f"word {letter} given twice")
                other[letter] = v
            else:
                raise GcodeError(path, no, f"word {letter} is not supported")
        _check_modal_groups(gs, ms, path, no)
        codes = []
        line_motion = None
        g53 = False
        for g in gs:
            gi = round(g)
            if abs(g - gi) > 1e-9:
                if gi == 5:
                    raise GcodeError(path, no, f"G{g:g} spline interpolation is not supported")
                raise GcodeError(path, no, f"G{g:g} is not supported")
            codes.append(f"G{gi}")
            if gi in (0, 1):
                if line_motion is not None:
                    raise GcodeError(path, no, "two motion codes on one line")
                line_motion = gi
            elif gi in _REFUSED_G:
                raise GcodeError(path, no, f"{_REFUSED_G[gi]} is not supported")
            elif gi == 5:
                raise GcodeError(path, no, "G05 spline/high-speed mode is not supported")
            elif gi in _CANNED:
                raise GcodeError(path, no, f"G{gi} canned cycle is not supported")
            elif gi not in _STATE_G:
                raise GcodeError(path, no, f"G{gi} is not supported")
            elif gi == 20:
                units_mm = False
                metric = False if metric is None else metric
            elif gi == 21:
                units_mm = True
                metric = True if metric is None else metric
            elif gi == 90:
                absolute = True
            elif gi == 91:
                absolute = False
            elif gi == 93:
                inverse_time = True
                feed = float("nan")
            elif gi == 94:
                inverse_time = False
                feed = float("nan")
            elif gi == 53:
                g53 = True
            elif 54 <= gi <= 59:
                state["work_offset"] = f"G{gi}"
            elif gi == 43:
                state["length_offset"] = other.get("H")
            elif gi == 49:
                state["length_offset"] = None
        if arc_words:
            raise GcodeError(path, no, f"arc word {arc_words[0]} is not supported (arcs are refused)")
        for m in ms:
            mi = float(m)
            codes.append(f"M{mi:g}")
            if mi in (2, 30):
                ended = True
            elif mi in (3, 4, 5):
                state["spindle"] = f"M{mi:g}"
        if "T" in other:
            state["tool"] = int(other["T"])
        if "F" in other:
            f = other["F"]
            if f <= 0:
                raise GcodeError(path, no, f"feed F{f:g} must be positive")
            if inverse_time:
                feed = f / 60.0                       # 1/min -> 1/s
            else:
                feed = f * (1.0 if units_mm else INCH) / 60.0   # -> mm/s
        if line_motion is not None:
            motion_mode = line_motion
        motion = None
        if axis_words:
            if motion_mode is None:
                raise GcodeError(path, no, "axis words with no motion mode (G00/G01) in effect")
            if g53 and motion_mode != 0:
                raise GcodeError(path, no, "G53 is only supported on a rapid (G00)")
            new = list(pos)
            for letter, v in axis_words.items():
                i = idx[letter]
                val = v * DEG if letter in rotary else v * (1.0 if units_mm else INCH)
                new[i] = val if (absolute or g53) else pos[i] + val
            motion = "rapid" if motion_mode == 0 else "feed"
            if motion == "feed" and math.isnan(feed):
                raise GcodeError(path, no, "G93 feed move without F" if inverse_time
                                 else "feed move with no F in effect")
            pos = new
        blocks.append(Block(no, raw, motion, tuple(pos),
                            feed if motion == "feed" else float("nan"),
                            inverse_time if motion == "feed" else False, tuple(codes)))
        if inverse_time and motion == "feed":
            feed = float("nan")   # G93: F is required on every block
    contours = []
    run: list[int] = []
    start = None
    prev_target = (0.0,) * len(axes)
    for i, b in enumerate(blocks):
        if b.motion == "feed":
            if not run:
                start = prev_target
            run.append(i)
        elif b.motion == "rapid" and run:
            contours.append(Contour(start, _indices(run, compact_blocks)))
            run = []
        prev_target = b.target
    if run:
        contours.append(Contour(start, _indices(run, compact_blocks)))
    return Program(path, tuple(axes), coords, blocks if compact_blocks else tuple(blocks), tuple(contours),
                   metric is not False, state)


def _indices(run: list[int], compact: bool):
    """A contour's block indices: a tuple, or a compact int array for a compact program."""
    return np.array(run, dtype=np.int64) if compact else tuple(run)


def read_program(path: str | Path, axes: tuple[str, ...], coords: str = "axis", compact: bool = False) -> Program:
    """Read and parse a G-code file; see :func:`parse_text` (``compact`` reads it line by line)."""
    p = Path(path)
    if compact:
        try:
            with open(p, encoding="utf-8", errors="strict", newline=None) as fh:
                first = fh.readline()
                lines = (ln.rstrip("\r\n") for ln in itertools.chain([first.lstrip("\ufeff")], fh))
                return parse_text(lines, str(p), axes, coords, compact_blocks=True)
        except UnicodeDecodeError:
            raise GcodeError(str(p), 0, "file is not UTF-8/ASCII text") from None
        except OSError as exc:
            raise GcodeError(str(p), 0, f"cannot read ({exc.strerror})") from None
    try:
        text = p.read_text(encoding="utf-8", errors="strict")
    except UnicodeDecodeError:
        raise GcodeError(str(p), 0, "file is not UTF-8/ASCII text") from None
    except OSError as exc:
        raise GcodeError(str(p), 0, f"cannot read ({exc.strerror})") from None
    return parse_text(text.lstrip("\ufeff"), str(p), axes, coords)   # a UTF-8 BOM is not G-code


# --------------------------------------------------------------------------- writing
def _fmt(v: float, decimals: int) -> str:
    s = f"{v:.{decimals}f}"
    if "." in s:
        s = s.rstrip("0").rstrip(".")
        if "." not in s:
            s += "."
    if s in ("-0.", "-0"):
        s = "0."
    return s


def format_move(axes, q, decimals, metric, feed_word=None, prefix="G1") -> str:
    """One G01 line for joint/program values q (5,) in mm and rad."""
    parts = [prefix] if prefix else []
    for a, v in zip(axes, q, strict=False):
        val = v / DEG if a in "ABC" else (v if metric else v / INCH)
        parts.append(f"{a}{_fmt(val, decimals)}")
    if feed_word is not None:
        parts.append(feed_word)
    return " ".join(parts)


@dataclass(frozen=True)
class ContourText:
    """Replacement motion for one contour of a program.

    q : ndarray (M, 5), mm and rad — knots after the contour's start, program coordinates.
    feed : ndarray (M,) — mm/s (G94) or 1/s (G93) per block.
    inverse_time : bool — write G93 blocks.
    """

    q: object
    feed: object
    inverse_time: bool


def render_program(program: Program, replacements: dict[int, ContourText], header: list[str],
                   decimals: int) -> str:
    """Text of ``program`` with the feed moves of some contours replaced; see :func:`render_lines`."""
    return "\n".join(render_lines(program, replacements, header, decimals)) + "\n"


def render_lines(program: Program, replacements: dict[int, ContourText], header: list[str],
                 decimals: int):
    """The lines (without newlines) of ``program`` with the feed moves of some contours replaced.

    Non-motion lines, rapids and untouched contours are kept verbatim, so the
    preamble and postamble (units, offsets, spindle, M30) survive. New blocks
    are absolute G01 moves in the program's units; the modal state the
    original program had after a replaced contour (G90/G91, G93/G94, F) is
    restored after it, and the first rapid after it is followed by a rapid to its
    full original target (a retract such as ``G0 Z50`` would otherwise leave
    the other axes at the compensated end point). ``header`` lines become
    comments after a leading ``%``.
    """
    axes = program.axes
    head = [f"( {h.replace('(', '[').replace(')', ']')} )" for h in header]
    first = 0
    if len(program.blocks) and program.blocks[0].source.strip() == "%":
        yield program.blocks[0].source
        first = 1
    yield from head
    spans = {program.contours[k].span[0]: k for k in replacements}
    skip_until = -1
    fix_rapid = False
    # modal state tracking of the original, to restore after a replaced contour
    absolute = True
    metric = True
    inverse = False
    last_f_word = None
    for i in range(first, len(program.blocks)):
        b = program.blocks[i]
        text = b.source
        if i in spans:
            k = spans[i]
            rep = replacements[k]
            c = program.contours[k]
            last = c.span[1]
            inner = [program.blocks[j] for j in range(i, last + 1)
                     if program.blocks[j].motion is None]
            for blk in inner:   # keep non-motion lines of the contour (e.g. M codes)
                if any(code.startswith("M") for code in blk.codes):
                    yield (blk.source)
            if not absolute:
                yield ("G90")
            yield ("G93" if rep.inverse_time else "G94")
            qs = np.asarray(rep.q)
            fs = np.asarray(rep.feed)
            prev_f = None
            for j in range(qs.shape[0]):
                if rep.inverse_time:
                    fw = f"F{_fmt(fs[j] * 60.0, decimals)}"
                else:
                    fv = fs[j] * 60.0 / (1.0 if metric else INCH)
                    fw = f"F{_fmt(fv, decimals)}"
                    fw = None if fw == prev_f else fw
                    prev_f = fw if fw is not None else prev_f
                yield (format_move(axes, qs[j], decimals, metric, fw, "G1" if j == 0 else ""))
            # state of the original at the end of the contour
            for j in range(i, last + 1):
                absolute, metric, inverse, last_f_word = _track(program.blocks[j], absolute,
                                                                metric, inverse, last_f_word)
            restore = []
            if not absolute:
                restore.append("G91")
            if inverse != rep.inverse_time:
                restore.append("G93" if inverse else "G94")
            if not inverse and last_f_word is not None:
                restore.append(last_f_word)
            if restore:
                yield (" ".join(restore))
            skip_until = last
            fix_rapid = True
            continue
        if i <= skip_until:
            continue
        absolute, metric, inverse, last_f_word = _track(b, absolute, metric, inverse, last_f_word)
        yield (text)
        if fix_rapid and b.motion is not None:
            fix_rapid = False
            if b.motion == "rapid" and "G53" not in b.codes:
                # axes this rapid leaves out would inherit the compensated end point:
                # after it, bring every axis to the original target
                move = format_move(axes, b.target, decimals, metric, prefix="G0")
                yield (("G90 " if not absolute else "") + move
                           + f" (cncilc: full target of line {b.line_no})")
                if not absolute:
                    yield ("G91")


def _strip_comments_safe(line: str) -> str:
    try:
        return _strip_comments(line, "", 0)
    except GcodeError:
        return ""


def _track(b: Block, absolute, metric, inverse, last_f_word):
    for code in b.codes:
        if code == "G90":
            absolute = True
        elif code == "G91":
            absolute = False
        elif code == "G20":
            metric = False
        elif code == "G21":
            metric = True
        elif code == "G93":
            inverse = True
        elif code == "G94":
            inverse = False
    m = re.search(r"F\s*([-+]?(?:\d+\.?\d*|\.\d+))", _strip_comments_safe(b.source).upper())
    if m:
        last_f_word = f"F{m.group(1)}"
    return absolute, metric, inverse, last_f_word


@contextlib.contextmanager
def atomic_output(path: str | Path, protect: tuple[str | Path, ...] = (), suffix: str = ".tmp"):
    """Yield a temporary path beside ``path``; on success it is renamed to ``path``.

    Refuses to replace any file in ``protect`` (the inputs), and removes the
    temporary file if writing fails, so nothing half-written is left.

    Raises
    ------
    OutputError
        If ``path`` is one of the protected input files, or cannot be written.
    """
    p = Path(path)
    for q in protect:
        with contextlib.suppress(OSError):
            if p.exists() and Path(q).exists() and p.resolve() == Path(q).resolve():
                raise OutputError(f"{p}: refusing to overwrite an input file")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=suffix, dir=str(p.parent))
        os.close(fd)
    except OSError as exc:
        raise OutputError(f"{p}: cannot write ({exc.strerror})") from None
    try:
        yield tmp
        os.replace(tmp, p)
    finally:
        with contextlib.suppress(OSError):
            os.unlink(tmp)


def write_lines_atomic(path: str | Path, lines, protect: tuple[str | Path, ...] = ()) -> Path:
    """Write an iterable of lines (newlines added) atomically, as :func:`write_atomic` does a text."""
    with atomic_output(path, protect) as tmp, open(tmp, "w", encoding="utf-8", newline="\n") as fh:
        for ln in lines:
            fh.write(ln)
            fh.write("\n")
    return Path(path)


def write_atomic(path: str | Path, text: str, protect: tuple[str | Path, ...] = ()) -> Path:
    """Write text to path through a temp file and a rename; refuse to overwrite ``protect``.

    Raises
    ------
    OutputError
        If ``path`` is one of the protected input files, or cannot be written.
    """
    with atomic_output(path, protect) as tmp, open(tmp, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)
    return Path(path)
