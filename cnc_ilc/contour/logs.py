"""Measured controller logs: reading, alignment with the reference, contour errors.

Used by ``cncilc learn`` (one learning step from a real machine) and by
``cncilc run --log`` (the errors of a real run, no simulation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np
from scipy.spatial import cKDTree

from ..config import Config
from ..errors import TraceError
from ..gcode import Program
from ..machine.kinematics import Machine
from ..reference.feed import Reference
from ..units import display_unit, is_rotary
from .estimate import WINDOW_MM
from .measure import RunResult, measure_contour


@dataclass
class Table:
    """A log file's numbers: column names (None for a headerless file), values (K, C), the file's
    line number of each row, and its comment lines."""

    names: list[str] | None
    data: np.ndarray
    line_no: np.ndarray
    comments: list[str]


def read_table(path: str | Path, need: int = 0) -> Table:
    """Read a CSV with a header row, or a whitespace-separated file without one (halsampler).

    ``#`` lines are comments; a headerless file keeps its first ``need`` columns (all, if 0).

    Raises
    ------
    TraceError
        Unreadable file, no data, a short row or a non-numeric value (with its line).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise TraceError(f"{p}: cannot read log ({getattr(exc, 'strerror', None) or exc})") from None
    comments, lines = [], []
    for no, ln in enumerate(text.splitlines(), start=1):
        s = ln.strip()
        if s.startswith("#"):
            comments.append(s)
        elif s:
            lines.append((no, s))
    if not lines:
        raise TraceError(f"{p}: empty log")
    sep = "," if "," in lines[0][1] else None
    first = [h.strip() for h in lines[0][1].split(sep)]
    try:
        [float(x) for x in first]
        names, body = None, lines
        width = need or len(first)
    except ValueError:
        names, body = first, lines[1:]
        width = len(first)
    rows = []
    for no, ln in body:
        parts = ln.split(sep)
        if len(parts) < width:
            raise TraceError(f"{p}:{no}: expected {width} columns, found {len(parts)}")
        try:
            rows.append([float(x) for x in parts[:width]])
        except ValueError:
            raise TraceError(f"{p}:{no}: non-numeric value") from None
    return Table(names, np.array(rows, float).reshape(-1, width), np.array([n for n, _ in body]), comments)


def check_samples(p, t: np.ndarray, values: np.ndarray) -> None:
    """Refuse NaN or infinite values and a time that does not strictly increase, naming the sample."""
    data = np.column_stack([t, values])
    if not np.all(np.isfinite(data)):
        k = int(np.argmax(~np.isfinite(data).all(axis=1)))
        raise TraceError(f"{p}: NaN or infinite value in sample {k + 1}")
    if np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0))
        raise TraceError(f"{p}: time is not strictly increasing at sample {k + 2} "
                         f"({t[k]:g} then {t[k + 1]:g} s)")


@dataclass
class Log:
    """A controller log: time (s) and axis positions (mm and rad), optional commanded-position
    (reference) columns, contour numbers and program lines (1-based), one per sample."""

    t: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray | None
    contour: np.ndarray | None
    line: np.ndarray | None = None
    saturated: np.ndarray | None = None     # per sample: a drive at its limit (a simulated log's)


def read_log(path: str | Path, cfg: Config) -> Log:
    """Read a CSV (header row) or whitespace-separated halsampler log.

    Column names come from ``trace`` in the config. A headerless file is read
    by position: time (or sample number), then the axes in machine order;
    ``trace.time_scale`` turns its time column into seconds.

    Raises
    ------
    TraceError
        Missing columns, non-numeric or NaN values, non-monotonic time.
    """
    p = Path(path)
    tc = cfg.trace
    axes = cfg.kinematics.axes
    wanted = [tc.time, *[c for _, c in tc.columns]]
    tab = read_table(p, need=len(wanted))
    names = tab.names if tab.names is not None else wanted
    if len(tab.data) < 4:
        raise TraceError(f"{p}: too few samples ({len(tab.data)})")
    col = {n: tab.data[:, j] for j, n in enumerate(names)}
    missing = [n for n in wanted if n not in col]
    if missing:
        raise TraceError(f"{p}: missing column(s) {', '.join(missing)} "
                         f"(set trace.columns / trace.time in the config)")
    ang = math.pi / 180.0 if tc.angle_unit == "deg" else 1.0
    q = np.column_stack([col[c] * (ang if is_rotary(a) else 1.0) for a, c in tc.columns])
    t = col[tc.time] * tc.time_scale
    if tab.names is None and tc.time_scale == 1.0 and is_sample_number(col[tc.time]):
        t = col[tc.time] * cfg.feed.servo_period        # halsampler's sample number: one per servo period
    check_samples(p, t, q)
    q_ref = None
    refs = tc.references or tuple((a, f"{a}_ref_{display_unit(a)[0]}") for a in axes)
    if all(n in col for _, n in refs):
        q_ref = np.column_stack([col[n] * (ang if is_rotary(a) else 1.0) for a, n in refs])
        check_samples(p, t, q_ref)
    contour = col["contour"].astype(int) if "contour" in col else None
    line = col[tc.program_line].astype(int) if tc.program_line in col else None
    return Log(t, q, q_ref, contour, line)


