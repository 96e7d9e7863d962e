"""Helpers the procedures share: checks, jog profiles, the closed-loop runs, segment finding."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..config import Axis, Config, StepDisturbance
from ..errors import IdentError


def axis_of(cfg: Config, axis: str) -> Axis:
    """The linear axis ``axis`` of the config, or an IdentError naming the choices."""
    if axis not in cfg.axis_names:
        raise IdentError(f"--axis {axis}: not an axis of this machine (axes: {', '.join(cfg.axis_names)})")
    a = cfg.axis(axis)
    if a.rotary:
        raise IdentError(f"--axis {axis}: the identification procedures of [Z] ch. 2 are for linear "
                         f"axes; {axis} is rotary")
    return a


def need_force_drive(cfg: Config, what: str) -> None:
    """Closed-loop experiments log the drive's force command: the controller must command it."""
    from ..servo.controllers import REGISTRY

    ctl = REGISTRY[cfg.controller.type]
    if ctl.drive != "current":
        names = ", ".join(n for n, c in REGISTRY.items() if c.drive == "current")
        raise IdentError(f"{what} runs under the machine's position loop and logs its force command; "
                         f"controller.type {cfg.controller.type} commands velocity (use one of {names})")


def noise(cfg: Config, K: int, offset: int, axis: str) -> np.ndarray:
    """The config's seeded measurement noise (K,) of one axis, mm: the simulator's own stream."""
    from ..servo.loop import measurement_noise

    return measurement_noise(cfg, K, offset)[:, cfg.axis_names.index(axis)]


