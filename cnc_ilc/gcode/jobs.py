"""One contour of a program as a job: what building its reference needs, picklable, so that a
contour is built, simulated and learned from on any worker (:mod:`cnc_ilc.run.stream`)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .model import Program, path_tolerance_at


@dataclass(frozen=True)
class _Block:
    line_no: int
    feed: float = float("nan")
    inverse_time: bool = False
    tool: int = 0


@dataclass(frozen=True)
class _Contour:
    blocks: tuple[int, ...]


@dataclass
class ContourJob:
    """What building contour k's reference needs of its program (a picklable view of it)."""

    k: int
    path: str
    coords: str
    knots: np.ndarray
    feed: np.ndarray
    inverse_time: np.ndarray
    block_idx: tuple[int, ...]
    lines: dict = field(default_factory=dict)
    knot_blocks: np.ndarray | None = None
    tool: int = 0                        # the length-offset tool of the contour (G43 H)
    approach_from: tuple | None = None   # where the contour's approach move started (program coordinates)
    iteration: int = 0                   # the program's learning iteration (its noise run, with ``repeat``)
    repeat: int = 0                      # which run of that program (1: the noise floor's second run)
    path_modes: tuple = ()               # the program's path-control changes (Program.path_modes)

    def path_tolerance_at(self, block_idx):
        return path_tolerance_at(self.path_modes, block_idx)

    # the parts of the Program interface contour_reference and the limit checks use
    def contour_knots(self, k: int):
        return self.knots, self.feed, self.inverse_time

    def contour_knot_data(self, k: int):
        return self.knots, self.feed, self.inverse_time, self.knot_blocks

    def contour_tool(self, k: int) -> int:
        return self.tool

    def contour_approach(self, k: int):
        return self.approach_from

    def __post_init__(self):
        self.contours = {self.k: _Contour(self.block_idx)}
        self.blocks = _Blocks(self)


class _Blocks(Mapping):
    """A job's blocks by program index, each built when asked for (a learned program's contour has
    thousands, of which a message reads one or two): its line, and the feed of its first span."""

    def __init__(self, job: ContourJob):
        self._job = job
        kb, first = np.unique(np.asarray(job.knot_blocks[1:], dtype=np.int64), return_index=True)
        self._first = dict(zip(kb.tolist(), first.tolist(), strict=True))

    def __getitem__(self, i) -> _Block:
        j, job = self._first[i], self._job
        return _Block(job.lines[i], float(job.feed[j]), bool(job.inverse_time[j]), job.tool)

    def __iter__(self):
        return iter(self._job.lines)

    def __len__(self) -> int:
        return len(self._job.lines)


def job_of(program: Program, k: int) -> ContourJob:
    q, f, inv, kb = program.contour_knot_data(k)
    blocks = program.contours[k].blocks
    idx = tuple(blocks.tolist() if isinstance(blocks, np.ndarray) else (int(i) for i in blocks))
    return ContourJob(k, program.path, program.coords, q, f, inv, idx,
                      dict(zip(idx, program.block_line_nos(idx), strict=True)), kb, program.contour_tool(k),
                      program.contour_approach(k), program.iteration, path_modes=program.path_modes)


def text_job(oj: ContourJob, text) -> ContourJob:
    """Contour ``oj.k`` as a program K+1 with ``text``'s blocks would carry it (one block index, the
    contour's first, for every new knot): what a law needs to build that program's reference."""
    b0 = oj.block_idx[0]
    n = len(text.q)
    return ContourJob(oj.k, oj.path, oj.coords, np.vstack([oj.knots[:1], text.q]), np.asarray(text.feed, float),
                      np.full(n, bool(text.inverse_time)), (b0,), {b0: oj.lines[b0]},
                      np.concatenate([[-1], np.full(n, b0)]), oj.tool, oj.approach_from,
                      path_modes=oj.path_modes)
