"""Kinematic chain of a table-tilting five-axis machine, built with Pinocchio.

Frames
------
- machine frame M: fixed to the bed; X Y Z joints are the tool tip in M
  (the controller applies the tool length, G43), the tool axis is +Z of M.
- workpiece frame W: fixed to the C table; equal to M when all joints are 0.

The chain is modelled from W to the tool, so that one Pinocchio frame placement
gives the tool tip P and tool axis O directly in the workpiece frame
([L] eq 5, x = ψ(q)), and one frame Jacobian gives [L] eq 6:

    T_WM(q) = Tr(p_C) · Rot_C(−c) · Tr(−off) · Rot_tilt(−t) · Tr(−p_B)

with p_B the tilt-axis pivot, off the offset from it to the C axis and
p_C = p_B + off. Joint vectors are ordered (X, Y, Z, tilt, C), in mm and rad.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import pinocchio as pin

from ..config import Kinematics
from ..errors import KinematicsError
from ..rows import row_norm

#: below this |sin(tilt)| the C angle is taken as free (singular pose) and held
SINGULAR_SIN = 1e-12


def _rot(axis: np.ndarray, ang: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) about a fixed unit axis by angles (N,), Rodrigues."""
    k = axis
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    s = np.sin(ang)[:, None, None]
    c = np.cos(ang)[:, None, None]
    return np.eye(3)[None] + s * K[None] + (1 - c) * (K @ K)[None]


