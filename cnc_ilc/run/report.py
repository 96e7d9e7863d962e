"""Summaries of programs and runs: named result objects with text and JSON forms."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from ..config import Config
from ..gcode import Program
from ..notices import Notice, runaway, skipped
from ..units import display_unit

#: a contour whose tilt comes closer than this to 0 (rad) is reported as
#: crossing the tilt = 0 singularity, where C is free and may swing fast
SINGULAR_WARN_RAD = 0.5 * math.pi / 180.0


_unit = display_unit


@dataclass
class InspectReport:
    """What ``cncilc inspect`` prints.

    Axis extrema are in mm (linear) or deg (rotary), over the program's
    targets and the sampled reference; velocities and accelerations are the
    peaks of the sampled joint reference, in mm/s, mm/s² or deg/s, deg/s².
    """

    program: str
    coords: str
    config_source: str
    config_sha256: str
    motion_blocks: int
    rapid_blocks: int
    contours: int
    tip_path_length_mm: float
    cycle_time_s: float
    axis_min: dict
    axis_max: dict
    peak_velocity: dict
    peak_acceleration: dict
    warnings: list = field(default_factory=list)
    reference_deviation_mm: float = 0.0
    reference_deviation_deg: float = 0.0
    path_tolerance_mm: float = 0.0     # feed.path_tolerance_mm: the blending tolerance of no G61/G64
    path_tolerance_deg: float = 0.0    # feed.path_tolerance_deg
    interpreter: str = "native"        # gcode.interpreter: who read the program

    def to_dict(self) -> dict:
        return {
            "program": self.program, "coords": self.coords, "interpreter": self.interpreter,
            "config": self.config_source, "config_sha256": self.config_sha256,
            "motion_blocks": self.motion_blocks, "rapid_blocks": self.rapid_blocks,
            "contours": self.contours, "tip_path_length_mm": self.tip_path_length_mm,
            "cycle_time_s": self.cycle_time_s, "axis_min": self.axis_min,
            "axis_max": self.axis_max, "peak_velocity": self.peak_velocity,
            "peak_acceleration": self.peak_acceleration,
            "reference_deviation_mm": self.reference_deviation_mm,
            "reference_deviation_deg": self.reference_deviation_deg,
            "path_tolerance_mm": self.path_tolerance_mm, "path_tolerance_deg": self.path_tolerance_deg,
            "warnings": self.warnings,
        }

    def to_text(self) -> str:
        lines = [
            f"program      {self.program}  ({self.coords} coordinates"
            + (", read by LinuxCNC's interpreter)" if self.interpreter == "linuxcnc" else ")"),
            f"config       {self.config_source}  sha256 {self.config_sha256[:16]}",
            f"blocks       {self.motion_blocks} feed, {self.rapid_blocks} rapid, "
            f"{self.contours} contour(s)",
            f"tip path     {self.tip_path_length_mm:.4f} mm",
            f"cycle time   {self.cycle_time_s:.3f} s",
            f"deviation    {self.reference_deviation_mm:.4f} mm, {self.reference_deviation_deg:.4f} deg "
            f"(the reference from the programmed path; tolerance {self.path_tolerance_mm:g} mm, "
            f"{self.path_tolerance_deg:g} deg, or the program's G64 P)",
            "",
            "axis        min          max     peak vel     peak acc",
        ]
        for a in self.axis_min:
            u, _ = _unit(a)
            lines.append(f"{a} [{u}] {self.axis_min[a]:11.4f}  {self.axis_max[a]:11.4f}  "
                         f"{self.peak_velocity[a]:9.3f}/s  {self.peak_acceleration[a]:9.2f}/s²")
        lines.append("")
        if self.warnings:
            lines += [f"warning: {w}" for w in self.warnings]
        else:
            lines.append("no warnings")
        return "\n".join(lines)


@numba.njit(cache=True)
def _q_stats(q):  # pragma: no cover - compiled
    """Per column of q (K, n): min, max, max |first difference|, max |second difference| (one pass)."""
    K, n = q.shape
    qmin = np.full(n, np.inf)
    qmax = np.full(n, -np.inf)
    d1 = np.zeros(n)
    d2 = np.zeros(n)
    for i in range(K):
        for j in range(n):
            x = q[i, j]
            qmin[j] = min(qmin[j], x)
            qmax[j] = max(qmax[j], x)
            if i >= 1:
                a = x - q[i - 1, j]
                d1[j] = max(d1[j], abs(a))
                if i >= 2:
                    d2[j] = max(d2[j], abs(a - (q[i - 1, j] - q[i - 2, j])))
    return qmin, qmax, d1, d2


@dataclass
class ContourSummary:
    """What ``inspect`` keeps of one contour once its reference is built and dropped.

    Attributes
    ----------
    index : int
        Contour index in the program.
    length_mm, duration_s : float
        Tool-tip arc length and time (sampled, or at the programmed feeds if not sampled).
    qmin, qmax : ndarray (n,), mm and rad
        Extremes of the sampled joint reference (None if not sampled).
    vpk, apk : ndarray (n,), mm/s and rad/s, mm/s² and rad/s²
        Peak joint velocity and acceleration of the sampled reference (by differences).
    ref_warnings, plan_warnings, limit_warnings : list of str
    """

    index: int
    length_mm: float = 0.0
    duration_s: float = 0.0
    sampled: bool = False
    qmin: np.ndarray | None = None
    qmax: np.ndarray | None = None
    vpk: np.ndarray | None = None
    apk: np.ndarray | None = None
    ref_warnings: list = field(default_factory=list)
    plan_warnings: list = field(default_factory=list)
    limit_warnings: list = field(default_factory=list)
    deviation_mm: float = 0.0
    deviation_rad: float = 0.0


def contour_summary(program, k: int, cfg: Config, machine, skip: bool = False) -> ContourSummary:
    """Build contour k's reference, reduce it to a :class:`ContourSummary` and drop it.

    ``program`` is a :class:`~cnc_ilc.gcode.Program` or a :class:`~cnc_ilc.gcode.jobs.ContourJob`.
    A contour in ``skip`` (a runaway) is not sampled: its time is estimated at the programmed feeds.
    """
    from ..reference.feed import contour_reference, programmed_time

    line = program.blocks[program.contours[k].blocks[0]].line_no
    out = ContourSummary(k)
    if skip:
        out.ref_warnings.append(runaway(line))
        out.duration_s = programmed_time(program, k, machine)
        return out
    c = contour_reference(program, k, cfg, machine)
    if c is None:
        out.ref_warnings.append(skipped(line))
        return out
    Ts = cfg.feed.servo_period
    out.sampled = True
    out.length_mm, out.duration_s = float(c.spline.length), c.duration
    out.qmin, out.qmax, d1, d2 = _q_stats(np.ascontiguousarray(c.q))
    off = cfg.joint_offset(program.contour_tool(k))            # the machine's joints: + tool length
    out.qmin, out.qmax = out.qmin + off, out.qmax + off
    out.vpk, out.apk = d1 / Ts, d2 / Ts**2
    if len(c.q) <= 2:           # too short to difference twice: no peaks
        out.vpk, out.apk = np.zeros_like(d1), np.zeros_like(d2)
    out.plan_warnings = list(c.plan.warnings)
    out.limit_warnings = _limit_warnings(program, c, out, line, cfg)
    dev = path_deviation(c, program.coords, machine)
    out.deviation_mm, out.deviation_rad = dev.mm, dev.rad
    if dev.excess > 1.0:
        d_w = dev.excess * dev.tol_mm
        out.limit_warnings.append(Notice(
            "deviation", f"contour at line {line}: the reference leaves the programmed path by "
                         f"{d_w:.4f} mm near line {_sample_line(program, c, dev.worst)}, beyond the tolerance "
                         f"in effect there, {dev.tol_mm:g} mm (G64 P, or feed.path_tolerance_mm)"))
    tol_o = cfg.feed.path_tolerance_o
    if dev.rad > tol_o:
        out.limit_warnings.append(Notice(
            "deviation", f"contour at line {line}: the tool axis leaves the programmed orientations by "
                         f"{math.degrees(dev.rad):.4f} deg near line {_sample_line(program, c, dev.rad_sample)}, "
                         f"beyond the tolerance {math.degrees(tol_o):g} deg (feed.path_tolerance_deg)"))
    return out


@dataclass(frozen=True)
class PathDeviation:
    """How far a sampled reference leaves its programmed path: the largest tool-tip distance (mm)
    from the polyline of the programmed points, the largest angle (rad) of its tool axis from the
    programmed axis interpolated at that foot, and the index of the tip's worst sample."""

    mm: float
    rad: float
    sample: int
    excess: float = 0.0        # the largest deviation over the tolerance in effect there (≤ 1: within)
    worst: int = 0             # the sample where that ratio is largest
    tol_mm: float = 0.0        # the tolerance in effect at that sample, mm
    rad_sample: int = 0        # the sample of the largest angle


