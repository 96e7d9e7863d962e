"""The plant: per axis, drive + mechanics + encoder, advanced one servo period at a time.

Per axis and sub-step h (default 10 kHz), with u the drive force:

    velocity drive:  u = sat( Kp (e_v + ∫e_v / Ti) ),  e_v = v_cmd − v   (PI velocity loop, current limit)
    current drive:   u = sat( u_cmd )                                   (force / current command)
    m ẍ = s·(u + d(t) + w(t) − F_fric − F_ripple − θ(x) − c v)           (mechanics)

with s the unit scale (1000 for kg, N and mm; 1 for rad or for the normalised
V units of [Z]), d(t) the step disturbances of ``sim.disturbances`` and w(t)
the non-repeating disturbance of ``sim.noise`` (held over each servo period).

- F_fric: LuGre friction, [Z] eq 29, with the asymmetric term of eq 38 acting
  in one direction only (zhao-spec §5 item 15): F −= a3 · sat⁻(v), where
  sat⁻(v) = 1 for v ≤ −v_b, −v/v_b for −v_b < v < 0 and 0 for v ≥ 0, which
  *raises* |F| by a3 for negative motion, as eq 37 does (v_b = 0.05 mm/s, [Z]).
- F_ripple: linear-motor force ripple, [Z] eq 16–17, read as
  Σ (a_n u + b_n) sin(2π n x / p + q_n) with p the pitch in mm (zhao-spec §5
  item 17: the printed spatial frequencies are n/p in cycles/mm).
- θ(x): the position-dependent repetitive disturbance of [L] Assumption 1.

Integration: the mechanics by semi-implicit (symplectic) Euler at step h. The
LuGre bristle state z is stiff (σ0|v|/g can reach 1e6 1/s); over one step v is
held and ż = v − (σ0|v|/g) z is linear in z, so z is advanced by its exact
solution, z ← z_ss + (z − z_ss) exp(−σ0|v|h/g), which is unconditionally
stable for any σ0 and h. ż for the damping term is the step's mean rate.

The velocity loop of the velocity drive is fed back the true velocity (a
high-resolution motor encoder); the controller and the log see the load
encoder, quantised to its resolution, plus optional seeded Gaussian noise.
"""

from __future__ import annotations

import numba
import numpy as np

from ..config import Config

#: parameter columns of the (n_axes, N_PAR) plant array
(P_KP, P_TI, P_M, P_SCALE, P_VISC, P_UMAX, P_RES, P_FC, P_FS, P_VS, P_S0, P_S1,
 P_A3, P_PITCH, P_DRIVE) = range(15)
N_PAR = 15
#: state columns: position, velocity, bristle z, velocity-loop integrator
(S_X, S_V, S_Z, S_I) = range(4)
N_STATE = 4
#: v_b of [Z] eq 38, mm/s (rad/s on a rotary axis): the asymmetric term ramps in below it
A3_VB = 0.05
DRIVE_VELOCITY = 0.0
DRIVE_CURRENT = 1.0
DRIVES = {"velocity": DRIVE_VELOCITY, "current": DRIVE_CURRENT}


