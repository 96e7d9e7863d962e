"""``cascade``: the P position loop with velocity feedforward of a commercial CNC, per axis.

Every servo period Ts (the position loop, [L] §IV.A 500 Hz):

    v_cmd = Kv (r_k − x_enc) + kff (r_k − r_{k−1}) / Ts        (P position loop + velocity feedforward)

on the velocity drive (the PI velocity loop of :mod:`cnc_ilc.servo.plant`).
The gains are the axes' own ``kv_1_s``, ``kff``, ``vel_kp`` and ``vel_ti_s``.
"""

from __future__ import annotations

import numba
import numpy as np

from .base import STEP_SIG, ControllerType


@numba.njit(STEP_SIG, cache=True)
def step(k, Ts, ref, geo, enc, par, st, cmd):  # pragma: no cover - compiled
    n = enc.shape[0]
    for i in range(n):
        r = ref[k, i, 0]
        cmd[i] = par[i] * (r - enc[i]) + par[n + i] * (r - st[i]) / Ts
        st[i] = r


def _parse(sec, axes):
    sec.done()          # the cascade's gains are the axes' kv_1_s, kff, vel_kp and vel_ti_s
    return None


def _check(settings, cfg):
    return None


def _params(settings, cfg):
    return np.array([a.kv for a in cfg.axes] + [a.kff for a in cfg.axes], dtype=float)


def _initial_state(settings, cfg, q0):
    """The previous position reference per axis (n,), mm and rad: q0, at rest."""
    return np.array(q0, dtype=float).copy()


CASCADE = ControllerType(
    name="cascade", summary="P position loop + velocity feedforward on a PI velocity drive, per axis",
    drive="velocity", parse=_parse, check=_check, params=_params, initial_state=_initial_state,
    step=step)