#: programmed segments either side of a sample's own span searched for its nearest point
DEVIATION_REACH = 3
#: each programmed segment is measured as this many chords of the path the controller interpolates
DEVIATION_SUB = 8


def programmed_path(c, coords: str, machine, m: int = DEVIATION_SUB):
    """The programmed path of contour reference ``c`` as a fine polyline: tips (M·m+1, 3), mm, and
    unit tool axes, workpiece frame. Between two programmed points a controller interpolates the
    words linearly: in ``axis`` mode the joints (the tip moves along their forward kinematics), in
    ``tcp`` mode the tip in a line and the rotary angles linearly."""
    q = np.asarray(c.knots_q, float)
    t = np.arange(m) / m
    qs = (q[:-1, None, :] * (1 - t[None, :, None]) + q[1:, None, :] * t[None, :, None]).reshape(-1, q.shape[1])
    qs = np.vstack([qs, q[-1:]])
    if coords == "axis":
        return machine.fk(qs)
    K = c.spline.knot_points
    P = (K[:-1, None, :] * (1 - t[None, :, None]) + K[1:, None, :] * t[None, :, None]).reshape(-1, 3)
    return np.vstack([P, K[-1:]]), machine.tool_axis(qs[:, 3], qs[:, 4]) if qs.shape[1] > 3 else None


