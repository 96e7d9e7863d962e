"""Model-based spatial ILC: the sILC update computed by inverting a model of the closed loop.

The P-type law of [L] moves the reference by −α ε: it halves the error per iteration at α = 0.5,
so it needs about 7 runs. This law asks the model instead. With r_K the reference program K
carries, e_K the error measured on the machine, and F̂(r) the model's error for reference r (one
simulation of the config's servo loop), it looks for the r_K+1 whose predicted change cancels the
measured error,

    F̂(r_K+1) = F̂(r_K) − γ_K e_K,      γ_K = min(2α, 1) / min(K + 1, W),   W = 3,

by a fixed number of inner P-type iterations *on the model* (each one simulation, with sILC's
step clamp, and sILC's spatial Q-filter widened by a band in time, :func:`loop_cutoff_hz`, for the
contours' slow starts; the spatial part is read :data:`LEAD_S` ahead, a phase lead). With an
exact model the first machine run (γ_0 = 1 at α = 0.5) takes the repeating error to the floor of
the program's resolution; with a wrong model the
increments, not the absolute errors, must be right, which makes it robust (measured ±30 % in
inertia, friction and Kv: see the docs).

Up to K = W − 1 the gain, 1/(K+1), is that of the running mean: what a run measures is
the repeating error plus the run's own noise, and a full inversion of every run would write each
run's noise into the next program (the error's noise variance doubles, σ² → 2σ²). With
γ_K = 1/(K+1) the program after K+1 runs carries the mean of their noise, and the error's noise
variance falls as σ²(1 + 1/(K+1)) (stochastic approximation; the learning-gain choice of Butcher,
Karimi & Longchamp for ILC with non-repeating disturbances).

From K = W − 1 on, the gain stays at 1/W (:data:`GAIN_WINDOW`; an exponential mean over about the
last five runs) instead of falling to zero. Program K is read back as it was written, so what program
K missed of its target (its 0.1 µm rounding, the inner iterations' residual) stays in the next
target with weight 1 − γ_K: with γ_K → 0 those misses add up run after run, a random walk that
made ε_p RMS creep up over 20 runs (last / best 1.28 on the saddle, 1.40 on the butterfly, noise
on; 1.63 and 1.51 noise off). With the floor they decay as (2/3)^k, for 1/5 of one run's noise
variance carried instead of 1/(K+1). Measured, docs "Gain window". Departure from [L]: [L] has
no model-based law.
"""

from __future__ import annotations

import numpy as np

from ..learned import ContourState, _clamp_rows, _learned_knots, _lowpass, _lowpass_time, silc_contour_text
from .base import LearningLaw
from .silc import _state

#: inner iterations on the model per machine run, and their gain (0.8: each leaves a
#: fifth of the model's residual, so three reach the floor of the programs' 0.1 µm resolution; a fixed
#: count, not a search for the best iterate, keeps the update a smooth function of the measured error)
INNER_ITERS = 3
INNER_GAIN = 0.8
#: shortest knot chord of this law's programs, mm: 5 counts of the 0.1 µm program resolution,
#: so that the start-up correction (the first ~0.05 mm of a contour, where the axes break away
#: from rest) has knots to live on: sILC's 0.02 mm keeps at most two there. The first knot
#: after the start is where the correction can first differ from the original's start point:
#: at the saddle's start the tip covers 1 µm in 13 ms, 0.5 µm in 10 ms (saddle ε_o MAX, noise on,
#: best of 4 runs: 1 µm knots −89.0 %, 0.5 µm −91.0 %, 0.3 µm −90.7 %; docs "Start-up peaks")
MIN_CHORD_MM = 0.0005
#: phase lead of the inner iterations' update, s: the error LEAD_S later corrects the reference now
#: (linear phase-lead ILC, Wang & Longman). A P-type step contracts only where the loop's phase lag
#: is under 90°; at the butterfly's body notches, where B and C swing, it is not, and more inner
#: iterations diverged (6 and 10 inner iterations: 1.18 and 2.50 µm at the second run, noise off).
#: A lead of τ adds ωτ of phase there. Measured, bc5's noise on, ε_p RMS after 3 runs at 0, 4, 6, 8,
#: 12 ms: butterfly 0.371, 0.246, 0.237, 0.274 µm, diverged (0.741 at run 2); saddle 0.140, 0.131,
#: 0.126, 0.131, 0.202 µm. docs "Phase lead"
LEAD_S = 0.006
#: the model law's gain stops falling at min(2α, 1) / GAIN_WINDOW (module docstring). 3 keeps the
#: first three runs as the running mean has them; measured over 20 noisy runs, seeds 1–3, mean
#: ε_p RMS of runs 10–20 in µm for W = 3, 5, 8 and none: saddle 0.135, 0.141, 0.148, 0.152;
#: butterfly 0.207, 0.223, 0.240, 0.263 (docs "Gain window")
GAIN_WINDOW = 3


