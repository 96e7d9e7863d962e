"""``task_frame``: the moving-frame contour controller of [Z] ch. 4 for paths in space (zhao-spec §2.4–2.7).

Frame (``frame``):
- ``frenet``: the path's Frenet frame F′ = {t, n′, b′} (eq 86). Where the
  curvature passes through zero the principal normal turns over in a sample
  or two, and the law's frame-rate terms spike (the saturation of [Z] §4.6).
- ``optimal``: the rotation-minimising frame of eq 97–101. F_1 = F′_1 and
  F_k = F′_k T_k, T_k a rotation by θ_k about t that minimises
  g = |n_k − n_{k−1}|² + |b_k − b_{k−1}|² (eq 96). With
  k1 = b_{k−1}·n′_k − b′_k·n_{k−1} and k2 = b_{k−1}·b′_k + n′_k·n_{k−1},
  g(θ) = 4 − 2 (k2 cos θ + k1 sin θ), so θ = atan2(k1, k2) and
  g_min = 4 − 2√(k1² + k2²) (zhao-spec §5 item 9: the printed atan(−k1/k2)
  does not minimise g with the printed T_k).

Error (``error``):
- ``linear``: e = T (D − Q), T = Fᵀ (eq 87–89).
- ``substitute`` (eq 103–110): the foot time t̂ = t_D − e_t / V (V = |Ṙ|, a
  first-order reading of eq 104–107), P̂ = R(t̂), and
  ε = [e_t, n·(P̂ − Q), b·(P̂ − Q)] (zhao-spec §5 item 11). Below
  ``v_min_mm_s`` the linear error is used.

Outer loop (eq 111–117): ε̈ + K_D ε̇ + K_P ε = 0 in the frame. With
Ë = R̈ + C Q̇ − B U (eq 113) and e = T E,

    U = B⁻¹ [ R̈ + C Q̇ + Tᵀ (K_D ε̇ + K_P ε + T̈ E + 2 Ṫ Ė) ]

Ṫ and T̈ are central differences of the frame (eq 93–94); the second
derivative of the substitute correction η is dropped (zhao-spec §2.6's φ:
differenced twice it is encoder noise).

Inner loop (``inner: ismc``, eq 118–133), per axis: the nominal model
p_n = b/(s + c) gives the reference velocity v̇_r = b U − c v_r; γ = v_r − v,
S = a − G γ − v̇_r, and

    u_r = U + (1/b) [ (G − c) γ − G_I ∫S dt − G_S ∫sign(S) dt ]

where ∫S dt = −γ − G ∫γ dt exactly (v_r and v start equal), so the measured
acceleration a is needed only inside sign(S). [Z] gives no G, G_I, G_S; the
values in ``configs/micromill.yaml`` are chosen (docs).

The velocity Q̇ comes from :func:`.common.zoh_velocity`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from ...errors import ConfigError
from .base import STEP_SIG, ControllerType
from .common import clip, sign, zoh_velocity

(Q_KP, Q_KD, Q_B, Q_C, Q_UMAX) = (0, 3, 6, 9, 12)
(Q_SUB, Q_ISMC, Q_G, Q_GI, Q_GS, Q_VMIN) = range(15, 21)
(S_PREV, S_UPREV, S_VPREV, S_ETA, S_VR, S_IG, S_ISG) = (0, 3, 6, 9, 11, 14, 17)
N_ST = 20


@dataclass(frozen=True)
class IsmcGains:
    """ISMC inner-loop gains: G (1/s), G_I (1/s), G_S (mm/s³)."""

    g: float
    gi: float
    gs: float


@dataclass(frozen=True)
class TaskFrameSettings:
    """Settings of the ch. 4 controller (Table 7 gains; b, c and the ISMC gains chosen)."""

    frame: str
    error: str
    inner: str
    kp: tuple[float, float, float]       # k_pt, k_pn, k_pb, 1/s²
    kd: tuple[float, float, float]       # k_dt, k_dn, k_db, 1/s
    b: tuple[float, float, float]        # b_x, b_y, b_z, mm/(V s²)
    c: tuple[float, float, float]        # viscous poles c_x, c_y, c_z, 1/s
    ismc: IsmcGains
    v_min: float                         # mm/s: below it the substitute error falls back to linear


@numba.njit(cache=True)
def optimal_frames(geo):  # pragma: no cover - compiled
    """Rotation-minimising frames (K, 9) from Frenet frames (K, 9), [Z] eq 97–101 corrected."""
    K = geo.shape[0]
    out = geo.copy()
    for k in range(1, K):
        n1 = out[k - 1, 3:6]
        b1 = out[k - 1, 6:9]
        nf = geo[k, 3:6]
        bf = geo[k, 6:9]
        k1 = b1[0] * nf[0] + b1[1] * nf[1] + b1[2] * nf[2] - (bf[0] * n1[0] + bf[1] * n1[1] + bf[2] * n1[2])
        k2 = b1[0] * bf[0] + b1[1] * bf[1] + b1[2] * bf[2] + nf[0] * n1[0] + nf[1] * n1[1] + nf[2] * n1[2]
        th = np.arctan2(k1, k2)
        c = np.cos(th)
        s = np.sin(th)
        for j in range(3):
            out[k, 3 + j] = c * nf[j] - s * bf[j]
            out[k, 6 + j] = s * nf[j] + c * bf[j]
    return out


def frame_cost(geo: np.ndarray) -> np.ndarray:
    """|n_k − n_{k−1}|² + |b_k − b_{k−1}|² (K,), [Z] eq 96 (0 at k = 0)."""
    d = np.diff(geo[:, 3:9], axis=0)
    return np.concatenate([[0.0], np.sum(d * d, axis=1)])


def _geometry(s: TaskFrameSettings, geo):
    if s.frame == "optimal":
        geo = optimal_frames(np.ascontiguousarray(geo))
    return geo, frame_cost(geo)


@numba.njit(cache=True)
def _tmat(geo, k):  # pragma: no cover - compiled
    """T = Fᵀ (3, 3) of row k clamped to the array: rows t, n, b."""
    j = min(max(k, 0), geo.shape[0] - 1)
    T = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            T[r, c] = geo[j, 3 * r + c]
    return T


@numba.njit(cache=True)
def _foot(ref, k, e_t, V, Ts, Q):  # pragma: no cover - compiled
    """P̂ − Q (3,): the reference at t̂ = t_k − e_t / V, linearly interpolated."""
    K = ref.shape[0]
    kf = k - e_t / (V * Ts)
    if kf < 0.0:
        kf = 0.0
    if kf > K - 1:
        kf = K - 1.0
    j = int(np.floor(kf))
    if j >= K - 1:
        j = K - 2
    w = kf - j
    out = np.empty(3)
    for a in range(3):
        out[a] = (1.0 - w) * ref[j, a, 0] + w * ref[j + 1, a, 0] - Q[a]
    return out


@numba.njit(cache=True)
def _ismc(a, u, v, b, c, par, st, Ts, k):  # pragma: no cover - compiled
    """The integral sliding-mode velocity loop of eq 118–124 on axis a; returns u_r."""
    G = par[Q_G]
    vr = st[S_VR + a]
    gam = vr - v
    vrd = b * u - c * vr
    acc = (v - st[S_VPREV + a]) / Ts if k > 0 else 0.0
    S = acc - G * gam - vrd
    st[S_IG + a] += gam * Ts
    st[S_ISG + a] += sign(S) * Ts
    int_s = -gam - G * st[S_IG + a]
    ur = u + ((G - c) * gam - par[Q_GI] * int_s - par[Q_GS] * st[S_ISG + a]) / b
    st[S_VR + a] = vr + Ts * vrd
    return ur


@numba.njit(STEP_SIG, cache=True)
def step(k, Ts, ref, geo, enc, par, st, cmd):  # pragma: no cover - compiled
    T = _tmat(geo, k)
    Tp = _tmat(geo, k + 1)
    Tm = _tmat(geo, k - 1)
    Td = (Tp - Tm) / (2.0 * Ts)
    Tdd = (Tp - 2.0 * T + Tm) / (Ts * Ts)
    E = np.empty(3)
    Ed = np.empty(3)
    v = np.empty(3)
    for a in range(3):
        v[a] = zoh_velocity(enc[a], st[S_PREV + a], st[S_UPREV + a], par[Q_B + a], Ts) if k > 0 else 0.0
        E[a] = ref[k, a, 0] - enc[a]
        Ed[a] = ref[k, a, 1] - v[a]
    e = T @ E
    ed = Td @ E + T @ Ed
    eps = e.copy()
    epsd = ed.copy()
    V = np.sqrt(ref[k, 0, 1] ** 2 + ref[k, 1, 1] ** 2 + ref[k, 2, 1] ** 2)
    eta_n = 0.0
    eta_b = 0.0
    if par[Q_SUB] != 0.0 and par[Q_VMIN] < V:
        d = _foot(ref, k, e[0], V, Ts, enc)
        eta_n = T[1, 0] * d[0] + T[1, 1] * d[1] + T[1, 2] * d[2] - e[1]
        eta_b = T[2, 0] * d[0] + T[2, 1] * d[1] + T[2, 2] * d[2] - e[2]
    eps[1] += eta_n
    eps[2] += eta_b
    if k > 0:
        epsd[1] += (eta_n - st[S_ETA]) / Ts
        epsd[2] += (eta_b - st[S_ETA + 1]) / Ts
    st[S_ETA] = eta_n
    st[S_ETA + 1] = eta_b
    Uc = np.empty(3)
    for r in range(3):
        Uc[r] = par[Q_KD + r] * epsd[r] + par[Q_KP + r] * eps[r]
    Uc += Tdd @ E + 2.0 * (Td @ Ed)
    acc = T.T @ Uc
    for a in range(3):
        b = par[Q_B + a]
        c = par[Q_C + a]
        u = (ref[k, a, 2] + c * v[a] + acc[a]) / b
        if par[Q_ISMC] != 0.0:
            u = _ismc(a, u, v[a], b, c, par, st, Ts, k)
        u = clip(u, par[Q_UMAX + a])
        cmd[a] = u
        st[S_PREV + a] = enc[a]
        st[S_UPREV + a] = u
        st[S_VPREV + a] = v[a]


def _vec3(sec, key, lo, hi, lo_open=False, doc=""):
    v = sec.vec(key, 3, lo=lo, hi=hi, doc=doc)
    if lo_open and min(v) <= lo:
        raise ConfigError(f"{sec.path}.{key}: {list(v)} is out of range; allowed ({lo:g}, {hi:g}] each")
    return v


def _parse(sec, axes):
    frame = sec.choice("frame", ("frenet", "optimal"), "optimal",
        doc="the task frame: the path's Frenet frame, or the optimal frame of [Z] ch. 4")
    error = sec.choice("error", ("linear", "substitute"), "substitute",
        doc="the contour error: linear, or the substitute of [Z] ch. 4")
    inner = sec.choice("inner", ("none", "ismc"), "ismc", doc="the inner loop: none, or integral sliding mode (ismc)")
    kp = _vec3(sec, "kp_1_s2", 0.0, 1e12, lo_open=True, doc="(tangent, normal, binormal) P gains, 1/s^2")
    kd = _vec3(sec, "kd_1_s", 0.0, 1e9, doc="(tangent, normal, binormal) D gains, 1/s")
    b = _vec3(sec, "b", 0.0, 1e9, lo_open=True, doc="(tangent, normal, binormal) the model's b, mm/(V s^2)")
    c = _vec3(sec, "c_1_s", 0.0, 1e6, doc="(tangent, normal, binormal) the model's c (b times viscous), 1/s")
    v_min = sec.num("v_min_mm_s", 0.5, lo=0, hi=1e4,
                    doc="below this path speed the substitute error falls back to the linear one, mm/s")
    ism = sec.sub("ismc", doc="the integral sliding-mode gains")
    gains = IsmcGains(g=ism.num("g_1_s", lo=0, hi=1e6, doc="sliding-surface gain, 1/s"),
                      gi=ism.num("gi_1_s", lo=0, hi=1e6, doc="integral gain, 1/s"),
                      gs=ism.num("gs_mm_s3", lo=0, hi=1e9, doc="switching gain, mm/s^3")) \
        if inner == "ismc" or ism.data else \
        IsmcGains(0.0, 0.0, 0.0)
    ism.done()
    sec.done()
    return TaskFrameSettings(frame, error, inner, kp, kd, b, c, gains, v_min)


def _check(settings, cfg):
    return None


def _params(s: TaskFrameSettings, cfg):
    umax = [cfg.axis(a).force_max for a in ("X", "Y", "Z")]
    return np.array([*s.kp, *s.kd, *s.b, *s.c, *umax, float(s.error == "substitute"),
                     float(s.inner == "ismc"), s.ismc.g, s.ismc.gi, s.ismc.gs, s.v_min])


def _initial_state(s, cfg, q0):
    """The moving-frame controller's states, zero but the previous tool-tip position (q0's X Y Z)."""
    st = np.zeros(N_ST)
    st[S_PREV:S_PREV + 3] = q0[:3]
    return st


TASK_FRAME = ControllerType(
    name="task_frame", summary="[Z] ch. 4: moving-frame contour control (Frenet or optimal frame, "
                               "linear or substitute error, optional ISMC inner loop)",
    drive="current", parse=_parse, check=_check, params=_params, initial_state=_initial_state,
    step=step, geometry=_geometry, kinematics=("xyz",),
    needs="controls the tool tip through X, Y and Z and needs a three-axis (xyz) machine")
