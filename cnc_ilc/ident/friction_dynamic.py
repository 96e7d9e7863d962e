"""``friction-dynamic``: the LuGre bristle stiffness σ0 and damping σ1 from a slow sinusoid ([Z] §2.5).

The excitation is an open-loop command sinusoid of ``amplitude_frac`` × the
break-away force a0 + a1 of the config, slow enough (``freq_hz``) that the
axis sticks, creeps in pre-sliding and slips at the peaks. [Z] eq 33: the
cost is Σ (x_i − x_i′)² between the logged position and the position of the
model (eq 29 and 38, with every other value from the config: run
``friction-static`` first) driven by the logged command from rest. The
minimiser is the particle swarm of [Z] (``identify.pso``, seeded by
``identify.seed``) over (log10 σ0, σ1, a3′, a1, offset), polished by scipy's bounded least
squares on the position residual; the better is written.

cncilc's plant has one a3 for the steady and the dynamic friction, the one
``friction-static`` identified: a3′ is fitted, as in [Z], and reported in
``fit``, but only ``lugre.sigma0`` and ``lugre.sigma1`` are written.

Departure: a1 (the Stribeck part of the break-away force) is fitted too, as a
nuisance parameter reported as ``fit.a1_dyn`` and not written. σ1 shapes only
the sticking transients and is weakly determined: with a1 held at the static
fit's value, its 1.6 % error moved σ1 by −64 % on the micro mill; fitted
jointly, σ1 came within 12 % (``make identify-demo``).

Departure: [Z]'s model starts at the log's first sample, one sample of the encoder noise, and
its force balance at the start comes from the config's ripple, an identified value. σ1, the
weakest value, absorbed both: at 0.1 µm noise it came −44 % to +119 % over three noise seeds
(standard errors 4–12 %), and +49 % on plant B in the round trip, where the ripple's b1 was
0.9 % low (a 0.001 V force offset at the start). So the experiment holds the axis at rest for
``LEAD_S`` before the sinusoid, and the start position is the encoder's mean over that rest
(:func:`start_position`); and a constant command offset is fitted as a fifth value
(``fit.cmd_offset``, within ±``OFFSET_FRAC`` of a0 + a1), which takes the ripple's error at the
start. The round trip then holds σ1 within 12.2 % at 0.1 µm (``make identify-demo``).

Search box (finite, where [Z] has [0, ∞]): with F = a0 + a1, D the log's
position range and m the inertia: σ0 ∈ [F/(10 D), 100 F/D] (searched in
log10), σ1 ∈ [0, 20 √(m σ0,max)] (ten times critical damping at the largest
σ0), a3′ ∈ [0, F/2], a1 ∈ [0.8, 1.2] × the config's, the offset ∈ ±0.05 F.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares

from ..config import Config
from ..errors import IdentError
from ..servo.plant import P_A3, P_FS, P_S0, P_S1
from .axis_sim import COL_CMD_OFFSET, AxisModel, model_costs, model_response, rest_state, run_open_loop
from .base import AxisLog, Excitation, IdentResult, Procedure, r_squared
from .common import axis_of, noise
from .pso import pso

COLS = np.array([P_S0, P_S1, P_A3, P_FS, COL_CMD_OFFSET])
NUISANCE = ("sigma0", "sigma1", "a3_prime", "a1", "cmd_offset")
#: the command offset's search box, a fraction of the break-away force a0 + a1
OFFSET_FRAC = 0.05
MIN_CYCLES = 1
#: the experiment holds the axis at rest this long (s) before the sinusoid: the start position is
#: the mean of the encoder over it, not one noisy sample
LEAD_S = 0.25
#: a fit that explains less of the motion has not converged
MIN_R2 = 0.99


def excite(cfg: Config, axis: str) -> Excitation:
    """The open-loop sinusoid u = A sin(2π f t) from rest at the middle of the travel, plus the
    config's ripple force there (so run ``ripple`` first)."""
    a = axis_of(cfg, axis)
    fd = cfg.identify.friction_dynamic
    brk = a.lugre.fc + a.lugre.fs
    if brk <= 0:
        raise IdentError(f"friction-dynamic: axes.{axis}.lugre has no break-away force (fc + fs = 0) to "
                         f"scale the sinusoid by; run friction-static first")
    A = fd.amplitude_frac * brk
    model = AxisModel.of(cfg, axis)
    K = round(fd.cycles / fd.freq_hz / model.Ts)
    lead = round(LEAD_S / model.Ts)
    t = np.concatenate([np.zeros(lead), np.arange(K) * model.Ts])
    mid = 0.5 * (a.travel[0] + a.travel[1])
    # the config's ripple at the start position is fed forward, so that the sinusoid acts about
    # zero net force: u = (Σ b_n s_n + A sin ωt) / (1 − Σ a_n s_n), s_n = sin(2π n x0/p + q_n);
    # it starts after LEAD_S at rest under that constant, over which the start position is measured
    sn = [(an, bn, math.sin(2 * math.pi * n * mid / a.ripple.pitch_mm + qn)) for n, an, bn, qn in a.ripple.harmonics]
    u = ((sum(bn * s for _, bn, s in sn) + A * np.sin(2 * math.pi * fd.freq_hz * t))
         / (1 - sum(an * s for an, _, s in sn)))
    K = len(u)
    x = run_open_loop(model, u, rest_state(mid), noise=noise(cfg, K, 41, axis))
    if not (a.travel[0] <= x.min() and x.max() <= a.travel[1]):
        raise IdentError(f"friction-dynamic: the sinusoid drives {axis} out of its travel; lower "
                         f"identify.friction_dynamic.amplitude_frac")
    return Excitation("friction-dynamic", axis, model.Ts, x, u,
                      meta={"amplitude": f"{A:.6g}", "freq_hz": f"{fd.freq_hz:g}", "config_sha256": cfg.sha256[:16]})


