"""``validate``: the closed-loop check of [Z] §2.6 — does the identified model predict the machine?

The experiment: a PD position loop on the axis with the identified friction
(eq 37, at the reference velocity) and ripple (eq 16–17) fed forward, as in
[Z] eq 39–42, following a step of ``step_mm`` and then a ``sine_hz`` sinusoid
of ``sine_mm``. The gains place the loop's poles at ``omega_1_s`` with damping
``zeta`` on the model's inertia: kp = m ω², kd = 2 ζ ω m.

Departure: [Z] closes a pure P loop for the step. On b/s² with the viscous
term only, that loop's damping is about b c_vis / 2ω ≈ 0.01 and it rings for
seconds, where any model error shows as phase drift; the PD loop of [Z]'s
tracking test serves both.

``identify validate`` simulates the same loop (gains from the log's header,
else from the config) on the config's model with the logged reference, and
reports the RMS difference between the simulated and the logged positions,
alone and relative to the RMS tracking error. It identifies nothing and
writes no config.
"""

from __future__ import annotations

import math

import numpy as np

from ..config import Config
from ..errors import IdentError
from .axis_sim import AxisModel, run_pd_ff
from .base import AxisLog, Excitation, IdentResult, Procedure, r_squared
from .common import axis_of, noise


def gains(cfg: Config, axis: str) -> tuple[float, float]:
    """(kp, kd) of the validation loop from the config's inertia: force/mm, force/(mm/s)."""
    v = cfg.identify.validate
    a = cfg.axis(axis)
    m = a.inertia / a.unit_scale
    return m * v.omega_1_s**2, 2 * v.zeta * v.omega_1_s * m


def reference(cfg: Config, axis: str, Ts: float) -> np.ndarray:
    """Step from the middle of the travel, 1 s hold, then two cycles of the sinusoid and 0.5 s at rest."""
    a = cfg.axis(axis)
    v = cfg.identify.validate
    mid = 0.5 * (a.travel[0] + a.travel[1])
    k_hold = round(0.2 / Ts)
    k_step = round(1.0 / Ts)
    k_sine = round(2.0 / v.sine_hz / Ts)
    t = np.arange(k_sine) * Ts
    parts = [np.full(k_hold, mid), np.full(k_step, mid + v.step_mm),
             mid + v.step_mm + v.sine_mm * np.sin(2 * math.pi * v.sine_hz * t),
             np.full(round(0.5 / Ts), mid + v.step_mm)]
    ref = np.concatenate(parts)
    if ref.min() < a.travel[0] or ref.max() > a.travel[1]:
        raise IdentError(f"identify.validate: the step and sinusoid ({ref.min():.3f} … {ref.max():.3f} mm) leave "
                         f"the travel of {axis} {list(a.travel)}")
    return ref


def excite(cfg: Config, axis: str, model_cfg: Config | None = None) -> Excitation:
    """Run the validation loop on the machine ``cfg`` with the feedforward and gains of ``model_cfg``
    (the identified config; by default ``cfg`` itself)."""
    axis_of(cfg, axis)
    mc = model_cfg or cfg
    axis_of(mc, axis)
    plant = AxisModel.of(cfg, axis)
    ff = AxisModel.of(mc, axis)
    kp, kd = gains(mc, axis)
    ref = reference(cfg, axis, plant.Ts)
    x, u = run_pd_ff(plant, ff, ref, kp, kd, noise(cfg, len(ref), 51, axis))
    return Excitation("validate", axis, plant.Ts, x, u, ref,
                      meta={"kp": f"{kp:.10g}", "kd": f"{kd:.10g}", "model_sha256": mc.sha256[:16],
                            "config_sha256": cfg.sha256[:16]})


def identify(logs: list[AxisLog], cfg: Config, axis: str) -> IdentResult:
    axis_of(cfg, axis)
    model = AxisModel.of(cfg, axis)
    rows = {}
    x_all, r_all = [], []
    curves = []
    for lg in logs:
        if lg.ref is None:
            raise IdentError(f"{lg.path}: missing column {axis}_ref_mm (validate needs the loop's reference)")
        lg.need(100, "validate")
        if abs(lg.Ts - model.Ts) > 1e-6 * model.Ts:
            raise IdentError(f"{lg.path}: sampled every {lg.Ts:g} s, but the config's servo period is {model.Ts:g} s")
        try:
            kp, kd = float(lg.meta["kp"]), float(lg.meta["kd"])
        except (KeyError, ValueError):
            kp, kd = gains(cfg, axis)
        x_sim, _ = run_pd_ff(model, model, lg.ref, kp, kd)
        d = x_sim - lg.x
        e = lg.ref - lg.x
        rows[lg.path] = {"rms_diff_mm": math.sqrt(float(np.mean(d**2))),
                         "rms_tracking_error_mm": math.sqrt(float(np.mean(e**2))), "kp": kp, "kd": kd}
        x_all.append(lg.x)
        r_all.append(d)
        t = np.arange(len(d)) * lg.Ts
        curves.append({"title": f"validate: tracking error, measured and simulated ({lg.path})", "x": t,
                       "xlabel": "t (s)", "ylabel": "r − x (µm)", "measured": e * 1e3,
                       "fitted": (lg.ref - x_sim) * 1e3})
    d = np.concatenate(r_all)
    rms = math.sqrt(float(np.mean(d**2)))
    track = math.sqrt(float(np.mean(np.concatenate([lg.ref - lg.x for lg in logs]) ** 2)))
    del x_all
    e_all = np.concatenate([lg.ref - lg.x for lg in logs])
    fit = {"rms_residual": rms, "residual_unit": "mm", "r2": r_squared(e_all, d),   # of the tracking error
           "n_samples": len(d), "rms_tracking_error_mm": track,
           "rms_diff_relative": rms / track if track > 0 else float("nan"), "logs": rows, "se": {}}
    return IdentResult("validate", axis, {}, fit, [(lg.path, lg.sha256) for lg in logs], cfg.sha256, curves)


PROCEDURE = Procedure(
    name="validate",
    summary="closed-loop check: the identified model's PD + feedforward loop against the log ([Z] §2.6)",
    excite=excite, identify=identify, gcode=None)
