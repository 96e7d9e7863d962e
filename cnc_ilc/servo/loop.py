"""The servo loop: controller and plant apart, advanced together one servo period at a time.

Each period k: every axis's encoder is read (:mod:`.plant`), the controller
(one of :mod:`.controllers`) computes every axis's drive command from the
reference and the readings, and the plant's drives and mechanics advance
through the period's sub-steps. The loop is compiled once against the
controller step's function type (:data:`.controllers.base.STEP_TYPE`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numba import types

from ..config import Config
from .controllers import REGISTRY
from .controllers.base import STEP_TYPE
from .plant import advance_axis, encoder, initial_plant_state, plant_params, settle_tolerance

_F2 = types.float64[:, ::1]
_F3 = types.float64[:, :, ::1]
_F1 = types.float64[::1]
_B1 = types.boolean[::1]


@numba.njit(types.void(STEP_TYPE, types.int64, types.int64, _F3, _F2, _F2, _F3, _F3, _F2, _F2, _F1, _F1,
                       _F2, _F2, types.int64, types.float64, _F2, _F2, _B1), cache=True, error_model="numpy")
def run_periods(step, k0, k1, ref, geo, par, rip, dist, steps, pstate, cpar, cstate, noise, force, n_sub, Ts,
                out, cmd_out, sat_out):  # pragma: no cover - compiled
    """Advance controller and plant through servo periods k0 … k1−1 (rows of ref, geo and out).

    Row k − k0 of ``noise`` is added to period k's encoder readings, of ``force`` to its axes'
    disturbance force (the chunk's rows of :class:`NoiseSource`)."""
    n = ref.shape[1]
    enc = np.empty(n)
    cmd = np.empty(n)
    h = Ts / n_sub
    for k in range(k0, k1):
        for i in range(n):
            enc[i] = encoder(pstate[i, 0], par[i, 6]) + noise[k - k0, i]
            out[k, i] = enc[i]
        step(k, Ts, ref, geo, enc, cpar, cstate, cmd)
        sat = False
        for i in range(n):
            cmd_out[k, i] = cmd[i]
            if advance_axis(i, cmd[i], k * Ts, par, rip, dist, steps, pstate, n_sub, h, force[k - k0, i]):
                sat = True
        sat_out[k] = sat


@dataclass
class ServoResult:
    """Logged encoder positions and drive commands of one simulated contour.

    Attributes
    ----------
    q_ref : ndarray (K2, n), mm and rad
        The reference with its last sample held over the run-out.
    q_act : ndarray (K2, n), mm and rad
        One row per servo period, K2 ≥ K (the run-out until every axis settled).
    cmd : ndarray (K2, n)
        The drive command per period: mm/s or rad/s (velocity drive) or the axis's
        force unit (current drive).
    saturated : ndarray (K2,) of bool
        Periods in which any axis's drive was at its limit.
    frame_cost : ndarray (K2,) or None
        The moving frame's cost |Δn|² + |Δb|² per period ([Z] eq 96), for controllers
        that choose a frame.
    settled : bool
    steps : int
        Sub-steps × axes simulated.
    """

    q_ref: np.ndarray
    q_act: np.ndarray
    cmd: np.ndarray
    saturated: np.ndarray
    frame_cost: np.ndarray | None
    settled: bool
    steps: int


def reference_rows(q_ref: np.ndarray, Ts: float) -> np.ndarray:
    """Position, velocity and acceleration (K, n, 3) of a sampled reference (K, n), mm and s.

    Central differences; the reference is at rest before its first and after its last sample.
    """
    q = np.vstack([q_ref[:1], q_ref, q_ref[-1:]])
    out = np.empty((*q_ref.shape, 3))
    out[:, :, 0] = q_ref
    out[:, :, 1] = (q[2:] - q[:-2]) / (2.0 * Ts)
    out[:, :, 2] = (q[2:] - 2.0 * q[1:-1] + q[:-2]) / Ts**2
    return out


def frenet_frames(d1: np.ndarray, d2: np.ndarray) -> np.ndarray:
    """Frenet frames (K, 9): unit tangent, principal normal and binormal from path derivatives.

    Parameters
    ----------
    d1, d2 : ndarray (K, 3)
        First and second derivative of the tool tip with respect to any path parameter.

    Where the curvature vanishes (a straight span) the principal normal is
    undefined; the last defined one is kept, made normal to the tangent
    (zhao-spec §2.4: this is where the Frenet frame flips).
    """
    K = len(d1)
    t = d1 / np.maximum(np.linalg.norm(d1, axis=1), 1e-300)[:, None]
    kn = d2 - np.sum(d2 * t, axis=1)[:, None] * t
    mag = np.linalg.norm(kn, axis=1)
    scale = np.maximum(np.linalg.norm(d2, axis=1), np.linalg.norm(d1, axis=1) ** 2)
    good = mag > 1e-9 * np.maximum(scale, 1e-300)
    nrm = np.zeros((K, 3))
    nrm[good] = kn[good] / mag[good, None]
    if not good.all():
        # undefined normal: the last defined one (+Z before any), orthogonalised to the tangent
        last = np.maximum.accumulate(np.where(good, np.arange(K), -1))
        src = np.where((last >= 0)[:, None], nrm[np.maximum(last, 0)], np.array([0.0, 0.0, 1.0]))
        v = src - np.sum(src * t, axis=1)[:, None] * t
        for alt in ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]):   # tangent along the fallback itself
            weak = np.linalg.norm(v, axis=1) < 1e-9
            v[weak] = np.cross(t[weak], alt)
        nrm[~good] = (v / np.linalg.norm(v, axis=1)[:, None])[~good]
    b = np.cross(t, nrm)
    return np.hstack([t, nrm, b])