def path_deviation(c, coords: str, machine) -> PathDeviation:
    """:class:`PathDeviation` of the contour reference ``c`` (a :class:`~cnc_ilc.reference.feed.ContourRef`)
    from its programmed path (:func:`programmed_path`).

    Each sample is measured against the chords of the segments within ``DEVIATION_REACH`` of its
    own span (a corner's overshoot stays near its corner); compiled, O(samples).
    """
    m = DEVIATION_SUB
    K, KO = programmed_path(c, coords, machine, m)
    span = np.ascontiguousarray(c.spline.block_of(c.s), np.int64)
    On = c.O / np.linalg.norm(c.O, axis=1)[:, None]
    best, best_o = _deviation(np.ascontiguousarray(c.P, float), np.ascontiguousarray(On, float),
                              np.ascontiguousarray(K, float),
                              np.ascontiguousarray(KO if KO is not None else K[:1], float), KO is not None,
                              span, m, DEVIATION_REACH)
    i = int(np.argmax(best))
    tol = _sample_tolerance(c, span)
    ratio = best / tol
    w = int(np.argmax(ratio))
    return PathDeviation(float(best[i]), float(best_o.max()), i, float(ratio[w]), w, float(tol[w]),
                         int(np.argmax(best_o)))


@numba.njit(cache=True)
def _deviation(P, On, K, KO, with_axis, span, m, reach):  # pragma: no cover - compiled
    """Per sample of P (N, 3): the distance (mm) to the nearest chord of the fine programmed path K
    (M, 3) among those within ``reach`` segments (of ``m`` chords each) of its span, and the angle
    (rad) of the unit tool axis On (N, 3) from the programmed one KO (M, 3) interpolated there
    (0 where ``with_axis`` is False). The chords are taken in order and a later one replaces the
    best only when strictly closer, as the vectorised loop this replaced did (one numpy pass per
    chord offset: 56 passes over every sample), and a dot product of three terms is summed as
    numpy's einsum sums it, (0 + 2) + 1: the figures are that loop's, to the bit. A chord whose
    squared distance is not below the best's cannot be strictly closer, so its root is not taken."""
    N = P.shape[0]
    nseg = K.shape[0] - 1
    D = np.empty((nseg, 3))
    DD = np.empty(nseg)
    for b in range(nseg):
        for j in range(3):
            D[b, j] = K[b + 1, j] - K[b, j]
        DD[b] = max(D[b, 0] * D[b, 0] + D[b, 2] * D[b, 2] + D[b, 1] * D[b, 1], 1e-300)
    best = np.full(N, np.inf)
    best_o = np.zeros(N)
    for i in range(N):
        bi, bsq = np.inf, np.inf
        for off in range(-reach * m, (reach + 1) * m):
            b = min(max(span[i] * m + off, 0), nseg - 1)
            d0, d1, d2 = D[b, 0], D[b, 1], D[b, 2]
            w0 = P[i, 0] - K[b, 0]
            w1 = P[i, 1] - K[b, 1]
            w2 = P[i, 2] - K[b, 2]
            t = min(max((w0 * d0 + w2 * d2 + w1 * d1) / DD[b], 0.0), 1.0)
            r0 = P[i, 0] - (K[b, 0] + t * d0)
            r1 = P[i, 1] - (K[b, 1] + t * d1)
            r2 = P[i, 2] - (K[b, 2] + t * d2)
            sq = r0 * r0 + r1 * r1 + r2 * r2
            if sq >= bsq:
                continue
            dist = np.sqrt(sq)
            if dist < bi:
                bi, bsq = dist, sq
                if with_axis:
                    o0 = KO[b, 0] * (1 - t) + KO[b + 1, 0] * t
                    o1 = KO[b, 1] * (1 - t) + KO[b + 1, 1] * t
                    o2 = KO[b, 2] * (1 - t) + KO[b + 1, 2] * t
                    n = np.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
                    dot = (o0 / n) * On[i, 0] + (o2 / n) * On[i, 2] + (o1 / n) * On[i, 1]
                    best_o[i] = np.arccos(min(max(dot, -1.0), 1.0))
        best[i] = bi
    return best, best_o


