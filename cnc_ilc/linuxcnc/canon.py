"""What LinuxCNC's task sends its planner for a program, and what the planner then commands.

:func:`predict` runs a cncilc program through LinuxCNC 2.9's canonical layer (``emccanon.cc``:
``getStraightVelocity``, ``getStraightAcceleration``, the naive-CAM merging of ``see_segment``,
G93 rates as the interpreter's ``inverse_time_rate_straight``) into the restated planner of
:mod:`.tp`, one trajectory period at a time, and returns the commanded axes.

Programs in axis coordinates only (the joints are LinuxCNC's axes: trivkins, or the trt kinematics
in identity mode, M429). Refused in one line: arcs and curves (G2/G3, G5, NURBS), which the
restated planner does not have yet, and a TCP program.
"""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, GcodeError
from ..gcode import CompactBlocks
from ..gcode.curves import PLANES
from .tp import EXACT, PARABOLIC, STOP, NotRestatedError, Planner, TpConfig

#: LinuxCNC's nine axes, in its order
AXES9 = "XYZABCUVW"
#: M codes that make LinuxCNC's task wait until motion is done before it goes on
SYNC_CODES = ("M0", "M1", "M3", "M4", "M5", "M6", "M7", "M8", "M9", "M60")
#: feed-mode codes: each sends motion a command (EMC_TRAJ_SET_SPINDLESYNC), which takes a period
FEED_MODE_CODES = ("G93", "G94", "G95")


@dataclass(frozen=True)
class Prediction:
    """LinuxCNC's commanded axes for a program, one row per trajectory period.

    Attributes
    ----------
    t : ndarray (K,), s — from the first period that moves (0) on.
    q : ndarray (K, n), mm and rad — the config's axes (joints in axis coordinates).
    line : ndarray (K,) — the program line of the segment LinuxCNC reports (motion.program-line).
    """

    t: np.ndarray
    q: np.ndarray
    line: np.ndarray

    @property
    def cycle_time_s(self) -> float:
        """Time from the first move to the end of the last, s."""
        return float(self.t[-1])


def tp_config(cfg) -> TpConfig:
    """The planner's limits of the LinuxCNC machine ``cncilc linuxcnc config`` writes for ``cfg``."""
    vmax, amax = [0.0] * 9, [0.0] * 9
    for a in cfg.axes:
        i = AXES9.index(a.name)
        sc = math.degrees(1.0) if a.rotary else 1.0
        vmax[i], amax[i] = float(f"{a.vmax * sc:.12g}"), float(f"{a.amax * sc:.12g}")
    lin = [a for a in cfg.axes if not a.rotary]
    v_limit = float(f"{max(a.vmax for a in lin):.12g}")
    servo_s = round(cfg.feed.servo_period * 1e9) * 1e-9
    return TpConfig(tuple(vmax), tuple(amax), servo_s, v_limit)