def ripple_force(a: Axis, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The ripple force of the config's model, [Z] eq 16–17: Σ (a_n u + b_n) sin(2π n x/p + q_n)."""
    f = np.zeros_like(np.asarray(x, float))
    for n, an, bn, qn in a.ripple.harmonics:
        f += (an * u + bn) * np.sin(2 * np.pi * n * x / a.ripple.pitch_mm + qn)
    return f


def stroke(a: Axis) -> tuple[float, float]:
    """The part of the travel the experiments use: 10 % margin at each end, mm."""
    lo, hi = a.travel
    m = 0.1 * (hi - lo)
    return lo + m, hi - m


def move_profile(x0: float, x1: float, v: float, acc: float, Ts: float) -> np.ndarray:
    """Positions (K,) of a trapezoidal move x0 → x1 at speed v and acceleration acc, at period Ts."""
    d = abs(x1 - x0)
    if d == 0:
        return np.array([x0])
    ta = v / acc
    if acc * ta * ta > d:            # triangular
        ta = np.sqrt(d / acc)
        v = acc * ta
    tc = (d - acc * ta * ta) / v
    T = 2 * ta + tc
    t = np.arange(int(np.ceil(T / Ts)) + 1) * Ts
    t = np.minimum(t, T)
    s = np.where(t < ta, 0.5 * acc * t**2,
                 np.where(t < ta + tc, 0.5 * acc * ta**2 + v * (t - ta),
                          d - 0.5 * acc * np.maximum(T - t, 0) ** 2))
    return x0 + np.sign(x1 - x0) * s


@dataclass
class Jog:
    """One closed-loop move of an experiment: target, speed (mm/s), load (force unit, opposing the motion)."""

    target: float
    speed: float
    load: float = 0.0


def run_jogs(cfg: Config, axis: str, x0: float, jogs: list[Jog], dwell_s: float = 0.3,
             rng_offset: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Simulate jogs under the config's position loop: encoder (K,), command (K,) and reference (K,), mm.

    The other axes hold still at the middle of their travel. Each load acts from the
    start of its move to its end, against the motion (a ``sim.disturbances`` step).
    """
    from ..servo.loop import simulate

    a = cfg.axis(axis)
    Ts = cfg.feed.servo_period
    acc = 0.25 * a.amax
    rest = max(1, round(dwell_s / Ts))
    parts = [np.full(rest, x0)]
    steps = []
    x = x0
    for j in jogs:
        if j.speed > a.vmax:
            raise IdentError(f"a jog at {j.speed:g} mm/s exceeds axes.{axis}.vmax_mm_s = {a.vmax:g}")
        prof = move_profile(x, j.target, j.speed, acc, Ts)
        k0 = sum(len(p) for p in parts)
        if j.load:
            sgn = np.sign(j.target - x)
            steps.append(StepDisturbance(axis, k0 * Ts, (k0 + len(prof)) * Ts, -sgn * j.load))
        parts += [prof, np.full(rest, j.target)]
        x = j.target
    q_axis = np.concatenate(parts)
    mid = [0.5 * (b.travel[0] + b.travel[1]) for b in cfg.axes]
    q = np.tile(np.array(mid, float), (len(q_axis), 1))
    i = cfg.axis_names.index(axis)
    q[:, i] = q_axis
    run_cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, disturbances=tuple(steps),
                                                               settle_max=0.0))
    res = simulate(q, run_cfg, rng_offset=rng_offset)
    K = len(q_axis)
    u = np.clip(res.cmd[:K, i], -a.force_max, a.force_max)
    return res.q_act[:K, i].copy(), u, q_axis


@dataclass(frozen=True)
class Segment:
    """A constant-speed part of a log: sample range [i0, i1), mean speed (mm/s, signed)."""

    i0: int
    i1: int
    v: float


def constant_speed_segments(x: np.ndarray, Ts: float, min_len_mm: float, tol: float = 0.02,
                            v_floor: float = 0.05) -> list[Segment]:
    """The constant-speed parts of each move: moves are split at rests and at reversals.

    Within a move, the part whose 50 ms mean velocity stays within ``tol`` (relative, at least
    ``v_floor`` mm/s) of the move's median velocity, as the longest such run; runs shorter than
    ``min_len_mm`` are dropped.
    """
    w = max(1, round(0.05 / Ts))
    if len(x) <= 2 * w + 2:
        return []
    v = (x[w:] - x[:-w]) / (w * Ts)                   # mean velocity over [k, k+w]
    moving = np.abs(v) > v_floor
    sign = np.sign(v) * moving
    out = []
    k = 0
    n = len(v)
    while k < n:
        if sign[k] == 0:
            k += 1
            continue
        j = k
        while j < n and sign[j] == sign[k]:
            j += 1
        vm = float(np.median(v[k:j]))
        good = np.abs(v[k:j] - vm) <= max(tol * abs(vm), v_floor)
        # longest run of good samples
        best, bl, start = (0, 0), 0, None
        for idx, g in enumerate(np.append(good, False)):
            if g and start is None:
                start = idx
            elif not g and start is not None:
                if idx - start > bl:
                    bl, best = idx - start, (start, idx)
                start = None
        # window j spans samples [j, j + w]: keep the samples every good window covers,
        # and drop another window at each end (the ramps' and the loop's settling)
        i0, i1 = k + best[0] + 2 * w, k + best[1] - w
        if i1 - i0 > 2 and abs(x[i1 - 1] - x[i0]) >= min_len_mm:
            seg_v = (x[i1 - 1] - x[i0]) / ((i1 - 1 - i0) * Ts)
            out.append(Segment(i0, i1, float(seg_v)))
        k = j
    return out


def whole_periods(x: np.ndarray, u: np.ndarray, pitch: float | None) -> tuple[float, int]:
    """The mean of u over the largest whole number of ripple periods in a segment (and that number).

    Without a ripple model (pitch None) the whole segment's mean, with count 0.
    """
    if pitch is None:
        return float(np.mean(u)), 0
    d = np.abs(x - x[0])
    n = int(d[-1] // pitch)
    if n < 1:
        return float("nan"), 0
    sel = d <= n * pitch
    # average over distance, not time (speed ripples): trapezoid over x
    xs, us = d[sel], u[sel]
    return float(np.trapezoid(us, xs) / (xs[-1] - xs[0])), n


def _d2_variance(lg, segs) -> float:
    """var(Δ²x)/6 over the constant-speed segments of one log, mm²: white measurement noise of
    variance σ² gives 6σ² in the second difference (1, −2, 1); the axis's own motion adds little."""
    d2 = [np.diff(lg.x[s.i0:s.i1], 2) for s in segs if s.i1 - s.i0 > 3]
    return float(np.var(np.concatenate(d2)) / 6.0) if d2 else 0.0


def noise_statistic(logs, min_len_mm: float = 0.5) -> float:
    """The logs' second-difference noise statistic (mm²; :func:`_d2_variance`), their mean."""
    vals = [_d2_variance(lg, constant_speed_segments(lg.x, lg.Ts, min_len_mm=min_len_mm)) for lg in logs]
    return float(np.mean(vals)) if vals else 0.0


def with_model_and_noise(cfg: Config, axis: str, noise_std: float, seed: int, **model) -> Config:
    """``cfg`` with axis ``axis``'s model values replaced (``viscous``, or ``lugre_<name>`` for a
    LuGre value) and its encoder noise set to ``noise_std`` (mm; 0: off), seeded by ``seed``:
    the simulated machine a procedure's noise-bias correction runs its experiment on."""
    a = cfg.axis(axis)
    lugre = dataclasses.replace(a.lugre, **{k[6:]: v for k, v in model.items() if k.startswith("lugre_")})
    rest = {k: v for k, v in model.items() if not k.startswith("lugre_")}
    a2 = dataclasses.replace(a, lugre=lugre, **rest)
    axes = tuple(a2 if b.name == axis else b for b in cfg.axes)
    sim = dataclasses.replace(cfg.sim, noise=noise_std > 0 or cfg.sim.noise, noise_std_mm=noise_std, seed=seed)
    return dataclasses.replace(cfg, axes=axes, sim=sim)