def is_sample_number(x: np.ndarray) -> bool:
    """A column of whole numbers counting up by one (halsampler's first column)."""
    return len(x) > 1 and bool(np.all(x == np.round(x))) and bool(np.all(np.diff(x) == 1.0))


def align_log(log_t, log_q, log_ref, ref_q: np.ndarray, Ts: float, path: str, k: int):
    """Resample a log to the servo period and align its start with the reference.

    The shift is found by least squares between the logged reference columns
    and cncilc's reference when the log has them (exact for cncilc's own
    traces), else between the logged actual positions and the reference
    (which leaves a bias of about the axes' lag time; the spatial estimator
    does not mind). Integer sample shifts are kept exact.
    """
    t = log_t - log_t[0]
    dt = np.diff(t)
    same_rate = abs(np.median(dt) - Ts) < 1e-9 * max(Ts, 1) and np.allclose(dt, Ts, rtol=1e-6)
    if same_rate:
        qg = log_q
        rg = log_ref
    else:
        tg = np.arange(0.0, t[-1] + 1e-12, Ts)
        qg = np.column_stack([np.interp(tg, t, log_q[:, j]) for j in range(log_q.shape[1])])
        rg = None if log_ref is None else np.column_stack(
            [np.interp(tg, t, log_ref[:, j]) for j in range(log_ref.shape[1])])
    probe = rg if rg is not None else qg
    K = len(ref_q)
    if len(probe) < K:
        raise TraceError(f"{path}: the log ({len(probe) * Ts:.3f} s) does not cover contour {k} "
                         f"of the program ({K * Ts:.3f} s)")
    floor = np.array([0.01 if j >= 3 else 1.0 for j in range(ref_q.shape[1])])  # rad, mm
    # (axes 3 and 4 are the rotary ones of a five-axis machine)
    scale = np.maximum(np.ptp(ref_q, axis=0), floor)
    best, best_e = 0, math.inf
    for sh in range(0, len(probe) - K + 1):
        e = float(np.mean(((probe[sh:sh + K] - ref_q) / scale) ** 2))
        if e < best_e - 1e-15:
            best, best_e = sh, e
        if sh > 0 and e > 4 * best_e + 1e-6 and sh > best + 50:
            break
    q = qg[best:]
    end_err = np.abs(q[-1] - ref_q[-1]) / scale
    if np.max(end_err) > 0.01:   # more than 1 % of the axis's travel in the program short
        raise TraceError(f"{path}: the log ends before the machine reached the end of contour {k}")
    return q


def measure_log(program: Program, ref: Reference, desired: Reference, path: str, cfg: Config,
                machine: Machine) -> RunResult:
    """Contour errors of a logged run of ``program`` (reference ``ref``) against ``desired``.

    A log written by cncilc for this program (its reference columns are ``ref``'s, sample for
    sample) is aligned in time, exactly. Any other log is placed on the program by position
    (:func:`place_on_path`): each sample at the arc length of its commanded position (its
    reference columns, else its actual position) on the contour's path, the rows of each contour
    told apart by the ``contour`` column, the program-line column, or else by their order; the
    approach, the retract, dwells and idle time fall off the path and are trimmed. Its actual
    positions are then taken at cncilc's reference samples by arc length, so that a controller
    with another planner, a feed override or a slower machine give the figures of the same path.

    Raises
    ------
    TraceError
        A bad log, a log that does not cover a contour (the fraction covered), or a log whose
        commanded positions or program lines do not belong to ``program``.
    """
    return measure_log_data(program, ref, desired, read_log(path, cfg), path, cfg, machine)