def loop_cutoff_hz(cfg) -> float:
    """The time-domain part of the update's Q-filter, Hz: the slowest position loop's
    bandwidth, min(Kv) / 2π over every axis (7.96 Hz on bc5, its C axis).

    At a contour's start the path speed is low, and sILC's fixed spatial wavelength is a very low
    temporal frequency there, which smooths away the correction of the axes' break-away. What the
    loop can follow is set in time, not along s. The tool tip's update takes the same cutoff as
    the tool axis's, because a rotary axis's lag moves the tip too (the butterfly's start-up
    ε_p peak is the B cradle's break-away seen through its 60 mm lever). Above the bandwidth
    the inner P-type iterations stop contracting where the tool axis swings fast (at twice it,
    15.9 Hz on bc5, the tool-axis error of boat-xyzbc.ngc rose again at the second run; at B's
    11.9 Hz likewise). Measured, noise on: docs "Start-up peaks".
    """
    return min(a.kv for a in cfg.axes) / (2.0 * np.pi)


def _led(x: np.ndarray, n: int, start: int) -> np.ndarray:
    """``x`` read ``n`` samples ahead from sample ``start`` on (the last sample held at the end)."""
    if n <= 0:
        return x
    i = np.arange(len(x))
    return x[np.minimum(np.where(i >= start, i + n, i), len(x) - 1)]


def _union_lowpass(x: np.ndarray, s: np.ndarray, cutoff_mm: float, Ts: float, cutoff_hz: float,
                   lead_s: float = 0.0) -> np.ndarray:
    """What passes sILC's spatial Q-filter *or* a low-pass in time: Q = 1 − (1 − Q_s)(1 − Q_t).

    The spatial part keeps what a fast stretch of path needs (a wavelength of 0.5 mm is 50 Hz at
    25 mm/s); the time part keeps what the slow start of a contour needs, where the same wavelength
    is a few Hz. ``cutoff_hz`` 0: the spatial filter alone.

    The spatial part is read ``lead_s`` ahead (:data:`LEAD_S`) from one period of ``cutoff_hz`` on:
    the start-up part, the time band's, is not shifted.
    """
    xs = _lowpass(x, s, cutoff_mm)
    n = round(lead_s / Ts)
    start = round(1.0 / (cutoff_hz * Ts)) if cutoff_hz > 0 else 0
    xl = _lowpass(_led(x, n, start), s, cutoff_mm) if n > 0 else xs
    if cutoff_hz <= 0:
        return xl
    return xl + _lowpass_time(x - xs, Ts, cutoff_hz)


def _text(program, ref, st, cfg, machine, what):
    """sILC's blocks, with knots down to :data:`MIN_CHORD_MM` apart."""
    return silc_contour_text(program, ref, st, cfg, machine, what, MIN_CHORD_MM)


def _model_errors(st: ContourState | None, ctx) -> tuple[np.ndarray, np.ndarray]:
    """The model's error vectors (K, 3), (K, 3) for the reference ``st``, against the original
    (``st`` None: for the original program's own blocks)."""
    from ...reference.feed import contour_reference
    from ...run.simulate import simulate_contour

    if ctx.model.feed.whole_program and ctx.program is not None:
        return _predicted_errors(st, ctx)
    job = ctx.job if st is None else ctx.job_with(_text(ctx.job, ctx.original, st, ctx.model, ctx.machine, "model"))
    ref = contour_reference(job, ctx.k, ctx.model, ctx.machine)
    run, _, _ = simulate_contour(ref, ctx.original, ctx.model, ctx.machine, ctx.k)
    K = run.n_des
    ep, eo = run.err.vectors(run.Pd, run.Od)
    return ep[:K], eo[:K]