class Canon:
    """The part of ``emccanon.cc`` that turns moves into planner segments (its ``canon`` state)."""

    def __init__(self, tcfg: TpConfig):
        self.cfg = tcfg
        self.cmds: list = []                 # what the task sends motion, in order
        self.end = [0.0] * 9                 # canon.endPoint
        self.chain: list = []                # chained_points: (pos9, line)
        self.naivecam = 0.0
        self.continuous = True
        self.atspeed_next_feed = False

    # getStraightVelocity / getStraightAcceleration: both share this displacement test
    def _deltas(self, p):
        d = [abs(p[i] - self.end[i]) for i in range(9)]
        valid = self.cfg.valid
        for i in range(9):
            if not valid[i] or d[i] < 1e-8:          # applyMinDisplacement (CART_FUZZ)
                d[i] = 0.0
        cart = any(d[i] > 0 for i in (0, 1, 2, 6, 7, 8))
        ang = any(d[i] > 0 for i in (3, 4, 5))
        return d, cart, ang

    def _limit(self, p, limits):
        """(value, tmax, cart, ang): the velocity or acceleration the axes allow along the move,
        and the time (s) its slowest axis needs at its limit (the ``tmax`` of VelData, AccelData)."""
        d, cart, ang = self._deltas(p)
        idx = {(True, False): (0, 1, 2, 6, 7, 8), (False, True): (3, 4, 5)}.get((cart, ang), range(9))
        if not cart and not ang:
            return None, 0.0, cart, ang
        tmax = max((d[i] / limits[i] if d[i] else 0.0) for i in idx)
        if cart:
            dtot = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2) if (d[0] or d[1] or d[2]) \
                else math.sqrt(d[6] ** 2 + d[7] ** 2 + d[8] ** 2)
        else:
            dtot = math.sqrt(d[3] ** 2 + d[4] ** 2 + d[5] ** 2)
        return (dtot / tmax if tmax > 0 else None), tmax, cart, ang

    def traverse(self, p, line):                                   # STRAIGHT_TRAVERSE
        self.flush()
        vel = self._limit(p, self.cfg.vmax)[0]
        acc = self._limit(p, self.cfg.amax)[0]
        if vel and acc:
            self._send(p, vel, vel, acc, True, line)
        self.end = list(p)

    def feed(self, p, line, feed_per_s):                           # STRAIGHT_FEED -> see_segment
        changed = any(p[i] != self.end[i] for i in range(3, 9))
        if self.chain and self.chain[-1][2] != feed_per_s:      # SET_FEED_RATE flushes on a change
            self.flush()
        if self.chain and not self._linkable(p):
            self.flush()
        self.chain.append((tuple(p), line, feed_per_s))
        if changed:
            self.flush()

    def _linkable(self, p) -> bool:
        last = self.chain[-1][0]
        if not self.continuous or self.naivecam == 0 or len(self.chain) > 100:
            return False
        if any(p[i] != last[i] for i in range(3, 9)):
            return False
        if p[0] == self.end[0] and p[1] == self.end[1] and p[2] == self.end[2]:
            return False
        M = np.subtract(p[:3], self.end[:3])
        B = np.asarray(self.end[:3])
        for q, _, _ in self.chain:
            P = np.asarray(q[:3])
            t0 = min(max(float(np.dot(M, P - B) / np.dot(M, M)), 0.0), 1.0)
            if float(np.linalg.norm(P - (B + t0 * M))) > self.naivecam:
                return False
        return True

    def flush(self):                                               # flush_segments
        if not self.chain:
            return
        p, line, feed_per_s = self.chain[-1]
        vel_lim, _, cart, ang = self._limit(p, self.cfg.vmax)
        vel = vel_lim if vel_lim is not None else feed_per_s
        if cart or ang:
            vel = min(vel, feed_per_s)          # linear feed (angular feed = linear in LinuxCNC 2.9)
        acc = self._limit(p, self.cfg.amax)[0]
        if vel and acc:
            self._send(p, vel, vel_lim if vel_lim is not None else vel, acc, False, line)
        self.end = list(p)
        self.chain = []

    def arc(self, p, center3, plane_axes, rotation, line, feed_per_s):   # ARC_FEED
        """An arc to ``p`` (9,) about ``center3`` (3,) in the plane of axes ``plane_axes`` (first,
        second, normal: indices 0-2), ``rotation`` turns (+ CCW, − CW), at ``feed_per_s``."""
        i0, i1, iz = plane_axes
        if self.chain and self.chain[-1][2] != feed_per_s:
            self.flush()
        if (i0, i1) == (0, 1) and self.continuous and self.naivecam > 0:
            lx, ly, lz = (self.chain[-1][0] if self.chain else self.end)[:3]
            dev, mx, my = _chord_deviation(lx, ly, p[0], p[1], center3[0], center3[1], rotation)
            if dev < self.naivecam:
                e = self.end
                mid = [mx, my, (lz + p[2]) / 2, *[(e[i] + p[i]) / 2 for i in range(3, 9)]]
                self.feed(tuple(mid), line, feed_per_s)
                self.feed(tuple(p), line, feed_per_s)
                return
        self.flush()
        s3, e3, c3 = self.end[:3], p[:3], center3
        normal = [0.0, 0.0, 0.0]
        normal[iz] = 1.0
        ux, uy = [0.0] * 3, [0.0] * 3
        ux[i0], uy[i1] = 1.0, 1.0
        er = [e3[k] - c3[k] for k in range(3)]
        sr = [s3[k] - c3[k] for k in range(3)]
        pe1, pe2 = sum(er[k] * ux[k] for k in range(3)), sum(er[k] * uy[k] for k in range(3))
        ps1, ps2 = sum(sr[k] * ux[k] for k in range(3)), sum(sr[k] * uy[k] for k in range(3))
        th0, th1 = math.atan2(ps2, ps1), math.atan2(pe2, pe1)
        r0, r1 = math.hypot(ps1, ps2), math.hypot(pe1, pe2)
        if rotation < 0:
            if th1 + 1e-12 >= th0:
                th1 -= 2.0 * math.pi
        elif th1 - 1e-12 <= th0:
            th1 += 2.0 * math.pi
        full = rotation - 1 if rotation > 1 else (rotation + 1 if rotation < -1 else 0)
        full_angle = th1 - th0 + 2.0 * math.pi * full
        spiral = r1 - r0
        dr = spiral / abs(full_angle)
        r_min = min(r0, r1)
        r_eff = math.sqrt(dr * dr + r_min * r_min)
        v_axes = min(self.cfg.vmax[i0], self.cfg.vmax[i1])
        a_axes = min(self.cfg.amax[i0], self.cfg.amax[i1])
        v_planar = min(math.sqrt(a_axes * math.sqrt(3.0) / 2.0 * r_eff), v_axes)
        spiral_len = math.hypot(r_min * abs(full_angle), spiral)
        axis_len = sum((e3[k] - s3[k]) * normal[k] for k in range(3))
        total = math.hypot(spiral_len, axis_len)
        v_max = total / max(self._limit(p, self.cfg.vmax)[1], spiral_len / v_planar)
        a_max = total / max(self._limit(p, self.cfg.amax)[1], spiral_len / a_axes)
        vel = min(feed_per_s, v_max)
        turn = rotation - 1 if rotation > 0 else rotation
        if vel and a_max:
            atspeed = self._atspeed(False)
            self.cmds.append(("arc", (tuple(p), tuple(c3), tuple(normal), turn, vel, v_max, a_max, atspeed, line)))
        self.end = list(p)

    def _atspeed(self, traverse) -> bool:
        if self.atspeed_next_feed and not traverse:               # command.c: issue_atspeed
            self.atspeed_next_feed = False
            return True
        return False

    def _send(self, p, vel, ini_maxvel, acc, traverse, line):
        atspeed = self._atspeed(traverse)
        self.cmds.append(("line", (tuple(p), vel, ini_maxvel, acc, traverse, atspeed, line)))

    def set_mode(self, code: str, tol_mm: float):                  # SET_MOTION_CONTROL_MODE
        self.flush()
        if code == "G61.1":
            self.continuous = False
            self.cmds.append(("term", (STOP, 0.0)))
        elif code == "G61":
            self.continuous = False
            self.cmds.append(("term", (EXACT, 0.0)))
        else:
            self.continuous = True
            self.cmds.append(("term", (PARABOLIC, tol_mm)))
            self.naivecam = tol_mm               # SET_NAIVECAM_TOLERANCE: Q, else P


