"""Model-based spatial ILC: the sILC update computed by inverting a model of the closed loop.

The P-type law of [L] moves the reference by −α ε: it halves the error per iteration at α = 0.5,
so it needs about 7 runs. This law asks the model instead. With r_K the reference program K
carries, e_K the error measured on the machine, and F̂(r) the model's error for reference r (one
simulation of the config's servo loop), it looks for the r_K+1 whose predicted change cancels the
measured error,

    F̂(r_K+1) = F̂(r_K) − e_K,

by a fixed number of inner P-type iterations *on the model* (each one simulation, with sILC's
Q-filter and step clamp). With an exact model one machine run
then takes the error to the floor of the program's resolution; with a wrong model the increments,
not the absolute errors, must be right, which makes it robust (measured ±30 % in inertia,
friction and Kv: see the README). Departure from [L]: [L] has no model-based law.
"""

from __future__ import annotations

import numpy as np

from ..ilc import ContourState, _clamp_rows, _lowpass, silc_contour_text
from .base import LearningLaw
from .silc import _state

#: inner iterations on the model per machine run, and their gain (0.8 at α = 0.5: each leaves a
#: fifth of the model's residual, so three reach the floor of the programs' 0.1 µm resolution; a fixed
#: count, not a search for the best iterate, keeps the update a smooth function of the measured error)
INNER_ITERS = 3
INNER_GAIN = 0.8


def _model_errors(st: ContourState, ctx) -> tuple[np.ndarray, np.ndarray]:
    """The model's error vectors (K, 3), (K, 3) for the reference ``st``, against the original."""
    from ..feed import contour_reference
    from ..run import simulate_contour
    from ..stream import ContourJob, job_of

    oj = ctx.job if isinstance(ctx.job, ContourJob) else job_of(ctx.job, ctx.k)
    text = silc_contour_text(oj, ctx.original, st, ctx.model, ctx.machine, "model")
    b0 = oj.block_idx[0]
    n = len(text.q)
    job = ContourJob(oj.k, oj.path, oj.coords, np.vstack([oj.knots[:1], text.q]), np.asarray(text.feed, float),
                     np.zeros(n, bool), (b0,), {b0: oj.lines[b0]}, np.concatenate([[-1], np.full(n, b0)]),
                     oj.tool)
    ref = contour_reference(job, oj.k, ctx.model, ctx.machine)
    run, _, _ = simulate_contour(ref, ctx.original, ctx.model, ctx.machine, oj.k)
    K = run.n_des
    ep, eo = run.err.vectors(run.Pd, run.Od)
    return ep[:K], eo[:K]


def _update(state: ContourState, run_c, cfg, alpha, ctx) -> ContourState:
    """One machine iteration: inner iterations on the model towards F̂(r) = F̂(r_K) − e_K."""
    if ctx is None:
        raise ValueError("the model-based law needs a LearnContext")
    K = run_c.n_des
    ep, eo = run_c.err.vectors(run_c.Pd, run_c.Od)
    ep, eo = ep[:K], eo[:K]
    mp, mo = _model_errors(state, ctx)
    tp, to = mp - ep, mo - eo                       # what the model should show next
    s = run_c.s[:K]
    il = cfg.ilc
    cur = state
    dp, do = mp - tp, mo - to                       # = e_K: the first step is sILC's, at the inner gain
    gain = INNER_GAIN * alpha / 0.5
    for j in range(INNER_ITERS):
        dP = _clamp_rows(_lowpass(-gain * dp, s, il.q_cutoff_mm), il.step_clamp_um * 1e-3)
        dO = _clamp_rows(_lowpass(-gain * do, s, il.q_cutoff_mm), il.step_clamp_o_rad)
        O = cur.O + dO
        cur = ContourState(cur.P + dP, O / np.linalg.norm(O, axis=1)[:, None], cur.q)
        if j + 1 < INNER_ITERS:
            mp, mo = _model_errors(cur, ctx)
            dp, do = mp - tp, mo - to
    return cur


MODEL_SILC = LearningLaw(
    name="model-silc",
    summary="sILC with the update found by inner iterations on the config's simulated loop (model "
            "inversion): learns in one or two machine runs",
    state=_state, update=_update, text=silc_contour_text,
)
