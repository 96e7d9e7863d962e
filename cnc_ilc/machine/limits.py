"""Pre-flight checks of a program against the machine's travel, before any path is sampled.

A program that leaves an axis's travel (G91 left on, a mistyped word) is
refused by ``run`` and ``compensate`` before the reference is built, naming
the first block that leaves it; its cost is one inverse kinematics per block,
whatever the program's length. ``inspect`` reports the same as warnings and
does not sample contours that leave the travel (their time is estimated).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import Config
from ..errors import LimitError, SpindleSyncError
from ..units import is_rotary
from .kinematics import Machine, program_to_pose

#: slack on a travel limit, mm or rad (rounding of the program's words)
TRAVEL_EPS = 1e-9
#: how far cncilc's smooth path between in-travel knots may pass a travel limit, mm (and 1e-5 rad):
#: the model's overshoot of G01 corners; the machine's own interpolation stays inside
SPLINE_SLACK_MM = 1e-3


@dataclass(frozen=True)
class TravelViolation:
    """The first block of a program that leaves an axis's travel."""

    block: int                # index into program.blocks
    line_no: int
    axis: str
    value: float              # mm or rad
    travel: tuple[float, float]

    def message(self, path: str) -> str:
        deg = is_rotary(self.axis)
        sc, u = (180.0 / math.pi, "deg") if deg else (1.0, "mm")
        lo, hi = self.travel[0] * sc, self.travel[1] * sc
        return (f"{path}:{self.line_no}: axis {self.axis} to {beyond_text(self.value * sc, lo, hi)} {u}, "
                f"beyond its travel [{lo:g}, {hi:g}] {u}")

    @property
    def excess(self) -> float:
        """How far beyond the travel, mm or rad."""
        return max(self.travel[0] - self.value, self.value - self.travel[1])


def beyond_text(v: float, lo: float, hi: float) -> str:
    """``v`` to 4 decimals, or to as many (up to 9) as show it outside [lo, hi]."""
    for d in range(4, 10):
        t = f"{v:.{d}f}"
        if not lo <= float(t) <= hi:
            return t
    return f"{v:.9f}"


