"""LinuxCNC 2.9's trajectory planner, restated: the axis positions LinuxCNC commands, cycle by cycle.

Read from LinuxCNC's source as Debian packages it (2.9.0~pre1+git20230208, master at 660c51d4):
``src/emc/tp/tp.c``, ``tc.c``, ``blendmath.c``, ``spherical_arc.c`` and the motion limits of
``src/emc/task/emccanon.cc``. Function names below are LinuxCNC's, so that each step can be put
beside the C it restates; the numbers are the same IEEE doubles in the same order of operations.

What is restated: straight moves (G0, G1; G93 and G94 feeds), per-segment trapezoidal velocity
under the axis limits (``tpCalculateTrapezoidalAccel``, ``tcUpdateDistFromAccel``), split cycles
at segment ends, exact stop (G61, G61.1), parabolic blends (G64 with rotary motion, or where a
blend arc is not possible), tangent "kink" joins, line-line blend arcs within G64 P
(``tpCreateLineLineBlend``), the look-ahead velocity optimisation (``tpRunOptimization``) and
short-segment velocity ramps. Not restated (a program using them is refused by the caller):
circular moves (G2/G3) and their blends, spindle-synchronised motion, feed override, pausing.

Why a restatement instead of LinuxCNC itself: LinuxCNC's planner runs only inside its realtime
motion module; there is no library entry point to call it with a program. Units are LinuxCNC's:
mm and degrees, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

# --- tc_types.h / tp_types.h / blendmath.h / posemath.h constants ---
STOP, EXACT, PARABOLIC, TANGENT = 0, 1, 2, 3          # tc_term_cond_t
LINEAR, CIRCULAR, SPHERICAL = 1, 2, 4                  # tc_motion_type_t
BLEND_DIST_FRACTION = 0.5
TP_MIN_SEGMENT_CYCLES = 1.02
TP_VEL_EPSILON = 1e-8
TP_POS_EPSILON = 1e-12
TP_TIME_EPSILON = 1e-12
TP_ANGLE_EPSILON = 1e-6
TP_ANGLE_EPSILON_SQ = TP_ANGLE_EPSILON * TP_ANGLE_EPSILON
TP_MIN_ARC_ANGLE = 1e-3
TP_MIN_ARC_LENGTH = 1e-6
BLEND_ACC_RATIO_TANGENTIAL = 0.5
BLEND_ACC_RATIO_NORMAL = math.sqrt(1.0 - BLEND_ACC_RATIO_TANGENTIAL ** 2)
CART_FUZZ = 1e-8
DOUBLE_FUZZ = 2.2204460492503131e-16
CIRCLE_FUZZ = 1e-6
ARC_MIN_RADIUS = 1e-12
ARC_MIN_ANGLE = 1e-6
# tpChooseBestBlend's enum
NO_BLEND, PARABOLIC_BLEND, TANGENT_SEGMENTS_BLEND, ARC_BLEND = -1, 0, 1, 2


@dataclass(frozen=True)
class TpConfig:
    """What LinuxCNC's planner reads from the INI.

    Attributes
    ----------
    vmax, amax : tuple of 9 float
        ``[AXIS_<L>] MAX_VELOCITY`` and ``MAX_ACCELERATION`` of X Y Z A B C U V W, mm/s and mm/s²
        (deg/s, deg/s² for A B C); 0 for an axis the machine does not have.
    cycle_s : float
        ``[EMCMOT] SERVO_PERIOD``, s (the trajectory period of LinuxCNC 2.9).
    v_limit : float
        ``[TRAJ] MAX_LINEAR_VELOCITY``, mm/s.
    """

    vmax: tuple
    amax: tuple
    cycle_s: float
    v_limit: float
    opt_depth: int = 50               # [TRAJ] ARC_BLEND_OPTIMIZATION_DEPTH
    ramp_freq_hz: float = 100.0       # [TRAJ] ARC_BLEND_RAMP_FREQ
    kink_ratio: float = 0.1           # [TRAJ] ARC_BLEND_KINK_RATIO
    gap_cycles: int = 4               # [TRAJ] ARC_BLEND_GAP_CYCLES
    arc_blend: bool = True            # [TRAJ] ARC_BLEND_ENABLE
    max_feed_scale: float = 1.0       # [DISPLAY] MAX_FEED_OVERRIDE

    @property
    def valid(self) -> tuple:
        return tuple(v > 0 for v in self.vmax)


class NotRestatedError(ValueError):
    """A move or join of LinuxCNC's planner that this restatement does not have, at ``line``."""

    def __init__(self, line: int, what: str):
        super().__init__(what)
        self.line, self.what = line, what


def _unit(v):
    """pmCartUnit of a 3-vector, and its magnitude."""
    m = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return (v[0] / m, v[1] / m, v[2] / m), m


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _mul(a, k):
    return (a[0] * k, a[1] * k, a[2] * k)


def _sat(x, m):
    """saturate(x, m): x held to [-m, m]."""
    return m if x > m else (-m if x < -m else x)


@dataclass
class CartLine:
    """PmCartLine: start, end, unit vector, length (``tmag_zero`` below CART_FUZZ)."""

    start: tuple
    end: tuple
    uvec: tuple = (1.0, 0.0, 0.0)
    tmag: float = 0.0
    tmag_zero: bool = True

    @classmethod
    def init(cls, start, end) -> CartLine:                         # pmCartLineInit
        d = _sub(end, start)
        tmag = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        if max(abs(d[0]), abs(d[1]), abs(d[2])) < CART_FUZZ:
            return cls(tuple(start), tuple(end), (1.0, 0.0, 0.0), tmag, True)
        return cls(tuple(start), tuple(end), (d[0] / tmag, d[1] / tmag, d[2] / tmag), tmag, False)

    def point(self, len_):                                        # pmCartLinePoint
        if self.tmag_zero:
            return self.start
        return _add(self.start, _mul(self.uvec, len_))


