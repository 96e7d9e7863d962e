"""Servo simulation: each axis a cascade, as a commercial CNC with digital drives.

Per axis, every servo period Ts (the position loop, [L] §IV.A 500 Hz):

    v_cmd = Kv (r_k − x_enc) + kff (r_k − r_{k−1}) / Ts          (P position loop + velocity feedforward)

and every sub-step h (the drive, default 10 kHz):

    u     = sat( Kp (e_v + ∫e_v / Ti) ),   e_v = v_cmd − v        (PI velocity loop, current limit)
    m ẍ   = s·(u − F_fric − F_ripple − θ(x) − c v)                (mechanics)

with s the unit scale (1000 for kg, N and mm; 1 for rad or for the
normalised V units of [Z]). F_fric is LuGre friction, [Z] eq 29 with the
asymmetric term of eq 38, F_ripple the linear-motor ripple of [Z] eq 16–17 and
θ(x) the position-dependent repetitive disturbance of [L] Assumption 1.

Integration: the mechanics by semi-implicit (symplectic) Euler at step h. The
LuGre bristle state z is stiff (σ0|v|/g can reach 1e6 1/s); over one step v is
held and ż = v − (σ0|v|/g) z is linear in z, so z is advanced by its exact
solution, z ← z_ss + (z − z_ss) exp(−σ0|v|h/g), which is unconditionally
stable for any σ0 and h. ż for the damping term is the step's mean rate.

The velocity loop is fed back the true velocity (a high-resolution motor
encoder); the position loop and the log see the load encoder, quantised to
its resolution, plus optional seeded Gaussian noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from .config import Config

# parameter columns of the (n_axes, N_PAR) array handed to the kernel
(P_KV, P_KFF, P_KP, P_TI, P_M, P_SCALE, P_VISC, P_UMAX, P_RES, P_FC, P_FS, P_VS, P_S0, P_S1,
 P_A3, P_PITCH) = range(16)
N_PAR = 16
# state columns: x, v, z, integrator, previous reference, previous encoder
(S_X, S_V, S_Z, S_I, S_RPREV) = range(5)
N_STATE = 5
A3_VSAT = 0.1   # mm/s (or rad/s): the sat(v) of [Z] eq 38 is linear below this


def axis_params(cfg: Config) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Kernel arrays from the config: params (n, N_PAR), ripple (n, H, 4), disturbance (n, D, 3)."""
    n = len(cfg.axes)
    par = np.zeros((n, N_PAR))
    H = max([len(a.ripple.harmonics) for a in cfg.axes] + [1])
    D = max([len(a.disturbance.terms) for a in cfg.axes] + [1])
    rip = np.zeros((n, H, 4))
    dist = np.zeros((n, D, 3))
    dist[:, :, 1] = 1.0
    for i, a in enumerate(cfg.axes):
        par[i] = [a.kv, a.kff, a.vel_kp, a.vel_ti, a.inertia, a.unit_scale, a.viscous,
                  a.force_max, a.encoder_res, a.lugre.fc, a.lugre.fs, a.lugre.vs, a.lugre.sigma0,
                  a.lugre.sigma1, a.lugre.a3, a.ripple.pitch_mm]
        for j, h in enumerate(a.ripple.harmonics):
            rip[i, j] = h
        for j, t in enumerate(a.disturbance.terms):
            dist[i, j] = t
    return par, rip, dist


