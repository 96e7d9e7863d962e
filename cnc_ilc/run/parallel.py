"""Contours on all cores: each contour of a program starts and ends at rest, so they are independent.

A contour is simulated and measured in a worker process exactly as in the
parent (same code, same per-contour noise stream), so ``-j N`` gives the same
bytes as ``-j 1``. The pool is started once per process and kept. Workers are
forked where the platform allows (start-up in milliseconds; the contour work
uses no numba thread pool, the one thing a fork would not carry over), else
spawned.
"""

from __future__ import annotations

import atexit
import multiprocessing as mp
import os
from concurrent.futures import ProcessPoolExecutor

_POOL: ProcessPoolExecutor | None = None
_POOL_SIZE = 0
_MACHINES: dict = {}


def default_jobs() -> int:
    """All the cores this process may use."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:        # pragma: no cover - not Linux
        return max(os.cpu_count() or 1, 1)


def pool(jobs: int) -> ProcessPoolExecutor:
    """The process pool of ``jobs`` workers (started on first use, reused)."""
    global _POOL, _POOL_SIZE
    if _POOL is None or jobs != _POOL_SIZE:
        if _POOL is not None:
            _POOL.shutdown(cancel_futures=True)
        method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
        if method == "fork":
            trim_heap()          # forked workers then allocate from fresh pages, not the parent's free ones
        _POOL = ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context(method))
        _POOL_SIZE = jobs
    return _POOL


@atexit.register
def _shutdown() -> None:  # pragma: no cover - interpreter exit
    if _POOL is not None:
        _POOL.shutdown(cancel_futures=True)


def trim_heap() -> None:
    """Give the heap's free memory back to the system (glibc keeps it otherwise); a no-op where
    there is no ``malloc_trim``."""
    import contextlib
    import ctypes
    import ctypes.util

    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").malloc_trim(0)


def machine_for(kin):
    """One Machine per kinematics per worker (Pinocchio models are built once)."""
    from ..machine.kinematics import Machine

    key = (kin.type, kin.pivot, kin.c_offset, kin.conventional)
    if key not in _MACHINES:
        _MACHINES[key] = Machine(kin)
    return _MACHINES[key]
