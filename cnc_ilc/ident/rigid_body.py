"""``rigid-body``: inertia, viscous and Coulomb friction from open-loop command steps ([Z] §2.4).

Model ([Z] eq 21–27, with eq 18's ripple removed by the config's ripple model,
so run ``ripple`` first): at speed, in one direction d,

    v(k+1) = p_d v(k) + β u(k) − β f0,   p_d = exp(−Ts b c_vis),  β = (1 − p_d)/c_vis,  f0 = d·F_c

with b = 1/inertia (× the unit scale), c_vis the viscous coefficient and F_c the
Coulomb level in that direction (a0, plus a3 for negative motion, eq 37).

Departures from eq 28, each for a reason:
- the log's velocity is the encoder difference over a period, a *mean* velocity,
  for which the exact zero-order-hold recursion carries both periods' commands:
  v̄(k+1) = p_d v̄(k) + β1 u(k+1) + β0 u(k) + γ, β = β1 + β0;
- the regression is solved by instrumental variables (instrument v̄(k−2)):
  v̄(k) and v̄(k+1) share an encoder reading, so plain least squares is biased by
  the measurement noise (by 8 % in viscous at 0.05 µm noise on the micro mill).

Samples slower than ``identify.rigid_body.v_min_mm_s`` (Stribeck, pre-sliding) and
in the other direction (the returns) are left out.
"""

from __future__ import annotations

import math

import numpy as np

from ..config import Config
from ..errors import IdentError
from .axis_sim import AxisModel, rest_state, run_open_loop
from .base import AxisLog, Excitation, IdentResult, Procedure, r_squared
from .common import axis_of, noise, ripple_force, stroke

#: fewest usable samples
MIN_SAMPLES = 50


def excite(cfg: Config, axis: str) -> Excitation:
    """Open-loop command steps: drive, coast, drive … across the stroke in direction d, brake; return.

    The levels come from the config's model: drive = d (F_c + m a) with a = accel_frac · amax,
    coast = 0.3 d F_c; the switching is on the encoder's 10 ms velocity, between 0.6 and
    0.24 vmax; braking starts where the config's model says it stops inside the stroke.
    """
    a = axis_of(cfg, axis)
    rb = cfg.identify.rigid_body
    model = AxisModel.of(cfg, axis)
    Ts = model.Ts
    d = rb.direction
    lo, hi = stroke(a)
    fc = a.lugre.fc + max(a.lugre.a3, 0.0)
    acc = rb.accel_frac * a.amax
    f_acc = a.inertia * acc / a.unit_scale
    if fc + f_acc >= a.force_max:
        raise IdentError(f"identify.rigid_body.accel_frac: {rb.accel_frac:g} needs {fc + f_acc:.4g} > "
                         f"axes.{axis}.force_max = {a.force_max:g}; lower it")
    v_top, v_low = 0.6 * a.vmax, 0.24 * a.vmax
    xs, us = [], []
    st = rest_state(hi if d < 0 else lo)
    nz = noise(cfg, 400000, 11, axis)
    k = 0
    w = max(1, round(0.01 / Ts))
    for _s in range(rb.strokes):
        for direction in (d, -d):                       # the stroke, then the return
            _start, stop = (hi, lo) if direction < 0 else (lo, hi)
            c = a.lugre.fc + (a.lugre.a3 if direction < 0 else 0.0)
            levels = {"drive": direction * (c + f_acc), "coast": direction * 0.3 * c,
                      "brake": -direction * f_acc, "rest": 0.0}
            mode = "drive"
            n_rest = 0
            while mode != "done":
                if k >= len(nz):
                    raise IdentError("rigid-body excitation did not finish (check the axis's model and limits)")
                xk = run_open_loop(model, [levels[mode]], st, k, nz[k:k + 1])[0]
                xs.append(xk)
                us.append(levels[mode])
                k += 1
                v = direction * (xs[-1] - xs[-1 - w]) / (w * Ts) if len(xs) > w else 0.0
                x_left = direction * (stop - xk)
                brake_dist = v * v / (2.0 * (acc + c / a.inertia * a.unit_scale))
                if mode in ("drive", "coast") and x_left <= brake_dist:
                    mode = "brake"
                elif mode == "drive" and v >= v_top:
                    mode = "coast"
                elif mode == "coast" and v <= v_low:
                    mode = "drive"
                elif mode == "brake" and v <= 0.02 * v_low:
                    mode = "rest"
                elif mode == "rest":
                    n_rest += 1
                    if n_rest > round(0.2 / Ts):
                        mode = "done"
            if not (a.travel[0] <= st[0, 0] <= a.travel[1]):
                raise IdentError(f"rigid-body excitation left the travel of {axis} (at {st[0, 0]:.3f} mm)")
    return Excitation("rigid-body", axis, Ts, np.array(xs), np.array(us),
                      meta={"direction": "negative" if d < 0 else "positive", "config_sha256": cfg.sha256[:16]})


