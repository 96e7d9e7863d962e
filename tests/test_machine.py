"""Kinematic chain: Pinocchio FK vs closed form, FK∘IK round trips, the singularity, the Jacobian."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cnc_ilc.config import Kinematics
from cnc_ilc.machine.kinematics import Machine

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


def _lcnc_forward(typ, p, j, conventional):
    """LinuxCNC's published trt forward kinematics (src/emc/kinematics/trtfuncs_math.h,
    xyzbc_forward_math / xyzac_forward_math), transcribed; joints (N, 5) in mm and degrees,
    tool offset 0. Returns the tool tip in the table frame."""
    con = 1.0 if conventional else -1.0
    xr, yr, zr = p["x_rot_point"], p["y_rot_point"], p["z_rot_point"]
    dz = p["z_offset"]
    x, y, z = j[:, 0], j[:, 1], j[:, 2]
    t, c = np.radians(j[:, 3]), np.radians(j[:, 4])
    if typ == "bc_trt":
        dx = p["x_offset"]
        X = (np.cos(c) * np.cos(t) * (x - dx - xr) - con * np.sin(c) * (y - yr)
             + con * np.cos(c) * np.sin(t) * (z - dz - zr) + np.cos(c) * dx + xr)
        Y = (con * np.sin(c) * np.cos(t) * (x - dx - xr) + np.cos(c) * (y - yr)
             + np.sin(c) * np.sin(t) * (z - dz - zr) + con * np.sin(c) * dx + yr)
        Z = -con * np.sin(t) * (x - dx - xr) + np.cos(t) * (z - dz - zr) + dz + zr
    else:
        dy = p["y_offset"]
        X = (np.cos(c) * (x - xr) - con * np.sin(c) * np.cos(t) * (y - dy - yr)
             + np.sin(c) * np.sin(t) * (z - dz - zr) - con * np.sin(c) * dy + xr)
        Y = (con * np.sin(c) * (x - xr) + np.cos(c) * np.cos(t) * (y - dy - yr)
             - con * np.cos(c) * np.sin(t) * (z - dz - zr) + np.cos(c) * dy + yr)
        Z = con * np.sin(t) * (y - dy - yr) + np.cos(t) * (z - dz - zr) + dz + zr
    return np.column_stack([X, Y, Z])


@pytest.mark.parametrize("conventional", [0, 1])
@pytest.mark.parametrize(("name", "typ", "params"), [
    ("xyzbc-trt.yaml", "bc_trt", {"x_rot_point": 3.0, "y_rot_point": -2.0, "z_rot_point": 5.0, "x_offset": -20.0,
                                  "z_offset": -15.0}),
    ("xyzac-trt.yaml", "ac_trt", {"x_rot_point": 1.5, "y_rot_point": 4.0, "z_rot_point": -7.0, "y_offset": 20.0,
                                  "z_offset": 10.0}),
])
def test_fk_is_linuxcncs_trt_kinematics(name, typ, params, conventional):
    """LinuxCNC's parameters in the config give LinuxCNC's forward kinematics, for both direction
    settings; IK inverts it."""
    from cnc_ilc.config import load_config

    sets = [f"kinematics.{k}={v}" for k, v in params.items()]
    cfg = load_config(Path(__file__).parents[1] / "configs" / name,
                      [*sets, f"kinematics.conventional_directions={conventional}"])
    assert cfg.kinematics.type == typ
    m = Machine(cfg.kinematics)
    rng = np.random.default_rng(7)
    j = rng.uniform(-1, 1, (200, 5)) * [200, 150, 100, 80, 400]
    q = j.copy()
    q[:, 3:] = np.radians(j[:, 3:])
    P, _ = m.fk(q)
    np.testing.assert_allclose(P, _lcnc_forward(typ, {"x_offset": 0.0, "y_offset": 0.0, **params}, j,
                                                conventional), atol=1e-9)
    np.testing.assert_allclose(m.fk_pin(q[0])[0], P[0], atol=1e-9)
    back = m.ik(*m.fk(q[:50]), q_prev=q[0])
    np.testing.assert_allclose(m.fk(back)[0], P[:50], atol=1e-9)
    J = m.jacobian(q[3])
    h = 1e-6
    for col in range(5):
        dq = np.zeros(5)
        dq[col] = h
        num = (m.fk(q[3] + dq)[0][0] - m.fk(q[3] - dq)[0][0]) / (2 * h)
        np.testing.assert_allclose(J[:3, col], num, atol=1e-5)


def test_linuxcnc_parameters_and_the_pivot_are_one_chain_or_the_other():
    from cnc_ilc.config import load_config
    from cnc_ilc.errors import ConfigError

    with pytest.raises(ConfigError, match=r"kinematics\.x_offset: LinuxCNC parameters and pivot_mm"):
        load_config(None, ["kinematics.x_offset=5"])
    with pytest.raises(ConfigError, match=r"kinematics\.y_offset: not a parameter of bc_trt"):
        load_config(Path(__file__).parents[1] / "configs" / "xyzbc-trt.yaml", ["kinematics.y_offset=5"])
    cfg = load_config(Path(__file__).parents[1] / "configs" / "xyzbc-trt.yaml")
    assert cfg.kinematics.pivot == (-20.0, 0.0, -15.0)
    assert cfg.kinematics.c_offset == (20.0, 0.0, 15.0)


def _lcnc_forward_dt(p, j, dt):
    """xyzbc_forward_math with tool_offset dt (LinuxCNC adds it to z_offset), conventional_directions 0."""
    q = dict(p)
    q["z_offset"] = p["z_offset"] + dt
    return _lcnc_forward("bc_trt", {"x_offset": 0.0, "y_offset": 0.0, **q}, j, 0)


def test_a_g43_program_maps_to_linuxcncs_joints_with_the_tools_table():
    """boat-xyzbc.ngc (G43 H1, TCP) on the demo's geometry with tool 1 of 50 mm: the joints cncilc
    checks, traces and reads logs in are LinuxCNC's, whose forward kinematics (tool_offset = 50)
    puts them at the tool tip plus the tool offset."""
    from cnc_ilc.config import load_config
    from cnc_ilc.gcode import read_program
    from cnc_ilc.machine.limits import block_joints

    from .conftest import wild

    root = Path(__file__).parents[1]
    cfg = load_config(root / "configs" / "xyzbc-trt.yaml", ["tools.1.length_mm=50"])
    prog = read_program(wild("boat-xyzbc.ngc"), cfg.kinematics.axes, "tcp")
    m = Machine(cfg.kinematics)
    idx, q = block_joints(prog, m, cfg)
    tools = prog.block_tools(idx)
    assert (tools == 1).mean() > 0.9                 # everything after G43 H1
    on = tools == 1
    tip = np.array([prog.blocks[i].target[:3] for i in idx[on]])
    j = q[on].copy()
    j[:, 3:] = np.degrees(j[:, 3:])
    p = {"x_rot_point": 0.0, "y_rot_point": 0.0, "z_rot_point": 0.0, "x_offset": -20.0, "z_offset": -15.0}
    world = _lcnc_forward_dt(p, j, 50.0)
    np.testing.assert_allclose(world, tip + np.array([0.0, 0.0, 50.0]), atol=1e-9)
    # without the table, the joints are the tool tip's (LinuxCNC with tool_offset 0)
    _, q0 = block_joints(prog, m, load_config(root / "configs" / "xyzbc-trt.yaml"))
    np.testing.assert_allclose(q[on] - q0[on], np.tile([0, 0, 50.0, 0, 0], (on.sum(), 1)), atol=1e-12)
