"""``pid``: [Z]'s baseline (§3.4, zhao-spec §2.1), a PID per axis on the current drive.

    e_k = r_k − x_enc,k
    u_k = k_p e_k + k_d (e_k − e_{k−1}) / Ts + k_i Σ e_j Ts

Gains in force unit per mm, per (mm/s) and per (mm·s): V/mm, V/(mm/s) and
V/(mm·s) on the micro mill ([Z]: X 600, 2.5, 50; Y 400, 1.6, 40). The derivative
acts on the error, so it carries the reference velocity; there is no other
feedforward ([Z]: "the PID uses no contour error"). The integral stops while
the command is at the drive limit (conditional integration, no wind-up).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from .base import STEP_SIG, ControllerType


@dataclass(frozen=True)
class AxisPid:
    """PID gains of one axis: kp (force/mm), kd (force/(mm/s)), ki (force/(mm·s))."""

    kp: float
    kd: float
    ki: float


@numba.njit(cache=True)
def pid_axis(i, k, Ts, ref, enc, kp, kd, ki, umax, st, j, cmd):  # pragma: no cover - compiled
    """Axis i's PID; st[j] holds the previous error, st[j+1] the integral."""
    e = ref[k, i, 0] - enc[i]
    de = (e - st[j]) / Ts if k > 0 else 0.0
    u = kp * e + kd * de + ki * st[j + 1]
    if -umax < u < umax:
        st[j + 1] += e * Ts
    st[j] = e
    cmd[i] = u


@numba.njit(STEP_SIG, cache=True)
def step(k, Ts, ref, geo, enc, par, st, cmd):  # pragma: no cover - compiled
    for i in range(enc.shape[0]):
        pid_axis(i, k, Ts, ref, enc, par[4 * i], par[4 * i + 1], par[4 * i + 2], par[4 * i + 3], st, 2 * i,
                 cmd)


def parse_axes(sec, axes) -> tuple[tuple[str, AxisPid], ...]:
    """``{X: {kp, kd, ki}, ...}`` for every axis of the machine."""
    out = []
    for ax in axes:
        a = sec.sub(ax, doc="one axis's PID gains")
        out.append((ax, AxisPid(kp=a.num("kp", lo=0, lo_open=True, hi=1e9, doc="P gain, force unit per mm"),
                                kd=a.num("kd", lo=0, hi=1e9, doc="D gain, force unit per mm/s"),
                                ki=a.num("ki", lo=0, hi=1e12, doc="I gain, force unit per mm*s"))))
        a.done()
    return tuple(out)


def _parse(sec, axes):
    out = parse_axes(sec, axes)
    sec.done()
    return out


def _check(settings, cfg):
    return None


def pid_params(settings, cfg, names) -> list[float]:
    gains = dict(settings)
    out = []
    for name in names:
        g = gains[name]
        out += [g.kp, g.kd, g.ki, cfg.axis(name).force_max]
    return out


def _params(settings, cfg):
    return np.array(pid_params(settings, cfg, cfg.axis_names), dtype=float)


def _initial_state(settings, cfg, q0):
    """Per axis, the error integral and the previous error (2n,), zero at rest."""
    return np.zeros(2 * len(cfg.axes))


PID = ControllerType(
    name="pid", summary="[Z]'s baseline: a PID per axis on the current drive (zhao-spec §2.1)",
    drive="current", parse=_parse, check=_check, params=_params, initial_state=_initial_state,
    step=step)
