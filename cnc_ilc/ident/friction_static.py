"""``friction-static``: the steady friction curve of [Z] eq 37 from constant-speed runs ([Z] §2.5).

    f_s(v) = a0 sgn v + a1 e^{−(v/v0)²} sgn v + a2 v − [v < 0] a3

is fitted to the steady command of each constant-speed segment (its mean over
whole ripple periods, the config's pitch; run ``ripple`` first), by particle
swarm ([Z]: swarm 20, 200 iterations; ``identify.pso``, seeded by
``identify.seed``) and then by scipy's bounded least squares started from the
swarm's best. Both are reported; the one with the lower cost (eq 32) is written.
In cncilc's plant a0 is ``lugre.fc``, a1 ``lugre.fs``, v0 ``lugre.vs``, a2
``viscous`` and a3 ``lugre.a3``.

The search box (finite, where [Z] has [0, ∞]): with F the largest steady
command and V the largest speed, a0, a1 ∈ [0, F], a2 ∈ [0, F/V],
a3 ∈ [0, F/2], v0 ∈ [V/1000, V].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from ..config import Config
from ..errors import IdentError
from .axis_sim import static_friction_curve
from .base import AxisLog, Excitation, IdentResult, Procedure, r_squared
from .common import (
    Jog,
    axis_of,
    constant_speed_segments,
    need_force_drive,
    noise_statistic,
    run_jogs,
    whole_periods,
    with_model_and_noise,
)
from .pso import pso

#: fewest distinct speeds for five parameters
MIN_SPEEDS = 6
#: a fit that explains less of the steady commands has not converged
MIN_R2 = 0.99
NAMES = ("a0", "a1", "a2", "a3", "v0")
#: the noise-bias rounds stop once the fit moves by less than this (relative, largest value)
BIAS_TOL = 0.005


def speeds(cfg: Config) -> np.ndarray:
    """The run speeds (mm/s): log-spaced magnitudes, each with both signs, slowest first."""
    fs = cfg.identify.friction_static
    mags = np.geomspace(fs.v_min, fs.v_max, fs.speeds // 2)
    return np.ravel(np.column_stack([mags, -mags]))


def _jogs(cfg: Config, axis: str) -> tuple[float, list[Jog]]:
    a = cfg.axis(axis)
    pitch = a.ripple.pitch_mm if a.ripple.harmonics else 0.0
    mid = 0.5 * (a.travel[0] + a.travel[1])
    lo, hi = a.travel
    jogs = []
    for v in speeds(cfg):
        ramp = v * v / (0.25 * a.amax)
        length = max(pitch * 1.05 + 2 * ramp + 0.3 * abs(v) + 1.0, 5.0)
        if length > 0.8 * (hi - lo):
            raise IdentError(f"friction-static: a run at {abs(v):g} mm/s needs {length:.1f} mm, more than "
                             f"80 % of the travel of {axis}")
        jogs.append(Jog(mid + 0.5 * length if v > 0 else mid - 0.5 * length, abs(v)))
    return 2 * mid - jogs[0].target, jogs          # the first run starts where its return ends


def excite(cfg: Config, axis: str) -> Excitation:
    """Constant-speed runs under the position loop at ``identify.friction_static.speeds`` speeds, each
    at least one whole ripple period long (the config's pitch), alternating in direction."""
    axis_of(cfg, axis)
    need_force_drive(cfg, "friction-static")
    x0, jogs = _jogs(cfg, axis)
    x, u, ref = run_jogs(cfg, axis, x0, jogs, rng_offset=31)
    return Excitation("friction-static", axis, cfg.feed.servo_period, x, u, ref,
                      meta={"speeds": len(jogs), "config_sha256": cfg.sha256[:16]})


def gcode(cfg: Config, axis: str) -> str:
    x0, jogs = _jogs(cfg, axis)
    out = [f"(cncilc excite friction-static, axis {axis}: constant-speed runs, [Z] 2.5)",
           "(log the position and the drive command every servo period, see docs/identification.md)",
           "G21 G90 G94 G61", f"G0 {axis}{x0:.4f}"]
    for j in jogs:
        out += [f"G1 {axis}{j.target:.4f} F{j.speed * 60:.2f}", "G4 P0.3"]
    out.append("M2")
    return "\n".join(out) + "\n"


def model(th: np.ndarray, v: np.ndarray) -> np.ndarray:
    """[Z] eq 37 for th = (a0, a1, a2, a3, v0): the compiled curve the validation feedforward uses."""
    a0, a1, a2, a3, v0 = (float(x) for x in th)
    return static_friction_curve(np.ascontiguousarray(v, float), a0, a1, v0, a2, a3)


def steady_points(logs: list[AxisLog], cfg: Config, axis: str) -> tuple[np.ndarray, np.ndarray]:
    """(speed, steady command) of every constant-speed segment of the logs."""
    a = cfg.axis(axis)
    pitch = a.ripple.pitch_mm if a.ripple.harmonics else None
    vs, fs = [], []
    for lg in logs:
        lg.need(100, "friction-static")
        segs = constant_speed_segments(lg.x, lg.Ts, min_len_mm=min(pitch or 1.0, 1.0) * 0.5)
        if not segs:
            raise IdentError(f"{lg.path}: no constant-speed segment (friction-static needs constant-speed runs)")
        for sg in segs:
            f, _n = whole_periods(lg.x[sg.i0:sg.i1], lg.u[sg.i0:sg.i1], pitch)
            if math.isfinite(f):
                vs.append(sg.v)
                fs.append(f)
    if len(vs) < MIN_SPEEDS:
        raise IdentError(f"friction-static: {len(vs)} constant-speed segment(s) cover a whole ripple period "
                         f"({pitch or 0:g} mm); the fit needs at least {MIN_SPEEDS}")
    return np.array(vs), np.array(fs)


@dataclass(frozen=True)
class StaticFit:
    """One fit of eq 37: the values written (``th``: a0, a1, a2, a3, v0), their standard errors,
    the residual and how it was found."""

    th: np.ndarray
    se: np.ndarray
    resid: np.ndarray
    method: str
    swarm: object
    ls: object


def _box(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    F = float(np.max(np.abs(f)))
    V = float(np.max(np.abs(v)))
    return np.array([0.0, 0.0, 0.0, 0.0, V / 1000]), np.array([F, F, F / V, F / 2, V])


def _fit(v: np.ndarray, f: np.ndarray, cfg: Config, start: np.ndarray | None = None) -> StaticFit:
    """Eq 37 fitted to the steady commands f at speeds v: by particle swarm then bounded least
    squares ([Z] §2.5), or, from ``start``, by least squares alone (the noise-bias rounds)."""
    lo, hi = _box(v, f)

    def cost(X):
        return np.array([np.sum((model(x, v) - f) ** 2) for x in X])      # eq 32
    ic = cfg.identify
    sw = pso(cost, lo, hi, ic.pso_swarm, ic.pso_iters, ic.seed) if start is None else None
    x0 = np.clip(sw.x if sw is not None else start, lo, hi)
    ls = least_squares(lambda th: model(th, v) - f, x0, bounds=(lo, hi), method="trf",
                       x_scale=hi - lo, xtol=1e-14, ftol=1e-14, gtol=1e-14)
    ls_cost = float(np.sum(ls.fun**2))
    if sw is not None and not ls.success and sw.cost > 10 * ls_cost:
        raise IdentError(f"friction-static: neither fit converged ({ls.message})")
    best, method = (ls.x, "least_squares") if sw is None or ls_cost <= sw.cost else (sw.x, "pso")
    resid = model(best, v) - f
    dof = max(len(f) - 5, 1)
    try:
        se = np.sqrt(np.maximum(np.diag(np.linalg.inv(ls.jac.T @ ls.jac) * float(resid @ resid) / dof), 0))
    except np.linalg.LinAlgError:
        se = np.full(5, np.nan)
    return StaticFit(best, se, resid, method, sw, ls)


def _params(th) -> dict:
    a0, a1, a2, a3, v0 = (float(x) for x in th)
    return {"viscous": a2, "lugre": {"fc": a0, "fs": a1, "vs": v0, "a3": a3}}


def _same_experiment(v_log: np.ndarray, v_sim: np.ndarray) -> bool:
    """The simulated experiment has the logs' constant-speed runs: the same speeds within 2 %."""
    b = np.sort(v_sim)
    near = np.abs(v_log[:, None] - b[None, :]) <= 0.02 * np.abs(b)[None, :]
    return bool(near.any(axis=1).all() and near.any(axis=0).all())


def debias(logs: list[AxisLog], v: np.ndarray, f: np.ndarray, fit0: StaticFit, cfg: Config,
           axis: str) -> tuple[StaticFit, dict]:
    """Remove the noise bias of the steady commands by simulating the experiment (docs "Noise bias").

    Encoder noise dithers the axis under its position loop, and friction averaged over the dither
    is below the static curve at the mean speed, by more as the speed falls (at 0.05 µm on the
    micro mill's X: −0.032 V at 0.2 mm/s, −0.0012 V at 5 mm/s). That is a bias, not scatter:
    longer runs or repeats do not remove it. Each round runs this config's experiment with the
    current fit and the noise the logs show, takes the bias b(v) = simulated steady command − eq 37
    at the same speeds, and refits eq 37 to f − b; until the fit moves by less than ``BIAS_TOL``
    (relative), at most ``identify.friction_static.bias_rounds`` rounds. The noise is estimated
    from the logs' second differences (:func:`~.common.noise_statistic`) and rescaled each round
    until the simulated log shows the same statistic.

    Returns the corrected fit and what the rounds measured (for ``fit["noise_bias"]``).
    """
    rounds = cfg.identify.friction_static.bias_rounds
    a = cfg.axis(axis)
    stat_log = noise_statistic(logs)
    noise_mm = math.sqrt(max(stat_log - a.encoder_res**2 / 12.0, 0.0))
    out = {"noise_um": noise_mm * 1e3, "rounds": 0, "converged": False, "uncorrected": _params(fit0.th)}
    fit, step = fit0, math.inf
    for _r in range(rounds):
        sim_cfg = with_model_and_noise(cfg, axis, noise_mm, cfg.identify.seed, viscous=fit.th[2],
                                       lugre_fc=fit.th[0], lugre_fs=fit.th[1], lugre_a3=fit.th[3],
                                       lugre_vs=fit.th[4])
        ex = excite(sim_cfg, axis)
        sim_log = AxisLog("simulated", np.arange(len(ex.x)) * ex.Ts, ex.x, ex.u, ex.ref, {}, "")
        v_s, f_s = steady_points([sim_log], cfg, axis)
        if not _same_experiment(v, v_s):
            out["skipped"] = "the logs' constant-speed runs are not this config's experiment"
            return fit0, out
        bias = f_s - model(fit.th, v_s)
        o = np.argsort(v_s)
        new = _fit(v, f - np.interp(v, v_s[o], bias[o]), cfg, start=fit.th)
        stat_sim = noise_statistic([sim_log])
        if stat_sim > 0 and noise_mm > 0:
            noise_mm *= math.sqrt(stat_log / stat_sim)
        step = float(np.max(np.abs(new.th - fit.th) / np.maximum(np.abs(fit.th), 1e-12)))
        fit = new
        out.update(rounds=_r + 1, noise_um=noise_mm * 1e3, last_step=step,
                   bias_slowest=float(bias[np.argmin(np.abs(v_s))]))
        if step < BIAS_TOL:
            out["converged"] = True
            break
    return fit, out


def identify(logs: list[AxisLog], cfg: Config, axis: str) -> IdentResult:
    a = axis_of(cfg, axis)
    v, f = steady_points(logs, cfg, axis)
    if (v > 0).sum() < 2 or (v < 0).sum() < 2:
        raise IdentError("friction-static: eq 37 needs runs in both directions (two speeds of each sign at least)")
    fit0 = _fit(v, f, cfg)
    _check_r2(f, fit0.resid)
    fit, bias = fit0, None
    if cfg.identify.friction_static.bias_rounds > 0:
        fit, bias = debias(logs, v, f, fit0, cfg, axis)
    r2 = _check_r2(f, fit.resid)          # of the corrected commands where the bias was removed
    best, se, resid = fit.th, fit.se, fit.resid
    params = _params(best)
    fit_d = {
        "rms_residual": math.sqrt(float(np.mean(resid**2))), "residual_unit": a.force_unit,
        "r2": r2, "n_samples": len(f), "written": fit.method if bias is None else "noise-bias corrected",
        "pso": {"params": dict(zip(NAMES, fit0.swarm.x.tolist(), strict=True)), "cost": fit0.swarm.cost,
                "evaluations": fit0.swarm.evaluations},
        "least_squares": {"params": dict(zip(NAMES, fit0.ls.x.tolist(), strict=True)),
                          "cost": float(np.sum(fit0.ls.fun**2)), "status": int(fit0.ls.status)},
        "speeds_mm_s": v.tolist(), "steady_cmd": f.tolist(),
        "se": {"viscous": se[2], "lugre": {"fc": se[0], "fs": se[1], "vs": se[4], "a3": se[3]}},
    }
    if bias is not None:
        fit_d["noise_bias"] = bias
    order = np.argsort(v)
    curves = [{"title": "friction-static: steady command against speed ([Z] Fig. 25)", "x": v[order],
               "xlabel": "speed (mm/s)", "ylabel": f"steady command ({a.force_unit})", "measured": f[order],
               "fitted": model(best, v[order]), "markers": True}]
    return IdentResult("friction-static", axis, params, fit_d, [(lg.path, lg.sha256) for lg in logs],
                       cfg.sha256, curves)


def _check_r2(f: np.ndarray, resid: np.ndarray) -> float:
    r2 = r_squared(f, resid)
    if r2 < MIN_R2:
        raise IdentError(f"friction-static: the fit did not converge (eq 37 explains r2 = {r2:.3f} of the steady "
                         f"commands, needs {MIN_R2})")
    return r2


PROCEDURE = Procedure(
    name="friction-static",
    summary="the steady friction curve a0, a1, a2, a3, v0 by particle swarm and least squares ([Z] §2.5, eq 37)",
    excite=excite, identify=identify, gcode=gcode)
