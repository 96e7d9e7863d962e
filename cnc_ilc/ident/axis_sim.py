"""One axis of the plant, alone: the compiled kernels the excitations and the fits run.

They advance the very integrator of :mod:`cnc_ilc.servo.plant` (``advance_axis``)
on a one-row parameter array, so a model fitted here is the model ``run``
simulates. Positions are mm (rad on a rotary axis), commands the axis's force
unit, time s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from ..config import Axis, Config
from ..servo.plant import N_STATE, advance_axis, axis_row, encoder

_NO_STEPS = np.zeros((0, 4))


@dataclass(frozen=True)
class AxisModel:
    """The compiled form of one axis's plant model: parameter row (1, N_PAR), ripple (1, H, 4),
    disturbance θ(x) (1, D, 3), sub-steps per period and the period Ts, s."""

    par: np.ndarray
    rip: np.ndarray
    dist: np.ndarray
    n_sub: int
    Ts: float

    @classmethod
    def of(cls, cfg: Config, axis: str) -> AxisModel:
        a = cfg.axis(axis)
        return cls(par=axis_row(a, "current")[None, :].copy(), rip=_ripple(a), dist=_dist(a),
                   n_sub=round(cfg.feed.servo_period / cfg.sim.substep), Ts=cfg.feed.servo_period)


def _ripple(a: Axis) -> np.ndarray:
    rip = np.zeros((1, max(len(a.ripple.harmonics), 1), 4))
    for j, h in enumerate(a.ripple.harmonics):
        rip[0, j] = h
    return rip


def _dist(a: Axis) -> np.ndarray:
    dist = np.zeros((1, max(len(a.disturbance.terms), 1), 3))
    dist[0, :, 1] = 1.0
    for j, t in enumerate(a.disturbance.terms):
        dist[0, j] = t
    return dist


#: a column index of :func:`model_costs` that is no plant parameter: a constant added to the command
#: (a force offset the model does not know, e.g. the ripple's error at a rest position)
COL_CMD_OFFSET = -1


@numba.njit(cache=True, error_model="numpy")
def open_loop(cmd, par, rip, dist, steps, st, k0, n_sub, Ts, noise, out):  # pragma: no cover - compiled
    """Drive the axis in state st (1, N_STATE) with the command sequence cmd (K,), from period k0.

    out[k] is the encoder reading (plus noise[k]) before period k0 + k; st is advanced in place.
    """
    h = Ts / n_sub
    for k in range(cmd.shape[0]):
        out[k] = encoder(st[0, 0], par[0, 6]) + noise[k]
        advance_axis(0, cmd[k], (k0 + k) * Ts, par, rip, dist, steps, st, n_sub, h)


@numba.njit(cache=True, error_model="numpy", parallel=True)
def open_loop_costs(cmd, par, rip, dist, x0, n_sub, Ts, cols, thetas, x_meas):  # pragma: no cover
    """Σ (x_model − x_meas)² ([Z] eq 33) of the open-loop model for each parameter set.

    thetas (P, C) are written into the parameter columns cols (C,) of par, one row per
    particle; the particles run in parallel (each on its own state, so the result does not
    depend on the thread count).
    """
    P = thetas.shape[0]
    out = np.empty(P)
    K = cmd.shape[0]
    for p in numba.prange(P):
        pp = par.copy()
        pp[0, 6] = 0.0                          # the model predicts the true position
        off = 0.0
        for c in range(cols.shape[0]):
            if cols[c] == COL_CMD_OFFSET:
                off = thetas[p, c]
            else:
                pp[0, cols[c]] = thetas[p, c]
        x = np.empty(K)
        st = np.zeros((1, N_STATE))
        st[0, 0] = x0
        open_loop(cmd + off, pp, rip, dist, np.zeros((0, 4)), st, 0, n_sub, Ts, np.zeros(K), x)
        s = 0.0
        for k in range(K):
            d = x[k] - x_meas[k]
            s += d * d
        out[p] = s
    return out


@numba.njit(cache=True, error_model="numpy")
def static_friction(v, fc, fs, vs, visc, a3):  # pragma: no cover - compiled
    """[Z] eq 37 at velocity v: a0 sgn v + a1 e^{−(v/v0)²} sgn v + a2 v − [v < 0] a3."""
    if v == 0.0:
        return 0.0
    sg = 1.0 if v > 0.0 else -1.0
    f = (fc + fs * np.exp(-(v / vs) * (v / vs))) * sg + visc * v
    if v < 0.0:
        f -= a3
    return f


@numba.njit(cache=True, error_model="numpy")
def static_friction_curve(v, a0, a1, v0, a2, a3):  # pragma: no cover - compiled
    """:func:`static_friction` at every velocity of v (N,)."""
    out = np.empty(v.shape[0])
    for i in range(v.shape[0]):
        out[i] = static_friction(v[i], a0, a1, v0, a2, a3)
    return out


@numba.njit(cache=True, error_model="numpy")
def pd_ff_loop(ref, kp, kd, par, rip, dist, x0, n_sub, Ts, noise, ffpar, ffrip, out_x, out_cmd):  # pragma: no cover
    """The validation loop of [Z] §2.6: PD on the encoder plus friction and ripple feedforward.

    u_k = kp (r_k − x_k) + kd ((r_k − x_k) − (r_{k−1} − x_{k−1}))/Ts + F̂_s(ṙ_k) + F̂_rip(x_k, u_{k−1})

    with F̂_s the static curve of eq 37 at the reference velocity and F̂_rip eq 16–17, both from
    the feedforward model ffpar (1, N_PAR), ffrip (1, H, 4). The command is limited to ±force_max.
    """
    K = ref.shape[0]
    st = np.zeros((1, N_STATE))
    st[0, 0] = x0
    h = Ts / n_sub
    steps = np.zeros((0, 4))
    e_prev = 0.0
    u_prev = 0.0
    umax = par[0, 5]
    for k in range(K):
        x = encoder(st[0, 0], par[0, 6]) + noise[k]
        out_x[k] = x
        e = ref[k] - x
        de = (e - e_prev) / Ts if k > 0 else 0.0
        e_prev = e
        if k == 0:
            vr = (ref[1] - ref[0]) / Ts
        elif k == K - 1:
            vr = (ref[k] - ref[k - 1]) / Ts
        else:
            vr = (ref[k + 1] - ref[k - 1]) / (2.0 * Ts)
        u = kp * e + kd * de
        u += static_friction(vr, ffpar[0, 7], ffpar[0, 8], ffpar[0, 9], ffpar[0, 4], ffpar[0, 12])
        for j in range(ffrip.shape[1]):
            nh = ffrip[0, j, 0]
            if nh != 0.0:
                u += (ffrip[0, j, 1] * u_prev + ffrip[0, j, 2]) * np.sin(
                    2.0 * np.pi * nh * x / ffpar[0, 13] + ffrip[0, j, 3])
        u = min(max(u, -umax), umax)
        u_prev = u
        out_cmd[k] = u
        advance_axis(0, u, k * Ts, par, rip, dist, steps, st, n_sub, h)


def rest_state(x0: float) -> np.ndarray:
    """The axis at rest at x0, as the (1, N_STATE) state the kernels advance."""
    st = np.zeros((1, N_STATE))
    st[0, 0] = x0
    return st


def run_open_loop(model: AxisModel, cmd: np.ndarray, st: np.ndarray, k0: int = 0,
                  noise: np.ndarray | None = None, par: np.ndarray | None = None) -> np.ndarray:
    """Encoder readings (K,) under the command sequence cmd (K,); advances st (1, N_STATE) in place."""
    cmd = np.ascontiguousarray(cmd, float)
    out = np.empty(len(cmd))
    nz = np.zeros(len(cmd)) if noise is None else np.ascontiguousarray(noise, float)
    open_loop(cmd, model.par if par is None else par, model.rip, model.dist, _NO_STEPS, st, int(k0),
              model.n_sub, model.Ts, nz, out)
    return out


def run_pd_ff(model: AxisModel, ff: AxisModel, ref: np.ndarray, kp: float, kd: float,
              noise: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Encoder readings and commands (K,) of the validation loop following ref (K,), mm."""
    ref = np.ascontiguousarray(ref, float)
    x = np.empty(len(ref))
    u = np.empty(len(ref))
    nz = np.zeros(len(ref)) if noise is None else np.ascontiguousarray(noise, float)
    pd_ff_loop(ref, float(kp), float(kd), model.par, model.rip, model.dist, float(ref[0]), model.n_sub,
               model.Ts, nz, ff.par, ff.rip, x, u)
    return x, u


def model_costs(model: AxisModel, cmd: np.ndarray, x0: float, cols: np.ndarray, thetas: np.ndarray,
                x_meas: np.ndarray) -> np.ndarray:
    """[Z] eq 33 for each row of thetas (P, C) written into the parameter columns cols (C,)."""
    return open_loop_costs(np.ascontiguousarray(cmd, float), model.par, model.rip, model.dist, float(x0),
                           model.n_sub, model.Ts, np.ascontiguousarray(cols, np.int64),
                           np.ascontiguousarray(thetas, float), np.ascontiguousarray(x_meas, float))


def model_response(model: AxisModel, cmd: np.ndarray, x0: float, cols: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """The open-loop model's true position (K,) with theta written into the columns cols."""
    par = model.par.copy()
    par[0, 6] = 0.0
    cols = np.asarray(cols, int)
    theta = np.asarray(theta, float)
    par[0, cols[cols != COL_CMD_OFFSET]] = theta[cols != COL_CMD_OFFSET]
    off = float(theta[cols == COL_CMD_OFFSET].sum())
    return run_open_loop(model, np.asarray(cmd, float) + off, rest_state(x0), par=par)