def _rows(log: AxisLog, cfg: Config, axis: str, d: int):
    a = cfg.axis(axis)
    Ts = log.Ts
    v = np.diff(log.x) / Ts                                       # v̄(j): mean over period j
    xm = 0.5 * (log.x[1:] + log.x[:-1])
    ue = log.u[:-1] - ripple_force(a, xm, log.u[:-1])            # eq 18: ripple removed
    sat = np.abs(log.u[:-1]) >= a.force_max * (1 - 1e-9)
    j = np.arange(2, len(v) - 1)
    ok = ((d * v[j - 2] > cfg.identify.rigid_body.v_min) & (d * v[j] > cfg.identify.rigid_body.v_min)
          & (d * v[j + 1] > cfg.identify.rigid_body.v_min) & ~sat[j] & ~sat[j + 1])
    j = j[ok]
    A = np.column_stack([v[j], np.ones(len(j)), ue[j + 1], ue[j]])
    Z = np.column_stack([v[j - 2], np.ones(len(j)), ue[j + 1], ue[j]])
    return A, Z, v[j + 1], Ts


def identify(logs: list[AxisLog], cfg: Config, axis: str) -> IdentResult:
    a = axis_of(cfg, axis)
    d = cfg.identify.rigid_body.direction
    blocks = [_rows(lg, cfg, axis, d) for lg in logs]
    for lg, b in zip(logs, blocks, strict=True):
        if len(b[2]) < MIN_SAMPLES:
            raise IdentError(f"{lg.path}: {len(b[2])} samples move faster than "
                             f"identify.rigid_body.v_min_mm_s = {cfg.identify.rigid_body.v_min:g} in the "
                             f"{'negative' if d < 0 else 'positive'} direction; rigid-body needs {MIN_SAMPLES}")
    Ts = blocks[0][3]
    if any(abs(b[3] - Ts) > 1e-6 * Ts for b in blocks):
        raise IdentError("the logs have different servo periods")
    A = np.vstack([b[0] for b in blocks])
    Z = np.vstack([b[1] for b in blocks])
    y = np.concatenate([b[2] for b in blocks])
    ZA = Z.T @ A
    if np.linalg.cond(ZA) > 1e14:
        raise IdentError("rigid-body: the regression is singular (the log has no command steps at speed)")
    th = np.linalg.solve(ZA, Z.T @ y)
    resid = y - A @ th
    derived = _derived(th, Ts, d, a.unit_scale)
    se = _jackknife_se(A, Z, y, Ts, d, a.unit_scale)
    p_d, beta, b_gain, c_vis, level, inertia = derived
    if not (0 < p_d < 1 and beta > 0 and c_vis > 0 and math.isfinite(inertia)):
        raise IdentError(f"rigid-body: the fit did not converge to a physical model (p_d = {p_d:.6g}, "
                         f"β = {beta:.4g}); the log needs faster motion or more command steps")
    a3 = a.lugre.a3 if d < 0 else 0.0
    params = {"inertia": inertia, "viscous": c_vis, "lugre": {"fc": level - a3}}
    fit = {
        "rms_residual": math.sqrt(float(np.mean(resid**2))), "residual_unit": "mm/s",
        "r2": r_squared(y, resid), "n_samples": len(y),
        "p_d": p_d, "b": b_gain, "beta": beta, "gamma": th[1],
        "coulomb_level": level, "direction": "negative" if d < 0 else "positive",
        "a3_assumed": a3, "Ts_s": Ts,
        "se": {"inertia": se[5], "viscous": se[3], "lugre": {"fc": se[4]}, "p_d": se[0], "b": se[2]},
    }
    first = blocks[0]
    curves = [{"title": "rigid-body: velocity one period ahead ([Z] Fig. 23)", "x": np.arange(len(first[2])) * Ts,
               "xlabel": "fitted sample time (s)", "ylabel": "mm/s", "measured": first[2],
               "fitted": first[0] @ th}]
    return IdentResult("rigid-body", axis, params, fit, [(lg.path, lg.sha256) for lg in logs], cfg.sha256,
                       curves)


def _jackknife_se(A: np.ndarray, Z: np.ndarray, y: np.ndarray, Ts: float, d: int, scale: float,
                  blocks: int = 10) -> np.ndarray:
    """Standard errors of the derived parameters by the delete-one-block jackknife over
    contiguous blocks: the equation error is the encoder noise differenced twice, serially
    correlated, for which the white-noise formula overstates the errors fourfold."""
    edges = np.linspace(0, len(y), blocks + 1).astype(int)
    est = []
    for b in range(blocks):
        keep = np.ones(len(y), bool)
        keep[edges[b]:edges[b + 1]] = False
        th = np.linalg.solve(Z[keep].T @ A[keep], Z[keep].T @ y[keep])
        est.append(_derived(th, Ts, d, scale))
    est = np.array(est)
    return np.sqrt((blocks - 1) / blocks * np.sum((est - est.mean(axis=0)) ** 2, axis=0))


def _derived(th: np.ndarray, Ts: float, d: int, scale: float) -> np.ndarray:
    """(p_d, β, b, c_vis, Coulomb level, inertia) from θ = (p_d, γ, β1, β0) ([Z] eq 24–27)."""
    p, g, b1, b0 = th
    beta = b1 + b0
    c_vis = (1 - p) / beta
    b = -math.log(p) / (Ts * c_vis) if 0 < p < 1 and c_vis > 0 else float("nan")
    level = -g / (beta * d)                   # γ = −β f0, f0 = d · level
    return np.array([p, beta, b, c_vis, level, scale / b])


PROCEDURE = Procedure(
    name="rigid-body",
    summary="inertia, viscous and Coulomb friction from open-loop command steps ([Z] §2.4, eq 23–28)",
    excite=excite, identify=identify, gcode=None)
