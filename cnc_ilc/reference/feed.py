"""Jerk-limited feed profile along a contour, and the sampled reference in time.

G94 contours: the speed limit v_lim(s) along the arc length is the programmed
feed, lowered where any axis would exceed its velocity limit or (through the
path curvature in joint space) its acceleration or jerk limit. A
forward–backward pass builds the fastest acceleration-limited (trapezoidal)
profile under that limit, and a moving-average (FIR) filter of duration
T_f = 2A/J turns it into a jerk-limited S-curve: averaging cannot raise the
speed or the acceleration, and bounds the jerk by 2A/T_f = J. The limit is
first eroded by the distance the filter can shift a sample, so the filtered
profile stays under v_lim too.

G93 contours (inverse time) are a programmed time law: each block takes
exactly its 60/F seconds; the arc length at the knot times is interpolated by a
clamped cubic spline in time (C2, at rest at both ends), or by PCHIP where that
would run backwards. Where that law would break an axis velocity or
acceleration limit, the contour is planned as for G94 instead, with each
block's mean programmed speed as its feed, and a warning says so; this is
what a controller that honours its limits does. (Jerk is not checked on the
G93 law: on rounded knots it is dominated by the rounding.)

The tangential acceleration limit is local (it follows |q'(s)|), the jerk
limit is one value per contour. Per-axis limits are shared out
conservatively: half of each axis's
acceleration to the tangential term q'·s̈ and half to the centripetal term
q''·ṡ²; a third of each jerk limit to each of q'·s⃛, 3q''·ṡ·s̈ and q'''·ṡ³.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass, field

import numba
import numpy as np
import scipy.linalg
from scipy.interpolate import CubicSpline, PchipInterpolator
from scipy.ndimage import convolve1d, minimum_filter1d, uniform_filter1d
from scipy.signal import savgol_coeffs

from ..config import Config
from ..machine.kinematics import Machine, program_to_pose
from ..notices import Notice, skipped
from ..rows import row_min, row_norm
from .corners import CornerPlan, corner_path, corner_plan, effective_tolerance
from .spline import PathSpline

#: longest FIR (jerk) filter, s: bounds how far a slow-down spreads along the path
FIR_MAX_S = 0.2


@dataclass
class FeedPlan:
    """A sampled time law s(t) of one contour.

    Attributes
    ----------
    t : ndarray (K,), s
        Sample times, t[0] = 0, spacing the servo period.
    s : ndarray (K,), mm
        Arc length at each sample; s[0] = 0, s[-1] = length, at rest at both ends.
    A, J : float
        Path acceleration (mm/s²) and jerk (mm/s³) limits used.
    """

    t: np.ndarray
    s: np.ndarray
    A: float
    J: float
    v_lim: np.ndarray | None = None
    s_grid: np.ndarray | None = None
    warnings: list[Notice] = field(default_factory=list)


#: joint-space derivatives along s come from a local cubic least-squares fit
#: (Savitzky–Golay) over this arc length, mm: the feed limits then follow the
#: path's geometry at the scale the servo sees, and µm-level rounding of the
#: knots (a compensated program) does not slow the feed down
DERIV_WINDOW_MM = 1.0
#: and the third derivative, behind the jerk limit, is averaged (signed, per axis) over this arc
#: length, mm: a 1 mm cubic fit still passes the third derivative of µm-level knot rounding and of a
#: learned correction, which put the jerk limit just under the feed over more and more of the path,
#: and the limit's erosion spread each dip over the jerk filter's reach. The butterfly at F3000, the
#: original and the model law's programs 1, 7 and 20: 13.72, 14.02, 14.14, 14.43 s before (the model
#: law, which predicts each candidate's plan, crept to 1.9 × its best over 20 runs); 13.437, 13.457,
#: 13.443, 13.439 s averaged over 1.5 mm (1.0 mm: 13.507–13.529 s). The original butterfly at F1500
#: plans 15.819 s instead of 15.975 (its own 4-decimal words had slowed it); the saddle is unchanged
DERIV3_WINDOW_MM = 1.5


def _edge_fit(x: np.ndarray) -> np.ndarray:
    """Cubic coefficients (4, d), highest power first, of x (win, d) over sample numbers 0..win-1:
    the fit ``savgol_filter(mode="interp")`` makes at an edge, done the same way (scaled Vandermonde,
    ``scipy.linalg.lstsq``), so that the result has the same bits."""
    t = np.arange(x.shape[0], dtype=float)
    lhs = t[:, None] ** np.arange(3, -1, -1, dtype=float)[None, :]
    scale = np.sqrt(np.sum(lhs * lhs, axis=0))
    lhs /= scale
    c = scipy.linalg.lstsq(lhs, x, cond=x.shape[0] * np.finfo(float).eps, check_finite=False)[0]
    return (c.T / scale).T


def _edge_values(c: np.ndarray, deriv: int, t: np.ndarray, h: float) -> np.ndarray:
    """The deriv-th derivative (len(t), d) of the cubics c (4, d) at sample numbers t, per unit of h."""
    dp = c[:-deriv].copy()
    for k in range(deriv):
        dp *= np.arange(3 - k, deriv - k - 1, -1, dtype=float)[:, None]
    y = np.zeros((len(t), 1))
    for j in range(dp.shape[0]):
        y = y * t[:, None] + dp[j]
    return y / h**deriv


@functools.lru_cache(maxsize=64)
def _sg_unit(win: int, deriv: int) -> np.ndarray:
    """``savgol_coeffs(win, 3, deriv=deriv)`` at unit step, kept for the run."""
    c = savgol_coeffs(win, 3, deriv=deriv)
    c.flags.writeable = False
    return c


def _sg_kernel(win: int, deriv: int, h: float) -> np.ndarray:
    """``savgol_coeffs(win, 3, deriv=deriv, delta=h)`` as the unit-step kernel over h**deriv (the
    coefficients are linear in the right-hand side deriv!/h**deriv; equal to the last bits): scipy's
    least-squares solve for each contour was a twelfth of the reference-building time."""
    return _sg_unit(win, deriv) / h**deriv


def _sg_derivs(q: np.ndarray, win: int, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """1st–3rd derivatives of q (n, d) sampled at step h by a local cubic least-squares fit.

    ``scipy.signal.savgol_filter(q, win, 3, deriv=k, delta=h, axis=0, mode="interp")`` for k = 1, 2, 3
    (the edges bit for bit, the rest to the last bits; a test pins them), with each edge fitted once
    for the three derivatives: scipy fits both edges again for each one, a fifth of the
    reference-building time.
    """
    n, half = len(q), win // 2
    lo, hi = _edge_fit(q[:win]), _edge_fit(q[n - win:])
    t_lo = np.arange(0, half, dtype=float)
    t_hi = np.arange(win - half, win, dtype=float)
    out = [np.empty(q.shape) for _ in range(3)]
    _convolve3(np.ascontiguousarray(q, float), _sg_kernel(win, 1, h), _sg_kernel(win, 2, h),
               _sg_kernel(win, 3, h), *out)
    for k, d in zip((1, 2, 3), out, strict=True):
        d[:half] = _edge_values(lo, k, t_lo, h)
        d[n - half:] = _edge_values(hi, k, t_hi, h)
    return out[0], out[1], out[2]


@numba.njit(cache=True)
def _convolve3(q, w1, w2, w3, o1, o2, o3):  # pragma: no cover - compiled
    """The three kernels w (win,) convolved along q (n, d)'s first axis, as
    ``convolve1d(q, w, axis=0)`` at the rows whose window lies inside q, in one pass over q
    (scipy's three passes were a sixth of the reference-building time); the edge rows are left
    to the caller."""
    n, d = q.shape
    win = w1.shape[0]
    half = win // 2
    col = np.empty(n)
    for e in range(d):
        for i in range(n):
            col[i] = q[i, e]
        for i in range(half, n - half):
            a1 = 0.0
            a2 = 0.0
            a3 = 0.0
            for j in range(win):
                x = col[i + half - j]
                a1 += w1[j] * x
                a2 += w2[j] * x
                a3 += w3[j] * x
            o1[i, e] = a1
            o2[i, e] = a2
            o3[i, e] = a3


def _joint_derivs(spline: PathSpline, machine: Machine, q0: np.ndarray, ds: float):
    n = max(int(np.ceil(spline.length / ds)), 8)
    sg = np.linspace(0.0, spline.length, n + 1)
    P, O = spline.at(sg)
    q = machine.ik(P, O, q_prev=q0)
    h = sg[1] - sg[0]
    win = int(np.ceil(DERIV_WINDOW_MM / h)) | 1          # odd number of samples
    if win < 5 or win > len(sg):
        d1 = np.gradient(q, h, axis=0)
        d2 = np.gradient(d1, h, axis=0)
        d3 = np.gradient(d2, h, axis=0)
        return sg, q, d1, d2, d3
    d1, d2, d3 = _sg_derivs(q, win, h)
    # the fit must not hide a real peak of |q'|: keep the larger of fit and difference
    _keep_difference_peaks(d1, np.ascontiguousarray(q, float), h)
    w3 = int(np.ceil(DERIV3_WINDOW_MM / h)) | 1
    if w3 <= len(sg):
        d3 = uniform_filter1d(d3, w3, axis=0, mode="nearest")
    return sg, q, d1, d2, d3


@numba.njit(cache=True)
def _keep_difference_peaks(d1, q, h):  # pragma: no cover - compiled
    """d1 (n, d) in place: where ``np.gradient(q, h, axis=0)`` is larger in magnitude, that
    (in numpy's operations, so the same bits), in one pass instead of numpy's five."""
    n, d = q.shape
    for i in range(n):
        for e in range(d):
            if i == 0:
                g = (q[1, e] - q[0, e]) / h
            elif i == n - 1:
                g = (q[n - 1, e] - q[n - 2, e]) / h
            else:
                g = (q[i + 1, e] - q[i - 1, e]) / (2.0 * h)
            if not abs(d1[i, e]) >= abs(g):
                d1[i, e] = g


#: samples of a blend's own grid (:func:`_fine_limits`)
FINE_SAMPLES = 65


def _blend_limit(path, s0: float, s1: float, machine: Machine, q_prev, vmax, amax, jmax):
    """The lowest velocity, acceleration and jerk speed limit (mm/s) inside [s0, s1] of ``path`` (a
    feature shorter than the planner's grid: a corner blend), from joint derivatives on a grid of
    its own, and its largest |q''| (5,) for the jerk term that needs the profile's acceleration."""
    sf = np.linspace(s0, s1, FINE_SAMPLES)
    P, O = path.at(sf)
    q = machine.ik(P, O, q_prev=q_prev)
    h = sf[1] - sf[0]
    d1 = np.gradient(q, h, axis=0)
    d2 = np.gradient(d1, h, axis=0)
    d3 = np.gradient(d2, h, axis=0)
    with np.errstate(divide="ignore"):
        v = min(float(row_min(vmax / np.abs(d1)).min()),
                float(row_min(np.sqrt(amax / (2.0 * np.abs(d2)))).min()),
                float(row_min(np.cbrt(jmax / (3.0 * np.abs(d3)))).min()))
    return v, np.abs(d2).max(axis=0)


def _fine_limits(path, machine: Machine, sg, q_g, vmax, amax, jmax):
    """:func:`_blend_limit` of each of a path's ``fine_ranges``, with the planner's grid points it
    covers (a point either side): [(mask (len(sg),), v mm/s, |q''| max (5,))]."""
    out = []
    for s0, s1 in getattr(path, "fine_ranges", ()):
        i0 = int(np.clip(np.searchsorted(sg, s0), 0, len(sg) - 1))
        v, d2 = _blend_limit(path, s0, s1, machine, q_g[i0], vmax, amax, jmax)
        m = np.zeros(len(sg), bool)
        m[max(i0 - 1, 0):min(int(np.searchsorted(sg, s1, side="right")) + 1, len(sg))] = True
        out.append((m, v, d2))
    return out


def _apply_fine(fine, v_lim, v_e, A_e, jmax, T_f: float, h: float):
    """The limits of :func:`_fine_limits` (corner blends) laid over the speed limit ``v_lim`` and its
    erosion ``v_e`` (both (n,), mm/s, on the grid of spacing h mm). A blend's limit is eroded by its
    own reach, the distance its speed covers in the jerk filter's length T_f (s): the filter
    averages the profile over T_f, and the profile keeps to the blend's speed over that reach either
    side (departure from the contour's erosion by its top speed, which would spread a slow blend
    over metres of path; a smooth contour has no blends, and its plan is unchanged)."""
    v_lim, v_e = v_lim.copy(), v_e.copy()
    for m, v_b, _d2 in fine:
        # no 3 q''·ṡ·s̈ jerk term: the profile is flat at v_b over the blend and its reach, so
        # the filtered profile accelerates only on the lines either side, where q'' is the lines'
        idx = np.nonzero(m)[0]
        r = int(np.ceil(v_b * T_f / h)) + 1
        lo, hi = max(idx[0] - r, 0), min(idx[-1] + r + 1, len(v_e))
        v_lim[idx] = np.minimum(v_lim[idx], v_b)
        v_e[lo:hi] = np.minimum(v_e[lo:hi], v_b)
    return v_lim, v_e


def plan_feed(spline: PathSpline, feed_block: np.ndarray, inverse_time: np.ndarray,
              cfg: Config, machine: Machine, q0: np.ndarray) -> FeedPlan:
    """Plan the time law of one contour.

    Parameters
    ----------
    spline : PathSpline
    feed_block : ndarray (M-1,)
        Per block: feed in mm/s (G94) or inverse time in 1/s (G93).
    inverse_time : ndarray (M-1,) of bool
    cfg : Config
    machine : Machine
    q0 : ndarray (5,), mm and rad
        Joint pose at the contour start (seeds the IK branch).
    """
    Ts = cfg.feed.servo_period
    axes = cfg.axes
    vmax = np.array([a.vmax for a in axes])
    amax = np.array([a.amax for a in axes])
    jmax = np.array([a.jmax for a in axes])
    warnings = []
    if np.all(inverse_time):
        law = _plan_inverse_time(spline, feed_block, Ts, machine, q0, vmax, amax)
        if law is not None:
            plan, stretched = law
            if stretched:
                plan.warnings.append(Notice("feed", "inverse-time (G93) blocks stretched to honour the "
                                                    "axis limits"))
            return plan
        warnings.append(Notice("feed", "inverse-time (G93) feeds slowed to honour the axis limits"))
    ds = min(0.05, spline.length / 64.0)
    sg, q_g, d1, d2, d3 = _joint_derivs(spline, machine, q0, ds)
    # mixed G93/G94 in one contour: a G93 block's mean speed is its limit
    blk = spline.block_of(sg)
    lens = np.diff(spline.s_knots)
    fb = np.where(inverse_time, lens * feed_block, feed_block)
    v_lim = fb[blk]
    fine = _fine_limits(spline, machine, sg, q_g, vmax, amax, jmax)
    # local tangential acceleration limit, and a global jerk limit
    ad1, ad2, ad3 = np.abs(d1), np.abs(d2), np.abs(d3)
    with np.errstate(divide="ignore"):
        A_loc = row_min(amax / (2.0 * ad1))
    a1 = ad1.max(axis=0)
    J = float(np.min(jmax / (3.0 * np.maximum(a1, 1e-12))))
    with np.errstate(divide="ignore"):
        v_lim = np.minimum(v_lim, row_min(vmax / ad1))
        v_lim = np.minimum(v_lim, row_min(np.sqrt(amax / (2.0 * ad2))))
        v_lim = np.minimum(v_lim, row_min(np.cbrt(jmax / (3.0 * ad3))))
    h = sg[1] - sg[0]
    # the FIR window length needs the largest acceleration the profile may use,
    # and the erosion the distance that window spans: iterate once on both
    # cap the FIR length (and so the erosion distance) at FIR_MAX_S
    A_cap = min(float(np.minimum(A_loc, 1e9).max()), 0.5 * J * FIR_MAX_S)
    A_loc = np.minimum(A_loc, A_cap)
    A = A_cap
    for _ in range(2):
        Vmax = float(np.minimum(v_lim, row_min(jmax / (9.0 * ad2 * A + 1e-300))).max())
        n_f = fir_samples(A, J, Ts)
        T_f = n_f * Ts
        w = int(np.ceil(Vmax * T_f / h)) + 1
        A_e = minimum_filter1d(A_loc, size=2 * w + 1, mode="nearest")
        A = float(A_e.max())
    with np.errstate(divide="ignore"):
        v_lim = np.minimum(v_lim, row_min(jmax / (9.0 * ad2 * A_e[:, None])))
    v_e = minimum_filter1d(v_lim, size=2 * w + 1, mode="nearest")
    if fine:
        v_lim, v_e = _apply_fine(fine, v_lim, v_e, A_e, jmax, T_f, h)
    # forward–backward acceleration pass: v_i² ≤ v_{i-1}² + 2 A_i h
    v2 = v_e**2
    v2[0] = 0.0
    v2[-1] = 0.0
    v2 = _fb_pass(v2, 2.0 * A_e * h)
    v = np.sqrt(v2)
    # time at each grid point; within an interval the acceleration is constant
    dt = 2.0 * h / np.maximum(v[:-1] + v[1:], 1e-300)
    tg = np.concatenate([[0.0], np.cumsum(dt)])
    K = int(np.floor(tg[-1] / Ts))
    tk = np.arange(K + 1) * Ts
    i = np.clip(np.searchsorted(tg, tk, side="right") - 1, 0, len(dt) - 1)
    tau = tk - tg[i]
    acc = (v2[i + 1] - v2[i]) / (2.0 * h)
    s_tr = np.minimum(sg[i] + v[i] * tau + 0.5 * acc * tau**2, sg[i + 1])
    s_tr = np.concatenate([s_tr, [spline.length]])
    # FIR (moving average) over n_f samples, padded with rest at both ends
    pad = np.concatenate([np.zeros(n_f - 1), s_tr, np.full(n_f - 1, spline.length)])
    c = np.concatenate([[0.0], np.cumsum(pad)])
    s_f = (c[n_f:] - c[:-n_f]) / n_f
    s_f[0] = 0.0
    s_f[-1] = spline.length
    t = np.arange(len(s_f)) * Ts
    return FeedPlan(t, s_f, A, J, v_lim, sg, warnings)


#: relative slack of the FIR length's rounding up: where A is capped at J·FIR_MAX_S/2 the ratio
#: 2A/(J·Ts) is an integer in exact arithmetic, and a last-bit difference took ceil() one sample up
#: or not (butterfly: 100.0 or 100.00000000000001, a 12 ms longer plan); the jerk this slack can
#: add is J·1e-9, nothing a drive sees
FIR_SLACK = 1e-9


def fir_samples(A: float, J: float, Ts: float) -> int:
    """Samples of the moving-average (jerk) filter, n_f = ⌈2A/(J·Ts)⌉ ≥ 1, so that its jerk 2A/(n_f·Ts)
    stays within J; rounded up with :data:`FIR_SLACK` so that a ratio at an integer does not flip."""
    return max(int(np.ceil(2.0 * A / (J * Ts) * (1.0 - FIR_SLACK))), 1)


@numba.njit(cache=True)
def _fb_pass(v2, c):  # pragma: no cover - compiled
    """Forward then backward pass: v2[i] <= v2[i±1] + c[i] (c per grid point)."""
    out = v2.copy()
    for i in range(1, len(out)):
        ci = min(c[i - 1], c[i])
        if out[i] > out[i - 1] + ci:
            out[i] = out[i - 1] + ci
    for i in range(len(out) - 2, -1, -1):
        ci = min(c[i], c[i + 1])
        if out[i] > out[i + 1] + ci:
            out[i] = out[i + 1] + ci
    return out


#: a G93 law may ask an axis for up to this factor of its velocity limit (and its square of the
#: acceleration limit) before its blocks are stretched: the 1 % the check has always allowed
G93_TOL = 1.01
#: stretch rounds of a G93 law that breaks a limit (then it is planned as G94)
G93_STRETCH_ROUNDS = 8
#: a G93 law that asks more than this factor of a limit is planned as G94 at its blocks' mean speeds
#: (jerk-limited), not stretched: a stretch by so much changes the speed from block to block where the
#: law breaks the limit, without a jerk limit (boat-xyzbc.ngc's contours at 2.3 and 3.2 × a limit,
#: stretched: ε_p MAX 199 µm; planned as G94: 44.0 µm, as before). The knife edge this leaves is at 1.5 ×,
#: where no program of the tests or samples sits (the boat's contours: 0.05–1.12, 2.33, 3.18 ×); the
#: tracking programs learning writes keep near 1 ×
G93_STRETCH_MAX = 1.5
#: a stretch is spread over this many blocks either side, s of the law, so that it does not make an
#: acceleration of its own where stretched blocks meet unstretched ones
G93_STRETCH_SPREAD_S = 0.05


def _g93_law(spline, dur, Ts, machine, q0):
    """The clamped-spline time law of block durations ``dur`` (s), sampled: (t, s, q, T)."""
    T = np.concatenate([[0.0], np.cumsum(dur)])
    sk = spline.s_knots
    law = CubicSpline(T, sk, bc_type="clamped")
    tt = np.linspace(0, T[-1], max(50 * len(T), 200))
    if np.any(law(tt, 1) < -1e-9):
        law = PchipInterpolator(T, sk)
    K = int(np.ceil(T[-1] / Ts - 1e-9))
    t = np.arange(K + 1) * Ts
    s = np.clip(law(np.minimum(t, T[-1])), 0.0, spline.length)
    s = np.maximum.accumulate(s)
    s[-1] = spline.length
    P, O = spline.at(s)
    return t, s, machine.ik(P, O, q_prev=q0), T


def _limit_ratio(q, Ts, vmax, amax):
    """Per sample (K,): the largest over the axes of |v|/vmax and sqrt(|a|/amax) (finite differences)."""
    r = np.zeros(len(q))
    if len(q) > 1:
        v = np.abs(np.diff(q, axis=0)) / Ts / vmax
        r[1:] = np.maximum(r[1:], v.max(axis=1))
        r[:-1] = np.maximum(r[:-1], v.max(axis=1))
    if len(q) > 2:
        a = np.sqrt(np.abs(np.diff(q, 2, axis=0)) / Ts**2 / amax)
        r[1:-1] = np.maximum(r[1:-1], a.max(axis=1))
    return r


def _plan_inverse_time(spline, inv_feed, Ts, machine, q0, vmax, amax):
    """The programmed G93 time law, its blocks stretched where it breaks a velocity or acceleration
    limit: (plan, stretched), or None (then it is planned as G94) where it asks more than
    :data:`G93_STRETCH_MAX` of a limit, or the stretching does not bring it within them.

    The stretch is continuous in the program: a block's duration grows by the factor its samples
    exceed :data:`G93_TOL` (spread over :data:`G93_STRETCH_SPREAD_S` either side), so a law just
    over the limit is slowed just a little. Departure from the earlier all-or-nothing rule (the whole
    contour planned as G94 once the law broke a limit by 1 %): a last-bit difference at that threshold
    changed the whole time law, and with it a tracking-ILC run's outcome (issue 20). A controller
    slows the blocks that need it, not the whole contour.
    """
    dur = 1.0 / inv_feed                       # s per block
    stretched = False
    for rnd in range(G93_STRETCH_ROUNDS):
        t, s, q, T = _g93_law(spline, dur, Ts, machine, q0)
        r = _limit_ratio(q, Ts, vmax, amax)
        if r.max() <= G93_TOL:
            return FeedPlan(t, s, float("nan"), float("nan"), None, None), stretched
        if rnd == 0 and r.max() > G93_STRETCH_MAX:
            return None
        blk = np.clip(np.searchsorted(T, t, side="right") - 1, 0, len(dur) - 1)
        f = np.ones(len(dur))
        np.maximum.at(f, blk, r / G93_TOL)
        w = max(int(np.ceil(G93_STRETCH_SPREAD_S / max(float(np.median(dur)), 1e-12))), 1)
        f = minimum_filter1d(-f, size=2 * w + 1, mode="nearest") * -1.0        # a moving maximum
        f = convolve1d(f, np.full(2 * w + 1, 1.0 / (2 * w + 1)), mode="nearest")
        dur = dur * np.maximum(f, 1.0)
        stretched = True
    return None


# --------------------------------------------------------------------------- reference
@dataclass
class ContourRef:
    """The sampled reference of one contour, in time.

    Attributes
    ----------
    index : int
        Contour index in the program.
    t : ndarray (K,), s
    s : ndarray (K,), mm — arc length of the tool tip.
    P : ndarray (K, 3), mm — tool tip, in workpiece frame.
    O : ndarray (K, 3) — unit tool axis, in workpiece frame.
    q : ndarray (K, 5), mm and rad — joint reference by IK.
    knots_q : ndarray (M, 5), mm and rad — joints at the (deduplicated) knots.
    knot_block : ndarray (M,) — program block index of each knot (-1 for the start).
    span_speed : ndarray (M-1,), mm/s — programmed speed of each span (G93: its block's mean).
    approach_dir : ndarray (5,) — sign of each joint's motion on the approach move (−1, 0, +1;
        zeros when no move led to the start): how the axes arrive (``sim.start: approach``).
    knot_tol_mm : ndarray (M,), mm — the blending tolerance in effect at each knot
        (:func:`~cnc_ilc.reference.corners.effective_tolerance`): how far the reference may leave the program there.
    """

    index: int
    t: np.ndarray
    s: np.ndarray
    P: np.ndarray
    O: np.ndarray
    q: np.ndarray
    spline: PathSpline
    plan: FeedPlan
    knots_q: np.ndarray
    knot_block: np.ndarray
    span_speed: np.ndarray | None = None
    approach_dir: np.ndarray | None = None
    knot_tol_mm: np.ndarray | None = None

    @property
    def duration(self) -> float:
        return float(self.t[-1])


@dataclass
class Reference:
    """The reference motion of a whole program: one :class:`ContourRef` per contour."""

    contours: list[ContourRef]
    rapid_time_s: float
    warnings: list[Notice]
    unsampled_time_s: float = 0.0      # s, of contours whose samples are not kept (a streamed run)

    @property
    def cycle_time_s(self) -> float:
        return float(sum(c.duration for c in self.contours) + self.rapid_time_s + self.unsampled_time_s)

    @property
    def tip_path_length_mm(self) -> float:
        return float(sum(c.spline.length for c in self.contours))


@dataclass
class ContourKnots:
    """What a contour's reference is built from: its moving knots and their blocks.

    Attributes
    ----------
    P : ndarray (M, 3), mm — tool tips at the kept knots, workpiece frame.
    O : ndarray (M, 3) — unit tool axes there.
    fb : ndarray (M-1,) — each span's feed (mm/s) or inverse time (1/s, merged G93 blocks'
        durations added); ``ib`` (M-1,) whether it is G93.
    qj : ndarray (N, 5) — joints at every knot (before dropping); ``keep`` (M,) the kept ones.
    blocks, feed, inv : ndarray (N,) — block index, feed and G93 flag of every knot.
    code : ndarray (M,) — path control of the block arriving at each kept knot (see
        :func:`~cnc_ilc.reference.corners.effective_tolerance`).
    line0 : int — the contour's first line.
    """

    P: np.ndarray
    O: np.ndarray
    fb: np.ndarray
    ib: np.ndarray
    qj: np.ndarray
    keep: np.ndarray
    blocks: np.ndarray
    feed: np.ndarray
    inv: np.ndarray
    code: np.ndarray
    line0: int


def _contour_knots(program, k: int, machine: Machine) -> ContourKnots | None:
    """Contour k's :class:`ContourKnots`, or None if the tool tip does not move."""
    from ..errors import GcodeError

    qk, feed, inv, blocks = program.contour_knot_data(k)
    P, O, qj = program_to_pose(program, machine, qk)
    # drop knots that do not move the tool tip (a block per knot remains)
    keep = _moving_knots(P)
    for i in np.setdiff1d(np.arange(len(P)), keep):
        j = keep[np.searchsorted(keep, i) - 1]          # the kept knot it repeats
        if np.linalg.norm(O[i] - O[j]) > 1e-6:
            line = program.blocks[blocks[i]].line_no
            raise GcodeError(program.path, line, "tool reorientation without tool-tip motion "
                                                 "is not supported")
    line0 = program.blocks[program.contours[k].blocks[0]].line_no
    if len(keep) < 2:
        return None            # the feed moves do not move the tool tip
    # per-span feed: the block that ends at each kept knot (merged blocks: the last one)
    fb = feed[keep[1:] - 1]
    ib = inv[keep[1:] - 1]
    if np.any(ib):
        # inverse time of merged blocks: durations add up
        dur = np.array([np.sum(1.0 / feed[a:b]) for a, b in itertools.pairwise(keep)])
        fb = np.where(ib, 1.0 / dur, fb)
    kb = blocks[keep]
    code = program.path_tolerance_at(np.where(kb < 0, program.contours[k].blocks[0], kb))
    return ContourKnots(P[keep], O[keep], fb, ib, qj, keep, blocks, feed, inv, code, line0)


def _contour_path(program, k: int, cfg: Config, machine: Machine):
    """Contour k's knots, corner plan and path (a spline, or pieces at its corners: :mod:`~cnc_ilc.reference.corners`),
    or None if the tool tip does not move."""
    ck = _contour_knots(program, k, machine)
    if ck is None:
        return None
    if cfg.feed.corners == "spline":           # one spline through every point, corners or not
        eff = effective_tolerance(ck.P, ck.code, cfg.feed.path_tolerance)
        return ck, CornerPlan([0, len(ck.P) - 1], [], [], [], eff), PathSpline.through(
            ck.P, ck.O, program.path, ck.line0)
    ori_at = _programmed_axis(program, ck, machine)
    cp = corner_plan(ck.P, ck.O, ck.code, cfg.feed.path_tolerance, cfg.feed.path_tolerance_o,
                     program.path, ck.line0, ori_at)
    tol_o = cfg.feed.path_tolerance_o
    path = corner_path(ck.P, ck.O, cp, program.path, ck.line0, ori_at, tol_o)
    slow = _slow_blends(path, cp, ck, cfg, machine)
    if slow:
        cp = cp.stopping_at(slow)
        path = corner_path(ck.P, ck.O, cp, program.path, ck.line0, ori_at, tol_o)
    return ck, cp, path


def _programmed_axis(program, ck: ContourKnots, machine: Machine):
    """In ``tcp`` mode on a five-axis machine, ``ori_at(j, t)``: the tool axis (N, 3) a controller
    interpolates at fractions t (N,) of spans j (N,), its rotary angles linearly (LinuxCNC after
    M428); else None (the axis of ``axis`` mode follows the joints, and the spline's axis is kept)."""
    q = ck.qj[ck.keep]
    if program.coords != "tcp" or q.shape[1] < 5:
        return None
    b, c = q[:, 3], q[:, 4]

    def ori_at(j, t):
        j = np.broadcast_to(np.asarray(j, int), np.shape(t))
        return machine.tool_axis(b[j] + t * (b[j + 1] - b[j]), c[j] + t * (c[j + 1] - c[j]))
    return ori_at


#: a corner blend whose speed limit is below this share of its programmed feed stops instead: a
#: tight blend (a hairpin within 0.01 mm) is crossed so slowly that it costs more time than the stop
#: it replaces; LinuxCNC likewise falls back from a blend it cannot make to a stop
BLEND_MIN_SHARE = 0.1


def _slow_blends(path, cp, ck: ContourKnots, cfg: Config, machine: Machine) -> list[int]:
    """The corners (knot indices) of ``cp`` whose blend in ``path`` is slower than BLEND_MIN_SHARE
    of the feed of the block arriving there (G93: its mean speed)."""
    ranges = getattr(path, "fine_ranges", ())
    if not ranges:
        return []
    vmax = np.array([a.vmax for a in cfg.axes])
    amax = np.array([a.amax for a in cfg.axes])
    jmax = np.array([a.jmax for a in cfg.axes])
    corners = [c for c, st in zip(cp.breaks[1:-1], cp.stops, strict=True) if not st]
    chord = np.linalg.norm(np.diff(ck.P, axis=0), axis=1)
    speed = np.where(ck.ib, chord * ck.fb, ck.fb)           # mm/s of each span
    slow = []
    for c, (s0, s1) in zip(corners, ranges, strict=True):
        v, _ = _blend_limit(path, s0, s1, machine, ck.qj[ck.keep[c]], vmax, amax, jmax)
        if v < BLEND_MIN_SHARE * speed[c - 1]:
            slow.append(int(c))
    return slow


def _joined_plan(plans) -> FeedPlan:
    """The feed plans of sections run one after the other, each from rest to rest (a stop at each
    corner where they meet): times and arc lengths offset, the shared corner sample kept once."""
    t, s, off_t, off_s = [plans[0].t], [plans[0].s], plans[0].t[-1], plans[0].s[-1]
    for p in plans[1:]:
        t.append(p.t[1:] + off_t)
        s.append(p.s[1:] + off_s)
        off_t, off_s = off_t + p.t[-1], off_s + p.s[-1]
    warnings = [w for p in plans for w in p.warnings]
    s = np.maximum.accumulate(np.concatenate(s))      # the offsets' last bits never step back
    return FeedPlan(np.concatenate(t), s, max(p.A for p in plans), min(p.J for p in plans),
                    None, None, list(dict.fromkeys(warnings)))


def _spline_and_plan(program, k: int, cfg: Config, machine: Machine):
    """Contour k's path and feed plan, with what the reference is sampled from:
    (path, plan, qj, keep, blocks, feed, inv), or None if the tool tip does not move.

    A contour that stops at corners (:mod:`~cnc_ilc.reference.corners`) is planned section by section, from
    rest to rest; one that blends them is planned as one."""
    cpath = _contour_path(program, k, cfg, machine)
    if cpath is None:
        return None
    ck, cp, path = cpath
    secs = cp.sections
    if len(secs) == 1:
        plan = plan_feed(path, ck.fb, ck.ib, cfg, machine, ck.qj[0])
    else:
        plan = _joined_plan([plan_feed(pc, ck.fb[a:b], ck.ib[a:b], cfg, machine, ck.qj[ck.keep[a]])
                             for pc, (a, b) in zip(path.pieces, secs, strict=True)])
    plan.warnings = [w.prefixed(f"contour at line {ck.line0}: ") for w in plan.warnings]
    return path, plan, ck.qj, ck.keep, ck.blocks, ck.feed, ck.inv, cp.knot_tol_mm


def g93_peak_ratio(program, k: int, cfg: Config, machine: Machine) -> float:
    """How far contour k's programmed G93 law, as written, asks an axis beyond its limits: the largest
    over its samples and axes of |v|/vmax and sqrt(|a|/amax) (0 for a contour with a G94 block, or
    whose tool tip does not move). Above :data:`G93_TOL` the planner stretches its blocks."""
    cpath = _contour_path(program, k, cfg, machine)
    if cpath is None or not np.all(cpath[0].ib):
        return 0.0
    ck, _cp, path = cpath
    _t, _s, q, _T = _g93_law(path, 1.0 / ck.fb, cfg.feed.servo_period, machine, ck.qj[0])
    vmax = np.array([a.vmax for a in cfg.axes])
    amax = np.array([a.amax for a in cfg.axes])
    return float(_limit_ratio(q, cfg.feed.servo_period, vmax, amax).max())


def contour_reference(program, k: int, cfg: Config, machine: Machine) -> ContourRef | None:
    """Spline, feed plan and sampled reference of contour k (None if the tool tip does not move)."""
    sp = _spline_and_plan(program, k, cfg, machine)
    if sp is None:
        return None
    spline, plan, qj, keep, blocks, feed, inv, knot_tol = sp
    Ps, Os = spline.at(plan.s)
    q = machine.ik(Ps, Os, q_prev=qj[0])
    fk, ik = feed[keep[1:] - 1], inv[keep[1:] - 1]
    speed = np.where(ik, np.diff(spline.s_knots) * fk, fk)
    return ContourRef(k, plan.t, plan.s, Ps, Os, q, spline, plan, qj[keep], blocks[keep], speed,
                      _approach_dir(program, k, machine, qj[0]), knot_tol)


def _approach_dir(program, k: int, machine: Machine, q0: np.ndarray) -> np.ndarray:
    """Signs (5,) of the joints' motion on contour k's approach move, ending at its start q0."""
    src = program.contour_approach(k)
    if src is None:
        return np.zeros(len(q0))
    _, _, qa = program_to_pose(program, machine, np.asarray(src, float)[None, :])
    d = q0 - qa[0]
    return np.where(np.abs(d) > 1e-9, np.sign(d), 0.0)


def _moving_knots(P: np.ndarray) -> np.ndarray:
    """Indices of the knots P (M, 3) mm that move the tool tip more than 0.1 nm from the last kept one."""
    d = np.sqrt(np.sum(np.diff(P, axis=0) ** 2, axis=1))
    if np.all(d > 2e-7):                  # the usual case (with a margin over the loop's rounding)
        return np.arange(len(P))
    keep = [0]
    for i in range(1, len(P)):
        if np.linalg.norm(P[i] - P[keep[-1]]) > 1e-7:
            keep.append(i)
    return np.array(keep)


def programmed_time(program, k: int, machine: Machine) -> float:
    """Contour k's time at its programmed feeds (tool-tip length / feed, or 1/F in G93), s."""
    qk, feed, inv = program.contour_knots(k)
    P = program_to_pose(program, machine, qk)[0]
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    return float(np.sum(np.where(inv, 1.0 / feed, seg / np.where(inv, 1.0, feed))))


def build_reference(program, cfg: Config, machine: Machine, check: bool = True) -> Reference:
    """The reference motion of every contour of a program, and the rapid time.

    Rapids are timed as a per-axis move at the configured rapid feed (limited
    by each axis's velocity), and are not simulated.

    With ``check`` (everything but ``inspect``), a program whose blocks or sampled
    path leave an axis's travel is refused first (:mod:`cnc_ilc.machine.limits`), before any
    contour is sampled.

    Raises
    ------
    LimitError
        Naming the first block that leaves the travel.
    """
    from ..machine.limits import check_reference_travel, check_travel

    if check:
        check_travel(program, cfg, machine)
    refs = []
    warnings: list[Notice] = []
    for k in range(len(program.contours)):
        r = contour_reference(program, k, cfg, machine)
        if r is not None and check:
            check_reference_travel(program, r, cfg)
        if r is None:
            warnings.append(skipped(program.blocks[program.contours[k].blocks[0]].line_no))
        else:
            refs.append(r)
    for r in refs:
        warnings.extend(r.plan.warnings)
    return Reference(refs, rapid_time(program, cfg), warnings)


def rapid_time(program, cfg: Config) -> float:
    """Time of a program's rapids and dwells, s: each rapid a per-axis move at the rapid feed,
    limited by each axis's velocity (rapids are timed, not simulated; a G28/G30 is timed through its
    intermediate point), each G04 its P seconds."""
    _idx, kind, tgt = program.motion_arrays()
    if len(kind) == 0:
        return program.dwell_s
    vmax = np.array([a.vmax for a in cfg.axes])
    d = np.abs(np.diff(np.vstack([np.zeros(len(cfg.axes)), tgt]), axis=0))[kind == 1]
    t = np.maximum(np.max(d / vmax, axis=1), row_norm(d[:, :3]) / cfg.feed.rapid_feed)
    return float(sum(t.tolist())) + program.dwell_s      # summed in block order, as a running total