def _chord_deviation(sx, sy, ex, ey, cx, cy, rotation):
    """emccanon's chord_deviation: (how far the arc's chord leaves it, its midpoint x, y)."""
    th1, th2 = math.atan2(sy - cy, sx - cx), math.atan2(ey - cy, ex - cx)
    r = math.hypot(sy - cy, sx - cx)
    for _ in range(2):
        dth = th2 - th1
        if rotation < 0 and dth >= -1e-5:
            th2 -= 2 * math.pi
        elif rotation >= 0 and dth <= 1e-5:
            th2 += 2 * math.pi
    mid = (th2 + th1) / 2
    return r * (1 - math.cos(abs(th2 - th1) / 2)), cx + r * math.cos(mid), cy + r * math.sin(mid)


def _pos9(names, q, rotary) -> tuple:
    p = [0.0] * 9
    for n, v, r in zip(names, q, rotary, strict=True):
        p[AXES9.index(n)] = math.degrees(v) if r else float(v)
    return tuple(p)


def _g93_rate(start, end, f_inv_s) -> float:
    """inverse_time_rate_straight: the feed, units/s, of a G93 move of inverse time f (1/s)."""
    d = [end[i] - start[i] for i in range(9)]
    if any(abs(d[i]) > 1e-7 for i in range(3)):
        length = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
    elif any(abs(d[i]) > 1e-7 for i in range(6, 9)):
        length = math.sqrt(d[6] ** 2 + d[7] ** 2 + d[8] ** 2)
    else:
        length = math.sqrt(d[3] ** 2 + d[4] ** 2 + d[5] ** 2)
    return max(0.1, length * f_inv_s * 60.0) / 60.0


