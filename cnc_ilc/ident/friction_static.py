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

import numpy as np
from scipy.optimize import least_squares

from ..config import Config
from ..errors import IdentError
from .axis_sim import static_friction_curve
from .base import AxisLog, Excitation, IdentResult, Procedure, r_squared
from .common import Jog, axis_of, constant_speed_segments, need_force_drive, run_jogs, whole_periods
from .pso import pso

#: fewest distinct speeds for five parameters
MIN_SPEEDS = 6
#: a fit that explains less of the steady commands has not converged
MIN_R2 = 0.99
NAMES = ("a0", "a1", "a2", "a3", "v0")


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
           "(log the position and the drive command every servo period, see README)",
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


def identify(logs: list[AxisLog], cfg: Config, axis: str) -> IdentResult:
    a = axis_of(cfg, axis)
    v, f = steady_points(logs, cfg, axis)
    if (v > 0).sum() < 2 or (v < 0).sum() < 2:
        raise IdentError("friction-static: eq 37 needs runs in both directions (two speeds of each sign at least)")
    F = float(np.max(np.abs(f)))
    V = float(np.max(np.abs(v)))
    lo = np.array([0.0, 0.0, 0.0, 0.0, V / 1000])
    hi = np.array([F, F, F / V, F / 2, V])

    def cost(X):
        return np.array([np.sum((model(x, v) - f) ** 2) for x in X])      # eq 32
    ic = cfg.identify
    sw = pso(cost, lo, hi, ic.pso_swarm, ic.pso_iters, ic.seed)
    ls = least_squares(lambda th: model(th, v) - f, np.clip(sw.x, lo, hi), bounds=(lo, hi), method="trf",
                       x_scale=hi - lo, xtol=1e-14, ftol=1e-14, gtol=1e-14)
    ls_cost = float(np.sum(ls.fun**2))
    best, method = (ls.x, "least_squares") if ls_cost <= sw.cost else (sw.x, "pso")
    resid = model(best, v) - f
    dof = max(len(f) - 5, 1)
    J = ls.jac
    try:
        cov = np.linalg.inv(J.T @ J) * float(resid @ resid) / dof
        se = np.sqrt(np.maximum(np.diag(cov), 0))
    except np.linalg.LinAlgError:
        se = np.full(5, np.nan)
    if not ls.success and sw.cost > 10 * ls_cost:
        raise IdentError(f"friction-static: neither fit converged ({ls.message})")
    r2 = r_squared(f, resid)
    if r2 < MIN_R2:
        raise IdentError(f"friction-static: the fit did not converge (eq 37 explains r2 = {r2:.3f} of the steady "
                         f"commands, needs {MIN_R2})")
    a0, a1, a2, a3, v0 = (float(x) for x in best)
    params = {"viscous": a2, "lugre": {"fc": a0, "fs": a1, "vs": v0, "a3": a3}}
    fit = {
        "rms_residual": math.sqrt(float(np.mean(resid**2))), "residual_unit": a.force_unit,
        "r2": r2, "n_samples": len(f), "written": method,
        "pso": {"params": dict(zip(NAMES, sw.x.tolist(), strict=True)), "cost": sw.cost,
                "evaluations": sw.evaluations},
        "least_squares": {"params": dict(zip(NAMES, ls.x.tolist(), strict=True)), "cost": ls_cost,
                          "status": int(ls.status)},
        "speeds_mm_s": v.tolist(), "steady_cmd": f.tolist(),
        "se": {"viscous": se[2], "lugre": {"fc": se[0], "fs": se[1], "vs": se[4], "a3": se[3]}},
    }
    order = np.argsort(v)
    curves = [{"title": "friction-static: steady command against speed ([Z] Fig. 25)", "x": v[order],
               "xlabel": "speed (mm/s)", "ylabel": f"steady command ({a.force_unit})", "measured": f[order],
               "fitted": model(best, v[order]), "markers": True}]
    return IdentResult("friction-static", axis, params, fit, [(lg.path, lg.sha256) for lg in logs],
                       cfg.sha256, curves)


PROCEDURE = Procedure(
    name="friction-static",
    summary="the steady friction curve a0, a1, a2, a3, v0 by particle swarm and least squares ([Z] §2.5, eq 37)",
    excite=excite, identify=identify, gcode=gcode)