def sampled_frames(q_ref: np.ndarray) -> np.ndarray:
    """Frenet frames (K, 9) of a sampled tool-tip path (K, ≥3) by finite differences (xyz machines)."""
    P = np.asarray(q_ref, float)[:, :3]
    if len(P) < 3:
        return np.tile(np.array([1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]), (len(P), 1))
    d1 = np.gradient(P, axis=0)
    d2 = np.gradient(d1, axis=0)
    # rest at the ends: carry the nearest moving sample's direction
    sp = np.linalg.norm(d1, axis=1)
    moving = np.flatnonzero(sp > 1e-12 * max(sp.max(), 1e-300))
    if len(moving) == 0:
        return np.tile(np.array([1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]), (len(P), 1))
    idx = moving[np.clip(np.searchsorted(moving, np.arange(len(P))), 0, len(moving) - 1)]
    return frenet_frames(d1[idx], d2[idx])


def _padded(a: np.ndarray, total: int) -> np.ndarray:
    out = np.empty((total, *a.shape[1:]))
    out[:len(a)] = a
    out[len(a):] = a[-1]
    return out


class NoiseSource:
    """The encoder noise and the non-repeating drive disturbance of ``sim.noise``, chunk by chunk.

    The encoder noise is white, ``std_mm`` / ``std_rad`` rms, from the stream
    ``sim.noise.seed + rng_offset`` (``run_key`` None: the identification procedures') or
    (seed, rng_offset, run_key) (:func:`run_key`: a new realisation for every program run).
    The disturbance is white noise through a first-order low-pass of ``bandwidth_hz`` (an AR(1)
    sequence at the servo period, started in its stationary distribution), ``force_std``
    (linear axes, N) or ``torque_std`` (rotary, N·m) rms, held over each period, from a stream of
    its own, so the encoder noise does not depend on it. Chunks concatenate to one draw: the
    values do not depend on the chunk sizes. Zeros when ``sim.noise.enabled`` is false.
    """

    def __init__(self, cfg: Config, rng_offset: int = 0, run_key: int | tuple[int, ...] | None = None):
        sm = cfg.sim
        self.n = len(cfg.axes)
        self.on = sm.noise
        self.std = np.array([sm.noise_std_rad if a.rotary else sm.noise_std_mm for a in cfg.axes])
        self.fstd = np.array([sm.noise_torque_std if a.rotary else sm.noise_force_std for a in cfg.axes])
        self.a = float(np.exp(-2.0 * np.pi * sm.noise_bandwidth_hz * cfg.feed.servo_period))
        key = [sm.seed, rng_offset] if run_key is None else [sm.seed, rng_offset, *np.atleast_1d(run_key).tolist()]
        self.rng = (np.random.default_rng(sm.seed + rng_offset) if run_key is None
                    else np.random.default_rng(key))
        self.frng = np.random.default_rng([*key, 1])
        self.zi = None

    def next(self, m: int) -> tuple[np.ndarray, np.ndarray]:
        """The next m periods' encoder noise and disturbance force, (m, n) each."""
        from scipy.signal import lfilter

        if not self.on:
            return np.zeros((m, self.n)), np.zeros((m, self.n))
        meas = self.rng.standard_normal((m, self.n)) * self.std
        if not self.fstd.any():
            return meas, np.zeros((m, self.n))
        a = self.a
        if self.zi is None:
            self.zi = a * self.frng.standard_normal((1, self.n))
        w = self.frng.standard_normal((m, self.n))
        f, self.zi = lfilter([np.sqrt(1.0 - a * a)], [1.0, -a], w, axis=0, zi=self.zi)
        return meas, np.ascontiguousarray(f * self.fstd)


def measurement_noise(cfg: Config, total: int, rng_offset: int) -> np.ndarray:
    """The encoder noise (total, n) of ``sim.noise``, mm or rad per axis (see :class:`NoiseSource`)."""
    return NoiseSource(cfg, rng_offset).next(total)[0]