def block_joints(program, machine: Machine, cfg: Config | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Indices (B,) of the motion blocks and their joint targets (B, n), mm and rad: with ``cfg``,
    the machine's own joints (the length of the tool in effect added to Z, see
    :meth:`~cnc_ilc.config.Config.joint_offset`)."""

    idx, _kind, targets = program.motion_arrays()
    if len(idx) == 0:
        return idx, np.zeros((0, len(program.axes)))
    if program.coords == "tcp":
        targets = program_to_pose(program, machine, targets)[2]
    if cfg is not None and cfg.tools:
        tools = program.block_tools(idx)
        used, where = np.unique(tools, return_inverse=True)       # a few tools, many blocks
        targets = targets + np.array([cfg.joint_offset(int(t)) for t in used])[where]
    return idx, targets


def travel_violations(program, cfg: Config, machine: Machine, joints=None) -> list[TravelViolation]:
    """Per axis, the first motion block whose target leaves that axis's travel (in block order).

    ``joints``: :func:`block_joints` of the program, if already computed."""
    idx, q = joints if joints is not None else block_joints(program, machine, cfg)
    out = []
    for j, ax in enumerate(cfg.axes):
        lo, hi = ax.travel
        bad = np.flatnonzero((q[:, j] < lo - TRAVEL_EPS) | (q[:, j] > hi + TRAVEL_EPS)) if len(q) else []
        if len(bad):
            b = int(idx[bad[0]])
            out.append(TravelViolation(b, program.blocks[b].line_no, ax.name, float(q[bad[0], j]), ax.travel))
    return sorted(out, key=lambda v: v.block)


#: a contour that leaves the travel is still sampled by ``inspect`` (for its other warnings) when its
#: knots' joint path is at most this many times the diagonal of the linear travel
SAMPLE_OUT_OF_TRAVEL = 10.0


def runaway_contours(program, cfg: Config, machine: Machine, joints=None) -> set[int]:
    """Contours that leave the travel *and* are longer than ``SAMPLE_OUT_OF_TRAVEL`` × the travel's
    diagonal (joint-space polyline of their knots): ``inspect`` does not sample them."""
    idx, q = joints if joints is not None else block_joints(program, machine, cfg)
    if len(q) == 0:
        return set()
    lo = np.array([a.travel[0] for a in cfg.axes]) - TRAVEL_EPS
    hi = np.array([a.travel[1] for a in cfg.axes]) + TRAVEL_EPS
    bad = set(idx[np.any((q < lo) | (q > hi), axis=1)].tolist())
    lin = [j for j, a in enumerate(cfg.axes) if not a.rotary]
    diag = float(np.sqrt(sum((cfg.axes[j].travel[1] - cfg.axes[j].travel[0]) ** 2 for j in lin)))
    row = {int(b): i for i, b in enumerate(idx)}
    out = set()
    for k, c in enumerate(program.contours):
        if not bad.intersection(c.blocks):
            continue
        rows = [row[b] for b in c.blocks if b in row]
        pts = q[rows][:, lin]
        length = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1))) if len(pts) > 1 else 0.0
        rot = q[rows][:, [j for j in range(q.shape[1]) if j not in lin]]
        turns = float(np.ptp(rot, axis=0).max() / (2 * np.pi)) if rot.size else 0.0
        if length > SAMPLE_OUT_OF_TRAVEL * diag or turns > SAMPLE_OUT_OF_TRAVEL:
            out.add(k)
    return out


def check_runnable(program) -> None:
    """Refuse a program with spindle-synchronised moves (``program.synced_lines``, G33): their
    feed is the spindle's, which cncilc does not have.

    Raises
    ------
    SpindleSyncError
        Naming the first such line.
    """
    if program.synced_lines:
        raise SpindleSyncError(program.path, program.synced_lines[0],
                               "G33 is spindle-synchronised motion (its feed is S × K), which cncilc cannot run "
                               "or learn (it has no spindle); `cncilc inspect` reads it", "G33")


def check_travel(program, cfg: Config, machine: Machine) -> None:
    """Refuse a program cncilc cannot run (:func:`check_runnable`), or whose block targets leave
    an axis's travel.

    Raises
    ------
    SpindleSyncError
        A spindle-synchronised move.
    LimitError
        Naming the first such block (file:line), the axis, the value and the travel.
    """
    check_runnable(program)
    v = travel_violations(program, cfg, machine)
    if v:
        raise LimitError(v[0].message(program.path) + "; nothing was simulated")


def check_written_travel(program, cfg: Config, machine: Machine) -> None:
    """Refuse a program as written, read back from its words, whose blocks leave an axis's travel.

    The learning laws check their programs before rounding; the words of a written program are
    rounded to ``decimals`` in the program's unit, which in inches (2.54 µm a count at 4 decimals)
    or against a travel given to more digits can carry a knot past the limit. ``program.path``
    names the file it is going to (what is read may be its temporary copy).

    Raises
    ------
    LimitError
        Naming the block, the axis and the value as written; ``excess`` says by how much.
    """
    v = travel_violations(program, cfg, machine)
    if v:
        raise LimitError(f"{v[0].message(program.path)} as written (its words rounded to {cfg.decimals} decimals); "
                         f"nothing written", excess=v[0].excess)


def check_reference_travel(program, ref, cfg: Config) -> None:
    """Refuse a sampled contour reference that leaves an axis's travel by more than
    ``SPLINE_SLACK_MM`` between in-travel knots (the spline's overshoot), naming the block."""
    off = cfg.joint_offset(program.contour_tool(ref.index))
    for j, ax in enumerate(cfg.axes):
        lo, hi = ax.travel
        col = ref.q[:, j] + off[j]
        slack = SPLINE_SLACK_MM * (0.01 if ax.rotary else 1.0)
        if col.min() >= lo - slack and col.max() <= hi + slack:
            continue
        k = int(np.argmax((col < lo - slack) | (col > hi + slack)))
        span = int(ref.spline.block_of(np.array([ref.s[k]]))[0])
        b = int(ref.knot_block[min(span + 1, len(ref.knot_block) - 1)])
        line = program.blocks[b].line_no
        raise LimitError(TravelViolation(b, line, ax.name, float(col[k]), ax.travel).message(program.path)
                         + " (the path between the programmed points); nothing was simulated")


def check_contour_pairs(path: str, n: int, original_path: str, m: int) -> None:
    """Refuse a program whose ``n`` contours do not pair one to one with its original's ``m``."""
    from ..errors import CncIlcError

    if n != m:
        raise CncIlcError(f"{path}: has {n} contour(s), its original {original_path} {m}; a compensated "
                          f"program's contours pair one to one with the original's")
