"""What a parsed program is: its blocks (one per source line), and its contours (runs of feed moves)."""

from __future__ import annotations

import functools
import math
from array import array
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

#: motion kinds of a block, in the order CompactBlocks stores them
MOTIONS = (None, "rapid", "feed")


#: the blending-tolerance code of exact stop (G61, G61.1) in :attr:`Program.path_modes`
PATH_STOP = -1.0


def path_tolerance_at(path_modes, block_idx) -> np.ndarray:
    """The blending tolerance in effect (N,), mm, at blocks ``block_idx`` (N,), from a program's
    path-control changes ``path_modes`` ((block index, tolerance mm), in order): -1 exact stop
    (G61, G61.1), 0 G64 without P, else G64's P; NaN where no mode was set.

    A corner takes the mode of the block that arrives at it, as LinuxCNC's planner gives each
    segment the termination condition current when the segment is queued."""
    b = np.asarray(block_idx, int)
    if not path_modes:
        return np.full(b.shape, np.nan)
    at = np.array([m[0] for m in path_modes])
    tol = np.concatenate([[np.nan], [m[1] for m in path_modes]])
    return tol[np.searchsorted(at, b, side="right")]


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
    target : tuple of n float, mm and rad
        Absolute position after the line, in the program's coordinates (joint
        values in ``axis`` mode, tool tip in workpiece frame + angles in
        ``tcp`` mode). Equal to the previous position for a non-motion line.
    feed : float
        Feed of a feed move: mm/s (G94) or inverse time in 1/s (G93).
    inverse_time : bool
        The feed of this line is G93 inverse time.
    codes : tuple of str
        The G and M codes on the line, as recorded state (``"G43"``, ``"M3"``).
    via : tuple of tuples, mm and rad
        Points the move passes through before ``target``, in order, program coordinates: the
        sampled arc of a G02/G03, the curve of a G05, the intermediate point of a G28/G30.
    dwell_s : float
        A G04 dwell on this line, s (it ends the contour).
    tool : int
        The tool whose length offset is in effect (G43 Hn; 0: none, G49).
    arc : tuple or None
        A G02/G03 as written: (plane ``"G17"``/``"G18"``/``"G19"``, centre (first, second in-plane
        coordinate, mm, program coordinates), LinuxCNC's rotation: +P counterclockwise, −P clockwise).
        None for any other block, and in :class:`CompactBlocks`.
    """

    line_no: int
    source: str
    motion: str | None
    target: tuple[float, ...]
    feed: float = float("nan")
    inverse_time: bool = False
    codes: tuple[str, ...] = ()
    via: tuple[tuple[float, ...], ...] = ()
    dwell_s: float = 0.0
    tool: int = 0
    arc: tuple | None = None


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
        self._via: dict[int, tuple] = {}
        self._dwell: dict[int, float] = {}
        self._tool: dict[int, int] = {}

    def append(self, b: Block) -> None:
        i = len(self._line)
        self._line.append(b.line_no)
        self._motion.append(MOTIONS.index(b.motion))
        self._target.extend(b.target)
        self._feed.append(b.feed)
        self._inv.append(1 if b.inverse_time else 0)
        if b.via:
            self._via[i] = b.via
        if b.dwell_s:
            self._dwell[i] = b.dwell_s
        if b.tool:
            self._tool[i] = b.tool

    def extend_feeds(self, line_nos: list[int], targets: np.ndarray, feed: float, tool: int) -> None:
        """Append G01 blocks with one feed and tool, no via points: what :meth:`append` would store for
        each of ``targets`` (m, n), mm and rad, without building the :class:`Block`."""
        start = len(self._line)
        self._line.extend(line_nos)
        self._motion.frombytes(np.full(len(line_nos), MOTIONS.index("feed"), np.int8).tobytes())
        self._target.frombytes(np.ascontiguousarray(targets, dtype=np.float64).tobytes())
        self._feed.frombytes(np.full(len(line_nos), feed, np.float64).tobytes())
        self._inv.frombytes(np.zeros(len(line_nos), np.int8).tobytes())
        if tool:
            self._tool.update(dict.fromkeys(range(start, len(self._line)), tool))

    def __len__(self) -> int:
        return len(self._line)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        if i < 0:
            i += len(self)
        n = self._n
        return Block(self._line[i], "", MOTIONS[self._motion[i]], tuple(self._target[i * n:(i + 1) * n]),
                     self._feed[i], bool(self._inv[i]), (), self._via.get(i, ()), self._dwell.get(i, 0.0),
                     self._tool.get(i, 0))

    def motion_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`Program.motion_arrays` straight from the arrays (no Block is built)."""
        kind = np.frombuffer(self._motion, dtype=np.int8)
        idx = np.flatnonzero(kind != 0)
        targets = np.frombuffer(self._target, dtype=float).reshape(-1, self._n)
        if not self._via:
            return idx, kind[idx].copy(), targets[idx]
        return _expand_via(idx, kind[idx], targets[idx], self._via, self._n)

    def line_nos(self, idx) -> list[int]:
        """The line numbers of blocks ``idx``."""
        return np.frombuffer(self._line, dtype=np.int64)[np.asarray(idx, dtype=np.int64)].tolist()

    def feed_rows(self, idx) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Targets (m, n) mm and rad, feeds (m,) and G93 flags (m,) of blocks ``idx``, as arrays; None
        when one of them has via points (an arc or a curve: its points are not in the arrays)."""
        idx = np.asarray(idx, dtype=np.int64)
        if self._via and any(int(i) in self._via for i in idx):
            return None
        targets = np.frombuffer(self._target, dtype=float).reshape(-1, self._n)
        return (targets[idx], np.frombuffer(self._feed, dtype=float)[idx],
                np.frombuffer(self._inv, dtype=np.int8)[idx].astype(bool))

    def split_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each block's motion (index into :data:`MOTIONS`) (N,), target (N, n) mm and rad, and
        the indices of the blocks with a dwell: what splitting into contours reads."""
        dwells = np.array(sorted(i for i, d in self._dwell.items() if d > 0), dtype=np.int64)
        return (np.frombuffer(self._motion, dtype=np.int8),
                np.frombuffer(self._target, dtype=float).reshape(-1, self._n), dwells)

    def tools_of(self, idx) -> np.ndarray:
        return np.array([self._tool.get(int(i), 0) for i in idx], dtype=int)

    def dwell_total(self) -> float:
        return float(sum(self._dwell.values()))


def _expand_via(idx, kind, targets, via: dict, n: int):
    """Motion rows with each block's via points inserted before its target (same index and kind)."""
    reps = np.array([len(via.get(int(i), ())) + 1 for i in idx], dtype=int)
    rows = []
    for i, t in zip(idx.tolist(), targets, strict=True):
        rows.extend(via.get(i, ()))
        rows.append(t)
    return np.repeat(idx, reps), np.repeat(kind, reps), np.array(rows, float).reshape(-1, n)


def _end_step(b: Block, at: np.ndarray, last: bool) -> float | None:
    """The sample spacing (mm, tool-tip axes) of curve block ``b`` at its end next to point ``at``
    (its last span if ``last``, else its first); None for a straight block."""
    if not b.via:
        return None
    if last:
        a, z = np.asarray(b.via[-1], float), np.asarray(b.target, float)
    else:
        a, z = at, np.asarray(b.via[0], float)
    return float(np.linalg.norm(z[:3] - a[:3])) or None


def _graded(length: float, h0: float | None, h1: float | None) -> list[float]:
    """Interior fractions (sorted) of a segment of ``length`` mm: pieces of h0, 2 h0, 4 h0 … from
    its start and of h1, 2 h1 … from its end, doubling until they meet."""
    if length <= 0:
        return []
    cuts = set()
    for h, from_end in ((h0, False), (h1, True)):
        if not h:
            continue
        d, step = h, h
        while d < length / 2:
            cuts.add(round((length - d if from_end else d) / length, 15))
            step *= 2
            d += step
    return sorted(c for c in cuts if 0 < c < 1)


@dataclass(frozen=True)
class Contour:
    """A maximal run of feed moves.

    ``start`` is the position before the first feed move (mm and rad, program
    coordinates); ``blocks`` are indices into :attr:`Program.blocks` of the
    feed moves, in order; ``span`` the first and last such index;
    ``approach_from`` where the last move before the contour (its approach) started, program
    coordinates (None: no move led to ``start``).
    """

    start: tuple[float, ...]
    blocks: tuple[int, ...]
    approach_from: tuple[float, ...] | None = None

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
    coords : {"axis", "tcp"}
    blocks : tuple of Block, or CompactBlocks
    contours : tuple of Contour
    state : dict
        Recorded non-geometric state (work offset, tool, length offset, spindle, path control).
    iteration : int
        The learning iteration whose program this is, as cncilc's header names it (0: a part
        program): which noise realisation a simulated run of it gets (:func:`~cnc_ilc.servo.loop.run_key`).
    path_modes : tuple of (int, float)
        Each change of path control: the block index of the G61 / G61.1 / G64 and the blending
        tolerance it sets, mm (-1: exact stop; 0: G64 without P; else G64's P).
    interpreter : {"native", "linuxcnc"}
        Which interpreter read it: cncilc's reader (one block per source line, every line kept) or
        LinuxCNC's (one block per canonical move, each with the line it came from; no source text).
    warnings : tuple of Notice
        What the reader noticed of the whole program (kind ``program``).
    synced_lines : tuple of int
        The source lines of spindle-synchronised moves (G33, read by LinuxCNC's interpreter): their
        path is read and inspected, their feed is the spindle's (S × K), which cncilc does not have,
        so nothing runs them (:func:`~cnc_ilc.machine.limits.check_runnable`).
    """

    path: str
    axes: tuple[str, ...]
    coords: str
    blocks: tuple[Block, ...]
    contours: tuple[Contour, ...]
    state: dict = field(default_factory=dict, compare=False)
    iteration: int = 0
    path_modes: tuple = ()
    interpreter: str = "native"
    warnings: tuple = field(default=(), compare=False)
    synced_lines: tuple = ()

    def path_tolerance_at(self, block_idx) -> np.ndarray:
        """:func:`path_tolerance_at` of this program's blocks ``block_idx`` (N,)."""
        return path_tolerance_at(self.path_modes, block_idx)

    @property
    def motion_blocks(self) -> int:
        idx, kind, _ = self.motion_arrays()
        return int(np.unique(idx[kind == MOTIONS.index("feed")]).size)

    @property
    def rapid_blocks(self) -> int:
        idx, kind, _ = self.motion_arrays()
        return int(np.unique(idx[kind == MOTIONS.index("rapid")]).size)

    @property
    def dwell_s(self) -> float:
        """Total G04 dwell time, s."""
        if isinstance(self.blocks, CompactBlocks):
            return self.blocks.dwell_total()
        return float(sum(b.dwell_s for b in self.blocks))

    def block_tools(self, idx) -> np.ndarray:
        """The length-offset tool (G43 H; 0: none) in effect at each block of ``idx``."""
        if isinstance(self.blocks, CompactBlocks):
            return self.blocks.tools_of(idx)
        return np.array([self.blocks[int(i)].tool for i in idx], dtype=int)

    def contour_tool(self, k: int) -> int:
        """The length-offset tool in effect over contour k (that of its first feed move)."""
        return int(self.blocks[self.contours[k].blocks[0]].tool)

    def block_line_nos(self, idx) -> list[int]:
        """The source line of each block of ``idx``."""
        if isinstance(self.blocks, CompactBlocks):
            return self.blocks.line_nos(idx)
        return [self.blocks[int(i)].line_no for i in idx]

    def motion_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every point the motion blocks pass, as arrays: the block index (P,) into :attr:`blocks`
        of each, its kind (P,) (1 rapid, 2 feed) and the point (P, n), mm and rad, program
        coordinates. A block with ``via`` points gives a row for each, then one for its target.
        (Computed once per program; the arrays are shared, do not write to them.)"""
        return self._motion

    @functools.cached_property
    def _motion(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if isinstance(self.blocks, CompactBlocks):
            return self.blocks.motion_arrays()
        moving = [(i, b) for i, b in enumerate(self.blocks) if b.motion is not None]
        idx = np.array([i for i, _ in moving], dtype=int)
        kind = np.array([MOTIONS.index(b.motion) for _, b in moving], dtype=np.int8)
        targets = np.array([b.target for _, b in moving], float).reshape(len(moving), len(self.axes))
        via = {i: b.via for i, b in moving if b.via}
        return _expand_via(idx, kind, targets, via, len(self.axes)) if via else (idx, kind, targets)

    def _contour_points(self, k: int) -> list[tuple[int, list]]:
        """(block index, the points it passes) for each block of contour k, with a straight block
        next to a curve (a block with ``via`` points) split into collinear pieces graded from the
        curve's sample spacing: the reference spline's four-knot stencil then never mixes the
        curve's dense samples with a long chord (which would bow the line and the curve's end)."""
        c = self.contours[k]
        blocks = [self.blocks[i] for i in c.blocks]
        if not any(b.via for b in blocks):                  # G01 only: one point per block
            return [(int(i), [b.target]) for i, b in zip(c.blocks, blocks, strict=True)]
        out = []
        prev = np.asarray(c.start, float)
        for j, (i, b) in enumerate(zip(c.blocks, blocks, strict=True)):
            pts = [*b.via, b.target]
            if not b.via and len(blocks) > 1:
                h0 = _end_step(blocks[j - 1], prev, last=True) if j > 0 else None
                h1 = _end_step(blocks[j + 1], np.asarray(b.target, float), last=False) \
                    if j + 1 < len(blocks) else None
                if h0 or h1:
                    t = np.asarray(b.target, float)
                    pts = [tuple(prev + f * (t - prev)) for f in _graded(float(np.linalg.norm(t[:3] - prev[:3])),
                                                                        h0, h1)] + [b.target]
            out.append((int(i), pts))
            prev = np.asarray(b.target, float)
        return out

    def contour_knots(self, k: int):
        """Knots of contour k: ndarray (M+1, n) mm and rad, and per span the feed (M,) and G93 flag (M,).

        A block with ``via`` points gives one span per point (and a straight block next to it is
        split, see :meth:`_contour_points`): in G94 each span has the block's feed; in G93 each the
        inverse time that makes the spans add up to the block's time (shared in proportion to
        their chord lengths)."""
        return self.contour_knot_data(k)[:3]

    def contour_approach(self, k: int) -> tuple[float, ...] | None:
        """Where contour k's approach move started (program coordinates; None: no approach)."""
        return self.contours[k].approach_from

    def contour_knot_data(self, k: int):
        """:meth:`contour_knots` of contour k, and the block index (M+1,) of each knot (-1 for the
        start), from one pass."""
        c = self.contours[k]
        rows = self.blocks.feed_rows(c.blocks) if isinstance(self.blocks, CompactBlocks) else None
        if rows is not None:                  # G01 only, from the arrays: one knot a block
            t, f, inv = rows
            return (np.vstack([np.asarray(c.start, float)[None], t]), f, inv,
                    np.concatenate([[-1], np.asarray(c.blocks, dtype=int)]))
        q, f, inv, kb = [c.start], [], [], [-1]
        for i, pts in self._contour_points(k):
            b = self.blocks[i]
            if b.inverse_time and len(pts) > 1:
                chord = np.linalg.norm(np.diff(np.array([q[-1], *pts], float), axis=0), axis=1)
                frac = chord / chord.sum() if chord.sum() > 0 else np.full(len(pts), 1.0 / len(pts))
                f.extend((b.feed / np.maximum(frac, 1e-300)).tolist())
            else:
                f.extend([b.feed] * len(pts))
            inv.extend([b.inverse_time] * len(pts))
            kb.extend([i] * len(pts))
            q.extend(pts)
        return np.array(q, float), np.array(f, float), np.array(inv, bool), np.array(kb, dtype=int)

    def feed_length_mm(self) -> float:
        """The length of the program's feed moves, mm, in X Y Z program coordinates: a straight
        move's chord, an arc's helix exactly (start radius × sweep, with the axis normal to its
        plane), a curve without arc data (G05, NURBS) its sampled polyline."""
        from . import curves

        total = 0.0
        ix = [self.axes.index(a) for a in "XYZ" if a in self.axes]
        pos = np.zeros(len(self.axes))
        for b in self.blocks:
            t = np.asarray(b.target, float)
            if b.motion == "feed" and b.arc is not None:
                plane, centre, rot = b.arc
                a0, a1, an = curves.PLANES[plane]
                i0, i1 = self.axes.index(a0), self.axes.index(a1)
                spec = curves.ArcSpec((pos[i0], pos[i1]), (t[i0], t[i1]), centre, None, rot < 0, abs(rot), math.inf)
                _c, _t0, sweep, r0, _r1 = curves.arc_angles(spec)
                dn = t[self.axes.index(an)] - pos[self.axes.index(an)] if an in self.axes else 0.0
                total += math.hypot(r0 * sweep, dn)
            elif b.motion == "feed":
                pts = np.array([pos, *b.via, t], float)[:, ix]
                total += float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
            pos = t
        return total

    def with_feed_scale(self, factor: float) -> Program:
        """The same program with every feed scaled (a feed override; G93 blocks get shorter)."""
        from dataclasses import replace

        blocks = tuple(replace(b, feed=b.feed * factor) if b.motion == "feed" else b
                       for b in self.blocks)
        return replace(self, blocks=blocks)

    def __repr__(self) -> str:
        return (f"Program(path={self.path!r}, coords={self.coords!r}, lines={len(self.blocks)}, "
                f"feed_blocks={self.motion_blocks}, contours={len(self.contours)})")
