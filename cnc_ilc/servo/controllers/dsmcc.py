"""``dsmcc``: discrete sliding-mode contouring control, [Z] ch. 3 (zhao-spec §2.3), for planar paths.

X and Y are controlled together in the path's tangent–normal frame; a Z axis,
if the machine has one, runs the ``pid`` law of ``controller.dsmcc.z``.

Per axis the plant is the double integrator g = b/s² (eq 51) under a
zero-order hold: x(k+1) = A x + B u with A = [[1, σ], [0, 1]] and
B = [bσ²/2; bσ] (zhao-spec §5 item 1: the printed B lacks a factor σ).

- Feedforward (eq 58, in volts): u_FF = R_a / b.
- Frame (eq 60–62): t the unit tangent of the reference in XY, n = ẑ × t,
  T(k) = [t n]ᵀ.
- States (eq 63–67): h = e_p − σ e_v / 2 (global), φ_h = T h, φ_l = T e_v, with
  e = R − x. Then φ_h(k+1) = T̃ (φ_h + σ φ_l) and
  φ_l(k+1) = T̃ φ_l − σ T(k+1) B2 u_FB, T̃ = T(k+1) T(k)ᵀ (eq 69–70 with the ZOH B̄_w).
- Surface (eq 71–73): s = C1 φ_h + φ_l, C1(k) = (I − T̃ᵀ C1p)/σ, so that on
  s = 0, φ_h(k+1) = C1p φ_h(k) (eq 76).
- Reaching law (eq 77–78): s(k+1) = Q̄ s − σ η̄ sgn_f(s), Q̄ = I − σ q̄, with
  sgn_f the first-order low-pass of sign(s) ([Z]: "a first order low pass
  filter" on the switching term; cutoff ``switch_cutoff_hz``, chosen).
- Law (eq 80), with C̄ at k+1 (zhao-spec §5 item 4, the exact choice):
  u_FB = (σ T(k+1) B2)⁻¹ [C1(k+1) T̃ (φ_h + σ φ_l) + T̃ φ_l − s(k+1)].
- Robust term (eq 81–83): the disturbance bound D_l < d < D_u is stated as a
  drive force in the axis force unit along t and n (``d_lower``, ``d_upper``;
  not reported by [Z], chosen), and adds
  T(k+1)ᵀ [(D_u + D_l)/2 + sgn_f(s) (D_u − D_l)/2] to the command.

The velocity comes from :func:`.common.zoh_velocity` (exact on the nominal model).

- Disturbance estimate (not in [Z]; one-step-delayed disturbance compensation of discrete
  sliding-mode control, Su, Drakunov and Özgüner 2000): under a zero-order hold with an input
  disturbance d (V), x(k) − 2x(k−1) + x(k−2) = bσ²/2 (u(k−1) + u(k−2) + 2d), so

      d̂ = (x(k) − 2x(k−1) + x(k−2)) / (bσ²) − (u(k−1) + u(k−2)) / 2

  per axis, from the encoder and the commands applied. It is low-passed at
  ``disturbance_cutoff_hz`` (the encoder's counts make the raw estimate noisy: 2 counts of
  0.02 µm over bσ² = 2e-4 mm/V is 0.2 V) and subtracted from the command. It removes what the
  reaching law cannot: a disturbance far beyond the eq 81–83 bound (case C's 3 V step against the
  0.4 V bound: the switching term moves s by σ η per period). 0: off, [Z]'s law.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from ...errors import ConfigError
from .base import STEP_SIG, ControllerType
from .common import clip, lowpass_coef, sign, zoh_velocity
from .pid import AxisPid, pid_axis

#: parameter layout
(Q_BX, Q_BY, Q_C1T, Q_C1N, Q_QT, Q_QN, Q_ET, Q_EN, Q_LP, Q_DLT, Q_DLN, Q_DUT, Q_DUN, Q_UX, Q_UY,
 Q_ZKP, Q_ZKD, Q_ZKI, Q_UZ, Q_DA) = range(20)
#: state layout: filtered switching (2), previous encoder (2), previous command (2), Z PID (2), the
#: encoder and command two periods back (2, 2), the disturbance estimate (2)
(S_SWT, S_SWN, S_PX, S_PY, S_UPX, S_UPY, S_ZE, S_ZI, S_PPX, S_PPY, S_UPPX, S_UPPY, S_DX, S_DY) = range(14)


@dataclass(frozen=True)
class DsmccSettings:
    """DSMCC gains (tangent, normal pairs) of [Z] §3.4 and the chosen values [Z] leaves open."""

    b: tuple[float, float]               # controller's model of b_x, b_y, mm/(V s²) (or per force unit)
    c1p: tuple[float, float]             # surface poles, in (0, 1)
    q: tuple[float, float]               # reaching-law rates, 1/s
    eta: tuple[float, float]             # switching gains, mm/s²
    switch_cutoff_hz: float              # low-pass of the switching term (0: off)
    disturbance_cutoff_hz: float         # low-pass of the one-step-delayed disturbance estimate (0: off)
    d_lower: tuple[float, float]         # disturbance bound along t, n, force unit
    d_upper: tuple[float, float]
    z: AxisPid | None                    # PID of the Z axis, if any


@numba.njit(cache=True)
def _frame(geo, k, K):  # pragma: no cover - compiled
    """Unit tangent (tx, ty) of row k (clamped): T = [[tx, ty], [−ty, tx]]."""
    j = min(k, K - 1)
    tx = geo[j, 0]
    ty = geo[j, 1]
    m = np.sqrt(tx * tx + ty * ty)
    if m < 1e-12:
        return 1.0, 0.0
    return tx / m, ty / m


@numba.njit(cache=True)
def _rot(tx, ty, x, y):  # pragma: no cover - compiled
    """T [x, y] for T = [t n]ᵀ, n = (−ty, tx)."""
    return tx * x + ty * y, -ty * x + tx * y


@numba.njit(cache=True)
def _rot_t(tx, ty, x, y):  # pragma: no cover - compiled
    """Tᵀ [x, y]."""
    return tx * x - ty * y, ty * x + tx * y


@numba.njit(STEP_SIG, cache=True)
def step(k, Ts, ref, geo, enc, par, st, cmd):  # pragma: no cover - compiled
    K = ref.shape[0]
    bx = par[Q_BX]
    by = par[Q_BY]
    # measured state and errors, global frame
    vx = zoh_velocity(enc[0], st[S_PX], st[S_UPX], bx, Ts) if k > 0 else 0.0
    vy = zoh_velocity(enc[1], st[S_PY], st[S_UPY], by, Ts) if k > 0 else 0.0
    ad = par[Q_DA]
    if ad > 0.0 and k > 1:               # one-step-delayed disturbance estimate (module docstring)
        dxh = (enc[0] - 2.0 * st[S_PX] + st[S_PPX]) / (bx * Ts * Ts) - 0.5 * (st[S_UPX] + st[S_UPPX])
        dyh = (enc[1] - 2.0 * st[S_PY] + st[S_PPY]) / (by * Ts * Ts) - 0.5 * (st[S_UPY] + st[S_UPPY])
        st[S_DX] += ad * (dxh - st[S_DX])
        st[S_DY] += ad * (dyh - st[S_DY])
    epx = ref[k, 0, 0] - enc[0]
    epy = ref[k, 1, 0] - enc[1]
    evx = ref[k, 0, 1] - vx
    evy = ref[k, 1, 1] - vy
    hx = epx - 0.5 * Ts * evx
    hy = epy - 0.5 * Ts * evy
    t0x, t0y = _frame(geo, k, K)
    t1x, t1y = _frame(geo, k + 1, K)
    t2x, t2y = _frame(geo, k + 2, K)
    ph_t, ph_n = _rot(t0x, t0y, hx, hy)
    pl_t, pl_n = _rot(t0x, t0y, evx, evy)
    # T̃ = T(k+1) T(k)ᵀ is a planar rotation by the frame's turn; C1 = (I − T̃ᵀ C1p)/σ
    c0 = t1x * t0x + t1y * t0y          # cos of the turn from k to k+1
    s0 = t0x * t1y - t0y * t1x          # sin
    c1 = t2x * t1x + t2y * t1y
    s1 = t1x * t2y - t1y * t2x
    c1t = par[Q_C1T]
    c1n = par[Q_C1N]
    # s(k) = C1(k) φ_h + φ_l, with T̃ᵀ = [[c, s], [−s, c]]
    st_ = (ph_t - (c0 * c1t * ph_t + s0 * c1n * ph_n)) / Ts + pl_t
    sn_ = (ph_n - (-s0 * c1t * ph_t + c0 * c1n * ph_n)) / Ts + pl_n
    # low-passed switching term
    a = par[Q_LP]
    st[S_SWT] += a * (sign(st_) - st[S_SWT])
    st[S_SWN] += a * (sign(sn_) - st[S_SWN])
    # targets of the reaching law
    tgt_t = (1.0 - Ts * par[Q_QT]) * st_ - Ts * par[Q_ET] * st[S_SWT]
    tgt_n = (1.0 - Ts * par[Q_QN]) * sn_ - Ts * par[Q_EN] * st[S_SWN]
    # predicted φ(k+1) without feedback: T̃ = [[c, −s], [s, c]]
    a_t = ph_t + Ts * pl_t
    a_n = ph_n + Ts * pl_n
    fh_t = c0 * a_t - s0 * a_n
    fh_n = s0 * a_t + c0 * a_n
    fl_t = c0 * pl_t - s0 * pl_n
    fl_n = s0 * pl_t + c0 * pl_n
    s1_t = (fh_t - (c1 * c1t * fh_t + s1 * c1n * fh_n)) / Ts + fl_t
    s1_n = (fh_n - (-s1 * c1t * fh_t + c1 * c1n * fh_n)) / Ts + fl_n
    # u_FB = (σ T(k+1) B2)⁻¹ (s_pred − target) = B2⁻¹ T(k+1)ᵀ (…) / σ
    gx, gy = _rot_t(t1x, t1y, (s1_t - tgt_t) / Ts, (s1_n - tgt_n) / Ts)
    # robust term of eq 81–83, a force along t and n
    dt = 0.5 * (par[Q_DUT] + par[Q_DLT]) + 0.5 * (par[Q_DUT] - par[Q_DLT]) * st[S_SWT]
    dn = 0.5 * (par[Q_DUN] + par[Q_DLN]) + 0.5 * (par[Q_DUN] - par[Q_DLN]) * st[S_SWN]
    rx, ry = _rot_t(t1x, t1y, dt, dn)
    ux = clip(ref[k, 0, 2] / bx + gx / bx + rx - st[S_DX], par[Q_UX])
    uy = clip(ref[k, 1, 2] / by + gy / by + ry - st[S_DY], par[Q_UY])
    cmd[0] = ux
    cmd[1] = uy
    st[S_PPX] = st[S_PX]
    st[S_PPY] = st[S_PY]
    st[S_UPPX] = st[S_UPX]
    st[S_UPPY] = st[S_UPY]
    st[S_PX] = enc[0]
    st[S_PY] = enc[1]
    st[S_UPX] = ux
    st[S_UPY] = uy
    if enc.shape[0] > 2:
        pid_axis(2, k, Ts, ref, enc, par[Q_ZKP], par[Q_ZKD], par[Q_ZKI], par[Q_UZ], st, S_ZE, cmd)


def _pair(sec, key, lo, hi, lo_open=False, default=None, doc=""):
    v = sec.vec(key, 2, default, lo=lo, hi=hi, doc=doc)
    if lo_open and min(v) <= lo:
        raise ConfigError(f"{sec.path}.{key}: {list(v)} is out of range; allowed ({lo:g}, {hi:g}]")
    return v


def _parse(sec, axes):
    c1p = _pair(sec, "c1p", 0.0, 1.0, lo_open=True, doc="(tangent, normal) sliding-surface pole c1', in (0, 1)")
    if max(c1p) >= 1.0:
        raise ConfigError(f"{sec.path}.c1p: {list(c1p)} is out of range; allowed (0, 1) each")
    s = DsmccSettings(
        b=_pair(sec, "b", 0.0, 1e9, lo_open=True,
                doc="(tangent, normal) the controller's model b_x, b_y, mm/(V s^2)"), c1p=c1p,
        q=_pair(sec, "q_1_s", 0.0, 1e6, doc="(tangent, normal) reaching-law gain q, 1/s"),
        eta=_pair(sec, "eta", 0.0, 1e9, doc="(tangent, normal) switching gain eta, force unit"),
        switch_cutoff_hz=sec.num("switch_cutoff_hz", 0.0, lo=0, hi=1e6,
            doc="low-pass of the switching term, Hz (0: off)"),
        disturbance_cutoff_hz=sec.num("disturbance_cutoff_hz", 0.0, lo=0, hi=1e6,
            doc="low-pass of the one-step-delayed disturbance estimate, Hz (0: off, [Z]'s law)"),
        d_lower=_pair(sec, "d_lower", -1e9, 0.0, default=(0.0, 0.0),
                      doc="(tangent, normal) lower bound of the disturbance, [Z] eq 81-83, force unit"),
        d_upper=_pair(sec, "d_upper", 0.0, 1e9, default=(0.0, 0.0),
                      doc="(tangent, normal) upper bound of the disturbance, force unit"),
        z=None)
    if "Z" in axes:
        zs = sec.sub("z", doc="the PID gains of Z, which runs the PID law")
        s = DsmccSettings(**{**s.__dict__, "z": AxisPid(
            kp=zs.num("kp", lo=0, lo_open=True, hi=1e9, doc="P gain, force unit per mm"),
            kd=zs.num("kd", lo=0, hi=1e9, doc="D gain, force unit per mm/s"),
            ki=zs.num("ki", lo=0, hi=1e12, doc="I gain, force unit per mm*s"))})
        zs.done()
    sec.done()
    return s


def _check(settings, cfg):
    Ts = cfg.feed.servo_period
    for name, q in zip(("tangent", "normal"), settings.q, strict=True):
        if not 0.0 < 1.0 - q * Ts < 1.0:
            raise ConfigError(f"controller.dsmcc.q_1_s: the {name} rate {q:g} needs 0 < 1 − q·Ts < 1 "
                              f"([Z] eq 47); allowed (0, {1.0 / Ts:g}) at Ts = {Ts:g} s")


def _params(s: DsmccSettings, cfg):
    z = s.z or AxisPid(0.0, 0.0, 0.0)
    uz = cfg.axis("Z").force_max if "Z" in cfg.axis_names else 0.0
    return np.array([s.b[0], s.b[1], s.c1p[0], s.c1p[1], s.q[0], s.q[1], s.eta[0], s.eta[1],
                     lowpass_coef(s.switch_cutoff_hz, cfg.feed.servo_period),
                     s.d_lower[0], s.d_lower[1], s.d_upper[0], s.d_upper[1],
                     cfg.axis("X").force_max, cfg.axis("Y").force_max, z.kp, z.kd, z.ki, uz,
                     0.0 if s.disturbance_cutoff_hz <= 0 else
                     lowpass_coef(s.disturbance_cutoff_hz, cfg.feed.servo_period)])


def _initial_state(s, cfg, q0):
    """The controller's 14 states (integrals and previous values), zero but the previous X and Y
    positions (one and two periods back), which start at q0."""
    st = np.zeros(14)
    st[S_PX] = st[S_PPX] = q0[0]
    st[S_PY] = st[S_PPY] = q0[1]
    return st


DSMCC = ControllerType(
    name="dsmcc", summary="[Z] ch. 3: discrete sliding-mode contouring control in the tangent–normal frame",
    drive="current", parse=_parse, check=_check, params=_params, initial_state=_initial_state,
    step=step, kinematics=("xyz",), needs="controls X and Y in a plane and needs a three-axis (xyz) machine")
