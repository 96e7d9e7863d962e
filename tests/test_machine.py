"""Kinematic chain: Pinocchio FK vs closed form, FK∘IK round trips, the singularity, the Jacobian."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cnc_ilc.config import Kinematics
from cnc_ilc.machine import Machine

KINS = [
    Kinematics("bc_trt", (12.0, -7.0, -85.0), (3.5, -1.25, 4.0)),
    Kinematics("ac_trt", (-4.0, 9.0, -60.0), (0.0, 2.5, -3.0)),
]


def closed_form(kin: Kinematics, q: np.ndarray):
    """Independent table-tilting FK: rotate the tool tip back through the table.

    The workpiece sits on C, C sits on the tilt cradle. A machine point
    P_M seen from the workpiece: undo the tilt about its pivot, then the C
    rotation about its own axis, p_C = pivot + offset:
        P_W = Rz(−c) · (R_tilt(−t) · (P_M − pivot) − offset) + p_C
        O_W = Rz(−c) · R_tilt(−t) · e_z
    """
    pB = np.array(kin.pivot)
    off = np.array(kin.c_offset)
    letter = "y" if kin.type == "bc_trt" else "x"
    out_p, out_o = [], []
    for x, y, z, t, c in q:
        Rt = Rotation.from_euler(letter, -t).as_matrix()
        Rc = Rotation.from_euler("z", -c).as_matrix()
        out_p.append(Rc @ (Rt @ (np.array([x, y, z]) - pB) - off) + pB + off)
        out_o.append(Rc @ Rt @ np.array([0.0, 0.0, 1.0]))
    return np.array(out_p), np.array(out_o)


def _random_q(rng, n, tilt=(-1.5, 1.5)):
    q = rng.uniform(-1, 1, (n, 5)) * [250, 200, 150, 1, 12]
    q[:, 3] = rng.uniform(*tilt, n)
    return q


@pytest.mark.parametrize("kin", KINS, ids=lambda k: k.type)
def test_fk_matches_pinocchio_and_closed_form(kin):
    m = Machine(kin)
    q = _random_q(np.random.default_rng(1), 200)
    P, O = m.fk(q)
    Pc, Oc = closed_form(kin, q)
    np.testing.assert_allclose(P, Pc, atol=1e-10)
    np.testing.assert_allclose(O, Oc, atol=1e-12)
    for k in range(0, 200, 17):
        p1, o1 = m.fk_pin(q[k])
        np.testing.assert_allclose(p1, P[k], atol=1e-10)
        np.testing.assert_allclose(o1, O[k], atol=1e-12)


@pytest.mark.parametrize("kin", KINS, ids=lambda k: k.type)
def test_ik_of_fk_is_identity(kin):
    m = Machine(kin)
    rng = np.random.default_rng(2)
    q = _random_q(rng, 500)
    q[:, 3] = np.sign(q[:, 3]) * np.maximum(np.abs(q[:, 3]), 1e-3)  # away from tilt = 0
    P, O = m.fk(q)
    for k in range(500):
        # seed near the true pose: the branch and the C turn are those of the seed
        seed = q[k] + rng.normal(0, 1e-3, 5)
        qi = m.ik(P[k:k + 1], O[k:k + 1], q_prev=seed)[0]
        np.testing.assert_allclose(qi, q[k], atol=1e-9)


@pytest.mark.parametrize("kin", KINS, ids=lambda k: k.type)
def test_fk_of_ik_near_singularity(kin):
    m = Machine(kin)
    rng = np.random.default_rng(3)
    q = _random_q(rng, 300)
    q[:, 3] = rng.choice([-1, 1], 300) * 10.0 ** rng.uniform(-12, -3, 300)
    P, O = m.fk(q)
    qi = np.vstack([m.ik(P[k:k + 1], O[k:k + 1], q_prev=q[k])[0] for k in range(300)])
    P2, O2 = m.fk(qi)
    np.testing.assert_allclose(P2, P, atol=1e-9)
    np.testing.assert_allclose(O2, O, atol=1e-9)


def test_singularity_crossing_has_no_jump():
    # the tool axis sweeps through the vertical along a straight line in O space
    m = Machine(KINS[0])
    n = 2001
    tilt = np.linspace(-0.3, 0.3, n)        # passes exactly through 0 at the middle
    c = 0.7
    q = np.column_stack([np.zeros(n), np.zeros(n), np.zeros(n), tilt, np.full(n, c)])
    P, O = m.fk(q)
    qi = m.ik(P, O, q_prev=q[0])
    assert np.abs(np.diff(qi[:, 4])).max() < 1e-9       # C held, no 180° flip
    assert np.abs(np.diff(qi[:, 3])).max() < 2 * 0.6 / (n - 1)
    np.testing.assert_allclose(qi, q, atol=1e-9)


def test_c_unwraps_over_several_turns():
    m = Machine(KINS[0])
    c = np.linspace(0, 6 * np.pi, 3000)
    q = np.column_stack([np.full(3000, 5.0), np.zeros(3000), np.zeros(3000),
                         np.full(3000, 0.4), c])
    P, O = m.fk(q)
    qi = m.ik(P, O, q_prev=q[0])
    np.testing.assert_allclose(qi[:, 4], c, atol=1e-9)


@pytest.mark.parametrize("kin", KINS, ids=lambda k: k.type)
def test_jacobian_matches_finite_differences(kin):
    m = Machine(kin)
    rng = np.random.default_rng(4)
    for q in _random_q(rng, 20):
        J = m.jacobian(q)
        assert J.shape == (6, 5)
        h = 1e-6
        Jn = np.empty((6, 5))
        for j in range(5):
            d = np.zeros(5)
            d[j] = h
            (pa,), (oa,) = m.fk(q + d)
            (pb,), (ob,) = m.fk(q - d)
            Jn[:, j] = np.concatenate([pa - pb, oa - ob]) / (2 * h)
        np.testing.assert_allclose(J, Jn, atol=1e-6)