def _g93_arc_rate(start, end, c3, ax, rotation, f_inv_s) -> float:
    """inverse_time_rate_arc: the feed, units/s, of a G93 arc (its length by find_arc_length)."""
    i0, i1, iz = ax
    r = math.hypot(start[i0] - c3[i0], start[i1] - c3[i1])
    t0 = math.atan2(start[i1] - c3[i1], start[i0] - c3[i0])
    t1 = math.atan2(end[i1] - c3[i1], end[i0] - c3[i0])
    if rotation < 0:
        sweep = (t0 - t1) % (2 * math.pi) or 2 * math.pi
        sweep += 2 * math.pi * (-rotation - 1)
    else:
        sweep = (t1 - t0) % (2 * math.pi) or 2 * math.pi
        sweep += 2 * math.pi * (rotation - 1)
    length = math.hypot(r * sweep, end[iz] - start[iz])
    return max(0.1, length * f_inv_s * 60.0) / 60.0


def _mode_code(b) -> str | None:
    for c in b.codes:
        if c in ("G61", "G61.1", "G64"):
            return c
    return None


def _interpolated(p: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """What motion's joint interpolator (``cubic.c`` at interpolation rate 1) makes of the planner's
    points p (K, 9): each period it adds a point and outputs the spline's way point
    (x0 + 4 x1 + x2) / 6 of its last four, so the joints lag the planner two periods and see it
    smoothed by 1-4-1. Returned from the first output that moves, through the last that settles."""
    if len(p) == 0:
        return p
    x = np.vstack([rest, rest, p, p[-1], p[-1]])
    return (x[:-2] + 4.0 * x[1:-1] + x[2:]) / 6.0


def task_commands(program, cfg, tcfg: TpConfig) -> list:
    """The commands LinuxCNC's task sends motion for ``program``, in order: ("line", args of
    :meth:`.tp.Planner.add_line`), ("term", (cond, tolerance mm)), and ("sync", dwell s) where the
    task waits for motion to finish (a dwell, spindle, coolant, tool change, pause)."""
    if program.coords != "axis":
        raise ConfigError(f"feed.planner: linuxcnc predicts programs in axis coordinates; {program.path} is read "
                          "in tcp coordinates (its tool tip is not LinuxCNC's axes without M428)")
    if isinstance(program.blocks, CompactBlocks):       # kept without codes: read them again
        from dataclasses import replace

        from ..gcode.programs import read

        program = read(program.path, replace(cfg, gcode=replace(cfg.gcode, interpreter=program.interpreter)),
                       program.coords)
    names = [a.name for a in cfg.axes]
    rotary = [a.rotary for a in cfg.axes]
    canon = Canon(tcfg)
    tol_at = program.path_tolerance_at
    for i, b in enumerate(program.blocks):                  # RS274NGC's order of execution:
        if any(c in FEED_MODE_CODES for c in b.codes):        # feed mode (SET_FEED_MODE),
            canon.flush()
            canon.cmds.append(("noop", None))                 # its EMC_TRAJ_SET_SPINDLESYNC
        if any(c in SYNC_CODES for c in b.codes) or b.dwell_s > 0:   # spindle ... dwell,
            canon.flush()
            canon.cmds.append(("sync", b.dwell_s))
            if any(c in ("M3", "M4") for c in b.codes):
                canon.atspeed_next_feed = True
        code = _mode_code(b)                                  # path control, then motion
        if code is not None:
            tol = float(tol_at([i])[0])
            canon.set_mode(code, tol if code == "G64" and tol > 0 else 0.0)
        if b.motion is None:
            continue
        off = cfg.joint_offset(b.tool)
        p = _pos9(names, np.asarray(b.target, float) + off, rotary)
        if b.motion == "rapid":
            for v in b.via:
                canon.traverse(_pos9(names, np.asarray(v, float) + off, rotary), b.line_no)
            canon.traverse(p, b.line_no)
            continue
        start = tuple(canon.chain[-1][0]) if canon.chain else tuple(canon.end)
        if b.arc is not None:
            plane, c2, rot = b.arc
            ax = [AXES9.index(a) for a in PLANES[plane]]
            c3 = list(p[:3])
            c3[ax[0]], c3[ax[1]] = c2[0] + off[names.index(PLANES[plane][0])], \
                c2[1] + off[names.index(PLANES[plane][1])]
            f = _g93_arc_rate(start, p, c3, ax, rot, b.feed) if b.inverse_time else b.feed
            canon.arc(p, tuple(c3), ax, rot, b.line_no, f)
            continue
        if b.via:
            raise GcodeError(program.path, b.line_no, "feed.planner: linuxcnc: G5 and NURBS curves are not "
                                                      "restated from LinuxCNC's planner (use feed.planner: cncilc)")
        f = _g93_rate(start, p, b.feed) if b.inverse_time else b.feed
        canon.feed(p, b.line_no, f)
    canon.flush()
    return canon.cmds


def predict(program, cfg) -> Prediction:
    """LinuxCNC's commanded axes for ``program`` on the machine cncilc writes for ``cfg``.

    Motion takes one command from the task per servo period (its command handler runs once a
    period, before the planner), so a segment reaches the planner one period after the one before
    it; at a "sync" the task waits until the planner's queue is empty, then for the dwell.

    Raises
    ------
    ConfigError
        A TCP program, or a move the restated planner does not have (arcs, curves).
    """
    tcfg = tp_config(cfg)
    cmds = task_commands(program, cfg, tcfg)
    try:
        return _run_task(cmds, tcfg, cfg)
    except NotRestatedError as exc:
        raise GcodeError(program.path, exc.line, f"feed.planner: linuxcnc: LinuxCNC makes {exc.what}; "
                                                 "the restated planner does not have it (use feed.planner: "
                                                 "cncilc)") from None


def _run_task(cmds, tcfg: TpConfig, cfg) -> Prediction:
    """Motion fed ``cmds`` one a period, its planner run until the last segment ends."""
    tp = Planner(tcfg)
    rest = np.asarray(tp.pos, float)
    rows, lines = array("d"), array("q")          # flat: 8 bytes a value, for hour-long programs
    start = list(rest)
    handlers = {"line": tp.add_line, "arc": tp.add_circle, "term": tp.set_term, "noop": lambda: None}
    i, wait = 0, 0
    while i < len(cmds) or not tp.done():
        if wait > 0:
            wait -= 1
        elif i < len(cmds):
            kind, arg = cmds[i]
            if kind != "sync":
                handlers[kind](*(arg or ()))
                i += 1
            elif tp.done():                  # the task waits for motion, then for the dwell
                wait = round(arg / tcfg.cycle_s)
                i += 1
        line = tp.run_cycle()
        if lines or tp.current != start:
            rows.extend(tp.current)
            lines.append(line)
    q = _interpolated(np.frombuffer(rows, float).reshape(-1, 9), rest)
    lines = np.concatenate([np.frombuffer(lines, np.int64), [0, 0]]) if lines else np.zeros(0, int)  # idle: 0
    cols = [AXES9.index(n) for n in names_of(cfg)]
    out = q[:, cols]
    for j, a in enumerate(cfg.axes):
        if a.rotary:
            out[:, j] = np.radians(out[:, j])
    t = np.arange(len(out)) * tcfg.cycle_s
    return Prediction(t, out, np.asarray(lines, int))


def names_of(cfg) -> list[str]:
    return [a.name for a in cfg.axes]