def _sample_tolerance(c, span: np.ndarray) -> np.ndarray:
    """The blending tolerance in effect (mm) at each sample of ``c``: the smaller of its span's
    two knots' (a reference built without one: the default 0.01 mm)."""
    kt = getattr(c, "knot_tol_mm", None)
    if kt is None:
        return np.full(len(span), 0.01)
    kt = np.asarray(kt, float)
    return np.minimum(kt[np.clip(span, 0, len(kt) - 1)], kt[np.clip(span + 1, 0, len(kt) - 1)])


def _limit_warnings(program, c, sm: ContourSummary, line: int, cfg: Config) -> list[Notice]:
    """Travel, velocity and acceleration limits and singularity crossings of one sampled contour."""
    out = []
    n = len(c.q)
    off = cfg.joint_offset(program.contour_tool(c.index))
    Ts = cfg.feed.servo_period
    for j, ax in enumerate(cfg.axes):
        u, sc = _unit(ax.name)
        lo, hi = ax.travel
        if sm.qmin[j] < lo - 1e-9 or sm.qmax[j] > hi + 1e-9:
            qj = c.q[:, j] + off[j]
            i = int(np.argmax(qj)) if sm.qmax[j] - hi >= lo - sm.qmin[j] else int(np.argmin(qj))
            out.append(Notice("travel", f"contour at line {line}: axis {ax.name} leaves its travel "
                                        f"[{lo * sc:g}, {hi * sc:g}] {u} (reaches {qj[i] * sc:.4f} {u} "
                                        f"at line {_sample_line(program, c, i)})"))
        if n > 1 and sm.vpk[j] > ax.vmax * (1 + 1e-6):
            i = int(np.argmax(np.abs(np.diff(c.q[:, j])))) + 1
            out.append(Notice("velocity", f"contour at line {line}: axis {ax.name} velocity "
                                          f"{sm.vpk[j] * sc:.3f} {u}/s exceeds {ax.vmax * sc:g} "
                                          f"(at line {_sample_line(program, c, i)})"))
        if n > 2 and sm.apk[j] > ax.amax * (1 + 1e-6):
            i = int(np.argmax(np.abs(np.diff(c.q[:, j], 2)))) + 1
            out.append(Notice("acceleration", f"contour at line {line}: axis {ax.name} acceleration "
                       f"{sm.apk[j] * sc:.2f} {u}/s² exceeds {ax.amax * sc:g} (at line "
                       f"{_sample_line(program, c, i)}, {i * Ts:.3f} s into the contour)"))
    if not cfg.kinematics.five_axis:
        return out
    tilt = np.abs(c.q[:, 3])
    if tilt.min() < SINGULAR_WARN_RAD:
        i = int(np.argmin(tilt))
        blk = c.spline.block_of(np.array([c.s[i]]))[0]
        bl = program.blocks[c.knot_block[min(blk + 1, len(c.knot_block) - 1)]].line_no
        out.append(Notice("singularity", f"contour at line {line}: passes within {math.degrees(tilt[i]):.3f} "
                                         f"deg of the {cfg.kinematics.tilt_axis} = 0 singularity near line {bl}"))
    return out


def _sample_line(program, c, i: int) -> int:
    """Source line of the programmed block that sample i of contour reference ``c`` lies in."""
    b = int(c.spline.block_of(np.array([c.s[min(i, len(c.s) - 1)]]))[0])
    return program.blocks[int(c.knot_block[min(b + 1, len(c.knot_block) - 1)])].line_no