def run_key(iteration: int, repeat: int = 0) -> tuple[int, int]:
    """The noise stream of one run of a program: the learning iteration the program belongs to
    (:attr:`~cnc_ilc.gcode.model.Program.iteration`, 0 for a part program) and which run of it this is
    (``repeat``: 0, or 1 for the second run the noise floor is measured from).

    Every program a learning loop writes is a new run with its own noise (non-repeating);
    rerunning the same program gives the same figures (determinism). The key names the run, not
    its samples: an earlier key hashed the reference's bytes, so a last-bit difference between two
    machines (or a 1e-9 mm change of one coordinate) drew a wholly different realisation and could
    flip a learning run's outcome (issue 20).
    """
    return int(iteration), int(repeat)


def simulate(q_ref: np.ndarray, cfg: Config, progress=None, chunk: int = 2000,
             rng_offset: int = 0, frames: np.ndarray | None = None,
             run_key: tuple[int, ...] | None = None, arrive: np.ndarray | None = None) -> ServoResult:
    """Simulate the configured controller and plant following a sampled joint reference.

    Parameters
    ----------
    q_ref : ndarray (K, n), mm and rad
        Joint reference at the servo period.
    cfg : Config
        ``cfg.controller`` picks the controller; ``cfg.axes`` the plant.
    progress : callable(int), optional
        Called with the number of servo periods done since the last call.
    chunk : int
        Servo periods per kernel call (granularity of ``progress``).
    rng_offset : int
        Added to the config's noise seed (one stream per contour).
    run_key : tuple of int, optional
        Makes the noise streams those of one run (see :func:`run_key`).
    arrive : ndarray (n,), optional
        Signs of the axes' last motion before the reference starts (``sim.start: approach``):
        the plant starts loaded by it (:func:`~.plant.initial_plant_state`); velocity drives only
        (the config refuses ``approach`` with a current-drive controller).
    frames : ndarray (K, 9), optional
        The path's Frenet frames (tangent, normal, binormal) in workpiece frame;
        by default from finite differences of ``q_ref``'s first three columns.

    Returns
    -------
    ServoResult
        The run goes on after the last sample, reference held, until every
        axis is within its settle tolerance (:func:`~.plant.settle_tolerance`)
        of the last reference sample and moves less than that tolerance per
        servo period (at most ``sim.settle_max_s``).
    """
    ctl = REGISTRY[cfg.controller.type]
    settings = cfg.controller.settings
    Ts = cfg.feed.servo_period
    n_sub = round(Ts / cfg.sim.substep)
    par, rip, dist, steps = plant_params(cfg, ctl.drive)
    K, n = q_ref.shape
    total = K + int(np.ceil(cfg.sim.settle_max / Ts))
    if not ctl.kinematics:          # joint-space controllers: no path frame needed
        geo = np.tile(np.eye(3).ravel(), (len(q_ref), 1))
    else:
        geo = sampled_frames(q_ref) if frames is None else np.asarray(frames, float)
    geo, cost = ctl.geometry(settings, geo)
    geo = np.ascontiguousarray(_padded(geo, total))
    ref = np.ascontiguousarray(reference_rows(_padded(q_ref, total), Ts))
    ref[K:, :, 1:] = 0.0            # at rest over the run-out
    noise = NoiseSource(cfg, rng_offset, run_key)
    tol = settle_tolerance(cfg)
    pstate = initial_plant_state(q_ref[0], par, arrive)
    cpar = np.ascontiguousarray(ctl.params(settings, cfg), dtype=float)
    cstate = np.ascontiguousarray(ctl.initial_state(settings, cfg, q_ref[0]), dtype=float)
    out = np.empty((total, n))
    cmd = np.empty((total, n))
    sat = np.zeros(total, dtype=bool)
    k = 0
    settled = False
    while k < total:
        m = min(chunk, total - k) if k < K else min(50, total - k)
        if k < K:
            m = min(m, K - k)
        meas, force = noise.next(m)
        run_periods(ctl.step, k, k + m, ref, geo, par, rip, dist, steps, pstate, cpar, cstate, meas,
                    force, n_sub, Ts, out, cmd, sat)
        k += m
        if progress is not None:
            progress(m)
        if k >= K:
            err = np.abs(pstate[:, 0] - q_ref[-1])
            vel = np.abs(pstate[:, 1]) * Ts
            if np.all(err < tol) and np.all(vel < tol):
                settled = True
                break
    fc = None
    if cost is not None:
        fc = _padded(cost, total)[:k]
    return ServoResult(ref[:k, :, 0].copy(), out[:k], cmd[:k], sat[:k], fc, settled, k * n_sub * n)