def _skew(k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """K and K @ K of _rot's Rodrigues formula for the unit axis k."""
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return K, K @ K


@numba.njit(cache=True)
def _tip_chain(P, t, c, Kz, KKz, Kt, KKt, pC, off, pB, out):  # pragma: no cover - compiled
    """tip_to_joints one pose at a time, in the same operations as the numpy form:
    v = Rot_C(c) (P − p_C) + off, out = p_B + Rot_tilt(t) v, with Rot = I + s K + (1 − cos) K²."""
    R = np.empty((3, 3))
    for n in range(P.shape[0]):
        s = np.sin(c[n])
        co = 1.0 - np.cos(c[n])
        for a in range(3):
            for b in range(3):
                R[a, b] = ((1.0 if a == b else 0.0) + s * Kz[a, b]) + co * KKz[a, b]
        d0 = P[n, 0] - pC[0]
        d1 = P[n, 1] - pC[1]
        d2 = P[n, 2] - pC[2]
        v0 = ((R[0, 0] * d0 + R[0, 1] * d1) + R[0, 2] * d2) + off[0]
        v1 = ((R[1, 0] * d0 + R[1, 1] * d1) + R[1, 2] * d2) + off[1]
        v2 = ((R[2, 0] * d0 + R[2, 1] * d1) + R[2, 2] * d2) + off[2]
        s = np.sin(t[n])
        co = 1.0 - np.cos(t[n])
        for a in range(3):
            for b in range(3):
                R[a, b] = ((1.0 if a == b else 0.0) + s * Kt[a, b]) + co * KKt[a, b]
        out[n, 0] = pB[0] + ((R[0, 0] * v0 + R[0, 1] * v1) + R[0, 2] * v2)
        out[n, 1] = pB[1] + ((R[1, 0] * v0 + R[1, 1] * v1) + R[1, 2] * v2)
        out[n, 2] = pB[2] + ((R[2, 0] * v0 + R[2, 1] * v1) + R[2, 2] * v2)


@numba.njit(cache=True)
def _fk_chain(q, kind, axis, LR, Lp, qi, sign, P, O):  # pragma: no cover - compiled
    """Forward kinematics along the chain for each pose: the same products as the numpy form
    (placement, then the joint: Rodrigues rotation or a prismatic shift), one pose at a time."""
    R = np.empty((3, 3))
    T = np.empty((3, 3))
    Q = np.empty((3, 3))
    for n in range(q.shape[0]):
        for a in range(3):
            for b in range(3):
                R[a, b] = 1.0 if a == b else 0.0
        p0 = 0.0
        p1 = 0.0
        p2 = 0.0
        for L in range(kind.shape[0]):
            p0 += R[0, 0] * Lp[L, 0] + R[0, 1] * Lp[L, 1] + R[0, 2] * Lp[L, 2]
            p1 += R[1, 0] * Lp[L, 0] + R[1, 1] * Lp[L, 1] + R[1, 2] * Lp[L, 2]
            p2 += R[2, 0] * Lp[L, 0] + R[2, 1] * Lp[L, 1] + R[2, 2] * Lp[L, 2]
            for a in range(3):
                for b in range(3):
                    T[a, b] = R[a, 0] * LR[L, 0, b] + R[a, 1] * LR[L, 1, b] + R[a, 2] * LR[L, 2, b]
            v = sign[L] * q[n, qi[L]]
            k0, k1, k2 = axis[L, 0], axis[L, 1], axis[L, 2]
            if kind[L]:
                s = np.sin(v)
                c = 1.0 - np.cos(v)
                # Rodrigues: I + s K + (1 - cos) K²
                Q[0, 0] = 1.0 + c * (-k2 * k2 - k1 * k1)
                Q[0, 1] = -s * k2 + c * (k0 * k1)
                Q[0, 2] = s * k1 + c * (k0 * k2)
                Q[1, 0] = s * k2 + c * (k0 * k1)
                Q[1, 1] = 1.0 + c * (-k2 * k2 - k0 * k0)
                Q[1, 2] = -s * k0 + c * (k1 * k2)
                Q[2, 0] = -s * k1 + c * (k0 * k2)
                Q[2, 1] = s * k0 + c * (k1 * k2)
                Q[2, 2] = 1.0 + c * (-k1 * k1 - k0 * k0)
                for a in range(3):
                    for b in range(3):
                        R[a, b] = T[a, 0] * Q[0, b] + T[a, 1] * Q[1, b] + T[a, 2] * Q[2, b]
            else:
                for a in range(3):
                    for b in range(3):
                        R[a, b] = T[a, b]
                p0 += (T[0, 0] * k0 + T[0, 1] * k1 + T[0, 2] * k2) * v
                p1 += (T[1, 0] * k0 + T[1, 1] * k1 + T[1, 2] * k2) * v
                p2 += (T[2, 0] * k0 + T[2, 1] * k1 + T[2, 2] * k2) * v
        P[n, 0] = p0
        P[n, 1] = p1
        P[n, 2] = p2
        O[n, 0] = R[0, 2]
        O[n, 1] = R[1, 2]
        O[n, 2] = R[2, 2]


@dataclass(frozen=True)
class _Link:
    kind: str              # "R" revolute or "P" prismatic
    axis: np.ndarray       # unit axis in the joint frame
    R: np.ndarray          # placement of the joint in its parent
    p: np.ndarray
    q_index: int           # index into our (X, Y, Z, tilt, C) vector
    sign: float            # joint value = sign * q[q_index]


class Machine:
    """The kinematic model of a configured machine: FK, IK and Jacobian.

    Parameters
    ----------
    kin : Kinematics
        The chain description from the config.

    Notes
    -----
    ``fk`` composes the Pinocchio model's own joint placements and axes in
    numpy for whole arrays of poses; ``fk_pin`` is the per-pose Pinocchio call.
    A test pins them together and against an independent closed form.
    """

    def __init__(self, kin: Kinematics):
        self.kin = kin
        self.axes = kin.axes
        pB = np.asarray(kin.pivot, float)
        off = np.asarray(kin.c_offset, float)
        self._pB, self._off, self._pC = pB, off, pB + off
        tilt_axis = np.array([0.0, 1.0, 0.0]) if kin.type == "bc_trt" else np.array([1.0, 0.0, 0.0])
        self._tilt_axis = tilt_axis
        self.n = len(kin.axes)
        ez = np.array([0.0, 0.0, 1.0])
        I3 = np.eye(3)
        # chain from the workpiece root to the tool tip; joint values are the
        # negated table angles because the table, not the tool, rotates
        linear = (
            _Link("P", np.array([1.0, 0, 0]), I3, -pB, 0, 1.0),
            _Link("P", np.array([0, 1.0, 0]), I3, np.zeros(3), 1, 1.0),
            _Link("P", np.array([0, 0, 1.0]), I3, np.zeros(3), 2, 1.0),
        )
        if kin.five_axis:
            self._links = (
                _Link("R", -ez, I3, self._pC, 4, 1.0),
                _Link("R", -tilt_axis, I3, -off, 3, 1.0),
                *linear,
            )
            names = ("C", kin.tilt_axis, "X", "Y", "Z")
        else:   # three linear axes: the tool tip in the workpiece frame is (X, Y, Z)
            self._links = (_Link("P", np.array([1.0, 0, 0]), I3, np.zeros(3), 0, 1.0), *linear[1:])
            names = ("X", "Y", "Z")
        model = pin.Model()
        parent = 0
        for link, name in zip(self._links, names, strict=False):
            jm = (pin.JointModelRevoluteUnaligned(link.axis) if link.kind == "R"
                  else pin.JointModelPrismaticUnaligned(link.axis))
            parent = model.addJoint(parent, jm, pin.SE3(link.R, link.p), name)
        self._tool = model.addFrame(pin.Frame("tool_tip", parent, pin.SE3.Identity(),
                                              pin.FrameType.OP_FRAME))
        self.model = model
        self._data = model.createData()
        # pinocchio q order is (C, tilt, X, Y, Z)
        self._perm = np.array([link.q_index for link in self._links])
        if self.kin.five_axis:       # the two rotations of tip_to_joints as Rodrigues terms
            self._Kz, self._KKz = _skew(np.array([0.0, 0.0, 1.0]))
            self._Kt, self._KKt = _skew(np.asarray(self._tilt_axis, float))
        # the chain as arrays for the compiled forward kinematics
        self._chain_kind = np.array([link.kind == "R" for link in self._links])
        self._chain_axis = np.array([link.axis for link in self._links], float)
        self._chain_R = np.array([link.R for link in self._links], float)
        self._chain_p = np.array([link.p for link in self._links], float)
        self._chain_q = np.array([link.q_index for link in self._links], np.int64)
        self._chain_sign = np.array([link.sign for link in self._links], float)

    def __repr__(self) -> str:
        k = self.kin
        return (f"Machine(Kinematics(type={k.type!r}, pivot={k.pivot!r}, "
                f"c_offset={k.c_offset!r}, conventional={k.conventional!r}))")

    # ------------------------------------------------------------------ FK
    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Forward kinematics for many poses.

        Parameters
        ----------
        q : ndarray (N, 5), mm and rad
            Joint positions (X, Y, Z, tilt, C).

        Returns
        -------
        P : ndarray (N, 3), mm
            Tool tip, in workpiece frame.
        O : ndarray (N, 3)
            Unit tool axis, in workpiece frame.
        """
        q = np.ascontiguousarray(np.atleast_2d(np.asarray(q, float)))
        if self.kin.conventional:
            q = self._internal(q)
        P = np.empty((q.shape[0], 3))
        O = np.empty((q.shape[0], 3))
        _fk_chain(q, self._chain_kind, self._chain_axis, self._chain_R, self._chain_p, self._chain_q,
                  self._chain_sign, P, O)
        return P, O

    def fk_pin(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Forward kinematics of one pose by Pinocchio, q : ndarray (5,), mm and rad."""
        qp = self._internal(np.atleast_2d(np.asarray(q, float)))[0][self._perm]
        pin.framesForwardKinematics(self.model, self._data, qp)
        M = self._data.oMf[self._tool]
        return M.translation.copy(), M.rotation[:, 2].copy()

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Jacobian of x = (P, O) with respect to q, [L] eq 6.

        Parameters
        ----------
        q : ndarray (5,), mm and rad

        Returns
        -------
        J : ndarray (6, 5)
            Rows dP (mm per joint unit) then dO (per joint unit), columns in
            (X, Y, Z, tilt, C) order, in workpiece frame.
        """
        qp = self._internal(np.atleast_2d(np.asarray(q, float)))[0][self._perm]
        J6 = pin.computeFrameJacobian(self.model, self._data, qp, self._tool,
                                      pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        O = self._data.oMf[self._tool].rotation[:, 2]
        Jp = J6[:3]
        Jo = np.cross(J6[3:].T, O).T        # dO = ω × O
        J = np.vstack([Jp, Jo])
        out = np.empty_like(J)
        out[:, self._perm] = J
        if self.kin.conventional:
            out[:, 3:] *= -1.0
        return out

    def _internal(self, q: np.ndarray) -> np.ndarray:
        """Joint values (N, n) in the chain's own sense: the rotary ones negated under LinuxCNC's
        ``conventional_directions 1`` (the chain is modelled with its default, 0)."""
        if not (self.kin.conventional and self.kin.five_axis):
            return q
        q = np.array(q, float)
        q[:, 3:] *= -1.0
        return q

    # ------------------------------------------------------------------ IK
    def ik(self, P: np.ndarray, O: np.ndarray, q_prev: np.ndarray | None = None) -> np.ndarray:
        """Inverse kinematics along a path of poses.

        Picks, at each pose, the tilt branch closest to the previous pose,
        unwraps C so that there are no 360° jumps, and holds C at the
        singularity (tilt = 0, where C is free).

        Parameters
        ----------
        P : ndarray (N, 3), mm
            Tool tip, in workpiece frame.
        O : ndarray (N, 3)
            Tool axis, in workpiece frame (normalised here).
        q_prev : ndarray (5,), mm and rad, optional
            Pose before the first one; its tilt sign and C turn seed the branch.

        Returns
        -------
        q : ndarray (N, 5), mm and rad
        """
        P = np.atleast_2d(np.asarray(P, float))
        O = np.atleast_2d(np.asarray(O, float))
        n = row_norm(O)
        if np.any(~np.isfinite(n)) or np.any(n < 1e-12):
            raise KinematicsError("tool axis of zero length or not finite")
        O = O / n[:, None]
        if not self.kin.five_axis:
            if np.any(O[:, 2] < 1.0 - 1e-9):
                raise KinematicsError("a three-axis machine cannot tilt the tool away from +Z")
            return P.copy()
        sg = -1.0 if self.kin.conventional else 1.0
        t0 = 0.0 if q_prev is None else sg * float(q_prev[3])
        c0 = 0.0 if q_prev is None else sg * float(q_prev[4])
        bc = self.kin.type == "bc_trt"
        tc = _ik_angles(O, t0, c0, bc)
        q = np.empty((P.shape[0], 5))
        q[:, 3:] = tc * sg if sg < 0 else tc
        q[:, :3] = self.tip_to_joints(P, q[:, 3], q[:, 4])
        return q

    def tip_to_joints(self, P: np.ndarray, t: np.ndarray, c: np.ndarray) -> np.ndarray:
        """Linear joints for tool tips P (N, 3) mm in workpiece frame, given angles (rad).

        P_M = p_B + Rot_tilt(t) · (Rot_C(c) · (P_W − p_C) + off), the inverse of T_WM.
        """
        if not self.kin.five_axis:
            return np.array(P, float)
        P = np.ascontiguousarray(P, float)
        out = np.empty((len(P), 3))
        if self.kin.conventional:
            t, c = -np.asarray(t, float), -np.asarray(c, float)
        _tip_chain(P, np.ascontiguousarray(t, float), np.ascontiguousarray(c, float), self._Kz, self._KKz,
                   self._Kt, self._KKt, np.asarray(self._pC, float), np.asarray(self._off, float),
                   np.asarray(self._pB, float), out)
        return out

    def tool_axis(self, t: np.ndarray, c: np.ndarray) -> np.ndarray:
        """Tool axis (N, 3) in workpiece frame for tilt and C angles (rad)."""
        if not self.kin.five_axis:
            return np.tile([0.0, 0.0, 1.0], (len(t), 1))
        q = np.zeros((len(t), 5))
        q[:, 3] = t
        q[:, 4] = c
        return self.fk(q)[1]


@numba.njit(cache=True)
def _ik_angles(O, t_prev, c_prev, bc):  # pragma: no cover - compiled
    N = O.shape[0]
    out = np.empty((N, 2))
    tp = t_prev
    cp = c_prev
    two_pi = 2.0 * np.pi
    for k in range(N):
        ox, oy, oz = O[k, 0], O[k, 1], O[k, 2]
        oz = min(1.0, max(-1.0, oz))
        s = np.hypot(ox, oy)           # = |sin t|
        t1 = np.arctan2(s, oz)         # principal tilt in [0, π]
        if s < SINGULAR_SIN:
            c1 = cp
        elif bc:
            c1 = np.arctan2(oy, -ox)   # O = (−sin t cos c, sin t sin c, cos t)
        else:
            c1 = np.arctan2(ox, oy)    # O = (sin t sin c, sin t cos c, cos t)
        # candidate 1: (t1, c1); candidate 2: (−t1, c1 + π); unwrap each near cp
        ca = c1 + two_pi * np.round((cp - c1) / two_pi)
        c2 = c1 + np.pi
        cb = c2 + two_pi * np.round((cp - c2) / two_pi)
        if s < SINGULAR_SIN:
            ca = cp
            cb = cp
        da = (t1 - tp) ** 2 + (ca - cp) ** 2
        db = (-t1 - tp) ** 2 + (cb - cp) ** 2
        if da <= db:
            tp, cp = t1, ca
        else:
            tp, cp = -t1, cb
        out[k, 0] = tp
        out[k, 1] = cp
    return out


def program_to_pose(program, machine: Machine, qprog: np.ndarray, q_hint=None):
    """Tool tips P (N, 3) mm, axes O (N, 3) and joints q (N, 5) of program coordinates.

    In ``axis`` mode the words are joints; in ``tcp`` mode X Y Z are the tool
    tip in workpiece frame and the angles are joints.
    """
    qprog = np.atleast_2d(qprog)
    if program.coords == "axis" or qprog.shape[1] == 3:
        P, O = machine.fk(qprog)
        return P, O, qprog.copy()
    O = machine.tool_axis(qprog[:, 3], qprog[:, 4])
    q = qprog.copy()
    q[:, :3] = machine.tip_to_joints(qprog[:, :3], qprog[:, 3], qprog[:, 4])
    return qprog[:, :3].copy(), O, q


def pose_to_program(program, machine: Machine, q: np.ndarray) -> np.ndarray:
    """Program coordinates (N, 5) for joints q (N, 5), inverse of :func:`program_to_pose`."""
    if program.coords == "axis" or np.shape(q)[1] == 3:
        return np.array(q, float)
    P, _ = machine.fk(q)
    out = np.array(q, float)
    out[:, :3] = P
    return out
