"""Learning laws and the compensated programs they write.

sILC ([L] §III.E, in the spatial domain). At each arc length s of the
*original* desired path the reference moves against the measured
contour-error vector, with the contractive sign of seed-notes §2:

    x_r,i+1(s) = x_r,i(s) − α · e_i(s),     e_i = ε_i + λ ∇ε_i           ([L] eq 19–20)

ε_i(s) = x_c(s) − x_d(s) is the error vector of run i measured against the
original path: foot point minus desired point for the tool tip, and the
difference of the unit axes for the orientation (the reference axis is
renormalised after the step). λ (``ilc.d_gain_mm``) is the optional
derivative term of e_v = ε̇ + Lε divided by L, with ε̇ = v ∇ε, so λ = v/L;
λ = 0 is the P-type law used in every experiment of [L]. The update can be
low-passed along s by a zero-phase Butterworth filter (``q_filter_cutoff_mm``,
the Q-filter) and saturated per iteration (``step_clamp_*``).

Tracking-error ILC, the baseline of [L], per axis and in time:

    q_r,i+1(t_k) = q_r,i(t_k) + α (q_d(t_k) − q_a,i(t_k))

A G-code file carries geometry, not time; this correction only survives the
trip through G-code if the time base is kept, so tracking-ILC programs are
written as G93 inverse-time blocks, one every ``TRACKING_KNOT_STEP`` servo
periods, each lasting exactly that long.

The total correction (``total_clamp_*``) is a safety limit, not a saturation:
a program that would need more is not written (:class:`LimitError`).
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass

import numba
import numpy as np
from scipy.ndimage import maximum_filter1d, uniform_filter1d

from ..config import Config
from ..contour.estimate import estimate
from ..errors import LimitError
from ..gcode import ContourText, Program
from ..machine.kinematics import Machine, pose_to_program, program_to_pose
from ..machine.limits import beyond_text
from ..reference.feed import ContourRef
from ..rows import row_angle
from ..units import DEG, display_unit, is_rotary

#: tracking-ILC programs: one G93 block per this many servo periods
TRACKING_KNOT_STEP = 4
#: first-order rounding bounds are widened by this factor for the terms they leave out
ROUNDING_SAFETY = 1.1
#: knots closer than this (mm of tool-tip chord) are merged: with coordinates
#: rounded to 0.1 µm, closer knots make the spline's curvature noisy
MIN_CHORD_MM = 0.02


def _spaced(P: np.ndarray, idx: np.ndarray, min_chord: float = MIN_CHORD_MM) -> np.ndarray:
    """Subset of knot indices idx whose tool tips P are at least min_chord apart (last kept)."""
    return _spaced_kernel(np.ascontiguousarray(P, dtype=float), np.asarray(idx, dtype=np.int64), float(min_chord))


@numba.njit(cache=True)
def _spaced_kernel(P, idx, min_chord):  # pragma: no cover - compiled
    """:func:`_spaced`, compiled: a greedy walk (each knot against the last one kept), which in
    Python was a tenth of a learning pass."""
    keep = np.empty(len(idx), np.int64)
    keep[0] = idx[0]
    n = 1
    for t in range(1, len(idx) - 1):
        if _dist(P, idx[t], keep[n - 1]) >= min_chord:
            keep[n] = idx[t]
            n += 1
    last = idx[-1]
    if n > 1 and _dist(P, last, keep[n - 1]) < min_chord:
        keep[n - 1] = last
    elif last != keep[n - 1]:
        keep[n] = last
        n += 1
    return keep[:n].copy()


@numba.njit(cache=True, inline="always")
def _dist(P, i, j):  # pragma: no cover - compiled
    acc = 0.0
    for e in range(P.shape[1]):
        d = P[i, e] - P[j, e]
        acc += d * d
    return np.sqrt(acc)


@dataclass
class ContourState:
    """The learned reference of one contour, on the original desired samples.

    P : ndarray (K, 3), mm — reference tool tip, workpiece frame (sILC).
    O : ndarray (K, 3) — unit reference tool axis (sILC).
    q : ndarray (K, 5), mm and rad — reference joints at the original times (tracking ILC).
    knots : ndarray (M,), optional — program K's knots as fractional indices of the original's
        samples (:func:`knots_on`): where program K+1 puts its own under ``ilc.knots: kept``.
    """

    P: np.ndarray
    O: np.ndarray
    q: np.ndarray
    knots: np.ndarray | None = None


def knots_on(o, c, seg: np.ndarray, r: np.ndarray) -> np.ndarray | None:
    """Program K's knots as fractional indices (M,) of the original's samples, increasing.

    ``o``, ``c``: the original's and program K's :class:`~cnc_ilc.reference.feed.ContourRef`;
    ``seg``, ``r``: for each original sample, the foot of its nearest point on program K's sampled
    path (:class:`~cnc_ilc.contour.estimate.ContourErrors`). A knot of program K at arc length s
    of its own path is at the original sample whose foot is there. None when program K is the
    original (its blocks are the part's, not knots a law placed).
    """
    if c is o or (len(c.knots_q) == len(o.knots_q) and np.array_equal(c.knots_q, o.knots_q)):
        return None
    i = np.clip(seg, 0, len(c.s) - 2)
    foot = np.maximum.accumulate(c.s[i] + r * (c.s[i + 1] - c.s[i]))   # arc length on c, mm
    x = np.interp(c.spline.s_knots, foot, np.arange(len(foot), dtype=float))
    return np.unique(x)


def _zero_phase(x: np.ndarray, wn: float) -> np.ndarray:
    """x (K, d), uniformly sampled, through a 2nd-order Butterworth low-pass forwards and
    backwards; ``wn`` the cutoff as a fraction of Nyquist (at most 0.99)."""
    from scipy.signal import filtfilt

    b, a = _butter2(min(wn, 0.99))
    return filtfilt(b, a, x, axis=0, padlen=min(3 * max(len(a), len(b)), len(x) - 1))


@functools.lru_cache(maxsize=64)
def _butter2(wn: float) -> tuple[np.ndarray, np.ndarray]:
    """scipy's 2nd-order Butterworth low-pass (b, a) at ``wn``, designed once per cutoff: a contour
    of a long program has the saddle's sample spacing, and designing it for every contour and
    coordinate was a twentieth of a learning pass."""
    from scipy.signal import butter

    b, a = butter(2, wn)
    b.flags.writeable = a.flags.writeable = False      # shared: nobody may change them
    return b, a


def _lowpass(x: np.ndarray, s: np.ndarray, cutoff_mm: float) -> np.ndarray:
    """Zero-phase low-pass of x (K, d) along arc length s (K,), cutoff wavelength in mm."""
    ds = float(np.median(np.diff(s))) if len(s) > 1 else 0.0
    if cutoff_mm <= 0 or ds <= 0 or len(s) < 16:
        return x
    n = int(np.ceil(s[-1] / ds)) + 1
    su = np.linspace(s[0], s[-1], n)
    xu = np.column_stack([np.interp(su, s, x[:, j]) for j in range(x.shape[1])])
    yu = _zero_phase(xu, 2.0 * ds / cutoff_mm)      # Nyquist = 1/(2 ds) cycles per mm
    return np.column_stack([np.interp(s, su, yu[:, j]) for j in range(x.shape[1])])


def _lowpass_time(x: np.ndarray, Ts: float, cutoff_hz: float) -> np.ndarray:
    """Zero-phase low-pass of x (K, d) sampled at the servo period Ts (s), cutoff in Hz."""
    if cutoff_hz <= 0 or len(x) < 16:
        return x
    return _zero_phase(x, 2.0 * Ts * cutoff_hz)


def _clamp_rows(v: np.ndarray, limit: float) -> np.ndarray:
    n = np.linalg.norm(v, axis=1)
    scale = np.where(n > limit, limit / np.maximum(n, 1e-300), 1.0)
    return v * scale[:, None]


def silc_update(state: ContourState, run_c, cfg: Config, alpha: float) -> ContourState:
    """One sILC step for one contour; see the module docstring ([L] eq 19–20)."""
    K = run_c.n_des
    ep, eo = run_c.err.vectors(run_c.Pd, run_c.Od)
    ep, eo = ep[:K], eo[:K]
    s = run_c.s[:K]
    il = cfg.ilc
    if il.d_gain_mm > 0:      # e = ε + λ ∇ε, ∇ = d/ds ([L] eq 16)
        ds = np.gradient(s)
        ok = ds > 1e-9
        grad_p = np.zeros_like(ep)
        grad_o = np.zeros_like(eo)
        grad_p[ok] = (np.gradient(ep, axis=0)[ok] / ds[ok, None])
        grad_o[ok] = (np.gradient(eo, axis=0)[ok] / ds[ok, None])
        ep = ep + il.d_gain_mm * grad_p
        eo = eo + il.d_gain_mm * grad_o
    dP = -alpha * ep
    dO = -alpha * eo
    if il.q_cutoff_mm > 0:
        dP = _lowpass(dP, s, il.q_cutoff_mm)
        dO = _lowpass(dO, s, il.q_cutoff_mm)
    if il.q_cutoff_hz > 0:      # and in time, at the servo rate (docs "Noise")
        dP = _lowpass_time(dP, cfg.feed.servo_period, il.q_cutoff_hz)
        dO = _lowpass_time(dO, cfg.feed.servo_period, il.q_cutoff_hz)
    dP = _clamp_rows(dP, il.step_clamp_um * 1e-3)
    dO = _clamp_rows(dO, il.step_clamp_o_rad)
    P = state.P + dP
    O = state.O + dO
    O /= np.linalg.norm(O, axis=1)[:, None]
    return ContourState(P, O, state.q, state.knots)


def tracking_update(state: ContourState, run_c, alpha: float, cutoff_hz: float = 0.0,
                    Ts: float = 0.0) -> ContourState:
    """One tracking-ILC step: q_r ← q_r + Q(α (q_d − q_a)) at the original sample times.

    Q: a zero-phase low-pass of ``cutoff_hz`` in time at the servo period ``Ts`` (``ilc.q_filter_cutoff_hz``;
    0: none, [L]'s law).
    """
    K = len(state.q)
    qd = run_c.ref.q                        # original desired joints
    qa = run_c.q_act[:K]
    if len(qa) < K:
        qa = np.vstack([qa, np.repeat(qa[-1:], K - len(qa), axis=0)])
    dq = alpha * (qd - qa)
    if cutoff_hz > 0:
        dq = _lowpass_time(dq, Ts, cutoff_hz)
    return ContourState(state.P, state.O, state.q + dq, state.knots)


# --------------------------------------------------------------------------- knots
#: knots are placed for a chord deviation of this fraction of the tolerance; the rest is for what the
#: density's smoothing does not see (a span still beyond the tolerance is split). On the saddle's
#: sILC programs 1–4: 0.5 wrote 3463–4413 blocks, 0.7 writes 2961–4248 (the greedy reduction this
#: replaced: 2595 and 2873 for programs 1 and 2)
KNOT_MARGIN = 0.7
#: samples over which the second differences are averaged, and the density's moving maximum taken
KNOT_SMOOTH = 7
#: samples per window of the knot placement (see place_knots)
KNOT_WINDOW = 64
#: rounds of splitting a span whose samples still leave the tolerance (rare: see place_knots)
KNOT_SPLIT_ROUNDS = 4


def knot_density(P: np.ndarray, O: np.ndarray, tol_mm: float, tol_rad: float, max_span: int) -> np.ndarray:
    """Knots per sample interval (K-1,) for a polyline through samples P (K, 3) mm, O (K, 3) to stay
    within ``KNOT_MARGIN`` × tol of them.

    A span of m samples on a path whose second difference per sample is d deviates from its chord by
    d·m²/8, so the span may be m = sqrt(8·margin·tol/d) samples long: the density is 1/m, the larger
    of the tool-tip and tool-axis terms, at least 1/``max_span``. The second differences are averaged
    over :data:`KNOT_SMOOTH` samples first (as vectors: a sample's jitter of a tenth of an encoder
    count cancels, a bend does not), and the density is the moving maximum over as many.
    """
    K = len(P)
    if K < 3:
        return np.ones(max(K - 1, 0))
    if tol_mm <= 0 or tol_rad <= 0:
        return np.ones(K - 1)                      # no tolerance: every sample is a knot
    n = np.full(K, 1.0 / max_span)
    for X, tol in ((P, tol_mm), (O, tol_rad)):
        d2 = np.zeros((K, 3))
        d2[1:-1] = X[2:] - 2.0 * X[1:-1] + X[:-2]
        d2[0], d2[-1] = d2[1], d2[-2]
        d2 = np.sqrt(np.sum(uniform_filter1d(d2, KNOT_SMOOTH, axis=0, mode="nearest") ** 2, axis=1))
        n = np.maximum(n, np.sqrt(d2 / (8.0 * KNOT_MARGIN * tol)))
    n = np.minimum(maximum_filter1d(n, size=KNOT_SMOOTH, mode="nearest"), 1.0)
    return 0.5 * (n[1:] + n[:-1])


def _knots_in_windows(dens: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Knots (fractional sample indices) from a density per sample interval (K-1,): each window
    [ends[w], ends[w+1]] cut into a whole number of equal parts of its knot measure, so that a knot
    moves with the density of its own window alone, not with the sum over the path."""
    K = len(dens) + 1
    N = np.concatenate([[0.0], np.cumsum(dens)])       # strictly increasing: dens ≥ 1/max_span
    a, b = ends[:-1], ends[1:]
    width = N[b] - N[a]
    n = np.maximum(np.ceil(width - 1e-9).astype(np.int64), 1)      # parts per window
    w = np.repeat(np.arange(len(n)), n)
    j = np.arange(len(w)) - np.repeat(np.cumsum(n) - n, n) + 1      # 1 … n within each window
    x = np.interp(N[a][w] + width[w] * j / n[w], N, np.arange(K, dtype=float))
    return np.unique(np.concatenate([[0.0], x, [K - 1.0]]))


def place_knots(P: np.ndarray, O: np.ndarray, tol_mm: float, tol_rad: float, max_span: int,
                like: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Knots (fractional sample indices, increasing, from 0 to K-1) such that the polyline through the
    samples P (K, 3) mm, O (K, 3) interpolated there stays within tol of every sample.

    The knots follow a density (:func:`knot_density`) in windows of :data:`KNOT_WINDOW` samples, each
    cut into a whole number of equal parts (:func:`_knots_in_windows`), so they move continuously
    with the samples: a last-bit change of the path moves them by a last bit, where the greedy
    reduction this replaces (each span as long as the tolerance allows, from the end of the last)
    could answer a last-bit change with another knot, and every knot after it shifted (issue 20:
    168 of 2 580 lines of the saddle's program 1 changed under a 1e-9 mm perturbation).

    ``like``: other samples (P, O) whose density is taken where it is the larger (the learning laws
    pass the original's desired path, smooth and the same in every iteration, so that a learned path
    whose correction is flat keeps the knots its geometry needs). A span whose samples still leave
    the tolerance is split at its middle, at most :data:`KNOT_SPLIT_ROUNDS` times.
    """
    K = len(P)
    if K < 2:
        return np.zeros(K)
    dens = knot_density(P, O, tol_mm, tol_rad, max_span)
    if like is not None:
        dens = np.maximum(dens, knot_density(*like, tol_mm, tol_rad, max_span))
    ends = np.unique(np.concatenate([np.arange(0, K - 1, KNOT_WINDOW), [K - 1]]))
    return split_spans(P, O, _knots_in_windows(dens, ends), tol_mm, tol_rad)


def split_spans(P: np.ndarray, O: np.ndarray, x: np.ndarray, tol_mm: float, tol_rad: float) -> np.ndarray:
    """The knots x (fractional sample indices of P (K, 3) mm, O (K, 3)) with every span whose samples
    leave the tolerance split at its middle, at most :data:`KNOT_SPLIT_ROUNDS` times."""
    if tol_mm <= 0 or tol_rad <= 0:
        return x
    for _ in range(KNOT_SPLIT_ROUNDS):
        dp, do = _span_deviation(P, O, x)
        bad = (dp > tol_mm) | (do > tol_rad)
        if not bad.any():
            break
        x = np.sort(np.concatenate([x, 0.5 * (x[:-1][bad] + x[1:][bad])]))
    return x


def at_fraction(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Rows of A (K, d) linearly interpolated at fractional indices x (M,)."""
    return _at(A, *_fractions(x, len(A)))


def _fractions(x: np.ndarray, K: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What :func:`at_fraction` needs of fractional indices x (M,) into K rows: the row below
    each (M,), and its weights (M, 1) on that row and the next; for several arrays at once."""
    i = np.clip(np.floor(x).astype(np.int64), 0, K - 2)
    f = (x - i)[:, None]
    return i, 1.0 - f, f


def _at(A: np.ndarray, i: np.ndarray, g: np.ndarray, f: np.ndarray) -> np.ndarray:
    return A[i] * g + A[i + 1] * f


def _span_deviation(P, O, x) -> tuple[np.ndarray, np.ndarray]:
    """Per span between knots x (M,): the largest distance (mm) of a sample inside it from the chord,
    and the largest angle (rad) of its tool axis from the interpolated one."""
    w = _fractions(x, len(P))
    return _span_dev(P, O, x, _at(P, *w), _at(O, *w))


@numba.njit(cache=True)
def _span_dev(P, O, x, Pk, Ok):  # pragma: no cover - compiled
    M = len(x)
    dp = np.zeros(M - 1)
    do = np.zeros(M - 1)
    for k in range(M - 1):
        ux = Pk[k + 1, 0] - Pk[k, 0]
        uy = Pk[k + 1, 1] - Pk[k, 1]
        uz = Pk[k + 1, 2] - Pk[k, 2]
        L2 = ux * ux + uy * uy + uz * uz
        for m in range(int(np.floor(x[k])) + 1, int(np.ceil(x[k + 1]))):
            wx = P[m, 0] - Pk[k, 0]
            wy = P[m, 1] - Pk[k, 1]
            wz = P[m, 2] - Pk[k, 2]
            t = (wx * ux + wy * uy + wz * uz) / L2 if L2 > 0 else 0.0
            t = min(max(t, 0.0), 1.0)
            dx = wx - t * ux
            dy = wy - t * uy
            dz = wz - t * uz
            dp[k] = max(dp[k], np.sqrt(dx * dx + dy * dy + dz * dz))
            ox = Ok[k, 0] + t * (Ok[k + 1, 0] - Ok[k, 0])
            oy = Ok[k, 1] + t * (Ok[k + 1, 1] - Ok[k, 1])
            oz = Ok[k, 2] + t * (Ok[k + 1, 2] - Ok[k, 2])
            on = np.sqrt(ox * ox + oy * oy + oz * oz)
            cx = (oy * O[m, 2] - oz * O[m, 1]) / on
            cy = (oz * O[m, 0] - ox * O[m, 2]) / on
            cz = (ox * O[m, 1] - oy * O[m, 0]) / on
            do[k] = max(do[k], np.sqrt(cx * cx + cy * cy + cz * cz))
    return dp, do


def _block_line(program: Program, ref: ContourRef, s: float) -> int:
    """Source line of the original block that contains arc length s of contour ``ref``."""
    b = int(ref.spline.block_of(np.array([s]))[0])
    blk = ref.knot_block[min(b + 1, len(ref.knot_block) - 1)]
    return program.blocks[blk].line_no


def _check_correction(program, ref: ContourRef, P, O, cfg: Config, what: str):
    """Refuse a learned reference whose correction from the original exceeds ilc.total_clamp_*."""
    dP = np.linalg.norm(P - ref.P, axis=1) * 1e3
    dO = row_angle(O, ref.O)
    _refuse_beyond(program, ref, dP, dO, cfg, what)


def _check_path_distance(program, ref: ContourRef, P, O, cfg: Config, what: str):
    """Refuse a G94 program whose path strays from the original's by more than ilc.total_clamp_*.

    ``P``, ``O`` (K, 3): the program's tool tips (mm) and axes at its samples. A program that the
    controller re-times carries no time base, so its correction is how far its path is from the
    original path (each sample's nearest point on it, [L] §II), not where it is at a given time:
    on the butterfly, ``tracking-g94``'s program 4 is 50 µm from the original path, but its learned
    reference was 532 µm from the original's point at the same time (and program 3, read back at the
    original times, 1016 µm): a time shift along the path that the G94 text does not hold.
    """
    err = estimate(P, O, ref.P, ref.O)
    _refuse_beyond(program, ref, err.eps_p * 1e3, err.eps_o, cfg, what)


def _beyond_clamp(dP, dO, cfg: Config):
    """The first correction beyond ``ilc.total_clamp_*`` (tip µm, then axis rad, per sample or knot):
    (index, "a <name> correction of <value> <unit>, beyond ilc.<key> = <limit> <unit>", excess),
    or None."""
    il = cfg.ilc
    for d, limit, key, name, unit, fmt in (
            (dP, il.total_clamp_um, "total_clamp_um", "tool-tip", "µm", ".3f"),
            (dO, il.total_clamp_o_rad, "total_clamp_o_rad", "tool-axis", "rad", ".3e")):
        k = int(np.argmax(d))
        if d[k] > limit:
            return k, (f"a {name} correction of {d[k]:{fmt}} {unit}, beyond ilc.{key} = {limit:g} "
                       f"{unit}"), float(d[k] - limit)
    return None


def _refuse_beyond(program, ref: ContourRef, dP, dO, cfg: Config, what: str):
    """Raise LimitError where a correction (tip µm, axis rad, per original sample) exceeds the clamp."""
    hit = _beyond_clamp(dP, dO, cfg)
    if hit is not None:
        k, text, excess = hit
        raise LimitError(f"{program.path}:{_block_line(program, ref, ref.s[k])}: {what} needs {text}; "
                         f"nothing written", excess=excess)


def check_written_corrections(written: Program, texts, cfg: Config, machine: Machine) -> None:
    """Refuse a learned program whose words, as written, correct a knot by more than
    ``ilc.total_clamp_*`` (the clamp with the words' rounding included).

    ``written``: the program read back from its text, so each knot is exactly what a controller
    reads; ``texts``: {contour index: :class:`~cnc_ilc.gcode.ContourText`} it was written from,
    whose ``target_tip``/``target_axis`` are the original poses its knots correct. The correction of a
    knot is the distance (µm) of its tool tip from that pose and the angle (rad) of its tool axis.
    The laws check their corrections before rounding at every sample (:func:`_check_correction`);
    rounding to ``decimals`` moves a knot by up to half a count per word, which this check includes.

    Raises
    ------
    LimitError
        Naming the written block, the correction and the clamp; ``excess`` by how much.
    """
    for i in texts:
        t = texts[i]
        if t.target_tip is None:
            continue
        qk, _, _, blocks = written.contour_knot_data(i)
        m = len(t.target_tip)
        P, O, _ = program_to_pose(written, machine, qk[-m:])
        dP = np.linalg.norm(P - t.target_tip, axis=1) * 1e3
        dO = row_angle(O, t.target_axis)
        hit = _beyond_clamp(dP, dO, cfg)
        if hit is not None:
            k, text, excess = hit
            line = written.blocks[int(blocks[-m:][k])].line_no
            raise LimitError(f"{written.path}:{line}: as written (its words rounded to {cfg.decimals} decimals) "
                             f"this knot needs {text} from the original; nothing written", excess=excess)


def _check_travel(program, ref: ContourRef, q: np.ndarray, s: np.ndarray, cfg: Config, what: str):
    q = q + cfg.joint_offset(program.contour_tool(ref.index))       # the machine's joints
    for j, ax in enumerate(cfg.axes):
        lo, hi = ax.travel
        bad = np.nonzero((q[:, j] < lo - 1e-12) | (q[:, j] > hi + 1e-12))[0]
        if len(bad):
            k = int(bad[0])
            u, sc = display_unit(ax.name)
            raise LimitError(
                f"{program.path}:{_block_line(program, ref, s[k])}: {what} would move axis "
                f"{ax.name} to {beyond_text(q[k, j] * sc, lo * sc, hi * sc)} {u}, beyond its travel "
                f"[{lo * sc:g}, {hi * sc:g}] {u}; nothing written",
                excess=float(max(lo - q[bad, j].min(), q[bad, j].max() - hi)))


def silc_contour_text(program: Program, ref: ContourRef, st: ContourState, cfg: Config,
                      machine: Machine, what: str, min_chord: float = MIN_CHORD_MM) -> ContourText:
    """The G01 blocks that carry a learned sILC reference for one contour (G94 feeds).

    Knots are the learned samples reduced to ``ilc.reduce_tol_um`` /
    ``ilc.reduce_tol_o_rad``, at least ``min_chord`` mm apart; each block keeps the feed of the
    original block it falls in (a G93 original block gives its mean speed).
    """
    _check_correction(program, ref, st.P, st.O, cfg, what)
    kn = _learned_knots(ref, st, cfg, min_chord)
    # the knots after the start (the start stays where the rapid put it, unless ilc.start learns it)
    Pk, Ok, sk, tP, tO = kn.P[1:], kn.O[1:], kn.s[1:], kn.target_tip[1:], kn.target_axis[1:]
    Ok = Ok / np.linalg.norm(Ok, axis=1)[:, None]
    q = machine.ik(Pk, Ok, q_prev=ref.knots_q[0])
    tO = tO / np.linalg.norm(tO, axis=1)[:, None]
    q = _pulled_in(program, machine, q, Pk, Ok, tP, tO, cfg)
    _check_travel(program, ref, q, sk, cfg, what)
    qprog = pose_to_program(program, machine, q)
    start_q = None
    if cfg.ilc.start == "learned":          # the start moved by its learned correction (ilc.start)
        O0 = kn.O[:1] / np.linalg.norm(kn.O[:1], axis=1)[:, None]
        start_q = pose_to_program(program, machine, machine.ik(kn.P[:1], O0, q_prev=ref.knots_q[0]))[0]
    # feed of the original block each new block ends in
    return ContourText(qprog, _original_speed(ref, sk), False, tP, tO, start_q)


def piece_ranges(ref: ContourRef) -> list[tuple[int, int]]:
    """The sample ranges [i0, i1] (both included) of a reference's pieces: one for a contour that
    does not stop, one per piece between the corners where it stops (:mod:`~cnc_ilc.reference.corners`)."""
    K = len(ref.s)
    off = getattr(ref.spline, "s_off", None)
    if off is None or len(off) <= 2:
        return [(0, K - 1)]
    at = [0] + [int(np.argmin(np.abs(ref.s - c))) for c in off[1:-1]] + [K - 1]
    return list(itertools.pairwise(at))


@dataclass
class LearnedKnots:
    """The knots of a learned contour: tips P (M, 3) mm and axes O (M, 3), workpiece frame, the
    original's arc length s (M,) mm at each, and the original poses they correct (target_tip,
    target_axis)."""

    P: np.ndarray
    O: np.ndarray
    s: np.ndarray
    target_tip: np.ndarray
    target_axis: np.ndarray
    x: np.ndarray           # (M,): each knot's fractional index of the original's samples


def _blend_marks(ref: ContourRef) -> list[tuple[int, int, int, np.ndarray]]:
    """Per corner blend of the reference's path: the samples where it starts, ends and is at its
    middle, the programmed corner (3,) mm it rounds, and the arc length (mm) where it starts."""
    out = []
    for s0, s1, c in getattr(ref.spline, "corners", ()):
        b0 = int(np.clip(np.searchsorted(ref.s, s0), 0, len(ref.s) - 1))
        b1 = int(np.clip(np.searchsorted(ref.s, s1, side="right") - 1, b0, len(ref.s) - 1))
        out.append((b0, b1, int(np.argmin(np.abs(ref.s - 0.5 * (s0 + s1)))), np.asarray(c, float), float(s0)))
    return out


def _run_knots(ref, st, cfg, a: int, b: int, min_chord: float):
    """Rows (P, O, s, tP, tO, x) of the knots of the learned samples a..b: placed by
    :func:`place_knots`, or under ``ilc.knots: kept`` program K's knots there (``st.knots``),
    split where the learned path now leaves the tolerance."""
    tol_mm, tol_rad = cfg.ilc.reduce_tol_um * 1e-3, cfg.ilc.reduce_tol_o_rad
    if cfg.ilc.knots == "kept" and st.knots is not None:
        inner = st.knots[(st.knots > a + KEPT_EPS) & (st.knots < b - KEPT_EPS)] - a
        x = a + split_spans(st.P[a:b + 1], st.O[a:b + 1], np.concatenate([[0.0], inner, [b - a]]),
                            KEPT_SLACK * tol_mm, KEPT_SLACK * tol_rad)
    else:
        x = a + place_knots(st.P[a:b + 1], st.O[a:b + 1], tol_mm, tol_rad, 400,
                            like=(ref.P[a:b + 1], ref.O[a:b + 1]))
    x = x[_spaced(at_fraction(st.P, x), np.arange(len(x)), min_chord)]
    w = _fractions(x, len(st.P))
    r = w if len(ref.P) == len(st.P) else _fractions(x, len(ref.P))   # st's samples are ref's, as a rule
    return [_at(st.P, *w), _at(st.O, *w), _at(ref.s[:, None], *r)[:, 0], _at(ref.P, *r), _at(ref.O, *r), x]


#: a kept knot this close (samples) to the end of a run of knots is that end
KEPT_EPS = 1e-6
#: under ``ilc.knots: kept`` a span is split only where the learned path leaves it by this many
#: times the tolerance: placed within it, a kept span may drift to twice it before the program's
#: blocks change (hysteresis: every split re-times the controller's run). Predicted LinuxCNC, bc5,
#: saddle, sILC, 3 learned runs, noise off, ε_o RMS fall: split at 1 x 79.8 %, 2 x 80.5 %, never
#: 80.5 % (knots placed anew: 78.6 %); docs "Knots kept"
KEPT_SLACK = 2.0


#: a learned program keeps its knots this many blend reaches from a blended corner, so that the
#: controller blends the corner again as it blended the original's (a blend reaches at most half of
#: either line)
CORNER_CLEARANCE = 2.2


#: a learned program keeps its knots this far (mm) from a corner where the original stops: its
#: chords there then stay long enough (CORNER_BREAK_MIN_MM) for the corner to stop the learned
#: program too (model-silc's knots, 0.5 µm apart where the reference creeps into a stop, hid it)
STOP_CLEARANCE_MM = 0.01


def _learned_knots(ref: ContourRef, st: ContourState, cfg: Config, min_chord: float) -> LearnedKnots:
    """The knots of a learned contour, piece by piece between the corners where the original stops
    (:func:`piece_ranges`), which stay knots so that the learned program stops there too.

    A corner the original blends is written as its programmed corner moved by the mean of the
    corrections where the blend meets its lines, with no knot within :data:`CORNER_CLEARANCE` reaches of it: the learned
    program then has the corner the controller blends again, with the same tolerance, as it did the
    original's (a program cannot command a blend's shape, only the corner it rounds)."""
    blends = _blend_marks(ref)
    cols, fixed = [], []            # per part, its knots' six columns; per knot, its clearance
    for i0, i1 in piece_ranges(ref):
        start, parts = i0, []
        for b0, b1, m, c, s0 in (b for b in blends if i0 < b[2] < i1):
            if b0 > start:                  # blends of the corners of a short move may overlap
                parts.append(("run", start, b0))
            parts.append(("corner", b0, b1, m, c, s0))
            start = max(start, b1)
        parts.append(("run", min(start, i1 - 1), i1))
        for part in parts:
            if part[0] == "run":
                new = _run_knots(ref, st, cfg, part[1], part[2], min_chord)
                fx = [False] * len(new[0])
                # a stop's corner is kept, clear of knots (the contour's own ends: no clearance)
                stop = STOP_CLEARANCE_MM / CORNER_CLEARANCE
                if part[1] == i0:
                    fx[0] = stop if i0 > 0 else 0.0
                if part[2] == i1:
                    fx[-1] = stop if i1 < len(ref.s) - 1 else 0.0
            else:
                _, b0, b1, m, c, s0 = part
                # moved as the lines either side are, by the mean of the corrections where the blend
                # meets them (the blend's own shape cannot be commanded: a corner moved by the
                # correction inside it winds up where that error does not go); its arc length the
                # blend's start (the corner ends the block that arrives there)
                corr = 0.5 * (st.P[b0] - ref.P[b0] + st.P[b1] - ref.P[b1])
                corr_o = 0.5 * (st.O[b0] - ref.O[b0] + st.O[b1] - ref.O[b1])
                new = [np.array([c + corr]), np.array([ref.O[m] + corr_o]), np.array([float(s0)]),
                       np.array([c]), np.array([ref.O[m]]), np.array([float(m)])]
                fx = [max(np.linalg.norm(c - ref.P[b0]), np.linalg.norm(c - ref.P[b1]), 0.5 * min_chord)]
            if fixed and part[0] == "run":  # a stop's or the run's first knot is the last one before
                new, fx = [a[1:] for a in new], fx[1:]
            cols.append(new)
            fixed.extend(fx)
    P = np.concatenate([c[0] for c in cols])
    corner = np.array([f is not False for f in fixed])
    keep = np.ones(len(fixed), bool)
    n = len(fixed)
    for j in np.nonzero(corner)[0]:
        if fixed[j] <= 0.0:
            continue
        for step in (-1, 1):                    # along the path either side, up to the next corner
            i = j + step
            while 0 < i < n - 1 and not corner[i] and np.linalg.norm(P[i] - P[j]) < CORNER_CLEARANCE * fixed[j]:
                keep[i] = False
                i += step
    return LearnedKnots(*(np.concatenate([c[i] for c in cols])[keep] for i in range(6)))


def rounding_bound(program: Program, machine: Machine, qprog: np.ndarray, axes, decimals: int):
    """How far (tip mm, axis rad) rounding each word (``axes``, their letters) of the knots ``qprog``
    (M, 5, program coordinates) to ``decimals`` can move them, to first order: the sum over the words of half a
    count's move (a count of 10^−decimals mm or degree; an inch program's linear count is 25.4
    times larger, and :func:`check_written_corrections` is its guarantee)."""
    P0, O0, _ = program_to_pose(program, machine, qprog)
    bp, bo = np.zeros(len(qprog)), np.zeros(len(qprog))
    for j, a in enumerate(axes[:qprog.shape[1]]):
        dq = qprog.copy()
        dq[:, j] += 0.5 * 10.0 ** -decimals * (DEG if is_rotary(a) else 1.0)
        P1, O1, _ = program_to_pose(program, machine, dq)
        bp += np.linalg.norm(P1 - P0, axis=1)
        bo += row_angle(O1, O0)
    return bp * ROUNDING_SAFETY, bo * ROUNDING_SAFETY


def _pull_in(program, machine, P, O, tP, tO, qprog, cfg: Config):
    """Knots within the words' rounding of ``ilc.total_clamp_*`` pulled in to the clamp less that
    rounding, so that the words as written stay within it: (P, O) moved, or None if none was.

    The learned correction is checked against the clamp before rounding (:func:`_check_correction`,
    a refusal); this only saturates the knots that the clamp admits but their words' rounding
    could carry past it (at most :func:`rounding_bound` from it). Only knots past half the clamp are
    bounded, so that a run far from its clamp pays nothing: a program whose words' rounding is worth
    more than half its clamp is left to the as-written check (a refusal)."""
    il = cfg.ilc
    cp = P - tP
    dp = np.linalg.norm(cp, axis=1)
    do = row_angle(O, tO)
    # only knots past half the clamp are bounded (a rounding worth half a clamp is left to the check)
    near = (dp > 0.5 * il.total_clamp_um * 1e-3) | (do > 0.5 * il.total_clamp_o_rad)
    if not near.any():
        return None
    bp, bo = np.zeros(len(P)), np.zeros(len(P))
    bp[near], bo[near] = rounding_bound(program, machine, qprog[near], cfg.kinematics.axes, cfg.decimals)
    room_p = il.total_clamp_um * 1e-3 - bp
    fp = np.where(near & (dp > room_p) & (room_p > 0), room_p / np.maximum(dp, 1e-300), 1.0)
    room_o = il.total_clamp_o_rad - bo
    fo = np.where(near & (do > room_o) & (room_o > 0), room_o / np.maximum(do, 1e-300), 1.0)
    moved = (fp < 1.0) | (fo < 1.0)
    if not moved.any():
        return None
    O2 = tO + (O - tO) * fo[:, None]
    return tP + cp * fp[:, None], O2 / np.linalg.norm(O2, axis=1)[:, None], moved


def _pulled_in(program, machine, q, P, O, tP, tO, cfg: Config):
    """The knots' joints q (M, 5) with those :func:`_pull_in` moves solved again (each from its
    own joints, so the branch stays); the others untouched, bit for bit."""
    pulled = _pull_in(program, machine, P, O, tP, tO, pose_to_program(program, machine, q), cfg)
    if pulled is None:
        return q
    P2, O2, moved = pulled
    q = q.copy()
    for k in np.nonzero(moved)[0]:
        q[k] = machine.ik(P2[k:k + 1], O2[k:k + 1], q_prev=q[k])[0]
    return q


def _original_speed(ref: ContourRef, s: np.ndarray) -> np.ndarray:
    """Feed (mm/s) of the original block containing each arc length s (G93: its mean speed)."""
    blk = ref.spline.block_of(s - 1e-9)
    return ref.span_speed[np.clip(blk, 0, len(ref.span_speed) - 1)]


def tracking_contour_text(program: Program, ref: ContourRef, st: ContourState, cfg: Config,
                          machine: Machine, what: str, keep_time: bool = True) -> ContourText:
    """Blocks for a tracking-ILC reference: G93, keeping the original time base.

    With ``keep_time=False`` (method ``tracking-g94``) the same points are
    written as G94 blocks at the original feed, as a post-processor without
    inverse time would: the controller then re-times them along the path, and
    the time-domain correction slides back (seed-notes §2). For comparison.
    """
    K = len(st.q)
    m = TRACKING_KNOT_STEP
    idx = np.arange(0, K, m)
    if idx[-1] != K - 1:
        idx = np.append(idx, K - 1)
    P, O = machine.fk(st.q)
    (_check_correction if keep_time else _check_path_distance)(program, ref, P, O, cfg, what)
    idx = _spaced(P, idx)[1:]
    q = st.q[idx]
    if keep_time:       # its targets: the original at the same times
        q = _pulled_in(program, machine, q, P[idx], O[idx], ref.P[idx], ref.O[idx], cfg)
    _check_travel(program, ref, q, ref.s[idx], cfg, what)
    if not keep_time:       # its correction is the distance to the original path: the foot points
        foot = estimate(P[idx], O[idx], ref.P, ref.O, start=idx)
        return ContourText(pose_to_program(program, machine, q),
                           _original_speed(ref, ref.s[idx]), False, foot.Pc, foot.Oc)
    Ts = cfg.feed.servo_period
    dur = np.diff(np.concatenate([[0], idx])) * Ts
    return ContourText(pose_to_program(program, machine, q), 1.0 / dur, True, ref.P[idx], ref.O[idx])