def measure_log_data(program: Program, ref: Reference, desired: Reference, log: Log, path: str,
                     cfg: Config, machine: Machine) -> RunResult:
    """:func:`measure_log` of a log already read (``path`` names it in errors)."""
    if _own_log(log, ref, cfg, program):
        return _measure_in_time(program, ref, desired, log, path, cfg, machine)
    runs = []
    cursor = 0
    span = []
    for k, (c, o) in enumerate(zip(ref.contours, desired.contours, strict=True)):
        off = cfg.joint_offset(program.contour_tool(c.index))       # the machine's joints hold the tool length
        rows = _contour_rows(log, k, cursor, path, program)
        rows, pl = _placed(log, rows, program, c, machine, off, cfg.trace.path_match)
        if pl.covered < COVERAGE:
            what = "commanded" if log.q_ref is not None else "actual"
            raise TraceError(f"{path}: the log covers {100 * pl.covered:.1f} % of contour {k} of {program.path} "
                             f"(its {what} positions within trace.path_match_mm = {cfg.trace.path_match:g} mm "
                             f"of the path): a log of another program, or of part of this one")
        _check_lines(log, program, c, rows[pl.rows], pl.s_mm, path, k)
        q_act = resample_by_path(pl.s_mm, log.q[rows][pl.rows] - off, c.s)
        runs.append(measure_contour(o, q_act, c.q, machine, WINDOW_MM, ran=c))
        if log.saturated is not None:
            runs[-1].saturated = log.saturated[rows[pl.rows[0]]:rows[pl.rows[-1]] + 1]
        cursor = int(rows[pl.rows[-1]]) + 1
        span += [float(log.t[rows[pl.rows[0]]]), float(log.t[rows[pl.rows[-1]]])]
    return RunResult(program, cfg, desired, runs, 0, list(ref.warnings), from_log=True,
                     log_cycle_s=span[-1] - span[0], with_approach=True)


def _measure_in_time(program, ref, desired, log, path, cfg, machine) -> RunResult:
    """A log of cncilc's own timing for ``program``: aligned in time (:func:`align_log`)."""
    n = len(ref.contours)
    if n > 1 and log.contour is None:
        raise TraceError(f"{path}: the program has {n} contours; the log needs a 'contour' "
                         f"column to tell them apart")
    runs = []
    Ts = cfg.feed.servo_period
    for k, (c, o) in enumerate(zip(ref.contours, desired.contours, strict=True)):
        sel = np.ones(len(log.t), bool) if log.contour is None else (log.contour == k)
        if sel.sum() < 4:
            raise TraceError(f"{path}: no samples for contour {k}")
        off = cfg.joint_offset(program.contour_tool(c.index))       # the machine's joints hold the tool length
        q_act = align_log(log.t[sel], log.q[sel] - off, None if log.q_ref is None else log.q_ref[sel] - off,
                          c.q, Ts, path, k)
        runs.append(measure_contour(o, q_act, c.q, machine, WINDOW_MM, ran=c))
    return RunResult(program, cfg, desired, runs, 0, list(ref.warnings), from_log=True)


#: a log's reference columns are cncilc's own for the program when they equal its reference
#: samples to this (mm, rad): cncilc writes 12 significant digits
OWN_LOG_TOL = 1e-6
#: the least fraction of a contour's length a log must cover
COVERAGE = 0.99


def _own_log(log: Log, ref: Reference, cfg: Config, program: Program) -> bool:
    """True when the log is cncilc's own of ``program``: reference columns at the servo period
    that equal the reference's samples, contour by contour, from a row on."""
    if log.q_ref is None or log.line is not None:
        return False
    dt = np.diff(log.t)
    Ts = cfg.feed.servo_period
    if not np.allclose(dt, Ts, rtol=1e-6):
        return False
    for k, c in enumerate(ref.contours):
        rows = np.nonzero(log.contour == k)[0] if log.contour is not None else np.arange(len(log.t))
        off = cfg.joint_offset(program.contour_tool(c.index))
        r = log.q_ref[rows] - off
        K = len(c.q)
        if len(r) < K:
            return False
        hit = np.nonzero(np.all(np.abs(r[: len(r) - K + 1] - c.q[0]) <= OWN_LOG_TOL, axis=1))[0]
        if not any(np.all(np.abs(r[h:h + K] - c.q) <= OWN_LOG_TOL) for h in hit[:50]):
            return False
    return True