def _proj(v, n):                                                  # pmCartCartProj
    return _mul(n, _dot(v, n) / _dot(n, n))


def _plane_proj(v, n):                                            # pmCartPlaneProj
    return _sub(v, _proj(v, n))


def _mag(v):
    return math.sqrt(_dot(v, v))


@dataclass
class Circle:
    """PmCircle (``pmCircleInit``, ``pmCirclePoint``) and its SpiralArcLengthFit
    (``findSpiralArcLengthFit``, ``pmCircleAngleFromProgress``)."""

    center: tuple
    normal: tuple
    rtan: tuple
    rperp: tuple
    rhelix: tuple
    radius: float
    angle: float
    spiral: float
    b0: float = 0.0
    b1: float = 0.0
    total_planar_length: float = 0.0
    spiral_in: bool = False

    @classmethod
    def init(cls, start, end, center, normal, turn) -> Circle:
        v = _proj(_sub(start, center), normal)
        c = _add(v, center)
        nrm, _ = _unit(normal)
        if turn < 0:
            turn = -1 - turn
            nrm = _mul(nrm, -1.0)
        radius = _mag(_sub(start, c))
        rtan = _sub(start, c)
        rperp = _cross(nrm, rtan)
        rhelix = _sub(end, c)
        r_end = _plane_proj(rhelix, nrm)
        spiral = _mag(r_end) - radius
        rhelix = _sub(rhelix, r_end)
        r_end = _mul(_unit(r_end)[0], radius)
        if _mag(r_end) == 0.0:
            r_end = _add(r_end, _mul(nrm, DOUBLE_FUZZ))
        dot = _dot(rtan, r_end) / (radius * radius)
        angle = 0.0 if dot > 1.0 else (math.pi if dot < -1.0 else math.acos(dot))
        if _dot(_cross(rtan, r_end), nrm) < DOUBLE_FUZZ:
            angle = 2.0 * math.pi - angle
        if _mag(_sub(_plane_proj(start, normal), _plane_proj(end, normal))) < CART_FUZZ:
            angle = 2.0 * math.pi
        if turn > 0:
            angle += turn * 2.0 * math.pi
        if angle == 0:
            angle += CIRCLE_FUZZ / 2
        circ = cls(c, nrm, rtan, rperp, rhelix, radius, angle, spiral)
        circ.fit()
        return circ

    def fit(self):                                                # findSpiralArcLengthFit
        coef = self.spiral / self.angle
        r_min = self.radius
        self.spiral_in = self.spiral < 0.0
        if self.spiral_in:
            coef *= -1.0
            r_min += self.spiral
        slope0 = math.sqrt(r_min * r_min + coef * coef)
        slope1 = math.sqrt((r_min + coef * self.angle) ** 2 + coef * coef)
        self.b0 = (slope1 - slope0) / (2.0 * self.angle)
        self.b1 = slope0
        self.total_planar_length = self.b0 * self.angle ** 2 + self.b1 * self.angle

    def target(self) -> float:                                    # pmCircle9Target
        return math.sqrt(self.total_planar_length ** 2 + _dot(self.rhelix, self.rhelix))

    def angle_from_progress(self, progress) -> float:             # pmCircleAngleFromProgress
        t = progress / self.target()
        if self.spiral_in:
            t = 1.0 - t
        C = -t * self.total_planar_length
        disc = self.b1 * self.b1 - 4.0 * self.b0 * C
        out = (2.0 * C) / (-self.b1 - math.sqrt(disc))
        return self.angle - out if self.spiral_in else out

    def point(self, angle):                                       # pmCirclePoint
        p = _add(_mul(self.rtan, math.cos(angle)), _mul(self.rperp, math.sin(angle)))
        scale = angle / self.angle
        p = _add(p, _mul(_unit(p)[0], scale * self.spiral))
        p = _add(p, _mul(self.rhelix, scale))
        return _add(self.center, p)

    def tangent(self, angle):                                     # pmCircleTangentVector
        radius = _sub(self.point(angle), self.center)
        u = _add(_cross(self.normal, radius), _mul(self.rhelix, 1.0 / self.angle))
        u = _add(u, _mul(_unit(radius)[0], self.spiral / self.angle))
        return _unit(u)[0]

    def effective_min_radius(self):                               # pmCircleEffectiveMinRadius
        dr = self.spiral / self.angle
        h2 = _dot(self.rhelix, self.rhelix)
        n_inner = dr * dr + self.radius * self.radius
        r_spiral = math.sqrt(n_inner ** 3) / (n_inner + dr * dr)
        return h2 / r_spiral + r_spiral


@dataclass
class SphericalArc:
    """The blend arc of ``spherical_arc.c`` (``arcInitFromPoints``, ``arcPoint``)."""

    start: tuple
    end: tuple
    center: tuple
    r_start: tuple
    r_end: tuple
    radius: float
    angle: float
    s_angle: float
    u_tan: tuple
    line_length: float
    binormal: tuple

    def point(self, progress):
        net = progress - self.line_length
        if net <= 0.0 and self.line_length > 0:
            return _add(_mul(self.u_tan, net), self.start)
        a_in = net / self.radius
        s0 = math.sin(self.angle - a_in) / self.s_angle
        s1 = math.sin(a_in) / self.s_angle
        return _add(self.center, _add(_mul(self.r_start, s0), _mul(self.r_end, s1)))