def start_position(lg: AxisLog) -> float:
    """Where the axis rests before the sinusoid (mm): the encoder's mean over the log's leading
    samples of constant command (the experiment's ``LEAD_S``), else the first sample."""
    moved = np.nonzero(np.abs(lg.u - lg.u[0]) > 1e-9 * max(float(np.max(np.abs(lg.u))), 1e-300))[0]
    n = int(moved[0]) if len(moved) else len(lg.u)
    return float(np.mean(lg.x[:n])) if n > 1 else float(lg.x[0])


def identify(logs: list[AxisLog], cfg: Config, axis: str) -> IdentResult:
    a = axis_of(cfg, axis)
    if len(logs) != 1:
        raise IdentError("friction-dynamic fits one log (one run from rest)")
    lg = logs[0]
    fd = cfg.identify.friction_dynamic
    lg.need(int(MIN_CYCLES / fd.freq_hz / lg.Ts * 0.5), "friction-dynamic (half a cycle of the sinusoid)")
    model = AxisModel.of(cfg, axis)
    if abs(lg.Ts - model.Ts) > 1e-6 * model.Ts:
        raise IdentError(f"{lg.path}: sampled every {lg.Ts:g} s, but the config's servo period is "
                         f"{model.Ts:g} s; the model is driven by the logged command period by period")
    F = a.lugre.fc + a.lugre.fs
    D = float(np.ptp(lg.x))
    if F <= 0 or D <= 0:
        raise IdentError(f"{lg.path}: the axis did not move (or the config has no friction): nothing to fit")
    x0 = start_position(lg)
    s0_lo, s0_hi = F / (10 * D), 100 * F / D
    m = a.inertia / a.unit_scale
    lo = np.array([math.log10(s0_lo), 0.0, 0.0, 0.8 * a.lugre.fs, -OFFSET_FRAC * F])
    hi = np.array([math.log10(s0_hi), 20 * math.sqrt(m * s0_hi), F / 2, 1.2 * a.lugre.fs, OFFSET_FRAC * F])

    def to_theta(z):
        z = np.atleast_2d(z)
        return np.column_stack([10.0 ** z[:, 0], z[:, 1], z[:, 2], z[:, 3], z[:, 4]])

    def cost(Z):
        return model_costs(model, lg.u, x0, COLS, to_theta(Z), lg.x)        # eq 33
    ic = cfg.identify
    sw = pso(cost, lo, hi, ic.pso_swarm, ic.pso_iters, ic.seed)

    def resid(z):
        return model_response(model, lg.u, x0, COLS, to_theta(z)[0]) - lg.x
    ls = least_squares(resid, np.clip(sw.x, lo, hi), bounds=(lo, hi), method="trf", x_scale=hi - lo,
                       diff_step=1e-4, xtol=1e-10, ftol=1e-12)
    ls_cost = float(np.sum(ls.fun**2))
    best, method = (ls.x, "least_squares") if ls_cost <= sw.cost else (sw.x, "pso")
    if not math.isfinite(min(ls_cost, sw.cost)):
        raise IdentError("friction-dynamic: the fit did not converge (the model's response is not finite)")
    th = to_theta(best)[0]
    x_fit = model_response(model, lg.u, x0, COLS, th)
    r = x_fit - lg.x
    dof = max(len(r) - len(COLS), 1)
    try:
        cov = np.linalg.inv(ls.jac.T @ ls.jac) * float(r @ r) / dof
        sez = np.sqrt(np.maximum(np.diag(cov), 0))
        se = [th[0] * math.log(10) * sez[0], sez[1], sez[2], sez[3], sez[4]]
    except np.linalg.LinAlgError:
        se = [float("nan")] * 5
    eps = 1e-6 * (hi - lo)
    at_edge = [n for n, j, both in (("sigma0", 0, True), ("sigma1", 1, False), ("a1", 3, True),
                                    ("cmd_offset", 4, True))
               if hi[j] - best[j] < eps[j] or (both and best[j] - lo[j] < eps[j])]   # σ1 = 0 is a model
    if at_edge:
        raise IdentError(f"friction-dynamic: the fit did not converge ({', '.join(at_edge)} at the edge of the "
                         f"search box); the log needs pre-sliding motion (amplitude below break-away)")
    r2 = r_squared(lg.x, r)
    if r2 < MIN_R2:
        raise IdentError(f"friction-dynamic: the fit did not converge (the model explains r2 = {r2:.3f} of the "
                         f"motion, needs {MIN_R2}); check the config's static friction and inertia")
    params = {"lugre": {"sigma0": float(th[0]), "sigma1": float(th[1])}}
    fit = {
        "rms_residual": math.sqrt(float(np.mean(r**2))), "residual_unit": "mm",
        "r2": r2, "n_samples": len(r), "written": method, "a3_prime": float(th[2]), "a1_dyn": float(th[3]),
        "cmd_offset": float(th[4]),
        "pso": {"params": dict(zip(NUISANCE, to_theta(sw.x)[0].tolist(), strict=True)),
                "cost": sw.cost, "evaluations": sw.evaluations},
        "least_squares": {"params": dict(zip(NUISANCE, to_theta(ls.x)[0].tolist(),
                                             strict=True)), "cost": ls_cost, "status": int(ls.status)},
        "se": {"lugre": {"sigma0": se[0], "sigma1": se[1]}, "a3_prime": se[2]},
        "repeat_by": "identify.friction_dynamic.cycles",      # one run from rest: more of it is longer
    }
    t = np.arange(len(r)) * lg.Ts
    curves = [{"title": "friction-dynamic: position under the sinusoid ([Z] Fig. 28)", "x": t,
               "xlabel": "t (s)", "ylabel": f"{axis} (µm)", "measured": (lg.x - x0) * 1e3,
               "fitted": (x_fit - x0) * 1e3}]
    return IdentResult("friction-dynamic", axis, params, fit, [(lg.path, lg.sha256)], cfg.sha256, curves)


PROCEDURE = Procedure(
    name="friction-dynamic",
    summary="LuGre bristle stiffness σ0 and damping σ1 from a slow open-loop sinusoid ([Z] §2.5, eq 33, 38)",
    excite=excite, identify=identify, gcode=None)
