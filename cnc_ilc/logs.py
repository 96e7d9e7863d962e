"""Measured controller logs: reading, alignment with the reference, contour errors.

Used by ``cncilc learn`` (one learning step from a real machine) and by
``cncilc run --log`` (the errors of a real run, no simulation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .config import Config
from .contour import WINDOW_MM
from .errors import TraceError
from .feed import Reference
from .gcode import Program
from .machine import Machine
from .run import RunResult, measure_contour
from .units import DEG, display_unit, is_rotary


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
    """A controller log: time (s) and axis positions (mm and rad), optional reference columns."""

    t: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray | None
    contour: np.ndarray | None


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
    ref_names = [f"{a}_ref_{display_unit(a)[0]}" for a in axes]
    q_ref = None
    if all(n in col for n in ref_names):
        q_ref = np.column_stack([col[n] * (DEG if is_rotary(a) else 1.0)
                                 for n, a in zip(ref_names, axes, strict=True)])
    contour = col["contour"].astype(int) if "contour" in col else None
    return Log(t, q, q_ref, contour)


def is_sample_number(x: np.ndarray) -> bool:
    """A column of whole numbers counting up by one (halsampler's first column)."""
    return len(x) > 1 and bool(np.all(x == np.round(x))) and bool(np.all(np.diff(x) == 1.0))


#: a log's time span may differ from the program's cycle time by at most this factor
SPAN_FACTOR = 2.0


def check_span(path, log: Log, cycle_time_s: float, time_scale: float) -> None:
    """Refuse a log whose time span disagrees with the program's cycle time by more than a factor
    of two: its time column is then in other units than seconds (before anything is resampled)."""
    span = float(log.t[-1] - log.t[0])
    if cycle_time_s > 0 and not (cycle_time_s / SPAN_FACTOR <= span <= SPAN_FACTOR * cycle_time_s):
        raise TraceError(f"{path}: the log spans {span:.4g} s but the program's cycle time is {cycle_time_s:.4g} s: "
                         f"it does not cover the program, or its time column is not in seconds (set "
                         f"trace.time_scale, now {time_scale:g})")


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

    Raises
    ------
    TraceError
        A bad log, a log that does not cover the program, or a multi-contour
        program whose log has no ``contour`` column.
    """
    log = read_log(path, cfg)
    check_span(path, log, ref.cycle_time_s, cfg.trace.time_scale)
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
    return RunResult(program, cfg, desired, runs, 0, list(ref.warnings))