def _summary_worker(task):
    """Summaries of a chunk of contours (one round trip to a worker for several)."""
    from .parallel import machine_for

    cfg, items = task
    machine = machine_for(cfg.kinematics)
    return [contour_summary(job, job.k, cfg, machine, skip) for job, skip in items]


#: contours per worker task in ``inspect`` (fewer round trips; results stay in order)
SUMMARY_CHUNK = 4


def inspect_program(program: Program, cfg: Config, jobs: int = 1) -> InspectReport:
    """Inspect a program: the travel pre-flight as warnings, then each contour's reference,
    built, reduced to a :class:`ContourSummary` and dropped (on ``jobs`` workers), so that memory
    stays bounded by one contour whatever the program's length. Runaway contours (beyond the travel
    and over ten times its diagonal long) are not sampled, so that the work stays bounded too."""
    from ..gcode.jobs import job_of
    from ..machine.kinematics import Machine
    from ..machine.limits import block_joints, runaway_contours, travel_violations
    from ..reference.feed import rapid_time
    from .stream import ordered_map

    machine = Machine(cfg.kinematics)
    joints = block_joints(program, machine, cfg)     # one IK of the blocks for both checks
    pre = [Notice("travel", v.message(program.path)) for v in travel_violations(program, cfg, machine, joints)]
    skip = runaway_contours(program, cfg, machine, joints)
    ks = range(len(program.contours))
    if jobs <= 1:
        sums = [contour_summary(program, k, cfg, machine, k in skip) for k in ks]
    else:
        chunks = (ks[i:i + SUMMARY_CHUNK] for i in range(0, len(ks), SUMMARY_CHUNK))
        tasks = ((cfg, [(job_of(program, k), k in skip) for k in c]) for c in chunks)
        sums = [s for part in ordered_map(_summary_worker, tasks, jobs) for s in part]
    rep = inspect_report(program, sums, rapid_time(program, cfg), cfg, joints)
    rep.warnings = [*program.warnings, *pre, *rep.warnings]
    return rep


def inspect_report(program: Program, sums: list[ContourSummary], rapid_time_s: float, cfg: Config,
                   joints: np.ndarray | None = None) -> InspectReport:
    """Build the :class:`InspectReport` of a program from its contours' summaries.

    ``joints``: :func:`~cnc_ilc.machine.limits.block_joints` of the program, if already computed.
    """
    names = cfg.axis_names
    if joints is None:
        from ..machine.kinematics import Machine
        from ..machine.limits import block_joints

        joints = block_joints(program, Machine(cfg.kinematics), cfg)
    targets = joints[1] if len(joints[1]) else np.zeros((1, len(names)))
    done = [s for s in sums if s.sampled]
    qmin = np.min([targets.min(axis=0)] + [s.qmin for s in done], axis=0)
    qmax = np.max([targets.max(axis=0)] + [s.qmax for s in done], axis=0)
    vpk = np.max([np.zeros(len(names))] + [s.vpk for s in done], axis=0)
    apk = np.max([np.zeros(len(names))] + [s.apk for s in done], axis=0)
    sc = {n: _unit(n)[1] for n in names}
    warnings = [w for s in sums for w in s.ref_warnings] + [w for s in sums for w in s.plan_warnings]
    warnings += [w for s in sums for w in s.limit_warnings]
    dev_mm = max([s.deviation_mm for s in done], default=0.0)
    dev_rad = max([s.deviation_rad for s in done], default=0.0)
    return InspectReport(
        program=program.path, coords=program.coords, config_source=cfg.source,
        config_sha256=cfg.sha256, motion_blocks=program.motion_blocks,
        rapid_blocks=program.rapid_blocks, contours=len(program.contours),
        tip_path_length_mm=float(sum(s.length_mm for s in sums)),
        cycle_time_s=float(sum(s.duration_s for s in sums) + rapid_time_s),
        axis_min={n: float(qmin[j] * sc[n]) for j, n in enumerate(names)},
        axis_max={n: float(qmax[j] * sc[n]) for j, n in enumerate(names)},
        peak_velocity={n: float(vpk[j] * sc[n]) for j, n in enumerate(names)},
        peak_acceleration={n: float(apk[j] * sc[n]) for j, n in enumerate(names)},
        warnings=warnings, reference_deviation_mm=float(dev_mm),
        reference_deviation_deg=float(math.degrees(dev_rad)), path_tolerance_mm=cfg.feed.path_tolerance,
        path_tolerance_deg=float(math.degrees(cfg.feed.path_tolerance_o)), interpreter=program.interpreter,
    )