@dataclass(eq=False)
class Tc:
    """TC_STRUCT: one segment of LinuxCNC's queue, with the fields the planner uses."""

    motion_type: int
    traverse: bool
    cycle_time: float
    line_no: int
    xyz: CartLine | None = None
    abc: CartLine | None = None
    uvw: CartLine | None = None
    arc: SphericalArc | None = None
    circle: Circle | None = None
    arc_abc: tuple = (0.0, 0.0, 0.0)
    arc_uvw: tuple = (0.0, 0.0, 0.0)
    target: float = 0.0
    nominal_length: float = 0.0
    reqvel: float = 0.0
    maxvel: float = 0.0
    maxaccel: float = 0.0
    target_vel: float = 0.0
    finalvel: float = 0.0
    term_cond: int = PARABOLIC
    tolerance: float = 0.0
    blend_prev: bool = False
    kink_vel: float = -1.0
    kink_accel_reduce: float = 0.0
    kink_accel_reduce_prev: float = 0.0
    acc_ratio_tan: float = BLEND_ACC_RATIO_TANGENTIAL
    atspeed: bool = False
    finalized: bool = False
    progress: float = 0.0
    currentvel: float = 0.0
    active: bool = False
    remove: bool = False
    splitting: bool = False
    term_vel: float = 0.0
    is_blending: bool = False
    blending_next: bool = False
    on_final_decel: bool = False
    vel_at_blend_start: float = 0.0
    blend_vel: float = 0.0
    accel_mode_ramp: bool = False
    optim_at_max: bool = False
    id: int = -1

    # --- geometry (tc.c) ---
    def pos(self, progress=None) -> tuple:
        """tcGetPosReal: the 9 axes at ``progress`` (default: the segment's own), mm and deg."""
        p = self.progress if progress is None else progress
        if self.motion_type == LINEAR:
            xyz = self.xyz.point(p * self.xyz.tmag / self.target)
            uvw = self.uvw.point(p * self.uvw.tmag / self.target)
            abc = self.abc.point(p * self.abc.tmag / self.target)
        elif self.motion_type == CIRCULAR:
            xyz = self.circle.point(self.circle.angle_from_progress(p))
            abc = self.abc.point(p * self.abc.tmag / self.target)
            uvw = self.uvw.point(p * self.uvw.tmag / self.target)
        else:
            xyz, abc, uvw = self.arc.point(p), self.arc_abc, self.arc_uvw
        return (*xyz, *abc, *uvw)

    def end_tangent(self):                                         # tcGetEndTangentUnitVector
        if self.motion_type == CIRCULAR:
            return self.circle.tangent(self.circle.angle)
        return self.xyz.uvec if self.motion_type == LINEAR else None

    def start_tangent(self):                                       # tcGetStartTangentUnitVector
        if self.motion_type == CIRCULAR:
            return self.circle.tangent(0.0)
        return self.xyz.uvec if self.motion_type == LINEAR else None

    def start_accel_unit(self):                                    # tcGetStartAccelUnitVector
        if self.motion_type == LINEAR:
            return self.xyz.uvec
        if self.motion_type == CIRCULAR:                           # tcCircleStartAccelUnitVector
            c = self.circle
            start = c.point(0.0)
            tan = _unit(_cross(c.normal, _sub(start, c.center)))[0]
            perp = _unit(_sub(c.center, start))[0]
            out = _add(_mul(tan, self.overall_max_accel()), _mul(perp, (0.5 * self.reqvel) ** 2 / c.radius))
            return _unit(out)[0]
        return self.arc.u_tan           # LinuxCNC leaves the vector unset (used only with a tolerance)

    def end_accel_unit(self):                                      # tcGetEndAccelUnitVector
        if self.motion_type == LINEAR:
            return self.xyz.uvec
        if self.motion_type == CIRCULAR:                           # tcCircleEndAccelUnitVector
            c = self.circle
            return _unit(_cross(c.normal, _sub(c.point(c.angle), c.center)))[0]
        return self.arc.u_tan

    def rotary(self) -> bool:                                      # tcRotaryMotionCheck
        if self.motion_type in (LINEAR, CIRCULAR):
            return not (self.abc.tmag_zero and self.uvw.tmag_zero)
        return self.motion_type == SPHERICAL

    def pure_rotary(self) -> bool:                                 # tcPureRotaryCheck
        return self.motion_type == LINEAR and self.xyz.tmag_zero and self.uvw.tmag_zero

    # --- limits (tc.c) ---
    def max_target_vel(self, max_scale):                           # tcGetMaxTargetVel
        return min(self.reqvel * max_scale, self.maxvel)

    def overall_max_accel(self):                                   # tcGetOverallMaxAccel
        a_scale = 1.0 - max(self.kink_accel_reduce, self.kink_accel_reduce_prev)
        if self.blend_prev or self.term_cond == PARABOLIC:
            a_scale *= 0.5
        return self.maxaccel * a_scale

    def tangential_max_accel(self):                                # tcGetTangentialMaxAccel
        a = self.overall_max_accel()
        if self.motion_type in (CIRCULAR, SPHERICAL):
            a *= self.acc_ratio_tan
        return a

    def dtg(self):
        return self.target - self.progress

    def clamp_velocity_by_length(self):                            # tcClampVelocityByLength
        self.maxvel = min(self.maxvel, self.target / self.cycle_time)

    def finalize(self):                                            # tcFinalizeLength
        if self.finalized:
            return
        self.clamp_velocity_by_length()
        if self.motion_type == CIRCULAR:                           # tcUpdateCircleAccRatio
            a_max = self.overall_max_accel()                       # pmCircleActualMaxVel
            cutoff = BLEND_ACC_RATIO_NORMAL * a_max
            r_eff = self.circle.effective_min_radius()
            a_n_vmax = self.maxvel ** 2 / max(r_eff, DOUBLE_FUZZ)
            if a_n_vmax > cutoff:
                self.maxvel, self.acc_ratio_tan = math.sqrt(cutoff * r_eff), BLEND_ACC_RATIO_TANGENTIAL
            else:
                self.acc_ratio_tan = math.sqrt(1.0 - (a_n_vmax / a_max) ** 2)
        self.finalized = True

    def can_consume(self):                                         # tcCanConsume
        return not (self.blend_prev or self.atspeed)