def _predicted_errors(st: ContourState, ctx) -> tuple[np.ndarray, np.ndarray]:
    """The model's errors when the model is LinuxCNC's planner restated (``feed.planner: linuxcnc``):
    the program as it would be written with this contour's blocks for ``st``, run as the LinuxCNC
    machine would run it (:func:`~cnc_ilc.linuxcnc.planned.predicted_run`: its timing, blends and
    interpolation of those very blocks), measured against the original."""
    from ...gcode import parse_text, render_program
    from ...linuxcnc.planned import predicted_run
    from ...reference.feed import build_reference

    cfg = ctx.model
    if st is None:
        prog = ctx.program
    else:
        text = _text(ctx.job, ctx.original, st, cfg, ctx.machine, "model")
        src = render_program(ctx.program, {ctx.k: text}, [], cfg.decimals)
        prog = parse_text(src, ctx.program.path, cfg.kinematics.axes, ctx.program.coords, home=cfg.home)
    run = predicted_run(prog, cfg, ctx.machine, build_reference(prog, cfg, ctx.machine), ctx.program_ref)
    rc = run.contours[ctx.k]
    K = rc.n_des
    ep, eo = rc.err.vectors(rc.Pd, rc.Od)
    return ep[:K], eo[:K]


def gain(alpha: float, iteration: int) -> float:
    """γ_K, the fraction of run K's measured error the update inverts (module docstring)."""
    return min(2.0 * alpha, 1.0) / min(iteration + 1, GAIN_WINDOW)


def _update(state: ContourState, run_c, cfg, alpha, ctx) -> ContourState:
    """One machine iteration: inner iterations on the model towards F̂(r) = F̂(r_K) − e_K."""
    if ctx is None:
        raise ValueError("the model-based law needs a LearnContext")
    K = run_c.n_des
    ep, eo = run_c.err.vectors(run_c.Pd, run_c.Od)
    ep, eo = ep[:K], eo[:K]
    # On LinuxCNC's planner restated, F̂(r_0) is the original's own blocks: re-written as knots,
    # their timing differs (the saddle's knots run 2.57 µm RMS against its blocks' 3.32 measured);
    # from K = 1 on program K is state K's knots. The simulator's model keeps state 0's knots:
    # with its own blocks the boat on controller corners diverged at the second run (2.49, 1.15,
    # 1.40 µm), the increments from state 0's knots carry what the rendering itself changes
    whole = ctx.model.feed.whole_program and ctx.program is not None
    mp, mo = _model_errors(None if (whole and ctx.iteration == 0) else state, ctx)
    g = gain(alpha, ctx.iteration)
    tp, to = mp - g * ep, mo - g * eo               # what the model should show next
    s = run_c.s[:K]
    il = cfg.ilc
    cur = state
    dp, do = mp - tp, mo - to                       # = γ e_K: the first step is sILC's, at the inner gain
    fc = loop_cutoff_hz(cfg)
    Ts = cfg.feed.servo_period
    best, best_miss = None, np.inf
    for j in range(INNER_ITERS):
        dP = _union_lowpass(-INNER_GAIN * dp, s, il.q_cutoff_mm, Ts, fc, LEAD_S)
        dP = _clamp_rows(dP, il.step_clamp_um * 1e-3)
        dO = _union_lowpass(-INNER_GAIN * do, s, il.q_cutoff_mm, Ts, fc, LEAD_S)
        dO = _clamp_rows(dO, il.step_clamp_o_rad)
        O = cur.O + dO
        cur = ContourState(cur.P + dP, O / np.linalg.norm(O, axis=1)[:, None], cur.q, cur.knots)
        if cur.knots is None and ctx.model.ilc.knots == "kept":
            # program 1: the first inner step places the knots, and the later steps keep them, as the
            # next programs will (a controller re-times knots placed anew)
            cur.knots = _learned_knots(ctx.original, cur, ctx.model, MIN_CHORD_MM).x
        if j + 1 < INNER_ITERS or whole:
            mp, mo = _model_errors(cur, ctx)
            dp, do = mp - tp, mo - to
            miss = float(np.mean(np.sum(dp * dp, axis=1)))
            if miss < best_miss:
                best, best_miss = cur, miss
    # LinuxCNC's planner re-times every knot the law moves: its inner iterations need not contract,
    # and the one nearest the target is taken (one more planned run; keeping program K's own state
    # as a candidate did worse, 0.697 against 0.676 µm at the saddle's second run, noise off); the
    # simulator's smooth model keeps the fixed count
    return best if whole else cur


MODEL_SILC = LearningLaw(
    name="model-silc",
    summary="sILC with the update found by inner iterations on the config's simulated loop (model "
            "inversion): learns in one or two machine runs",
    state=_state, update=_update, text=_text, uses_model=True, keeps_knots=True,
)
