"""Writing programs: a compensated program is the original with the feed moves of its contours
replaced by G01 knots, every other line kept verbatim, and the original's modal state restored
after each replaced contour. The writer follows the original line by line with the reader's own
:class:`~cnc_ilc.gcode.reader.ModalState`.

Arcs (G02/G03) and G05 curves of a replaced contour are written as G01 knots: the learned path is
no longer an arc.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..units import is_rotary
from . import curves
from .model import PATH_STOP, Block, Program
from .numbers import fixed_text, plain_lines
from .numbers import fmt_number as _fmt
from .reader import DEG, INCH, Ctx, ModalState, plain_moved, plain_state, read_line


def _follow(st: ModalState, b: Block, ctx: Ctx) -> None:
    """Step the writer's copy of the original's modal state over one of its lines."""
    read_line(st, b.line_no, b.source, ctx)     # read once already: it cannot fail here
    st.pos = list(b.target)


def _follow_span(st: ModalState, blocks: list[Block], ctx: Ctx) -> None:
    """:func:`_follow` over consecutive lines; a line of axis words alone where the reader batches
    such lines (:func:`~cnc_ilc.gcode.reader.plain_state`) moves the state as its batch reading does
    (:func:`~cnc_ilc.gcode.reader.read_plain`: the position, and no G05 before it), without lexing it."""
    plain = plain_lines([b.source for b in blocks]) if blocks else None
    for j, b in enumerate(blocks):
        if plain is not None and plain[j] and plain_state(st):
            plain_moved(st, list(b.target))
        else:
            _follow(st, b, ctx)


# --------------------------------------------------------------------------- writing
def format_move(axes, q, decimals, metric, feed_word=None, prefix="G1") -> str:
    """One G01 line for joint/program values q (5,) in mm and rad."""
    parts = [prefix] if prefix else []
    for a, v in zip(axes, q, strict=False):
        val = v / DEG if is_rotary(a) else (v if metric else v / INCH)
        parts.append(f"{a}{_fmt(val, decimals)}")
    if feed_word is not None:
        parts.append(feed_word)
    return " ".join(parts)


def format_moves(axes, q, decimals: int, metric: bool) -> list[str]:
    """:func:`format_move` (no prefix) for each row of q (M, 5), mm and rad, formatted together: the
    same text, a line a row. Writing a long learned contour spent its time formatting its words one
    by one."""
    q = np.asarray(q, dtype=float)
    return _moves_text(axes, q, decimals, metric).split("\n") if len(q) else []


def _moves_text(axes, q: np.ndarray, decimals: int, metric: bool) -> str:
    """The lines of :func:`format_moves` (q (M, 5), M ≥ 1), joined by newlines."""
    axes = tuple(axes)[:q.shape[1]]
    div = np.array([DEG if is_rotary(a) else (1.0 if metric else INCH) for a in axes])
    return fixed_text(q[:, :len(axes)] / div, "".join(axes), decimals)


def _move_pieces(axes, q, decimals: int, metric: bool, words: list[str | None]):
    """A replaced contour's G01 blocks (q (M, 5), mm and rad; ``words``: each block's F word or None)
    as pieces of text, each the lines from one F word to the next joined (no final newline): the
    same lines as one :func:`format_move` each, the first with G1, without a string a line."""
    starts = [j for j, w in enumerate(words) if w is not None]
    if not starts or starts[0] != 0:
        starts = [0, *starts]
    for a, b in zip(starts, [*starts[1:], len(q)], strict=True):
        head, sep, rest = _moves_text(axes, q[a:b], decimals, metric).partition("\n")
        head = ("G1 " if a == 0 else "") + head + (f" {words[a]}" if words[a] is not None else "")
        yield head + sep + rest


def format_numbers(values, decimals: int) -> list[str]:
    """:func:`_fmt` of each of ``values`` (M,), formatted together."""
    v = np.asarray(values, dtype=float)
    return [w[1:] for w in fixed_text(v[:, None], "F", decimals).split("\n")] if len(v) else []


@dataclass(frozen=True)
class ContourText:
    """Replacement motion for one contour of a program.

    q : ndarray (M, 5), mm and rad — knots after the contour's start, program coordinates.
    feed : ndarray (M,) — mm/s (G94) or 1/s (G93) per block.
    inverse_time : bool — write G93 blocks.
    target_tip, target_axis : ndarray (M, 3) or None — mm, unit; workpiece frame. The original pose each
        knot corrects, against which the words as written are held to ``ilc.total_clamp_*``
        (:func:`~cnc_ilc.ilc.learned.check_written_corrections`); None: not checked (not a learned text).
    start_q : ndarray (5,) or None — mm and rad, program coordinates: a learned contour start, reached
        by a rapid from where the original's approach ends (``ilc.start``); None: the start stays.
    """

    q: object
    feed: object
    inverse_time: bool
    target_tip: object = None
    target_axis: object = None
    start_q: object = None


def render_program(program: Program, replacements: dict[int, ContourText], header: list[str],
                   decimals: int) -> str:
    """Text of ``program`` with the feed moves of some contours replaced; see :func:`render_lines`."""
    return "\n".join(render_lines(program, replacements, header, decimals)) + "\n"


def _replaced_contour(program: Program, c, rep: ContourText, st: ModalState, ctx: Ctx, decimals: int):
    """The lines of one replaced contour: its M codes, the new G01 blocks, then the modal state the
    original had after it (``st`` is advanced through the original's blocks of the contour)."""
    axes = program.axes
    i, last = c.span
    for j in range(i, last + 1):     # keep non-motion lines of the contour (e.g. M codes)
        blk = program.blocks[j]
        if blk.motion is None and any(code.startswith("M") for code in blk.codes):
            yield blk.source
    if not st.absolute:
        yield "G90"
    if rep.start_q is not None:
        yield format_move(axes, rep.start_q, decimals, st.units_mm, prefix="G0") + " (cncilc: learned contour start)"
    yield "G93" if rep.inverse_time else "G94"
    qs = np.asarray(rep.q)
    fs = np.asarray(rep.feed, dtype=float)
    words = ["F" + w for w in format_numbers(fs * 60.0 if rep.inverse_time
                                             else fs * 60.0 / (1.0 if st.units_mm else INCH), decimals)]
    if not rep.inverse_time:         # G94: F where it changes
        words = [w if j == 0 or w != words[j - 1] else None for j, w in enumerate(words)]
    yield from _move_pieces(axes, np.asarray(qs, dtype=float), decimals, st.units_mm, words)
    _follow_span(st, [program.blocks[j] for j in range(i, last + 1)], ctx)   # the original's state after it
    restore = []
    if not st.absolute:
        restore.append("G91")
    if st.inverse_time != rep.inverse_time:
        restore.append("G93" if st.inverse_time else "G94")
    if not st.inverse_time and st.f_word is not None:
        restore.append(st.f_word)
    if restore:
        yield " ".join(restore)


def render_lines(program: Program, replacements: dict[int, ContourText], header: list[str],
                 decimals: int):
    """The text of ``program`` with the feed moves of some contours replaced, in pieces without their
    last newline: a line each, but a replaced contour's G01 blocks in a few pieces of many lines.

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
    if program.interpreter != "native":
        yield from _flat_lines(program, replacements, head, decimals)
        return
    st = ModalState([0.0] * len(axes))          # the original's modal state, line by line
    ctx = Ctx(program.path, tuple(axes), (0.0,) * len(axes))
    first = 0
    if len(program.blocks) and program.blocks[0].source.strip() == "%":
        yield program.blocks[0].source
        first = 1
    yield from head
    spans = {program.contours[k].span[0]: k for k in replacements}
    skip_until = -1
    fix_rapid = False
    for i in range(first, len(program.blocks)):
        b = program.blocks[i]
        text = b.source
        if i in spans:
            c = program.contours[spans[i]]
            yield from _replaced_contour(program, c, replacements[spans[i]], st, ctx, decimals)
            skip_until = c.span[1]
            fix_rapid = True
            continue
        if i <= skip_until:
            continue
        _follow(st, b, ctx)
        yield (text)
        if fix_rapid and b.motion is not None:
            fix_rapid = False
            if b.motion == "rapid" and "G53" not in b.codes:
                # axes this rapid leaves out would inherit the compensated end point:
                # after it, bring every axis to the original target
                move = format_move(axes, b.target, decimals, st.units_mm, prefix="G0")
                yield (("G90 " if not st.absolute else "") + move
                       + f" (cncilc: full target of line {b.line_no})")
                if not st.absolute:
                    yield ("G91")




# --------------------------------------------------------------------------- flattened programs
#: decimals of the blocks a flattened program keeps from its source (mm; its words are not there)
FLAT_DECIMALS = 6
_FLAT_PREAMBLE = "G21 G90 G17 G91.1 G94 (cncilc: motion as LinuxCNC's interpreter read it, mm, every offset applied)"


@dataclass
class _Flat:
    """What a flattened program has set so far."""

    plane: str = "G17"
    inverse_time: bool = False
    f_word: str | None = None
    tool: int = 0
    pos: object = None


def _flat_feed(fs: _Flat, b: Block, decimals: int) -> tuple[list[str], str | None]:
    """The G93/G94 switch (if any) before a feed move and its F word (None: F as before)."""
    pre = []
    if b.inverse_time != fs.inverse_time:
        pre.append("G93" if b.inverse_time else "G94")
        fs.inverse_time, fs.f_word = b.inverse_time, None
    fw = f"F{_fmt(b.feed * 60.0, decimals)}"
    if b.inverse_time or fw != fs.f_word:
        fs.f_word = fw
        return pre, fw
    return pre, None


def _flat_arc(fs: _Flat, b: Block, axes, decimals: int) -> list[str]:
    plane, centre, rot = b.arc
    out = []
    if plane != fs.plane:
        out.append(plane)
        fs.plane = plane
    a0, a1, _n = curves.PLANES[plane]
    i0, i1 = axes.index(a0), axes.index(a1)
    pre, fw = _flat_feed(fs, b, decimals)
    words = [f"{curves.OFFSET_WORD[a0]}{_fmt(centre[0] - fs.pos[i0], decimals)}",
             f"{curves.OFFSET_WORD[a1]}{_fmt(centre[1] - fs.pos[i1], decimals)}"]
    words += [f"P{abs(rot)}"] if abs(rot) > 1 else []
    words += [fw] if fw else []
    out += pre
    out.append(format_move(axes, b.target, decimals, True, " ".join(words), "G2" if rot < 0 else "G3"))
    return out


def _flat_block(fs: _Flat, b: Block, axes, decimals: int) -> list[str]:
    """The lines of one block of a program read by LinuxCNC's interpreter."""
    out = []
    if b.tool != fs.tool:
        out.append(f"G43 H{b.tool}" if b.tool else "G49")
        fs.tool = b.tool
    if b.motion is None:
        if b.dwell_s > 0:
            out.append(f"G4 P{_fmt(b.dwell_s, decimals)}")
        return out
    if b.motion == "rapid":
        out.append(format_move(axes, b.target, decimals, True, prefix="G0"))
    elif b.arc is not None:
        out += _flat_arc(fs, b, axes, decimals)
    else:
        pre, fw = _flat_feed(fs, b, decimals)
        out += pre
        if b.via:                     # a curve without arc data: its samples, as G01
            out += [format_move(axes, v, decimals, True, prefix="G1") for v in b.via]
        out.append(format_move(axes, b.target, decimals, True, fw, "G1"))
    fs.pos = b.target
    return out


def _flat_path_mode(tol: float, decimals: int) -> str:
    if tol == PATH_STOP:
        return "G61"
    return "G64" if tol == 0 else f"G64 P{_fmt(tol, decimals)}"


def _flat_lines(program: Program, replacements: dict[int, ContourText], head: list[str], decimals: int):
    """A program read by LinuxCNC's interpreter, written flattened: one line per canonical move (mm,
    absolute, every offset applied; arcs as G02/G03 with incremental centres), the learned contours
    as in :func:`render_lines`, no spindle, coolant or tool-change codes. cncilc's reader and
    LinuxCNC's read it to the same moves."""
    axes = program.axes
    yield "%"
    yield from head
    yield _FLAT_PREAMBLE
    fs = _Flat(pos=(0.0,) * len(axes))
    modes = dict(program.path_modes)
    spans = {program.contours[k].span[0]: k for k in replacements}
    keep = max(decimals, FLAT_DECIMALS)
    i, n = 0, len(program.blocks)
    while i < n:
        if i in modes:
            yield _flat_path_mode(modes[i], keep)
        if i in spans:
            c = program.contours[spans[i]]
            yield from _flat_contour(program, c, replacements[spans[i]], fs, decimals)
            i = c.span[1] + 1
            continue
        yield from _flat_block(fs, program.blocks[i], axes, keep)
        i += 1
    yield "M2"


def _flat_contour(program: Program, c, rep: ContourText, fs: _Flat, decimals: int):
    """A learned contour in a flattened program: its tool, the learned start, the G01 knots."""
    axes = program.axes
    tool = program.blocks[c.span[0]].tool
    if tool != fs.tool:
        yield f"G43 H{tool}" if tool else "G49"
        fs.tool = tool
    if rep.start_q is not None:
        yield format_move(axes, rep.start_q, decimals, True, prefix="G0") + " (cncilc: learned contour start)"
    if rep.inverse_time != fs.inverse_time:
        yield "G93" if rep.inverse_time else "G94"
    fs.inverse_time, fs.f_word = rep.inverse_time, None
    qs, ff = np.asarray(rep.q), np.asarray(rep.feed)
    for j in range(qs.shape[0]):
        fw = f"F{_fmt(ff[j] * 60.0, decimals)}"
        if not rep.inverse_time:
            fw, fs.f_word = (None if fw == fs.f_word else fw), fw
        yield format_move(axes, qs[j], decimals, True, fw, "G1" if j == 0 else "")
    fs.pos = tuple(qs[-1])
