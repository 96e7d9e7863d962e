"""One learning pass's results, between the run that feeds it and the loop that writes them:
program K's run and program K+1's blocks (:class:`Pass`), the blocks spooled to a temporary file
(:class:`TextSpool`), and the learning config a run calls for (:func:`for_run`).

Every way of running a program gives the loop a :class:`Pass`: the simulator's streamed pass
(:func:`cnc_ilc.ilc.compensate.learning_pass`) and LinuxCNC's (:mod:`cnc_ilc.linuxcnc.loop`).
"""

from __future__ import annotations

import dataclasses
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..config import Config
from ..contour.measure import RunResult
from ..errors import LimitError
from ..gcode import ContourText


class TextSpool(Mapping):
    """Program K+1's replacement blocks, contour by contour, in a temporary file instead of memory.

    A learned program has tens of times the original's blocks; held as arrays until the program is
    rendered they were the largest part of ``compensate``'s memory. ``spool[k]`` reads contour k's
    :class:`~cnc_ilc.gcode.ContourText` back (the same arrays, bit for bit).
    """

    def __init__(self):
        self._fh = tempfile.TemporaryFile(prefix="cncilc-")  # noqa: SIM115 - owned, see close()
        self._at: dict[int, tuple[int, bool, bool, bool]] = {}

    def add(self, k: int, text: ContourText) -> None:
        self._fh.seek(0, 2)
        has_target = text.target_tip is not None
        has_start = text.start_q is not None
        self._at[k] = (self._fh.tell(), bool(text.inverse_time), has_target, has_start)
        arrays = (text.q, text.feed, *((text.target_tip, text.target_axis) if has_target else ()),
                  *((text.start_q,) if has_start else ()))
        for a in arrays:
            np.save(self._fh, np.asarray(a, float), allow_pickle=False)

    def __getitem__(self, k: int) -> ContourText:
        at, inv, has_target, has_start = self._at[k]
        self._fh.seek(at)
        q, feed = (np.load(self._fh, allow_pickle=False) for _ in range(2))
        tP = tO = start = None
        if has_target:
            tP, tO = (np.load(self._fh, allow_pickle=False) for _ in range(2))
        if has_start:
            start = np.load(self._fh, allow_pickle=False)
        return ContourText(q, feed, inv, tP, tO, start)

    def __iter__(self):
        return iter(self._at)

    def __len__(self) -> int:
        return len(self._at)

    def close(self) -> None:
        self._fh.close()


@dataclass
class Pass:
    """One streamed learning pass: program K's run (as per-contour stats) and program K+1's blocks."""

    run: RunResult
    texts: TextSpool
    error: LimitError | None = None       # program K+1 would break a limit (the first contour's)


def for_run(cfg: Config, run: RunResult) -> Config:
    """The config of a learning step from ``run``. A run that includes each contour's approach (a
    controller's log placed by position: a real machine's, LinuxCNC's, or a predicted one) learns
    the contours' starts under ``ilc.start: auto`` (a contour starts there before the axes settle;
    cncilc's simulator, and its own traces, start contours settled), and reduces the learned path
    to ``ilc.controller_reduce_tol_*`` instead of ``ilc.reduce_tol_*`` (a controller re-times dense
    programs), and keeps program K's knots under ``ilc.knots: auto`` (a controller re-times knots
    placed anew)."""
    if not run.with_approach:
        return cfg
    il = cfg.ilc
    return dataclasses.replace(cfg, ilc=dataclasses.replace(
        il, start="learned" if il.start == "auto" else il.start, reduce_tol_um=il.controller_reduce_tol_um,
        reduce_tol_o_rad=il.controller_reduce_tol_o_rad, knots="kept" if il.knots == "auto" else il.knots))