def plant_params(cfg: Config, drive: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Kernel arrays: params (n, N_PAR), ripple (n, H, 4), disturbance θ(x) (n, D, 3), steps (S, 4).

    ``steps`` rows are (axis index, start_s, end_s, force) of ``sim.disturbances``.
    """
    n = len(cfg.axes)
    par = np.zeros((n, N_PAR))
    H = max([len(a.ripple.harmonics) for a in cfg.axes] + [1])
    D = max([len(a.disturbance.terms) for a in cfg.axes] + [1])
    rip = np.zeros((n, H, 4))
    dist = np.zeros((n, D, 3))
    dist[:, :, 1] = 1.0
    for i, a in enumerate(cfg.axes):
        par[i] = axis_row(a, drive)
        for j, h in enumerate(a.ripple.harmonics):
            rip[i, j] = h
        for j, t in enumerate(a.disturbance.terms):
            dist[i, j] = t
    names = cfg.axis_names
    steps = np.array([[names.index(s.axis), s.start_s, s.end_s, s.force] for s in cfg.sim.disturbances],
                     dtype=float).reshape(-1, 4)
    return par, rip, dist, steps


def axis_row(a, drive: str) -> np.ndarray:
    """One axis's row (N_PAR,) of the plant parameter array."""
    return np.array([a.vel_kp, a.vel_ti, a.inertia, a.unit_scale, a.viscous, a.force_max,
                     a.encoder_res, a.lugre.fc, a.lugre.fs, a.lugre.vs, a.lugre.sigma0,
                     a.lugre.sigma1, a.lugre.a3, a.ripple.pitch_mm, DRIVES[drive]], dtype=float)


def initial_plant_state(q0: np.ndarray, par: np.ndarray | None = None,
                        arrive: np.ndarray | None = None) -> np.ndarray:
    """Axes at rest at q0 (n,), mm and rad.

    Unloaded (bristles undeflected, integrators empty) unless ``arrive`` (n,) gives the sign of
    each axis's last motion: then as an axis stands after sliding to a stop in that direction,
    its LuGre bristle at z = ±(fc + fs)/σ0 ([Z] eq 29 as v → 0) and its velocity loop's
    integrator holding the bristle force σ0 z (``par``: the plant array of :func:`plant_params`,
    velocity drives).
    """
    st = np.zeros((len(q0), N_STATE))
    st[:, S_X] = q0
    if arrive is None or par is None:
        return st
    for i, d in enumerate(arrive):
        if d == 0.0 or par[i, P_S0] <= 0.0:
            continue
        z = d * (par[i, P_FC] + par[i, P_FS]) / par[i, P_S0]
        st[i, S_Z] = z
        st[i, S_I] = par[i, P_S0] * z * par[i, P_TI] / par[i, P_KP]
    return st


@numba.njit(cache=True)
def encoder(x, res):  # pragma: no cover - compiled
    """The load encoder's reading of position x: quantised to res (0: ideal)."""
    if res > 0.0:
        return np.floor(x / res + 0.5) * res
    return x


@numba.njit(cache=True)
def step_force(steps, i, t):  # pragma: no cover - compiled
    """Sum of the step disturbances acting on axis i at time t, s."""
    d = 0.0
    for j in range(steps.shape[0]):
        if int(steps[j, 0]) == i and steps[j, 1] <= t < steps[j, 2]:
            d += steps[j, 3]
    return d


@numba.njit(cache=True, inline="always", error_model="numpy")
def advance_axis(i, cmd, t, par, rip, dist, steps, state, n_sub, h, extra=0.0):  # pragma: no cover - compiled
    """Advance axis i through one servo period under drive command cmd; True if the drive saturated.

    ``extra``: a further disturbance force on the axis over the period (the non-repeating one of
    ``sim.noise``), in the axis's force unit."""
    kp = par[i, 0]
    ti = par[i, 1]
    minv = par[i, 3] / par[i, 2]
    visc = par[i, 4]
    umax = par[i, 5]
    fc = par[i, 7]
    fs = par[i, 8]
    vs = par[i, 9]
    s0 = par[i, 10]
    s1 = par[i, 11]
    a3 = par[i, 12]
    pitch = par[i, 13]
    current = par[i, 14] != 0.0
    nrip = rip.shape[1]
    ndist = dist.shape[1]
    x = state[i, 0]
    v = state[i, 1]
    z = state[i, 2]
    integ = state[i, 3]
    d = step_force(steps, i, t) + extra
    sat = False
    for _ in range(n_sub):
        if current:
            u = cmd
            if u >= umax:
                u = umax
                sat = True
            elif u <= -umax:
                u = -umax
                sat = True
        else:
            ev = cmd - v
            u = kp * (ev + integ / ti)
            if u > umax:
                u = umax
                sat = True
            elif u < -umax:
                u = -umax
                sat = True
            else:
                integ += ev * h          # conditional integration: no wind-up at the limit
        f = 0.0
        if s0 > 0.0:
            # LuGre friction, [Z] eq 29/38; exact update of the stiff bristle state
            g = fc + fs * np.exp(-(v / vs) * (v / vs))
            av = abs(v)
            z0 = z
            if av > 0.0 and g > 0.0:
                zss = g * v / (s0 * av)
                z = zss + (z - zss) * np.exp(-s0 * av * h / g)
            f = s0 * z + s1 * (z - z0) / h
            if v < 0.0 and a3 != 0.0:    # asymmetric: raises the friction of negative motion only
                f -= min(-v / A3_VB, 1.0) * a3
        # linear-motor force ripple, [Z] eq 16–17 with the 2π of zhao-spec §5: g_n = a_n u + b_n
        for j in range(nrip):
            nh = rip[i, j, 0]
            if nh != 0.0:
                f += (rip[i, j, 1] * u + rip[i, j, 2]) * np.sin(2.0 * np.pi * nh * x / pitch + rip[i, j, 3])
        # repetitive position-dependent disturbance θ(x), [L] Assumption 1
        for j in range(ndist):
            amp = dist[i, j, 0]
            if amp != 0.0:
                f += amp * np.sin(2.0 * np.pi * x / dist[i, j, 1] + dist[i, j, 2])
        acc = minv * (u + d - f - visc * v)
        v += acc * h
        x += v * h
    state[i, 0] = x
    state[i, 1] = v
    state[i, 2] = z
    state[i, 3] = integ
    return sat


def settle_tolerance(cfg: Config) -> np.ndarray:
    """Per-axis settle tolerance (n,), mm or rad: ``sim.settle_tol_mm`` (×0.01 rad/mm on rotary axes),
    at least two encoder counts."""
    tol = np.array([cfg.sim.settle_tol * (0.01 if a.rotary else 1.0) for a in cfg.axes])
    res = np.array([a.encoder_res for a in cfg.axes])
    return np.maximum(tol, 2 * res)