def set_term_cond(prev: Tc | None, tc: Tc | None, cond: int):     # tcSetTermCond
    if tc is not None:
        tc.blend_prev = cond == PARABOLIC
    if prev is not None:
        prev.term_cond = cond


def set_kink(prev: Tc, tc: Tc, kink_vel, reduce):                 # tcSetKinkProperties
    prev.kink_vel = kink_vel
    prev.kink_accel_reduce = max(reduce, prev.kink_accel_reduce)
    tc.kink_accel_reduce_prev = max(reduce, tc.kink_accel_reduce_prev)


def remove_kink(prev: Tc, tc: Tc):                                # tcRemoveKinkProperties
    prev.kink_vel = -1.0
    prev.kink_accel_reduce = 0.0
    tc.kink_accel_reduce_prev = 0.0


def _intersection_angle(u1, u2):                                  # findIntersectionAngle
    d = _sat(_dot(u1, u2), 1.0)
    return math.acos(-d) / 2.0


def _inscribed(normal, bounds):                                   # calculateInscribedDiameter
    n2 = _dot(normal, normal)
    if abs(1.0 - n2) > math.sqrt(TP_POS_EPSILON):
        return None
    ext = []
    for i in range(3):
        p = [-normal[i] * normal[0], -normal[i] * normal[1], -normal[i] * normal[2]]
        p[i] += 1.0
        p = [abs(x) for x in p]
        p[i] = max(p[i], TP_POS_EPSILON)
        scale = math.sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2])
        ext.append(bounds[i] / scale if bounds[i] != 0 else 0.0)
    d = max(ext)
    for i in range(3):
        if bounds[i] != 0:
            d = min(d, ext[i])
    return d