def _placed(log: Log, rows: np.ndarray, program: Program, c, machine: Machine, off, tol_mm: float):
    """(rows, placement) of contour ``c`` in the log: by the program-line column first, where the
    log has one and the rows running the contour's own lines cover it (a move before the contour
    that runs along its path, as a rapid turning C back a whole turn does, is then not taken for
    it); else by position over ``rows`` (and the line check then judges the lines)."""
    probe_of = log.q if log.q_ref is None else log.q_ref
    if log.line is not None:
        own = np.array(sorted({program.blocks[b].line_no for b in program.contours[c.index].blocks}))
        mine = rows[np.isin(log.line[rows], own)]
        if len(mine) >= 4:
            pl = place_on_path(machine.fk(probe_of[mine] - off)[0], c, tol_mm)
            if pl.covered >= COVERAGE:
                return mine, pl
    return rows, place_on_path(machine.fk(probe_of[rows] - off)[0], c, tol_mm)


def _contour_rows(log: Log, k: int, cursor: int, path, program: Program) -> np.ndarray:
    """The log rows that may belong to contour k: those its ``contour`` column names, else every
    row from ``cursor`` on (the rows after the previous contour's: the walk finds where it starts)."""
    rows = np.nonzero(log.contour == k)[0] if log.contour is not None else np.arange(cursor, len(log.t))
    if len(rows) < 4:
        raise TraceError(f"{path}: no samples for contour {k} of {program.path}")
    return rows


#: the share of a contour's placed samples whose program line must be that of a block at (or
#: within LINE_REACH spans of) the point where its command is: a controller reports the line of
#: the move it executes, a blend or its look-ahead a span early or late
LINE_SHARE = 0.9
LINE_REACH = 2
#: ... or of a block up to this many spans ahead: under G64 P (or Q) LinuxCNC's canon merges up to
#: 101 nearly collinear blocks into one move (emccanon.cc's see_segment, at most 100 chained points)
#: and reports the last one's line while it runs
LINE_MERGE = 101


def _check_lines(log: Log, program: Program, c, rows: np.ndarray, s_mm: np.ndarray, path, k: int) -> None:
    """Refuse a log whose program lines, over the samples placed on contour k at arc lengths s_mm,
    are mostly not the lines of the blocks there: a log of another program along the same path
    (iteration 0's log given for iteration 1's program, whose lines differ)."""
    if log.line is None:
        return
    span_line = np.array([program.blocks[b].line_no if b >= 0 else -1 for b in c.knot_block[1:]])
    span = np.clip(c.spline.block_of(s_mm), 0, len(span_line) - 1)
    got = log.line[rows]
    ok = np.zeros(len(rows), bool)
    for d in range(-LINE_REACH, LINE_MERGE + 1):
        ok |= span_line[np.clip(span + d, 0, len(span_line) - 1)] == got
    if ok.mean() < LINE_SHARE:
        i = int(np.argmin(ok))
        raise TraceError(f"{path}: the log's program lines do not belong to {program.path}: "
                         f"{100 * ok.mean():.0f} % of contour {k}'s samples run the line of the block where "
                         f"they are (sample {int(rows[i]) + 1} runs line {int(got[i])}, the program's block "
                         f"there is line {int(span_line[span[i]])})")


@dataclass(frozen=True)
class Placement:
    """Where a log's samples lie on a contour's path.

    Attributes
    ----------
    rows : ndarray (n,) of int
        The samples placed (indices into the probe given), in order, arc length increasing.
    s_mm : ndarray (n,), mm
        Their arc lengths on the contour's reference path, strictly increasing.
    covered : float
        The fraction of the contour's length between the first and the last placed sample.
    """

    rows: np.ndarray
    s_mm: np.ndarray
    covered: float