@numba.njit(cache=True, fastmath=False)
def servo_chunk(ref, par, rip, dist, state, noise, n_sub, Ts, out):  # pragma: no cover - compiled
    """Advance every axis through len(ref) servo periods.

    ref : (K, n) position references; state : (n, N_STATE) updated in place;
    noise : (K, n) added to the encoder reading; out : (K, n) logged encoder positions.
    """
    K, n = ref.shape
    h = Ts / n_sub
    for k in range(K):
        for i in range(n):
            kv = par[i, 0]
            kff = par[i, 1]
            kp = par[i, 2]
            ti = par[i, 3]
            minv = par[i, 5] / par[i, 4]
            visc = par[i, 6]
            umax = par[i, 7]
            res = par[i, 8]
            fc = par[i, 9]
            fs = par[i, 10]
            vs = par[i, 11]
            s0 = par[i, 12]
            s1 = par[i, 13]
            a3 = par[i, 14]
            pitch = par[i, 15]
            x = state[i, 0]
            v = state[i, 1]
            z = state[i, 2]
            integ = state[i, 3]
            r = ref[k, i]
            rprev = state[i, 4]
            # load encoder: quantised, plus optional measurement noise
            if res > 0.0:
                xe = np.floor(x / res + 0.5) * res
            else:
                xe = x
            xe += noise[k, i]
            out[k, i] = xe
            vcmd = kv * (r - xe) + kff * (r - rprev) / Ts
            state[i, 4] = r
            for _ in range(n_sub):
                ev = vcmd - v
                u = kp * (ev + integ / ti)
                if u > umax:
                    u = umax
                elif u < -umax:
                    u = -umax
                else:
                    integ += ev * h          # conditional integration: no wind-up at the limit
                # LuGre friction, [Z] eq 29/38; exact update of the stiff bristle state
                f = 0.0
                if s0 > 0.0:
                    g = fc + fs * np.exp(-(v / vs) * (v / vs))
                    av = abs(v)
                    z0 = z
                    if av > 0.0 and g > 0.0:
                        zss = g * v / (s0 * av)
                        z = zss + (z - zss) * np.exp(-s0 * av * h / g)
                    f = s0 * z + s1 * (z - z0) / h
                    sat = v / A3_VSAT
                    if sat > 1.0:
                        sat = 1.0
                    elif sat < -1.0:
                        sat = -1.0
                    f -= sat * a3
                # linear-motor force ripple, [Z] eq 16–17: g_n = a_n u + b_n
                for j in range(rip.shape[1]):
                    nh = rip[i, j, 0]
                    if nh != 0.0:
                        f += (rip[i, j, 1] * u + rip[i, j, 2]) * np.sin(nh * x / pitch + rip[i, j, 3])
                # repetitive position-dependent disturbance θ(x), [L] Assumption 1
                for j in range(dist.shape[1]):
                    amp = dist[i, j, 0]
                    if amp != 0.0:
                        f += amp * np.sin(2.0 * np.pi * x / dist[i, j, 1] + dist[i, j, 2])
                acc = minv * (u - f - visc * v)
                v += acc * h
                x += v * h
            state[i, 0] = x
            state[i, 1] = v
            state[i, 2] = z
            state[i, 3] = integ



@dataclass
class ServoResult:
    """Logged encoder positions of one simulated contour.

    q_act : ndarray (K2, n), mm and rad — one row per servo period, K2 ≥ K
    (the run-out until every axis settled); q_ref : ndarray (K2, n), the
    reference with its last sample held; steps : int — sub-steps × axes simulated.
    """

    q_ref: np.ndarray
    q_act: np.ndarray
    settled: bool
    steps: int


def initial_state(q0: np.ndarray, cfg: Config) -> np.ndarray:
    """Axes at rest at q0 (n,), with the integrator holding any static load."""
    st = np.zeros((len(cfg.axes), N_STATE))
    st[:, 0] = q0
    st[:, 4] = q0
    return st


def simulate(q_ref: np.ndarray, cfg: Config, progress=None, chunk: int = 2000,
             rng_offset: int = 0) -> ServoResult:
    """Simulate every axis following a sampled joint reference.

    Parameters
    ----------
    q_ref : ndarray (K, n), mm and rad
        Joint reference at the servo period.
    cfg : Config
    progress : callable(int), optional
        Called with the number of servo periods done since the last call.
    chunk : int
        Servo periods per kernel call (granularity of ``progress``).
    rng_offset : int
        Added to the config's noise seed (one stream per contour).

    Returns
    -------
    ServoResult
        The run goes on after the last sample, reference held, until every
        axis is within its settle tolerance and at rest (at most
        ``sim.settle_max_s``).
    """
    Ts = cfg.feed.servo_period
    n_sub = round(Ts / cfg.sim.substep)
    par, rip, dist = axis_params(cfg)
    K, n = q_ref.shape
    n_extra = int(np.ceil(cfg.sim.settle_max / Ts))
    total = K + n_extra
    if cfg.sim.noise:
        rng = np.random.default_rng(cfg.sim.seed + rng_offset)
        std = np.array([cfg.sim.noise_std_rad if a.rotary else cfg.sim.noise_std_mm
                        for a in cfg.axes])
        noise = rng.standard_normal((total, n)) * std
    else:
        noise = np.zeros((total, n))
    tol = np.array([cfg.sim.settle_tol * (0.01 if a.rotary else 1.0) for a in cfg.axes])
    tol = np.maximum(tol, 2 * par[:, P_RES])
    state = initial_state(q_ref[0], cfg)
    out = np.empty((total, n))
    ref_full = np.empty((total, n))
    ref_full[:K] = q_ref
    ref_full[K:] = q_ref[-1]
    k = 0
    settled = False
    while k < total:
        m = min(chunk, total - k) if k < K else min(50, total - k)
        if k < K:
            m = min(m, K - k)
        servo_chunk(ref_full[k:k + m], par, rip, dist, state, noise[k:k + m], n_sub, Ts, out[k:k + m])
        k += m
        if progress is not None:
            progress(m)
        if k >= K:
            err = np.abs(state[:, 0] - q_ref[-1])
            vel = np.abs(state[:, 1]) * Ts
            if np.all(err < tol) and np.all(vel < tol):
                settled = True
                break
    return ServoResult(ref_full[:k], out[:k], settled, k * n_sub * n)