@dataclass
class Planner:
    """TP_STRUCT and the functions of tp.c that add segments and run cycles."""

    cfg: TpConfig
    pos: tuple = (0.0,) * 9
    queue: list = field(default_factory=list)
    term_cond: int = PARABOLIC
    tolerance: float = 0.0
    goal: tuple = (0.0,) * 9

    def __post_init__(self):
        self.goal = tuple(self.pos)
        self.current = list(self.pos)
        self.acc_bound = tuple(self.cfg.amax[:3])
        self.vel_bound = tuple(self.cfg.vmax[:3])

    # --- tp.c: getters ---
    def max_target_vel(self, tc: Tc):                              # tpGetMaxTargetVel
        scale = self.cfg.max_feed_scale
        if tc.is_blending:
            scale = min(scale, 1.0)
        v = tc.max_target_vel(scale)
        if not tc.pure_rotary():
            v = min(v, self.cfg.v_limit)
        return v

    def real_target_vel(self, tc: Tc | None):                      # tpGetRealTargetVel
        if tc is None:
            return 0.0
        return min(tc.reqvel * 1.0, self.max_target_vel(tc))

    def real_final_vel(self, tc: Tc, nexttc: Tc | None):           # tpGetRealFinalVel
        if tc.term_cond != TANGENT:
            return 0.0
        v_this = self.real_target_vel(tc)
        v_next = self.real_target_vel(nexttc) if nexttc is not None else 0.0
        return min(tc.finalvel, min(v_this, v_next))

    # --- adding segments ---
    def set_term(self, cond: int, tolerance: float):
        self.term_cond, self.tolerance = cond, tolerance

    def _new_tc(self, motion_type, traverse, vel, ini_maxvel, acc, atspeed, line_no) -> Tc:
        tc = Tc(motion_type, traverse, self.cfg.cycle_s, line_no, atspeed=atspeed)
        set_term_cond(tc, None, self.term_cond)                    # tcSetupState
        tc.tolerance = self.tolerance
        tc.maxaccel, tc.maxvel, tc.reqvel = acc, ini_maxvel, vel   # tcSetupMotion
        return tc

    def add_line(self, end, vel, ini_maxvel, acc, traverse: bool, atspeed: bool, line_no: int) -> bool:
        """tpAddLine: False for a zero-length line (LinuxCNC ignores it)."""
        start = self.goal
        tc = self._new_tc(LINEAR, traverse, vel, ini_maxvel, acc, atspeed, line_no)
        tc.xyz = CartLine.init(start[0:3], end[0:3])
        tc.abc = CartLine.init(start[3:6], end[3:6])
        tc.uvw = CartLine.init(start[6:9], end[6:9])
        tc.target = self._line9_target(tc)
        if tc.target < TP_POS_EPSILON:
            return False
        self._queue_new(tc)
        return True

    def add_circle(self, end, center, normal, turn, vel, ini_maxvel, acc, atspeed: bool, line_no: int) -> bool:
        """tpAddCircle: an arc or helix about ``center`` (3,) with axis ``normal`` (3,), ``turn``
        extra turns (negative: clockwise), to ``end`` (9,)."""
        start = self.goal
        tc = self._new_tc(CIRCULAR, False, vel, ini_maxvel, acc, atspeed, line_no)
        tc.circle = Circle.init(start[0:3], end[0:3], center, normal, turn)
        tc.abc = CartLine.init(start[3:6], end[3:6])
        tc.uvw = CartLine.init(start[6:9], end[6:9])
        tc.target = tc.circle.target()
        if tc.target < TP_POS_EPSILON:
            return False
        self._queue_new(tc)
        return True

    def _queue_new(self, tc: Tc):
        """The common tail of tpAddLine and tpAddCircle."""
        tc.nominal_length = tc.target
        tc.clamp_velocity_by_length()
        prev = self.queue[-1] if self.queue else None
        self._mode_change(prev, tc)
        if self.cfg.arc_blend:
            self._handle_blend_arc(tc)
        if prev is not None:
            prev.finalize()
            if tc.atspeed:                                         # tcFlagEarlyStop
                set_term_cond(prev, tc, STOP)
        self._enqueue(tc)
        self._optimize()

    @staticmethod
    def _line9_target(tc: Tc) -> float:                            # pmLine9Target
        for part in (tc.xyz, tc.uvw, tc.abc):
            if not part.tmag_zero:
                return part.tmag
        return 0.0

    def _enqueue(self, tc: Tc):                                    # tpAddSegmentToQueue
        self.queue.append(tc)
        self.goal = tc.pos(tc.target)

    @staticmethod
    def _mode_change(prev: Tc | None, tc: Tc):                     # handleModeChange
        if prev is not None and prev.traverse != tc.traverse:
            set_term_cond(prev, tc, STOP)

    def _setup_tangent(self, prev: Tc, tc: Tc) -> str:             # tpSetupTangent
        if tc.rotary() or prev.rotary():
            return "fail"
        if self.cfg.opt_depth < 2 or prev.term_cond == STOP:
            return "fail"
        pt, tt = prev.end_tangent(), tc.start_tangent()
        sharp = (math.pi * (2.0 / 180.0)) ** 2
        s = _add(pt, tt)
        if _dot(s, s) < sharp:
            set_term_cond(prev, tc, STOP)
            return "fail"
        v_max = min(prev.max_target_vel(self.cfg.max_feed_scale), tc.max_target_vel(self.cfg.max_feed_scale))
        a_inst = v_max / self.cfg.cycle_s + tc.maxaccel
        diff = _sub(_mul(tt, a_inst), _mul(pt, a_inst))
        scale = [abs(diff[i] / self.acc_bound[i]) if self.acc_bound[i] != 0 else 0.0 for i in range(3)]
        acc_scale_max = max(scale)
        if CIRCULAR in (prev.motion_type, tc.motion_type):
            acc_scale_max /= BLEND_ACC_RATIO_TANGENTIAL
        kink = max(min(self.cfg.kink_ratio, 0.7071), 0.001)
        if acc_scale_max < kink:
            set_term_cond(prev, tc, TANGENT)
            set_kink(prev, tc, v_max, acc_scale_max)
            return "ok"
        set_kink(prev, tc, v_max * kink / acc_scale_max, kink)
        return "no_action"

    def _handle_blend_arc(self, tc: Tc):                           # tpHandleBlendArc
        prev = self.queue[-1] if self.queue else None
        if prev is None or prev.progress > prev.target / 2.0:
            return
        if self._setup_tangent(prev, tc) != "no_action":
            return
        kind = self._blend_arc_type(prev, tc)
        blend = self._line_line_blend(prev, tc) if kind == "line-line" else None
        if kind not in (None, "line-line") and self._arc_blend_coplanar(prev, tc):
            raise NotRestatedError(tc.line_no, "a blend arc between a line and an arc, or two arcs, at a "
                                              "corner that is not tangent")
        if blend is not None:
            self.queue.append(blend)                               # tpAddSegmentToQueue, same id
            self.goal = blend.pos(blend.target)
        else:
            self._choose_best_blend(prev, tc, None)

    @staticmethod
    def _blend_arc_type(prev: Tc, tc: Tc) -> str | None:           # tpCheckBlendArcType
        if prev.term_cond != PARABOLIC or tc.rotary() or prev.rotary():
            return None
        if tc.finalized or prev.finalized:
            return None
        names = {LINEAR: "line", CIRCULAR: "arc"}
        if prev.motion_type not in names or tc.motion_type not in names:
            return None
        return f"{names[prev.motion_type]}-{names[tc.motion_type]}"

    @staticmethod
    def _arc_blend_coplanar(prev: Tc, tc: Tc) -> bool:
        """Whether LinuxCNC's line-arc, arc-line or arc-arc blend could be made: its arcs lie in
        the plane of the two tangents at the corner (pmUnitCartsColinear of the binormal and each
        circle's normal); where they do not, LinuxCNC falls back to a parabolic or tangent join."""
        b = _cross(prev.end_tangent(), tc.start_tangent())
        if _mag(b) < TP_ANGLE_EPSILON:
            return False
        b = _unit(b)[0]
        for seg in (prev, tc):
            if seg.motion_type == CIRCULAR and 2.0 - 2.0 * abs(_dot(b, seg.circle.normal)) >= TP_ANGLE_EPSILON_SQ:
                return False
        return True

    def _choose_best_blend(self, prev: Tc, tc: Tc, blend: Tc | None) -> int:   # tpChooseBestBlend
        if prev.term_cond in (EXACT, STOP):
            return NO_BLEND
        perf = [self._parabolic_perf(prev, tc) / 2.0, prev.kink_vel, blend.maxvel if blend else 0.0]
        best = int(np.argmax(perf))                                # find_max_element: first max
        if best == PARABOLIC_BLEND:
            remove_kink(prev, tc)
            set_term_cond(prev, tc, PARABOLIC)
        elif best == TANGENT_SEGMENTS_BLEND:
            set_term_cond(prev, tc, TANGENT)
        else:
            remove_kink(prev, tc)
        return best

    def _parabolic_perf(self, tc: Tc, nexttc: Tc) -> float:        # estimateParabolicBlendPerformance
        r = self._blend_velocity(tc, nexttc, self.max_target_vel(tc), self.max_target_vel(nexttc))
        return r[2]

    def _line_line_blend(self, prev: Tc, tc: Tc) -> Tc | None:      # tpCreateLineLineBlend
        u1, u2 = prev.end_tangent(), tc.start_tangent()
        P = tc.xyz.start
        theta = _intersection_angle(u1, u2)
        if math.pi / 2.0 - theta < TP_ANGLE_EPSILON or theta < TP_ANGLE_EPSILON:
            return None
        binormal, _ = _unit(_cross(u1, u2))
        normal, _ = _unit(_sub(u2, u1))
        phi = math.pi - theta * 2.0
        L1 = min(prev.target, prev.nominal_length * BLEND_DIST_FRACTION)
        L2 = tc.target * BLEND_DIST_FRACTION
        # blendParamKinematics
        T1 = prev.tolerance if prev.tolerance != 0 else prev.nominal_length * 0.25
        T2 = tc.tolerance if tc.tolerance != 0 else tc.nominal_length * 0.25
        nominal = min(T1, T2)
        tolerance = min(min(nominal, prev.nominal_length * 0.25), tc.nominal_length * 0.25)
        a_max = _inscribed(binormal, self.acc_bound)
        v_planar_max = _inscribed(binormal, self.vel_bound)
        if a_max is None or v_planar_max is None:
            return None
        a_n_max = a_max * BLEND_ACC_RATIO_NORMAL
        v_req = max(prev.max_target_vel(1.0), tc.max_target_vel(1.0))
        fs = self.cfg.max_feed_scale
        v_goal = max(prev.max_target_vel(fs), tc.max_target_vel(fs))
        phi_eff = min(phi, math.pi * 0.49)
        v_max1 = min(prev.maxvel, tc.maxvel / math.cos(phi_eff))
        v_max2 = min(tc.maxvel, prev.maxvel / math.cos(phi_eff))
        v_area = v_max1 * v_max2 / 2.0 * math.sin(phi)
        d = _sub(_mul(u2, v_max2), _mul(u1, v_max1))
        base = math.sqrt(_dot(d, d))
        v_max_alt = 2.0 * v_area / base
        v_goal = min(v_goal, max(v_max_alt, v_planar_max))
        # blendComputeParameters
        h_tol = tolerance / (1.0 - math.sin(theta))
        d_tol = math.cos(theta) * h_tol
        d_geom = min(min(L1, L2), d_tol)
        R_geom = math.tan(theta) * d_geom
        v_plan = min(math.sqrt(a_n_max * R_geom), v_goal)
        a_par = a_max * 0.5
        v_tri = math.sqrt(2.0 * a_par * d_geom)
        t_blend = min(v_tri, v_plan) / a_par
        s_blend = t_blend * v_plan
        R_blend = min(s_blend / phi, R_geom)
        R_plan = max(v_plan * v_plan / a_n_max, R_blend)
        d_plan = R_plan / math.tan(theta)
        if R_plan < TP_POS_EPSILON or R_plan * phi < TP_MIN_ARC_LENGTH:
            return None
        # blendFindPoints3
        center = _add(_mul(normal, R_plan / math.sin(theta)), P)
        a_start = _add(_mul(u1, -d_plan), P)
        a_end = _add(_mul(u2, d_plan), P)
        # blendCheckConsume
        L_prev = prev.target - d_plan
        consume = (L_prev / v_plan < self.cfg.gap_cycles * prev.cycle_time) and prev.can_consume()
        line_length = L_prev if consume else 0.0
        arc = self._arc_from_points(a_start, a_end, center, u1, line_length, binormal)
        if arc is None:
            return None
        blend = Tc(SPHERICAL, prev.traverse, self.cfg.cycle_s, tc.line_no, arc=arc,
                   arc_abc=prev.abc.end, arc_uvw=prev.uvw.end)
        set_term_cond(blend, None, self.term_cond)                 # tcSetupState
        blend.tolerance = self.tolerance
        blend.maxaccel, blend.maxvel, blend.reqvel = a_max, v_plan, v_req   # tpInitBlendArcFromPrev
        blend.target = blend.nominal_length = arc.radius * arc.angle + arc.line_length
        set_term_cond(blend, None, TANGENT)
        blend.finalize()
        if self._choose_best_blend(prev, tc, blend) != ARC_BLEND:
            return None
        if consume:
            self.queue.pop()
        else:
            prev.xyz = CartLine.init(prev.xyz.start, a_start)      # tcConnectBlendArc
            prev.target = prev.xyz.tmag
            set_term_cond(prev, tc, TANGENT)
        tc.xyz = CartLine.init(a_end, tc.xyz.end)
        tc.target = tc.xyz.tmag
        set_term_cond(prev if not consume else None, tc, TANGENT)
        return blend

    @staticmethod
    def _arc_from_points(start, end, center, u_tan, line_length, binormal):   # arcInitFromPoints
        r0v, r1v = _sub(start, center), _sub(end, center)
        r0, r1 = math.sqrt(_dot(r0v, r0v)), math.sqrt(_dot(r1v, r1v))
        if r0 < ARC_MIN_RADIUS or r1 < ARC_MIN_RADIUS:
            return None
        angle = math.acos(_dot(_mul(r0v, 1.0 / r0), _mul(r1v, 1.0 / r1)))
        if angle < ARC_MIN_ANGLE:
            return None
        return SphericalArc(tuple(start), tuple(end), tuple(center), r0v, r1v, r0, angle,
                            math.sin(angle), u_tan, line_length, binormal)

    # --- tpRunOptimization ---
    def _optimize(self):
        q = self.queue
        n = len(q)
        hit_non_tangent = False
        for x in range(1, self.cfg.opt_depth + 2):
            ind = n - x
            if ind - 1 < 0:
                return
            tc, prev = q[ind], q[ind - 1]
            if prev.term_cond != TANGENT:
                if hit_non_tangent:
                    return
                hit_non_tangent = True
                continue
            if prev.progress / prev.target >= BLEND_DIST_FRACTION / 2.0:
                return
            if prev.splitting or prev.blending_next:
                return
            if tc.atspeed:
                tc.finalvel = 0.0
            if not tc.finalized:
                v0 = min(math.sqrt(tc.tangential_max_accel() * tc.target), self.max_target_vel(tc))
                prev.finalvel = min(prev.maxvel, v0)
                if prev.kink_vel >= 0 and prev.term_cond == TANGENT:
                    prev.finalvel = min(prev.finalvel, prev.kink_vel)
                tc.finalvel = 0.0
            else:
                self._optimal_velocity(tc, prev)

    def _optimal_velocity(self, tc: Tc, prev: Tc):                 # tpComputeOptimalVelocity
        vs_back = math.sqrt(tc.finalvel * tc.finalvel + 2.0 * tc.tangential_max_accel() * tc.target)
        vf_prev = prev.maxvel
        if prev.kink_vel >= 0 and prev.term_cond == TANGENT:
            vf_prev = min(vf_prev, prev.kink_vel)
        vf_limit = min(tc.maxvel, vf_prev)
        if vs_back >= vf_limit:
            vs_back = vf_limit
            prev.optim_at_max = True
        prev.finalvel = vs_back
        tc.maxvel = min(tc.maxvel, tc.target / (self.cfg.cycle_s * TP_MIN_SEGMENT_CYCLES))

    # --- running: tpRunCycle ---
    def done(self) -> bool:
        return not self.queue

    def run_cycle(self):
        """tpRunCycle: one trajectory period; returns the active segment's line number (0: idle)."""
        q = self.queue
        if not q:
            return 0
        tc = q[0]
        nexttc = q[1] if len(q) > 1 else None
        self._activate(tc)
        tc.is_blending = False
        if nexttc is not None:
            nexttc.is_blending = False
        line = tc.line_no
        if tc.splitting:
            line = self._split_cycle(tc, nexttc)
        else:
            line = self._regular_cycle(tc, nexttc)
        if tc.remove:
            self._complete(tc)
        return line

    def _activate(self, tc: Tc):                                   # tpActivateSegment
        if tc.active:
            return
        cutoff = 1.0 / max(self.cfg.ramp_freq_hz, TP_TIME_EPSILON)
        length = tc.dtg()
        den = tc.currentvel + min(tc.finalvel, self.real_target_vel(tc))
        seg_time = 2.0 * length / den if den != 0 else math.inf
        if seg_time < cutoff and not tc.traverse and tc.term_cond == TANGENT and length != 0:
            tc.accel_mode_ramp = True
        tc.active = True
        tc.blending_next = False
        tc.on_final_decel = False

    def _complete(self, tc: Tc):                                   # tpCompleteSegment
        tc.active = tc.remove = tc.is_blending = tc.splitting = False
        tc.cycle_time = self.cfg.cycle_s
        tc.currentvel = tc.term_vel = 0.0
        self.queue.pop(0)

    def _add_displacement(self, tc: Tc, before):                    # tpAddCurrentPos
        after = tc.pos()
        cur = self.current
        for i in range(9):
            cur[i] += after[i] - before[i]

    def _update_cycle(self, tc: Tc, nexttc: Tc | None):            # tpUpdateCycle
        before = tc.pos()
        if not tc.blending_next:
            tc.vel_at_blend_start = tc.currentvel
        res = None
        if tc.accel_mode_ramp and tc.term_cond == TANGENT:
            res = self._ramp_accel(tc, nexttc)
        if res is None:
            res = self._trapezoidal_accel(tc, nexttc)
        acc, vel_desired = res
        self._dist_from_accel(tc, acc, vel_desired)
        self._check_end(tc, nexttc)
        self._add_displacement(tc, before)

    def _trapezoidal_accel(self, tc: Tc, nexttc: Tc | None):       # tpCalculateTrapezoidalAccel
        v_target = self.real_target_vel(tc)
        v_final = self.real_final_vel(tc, nexttc)
        dx = tc.dtg()
        maxaccel = tc.tangential_max_accel()
        t1 = v_final * v_final
        t2 = maxaccel * (2.0 * dx - tc.currentvel * tc.cycle_time)
        tmp_adt = maxaccel * tc.cycle_time * 0.5
        t3 = tmp_adt * tmp_adt
        discr = t1 + t2 + t3
        maxnewvel = -tmp_adt
        if discr > t3:
            maxnewvel += math.sqrt(discr)
        newvel = _sat(maxnewvel, v_target)
        dt = max(tc.cycle_time, TP_TIME_EPSILON)
        return _sat((newvel - tc.currentvel) / dt, maxaccel), maxnewvel

    def _ramp_accel(self, tc: Tc, nexttc: Tc | None):              # tpCalculateRampAccel
        dx = tc.dtg()
        if not tc.blending_next:
            tc.vel_at_blend_start = tc.currentvel
        vel_final = self.real_final_vel(tc, nexttc)
        if vel_final < TP_VEL_EPSILON:
            return None
        vel_avg = (tc.currentvel + vel_final) / 2.0
        dt = 1e-16
        if vel_avg > TP_VEL_EPSILON:
            dt = max(dx / vel_avg, 1e-16)
        acc_final = (vel_final - tc.currentvel) / dt
        return _sat(acc_final, tc.tangential_max_accel()), vel_final

    @staticmethod
    def _dist_from_accel(tc: Tc, acc, vel_desired):                # tcUpdateDistFromAccel
        v_next = tc.currentvel + acc * tc.cycle_time
        if v_next < 0.0:
            v_next = 0.0
            if tc.dtg() < tc.currentvel * tc.cycle_time:
                tc.progress = tc.target
        else:
            tc.progress += (v_next + tc.currentvel) * 0.5 * tc.cycle_time
            tc.progress = min(max(tc.progress, 0.0), tc.target)    # bisaturate(target, 0)
        tc.currentvel = v_next
        tc.on_final_decel = abs(vel_desired - tc.currentvel) < TP_VEL_EPSILON and acc < 0.0

    def _set_split(self, tc: Tc, split_time, v_f):                 # tcSetSplitCycle
        if tc.splitting and split_time > 0.0:
            return
        tc.splitting = True
        tc.cycle_time = split_time
        tc.term_vel = v_f

    def _check_end(self, tc: Tc, nexttc: Tc | None):               # tpCheckEndCondition
        cyc = self.cfg.cycle_s
        tc.cycle_time = cyc
        dx = tc.dtg()
        if dx <= TP_POS_EPSILON:
            tc.progress = tc.target
            self._set_split(tc, 0.0, tc.currentvel)
            if tc.term_cond in (STOP, EXACT):
                tc.remove = True
            return
        if tc.term_cond in (STOP, EXACT):
            return
        v_f = self.real_final_vel(tc, nexttc)
        v_avg = (tc.currentvel + v_f) / 2.0
        dt = TP_TIME_EPSILON / 2.0
        if v_avg > TP_VEL_EPSILON:
            dt = max(dt, dx / v_avg)
        elif dx > v_avg * cyc and dx > TP_POS_EPSILON:
            return
        a_f = (v_f - tc.currentvel) / dt
        a_max = tc.tangential_max_accel()
        a = _sat(a_f, a_max)
        if a != a_f:                                               # sat_inplace recalculated
            disc = (tc.currentvel / a) ** 2 + 2.0 / a * dx
            if disc < 0:
                return
            if disc < TP_TIME_EPSILON * TP_TIME_EPSILON:
                dt = -tc.currentvel / a
            elif a > 0:
                dt = -tc.currentvel / a + math.sqrt(disc)
            else:
                dt = -tc.currentvel / a - math.sqrt(disc)
            v_f = tc.currentvel + dt * a
        if dt < TP_TIME_EPSILON:
            tc.progress = tc.target
            self._set_split(tc, 0.0, v_f)
        elif dt < cyc:
            self._set_split(tc, dt, v_f)

    def _split_cycle(self, tc: Tc, nexttc: Tc | None) -> int:      # tpHandleSplitCycle
        if tc.remove:
            return tc.line_no
        before = tc.pos()
        tc.progress = tc.target
        self._add_displacement(tc, before)
        tc.remove = True
        if nexttc is None:
            return tc.line_no
        if tc.term_cond == TANGENT:
            nexttc.cycle_time = self.cfg.cycle_s - tc.cycle_time
            nexttc.currentvel = tc.term_vel
        next2 = self.queue[2] if len(self.queue) > 2 else None
        self._update_cycle(nexttc, next2)
        if tc.cycle_time > nexttc.cycle_time and tc.term_cond == TANGENT:
            return tc.line_no
        return nexttc.line_no

    def _regular_cycle(self, tc: Tc, nexttc: Tc | None) -> int:    # tpHandleRegularCycle
        if tc.remove:
            return tc.line_no
        tc.cycle_time = self.cfg.cycle_s
        self._update_cycle(tc, nexttc)
        v_this, v_next, _ = self._blend_velocity(tc, nexttc, self.real_target_vel(tc),
                                                 self.real_target_vel(nexttc))
        tc.blend_vel = v_this
        if nexttc is not None:
            nexttc.blend_vel = v_next
        if nexttc is not None and self._is_blending(tc):
            self._update_blend(tc, nexttc)
            return tc.line_no if tc.currentvel > nexttc.currentvel else nexttc.line_no
        return tc.line_no

    @staticmethod
    def _is_blending(tc: Tc) -> bool:                              # tcIsBlending
        now = tc.term_cond == PARABOLIC and tc.on_final_decel and tc.currentvel < tc.blend_vel
        tc.blending_next = tc.blending_next or now
        return tc.blending_next

    def _update_blend(self, tc: Tc, nexttc: Tc):                   # tpUpdateBlend
        save = nexttc.target_vel
        dv = tc.vel_at_blend_start - tc.currentvel
        vel_start = max(tc.vel_at_blend_start, TP_VEL_EPSILON)
        progress = max(min(dv / vel_start, 1.0), 0.0)
        scale = tc.vel_at_blend_start / tc.blend_vel
        nexttc.target_vel = progress * nexttc.blend_vel * scale
        nexttc.is_blending = True
        self._update_cycle(nexttc, None)
        nexttc.target_vel = save

    def _blend_velocity(self, tc: Tc, nexttc: Tc | None, vt_this, vt_next):   # tpComputeBlendVelocity
        if nexttc is None:
            return 0.0, 0.0, 0.0
        acc_this = tc.tangential_max_accel()
        acc_next = nexttc.tangential_max_accel()
        v_this = min(self._triangle_vel(tc), vt_this)
        v_next = min(self._triangle_vel(nexttc), vt_next)
        t_max = min(tc.target / v_this, nexttc.target / v_next)
        t_blend = min(t_max, max(v_this / acc_this, v_next / acc_next))
        b_this = min(v_this, t_blend * acc_this)
        b_next = min(v_next, t_blend * acc_next)
        u1, u2 = tc.end_accel_unit(), nexttc.start_accel_unit()
        theta = _intersection_angle(u1, u2)
        cos_theta = math.cos(theta)
        if tc.tolerance > 0 and cos_theta > math.cos(math.pi / 2.0 - TP_MIN_ARC_ANGLE):
            tv = 2.0 * math.sqrt(acc_this * tc.tolerance / cos_theta)
            b_this, b_next = min(b_this, tv), min(b_next, tv)
        return b_this, b_next, math.sin(theta) * (b_this + b_next) / 2.0

    @staticmethod
    def _triangle_vel(tc: Tc) -> float:                            # tpCalculateTriangleVel
        length = tc.target if tc.finalized else tc.target / 2.0
        return math.sqrt(tc.tangential_max_accel() * length)