def place_on_path(X: np.ndarray, c, tol_mm: float) -> Placement:
    """Place tool tips X (N, 3) mm, workpiece frame, in log order, on contour ``c``'s path.

    The first sample within ``tol_mm`` of the path's start point starts the walk (of a path that
    ends where it starts, the approach may pass its end first: measured on the butterfly), or, in
    a log that never reaches the start, the first within ``tol_mm`` of the path (the coverage then
    tells); each next one takes the foot of
    its nearest point on the reference's sample polyline, searched forward only from the last
    foot over twice the distance the tips moved since it (progress is monotone). A sample farther
    than ``tol_mm`` from the path is not placed (the approach, the retract, a move off the path);
    of a run of samples at one arc length (standing still) the first is kept, and at the start
    the last (the pose the contour starts from).
    """
    R = np.ascontiguousarray(c.P, float)
    s = np.ascontiguousarray(c.s, float)
    X = np.ascontiguousarray(X, float)
    empty = Placement(np.zeros(0, int), np.zeros(0), 0.0)
    if len(X) == 0 or len(R) < 2:
        return empty
    at_start = np.nonzero(np.linalg.norm(X - R[0], axis=1) <= tol_mm)[0]
    if len(at_start):           # the contour starts where the machine first reaches its start point
        i0, j0 = int(at_start[0]), 0
    else:                       # a log of part of the contour: from where it first meets the path
        tree = cKDTree(R)
        d0, _ = tree.query(X, distance_upper_bound=tol_mm)
        near = np.nonzero(np.isfinite(d0))[0]
        if not len(near):
            return empty
        i0 = int(near[0])
        j0 = max(min(tree.query_ball_point(X[i0], tol_mm)) - 1, 0)
    sig = np.full(len(X), np.nan)
    _walk(X, R, s, tol_mm, i0, j0, sig)
    rows = np.nonzero(np.isfinite(sig))[0]
    if not len(rows):
        return empty
    sg = sig[rows]
    lead = int(np.searchsorted(sg, sg[0], side="right")) - 1     # the last sample at the start's arc length
    rows, sg = rows[lead:], sg[lead:]
    keep = np.concatenate([[True], np.diff(sg) > 0])
    rows, sg = rows[keep], sg[keep]
    L = float(s[-1])
    covered = (float(sg[-1] - sg[0]) / L) if L > 0 else 1.0
    return Placement(rows, sg, covered)


@numba.njit(cache=True)
def _walk(X, R, s, tol, i0, j0, out):  # pragma: no cover - compiled
    """:func:`place_on_path`'s walk: out[i] the arc length of X[i]'s foot on the polyline R (K, 3)
    with arc lengths s (K,), NaN off the path; from sample i0, segment j0."""
    K = R.shape[0]
    j = j0
    moved = 0.0
    last_s = s[j0]
    for i in range(i0, X.shape[0]):
        if i > i0:
            dx = X[i, 0] - X[i - 1, 0]
            dy = X[i, 1] - X[i - 1, 1]
            dz = X[i, 2] - X[i - 1, 2]
            moved += np.sqrt(dx * dx + dy * dy + dz * dz)
        reach = last_s + 2.0 * moved + tol
        best = np.inf
        bj = j
        bt = 0.0
        m = j
        while m < K - 1 and (m == j or s[m] <= reach):
            ax = R[m + 1, 0] - R[m, 0]
            ay = R[m + 1, 1] - R[m, 1]
            az = R[m + 1, 2] - R[m, 2]
            px = X[i, 0] - R[m, 0]
            py = X[i, 1] - R[m, 1]
            pz = X[i, 2] - R[m, 2]
            dd = ax * ax + ay * ay + az * az
            t = 0.0
            if dd > 0.0:
                t = (px * ax + py * ay + pz * az) / dd
                t = min(max(t, 0.0), 1.0)
            ex = px - t * ax
            ey = py - t * ay
            ez = pz - t * az
            e = ex * ex + ey * ey + ez * ez
            if e < best:
                best = e
                bj = m
                bt = t
            m += 1
        if np.sqrt(best) > tol:
            continue
        j = bj
        sv = s[bj] + bt * (s[bj + 1] - s[bj]) if bt < 1.0 else s[bj + 1]
        if sv < last_s:
            sv = last_s
        out[i] = sv
        last_s = sv
        moved = 0.0


def resample_by_path(s_log: np.ndarray, q_log: np.ndarray, s_ref: np.ndarray) -> np.ndarray:
    """The logged joints q_log (n, 5) of samples at arc lengths s_log (n,), strictly increasing,
    taken at the reference's arc lengths s_ref (K,) by linear interpolation (held at the ends): the
    actual pose when the command was at each reference sample's point."""
    return np.column_stack([np.interp(s_ref, s_log, q_log[:, j]) for j in range(q_log.shape[1])])
