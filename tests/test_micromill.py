"""The 3-axis linear-motor micro mill of [Z] ch. 2 (configs/micromill.yaml)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cnc_ilc.config import load_config
from cnc_ilc.gcode import parse_text
from cnc_ilc.machine.kinematics import Machine
from cnc_ilc.run.simulate import run_program

from .conftest import CONFIGS


@pytest.fixture(scope="module")
def mm():
    return load_config(CONFIGS / "micromill.yaml")


def test_identified_values(mm):
    x, y = mm.axis("X"), mm.axis("Y")
    # [Z] ch. 3: b_x = 200.2, b_y = 341.7 mm/(V s²); inertia is 1/b in V s²/mm
    assert 1 / x.inertia == pytest.approx(200.2, rel=1e-3)
    assert 1 / y.inertia == pytest.approx(341.7, rel=1e-3)
    assert x.unit_scale == 1.0
    # [Z] Table 3 static friction, Table 1 ripple means
    assert (x.lugre.fc, x.lugre.fs, x.viscous, x.lugre.a3) == (0.16, 0.19, 0.005, 0.0066)
    assert x.ripple.pitch_mm == 31.95
    assert [h[0] for h in x.ripple.harmonics] == [1, 2, 6]
    assert mm.kinematics.axes == ("X", "Y", "Z")


def test_three_axis_kinematics(mm):
    m = Machine(mm.kinematics)
    q = np.random.default_rng(0).uniform(-20, 20, (50, 3))
    P, O = m.fk(q)
    np.testing.assert_allclose(P, q, atol=1e-12)
    np.testing.assert_allclose(O, np.tile([0, 0, 1.0], (50, 1)))
    np.testing.assert_allclose(m.ik(P, O), q)
    J = m.jacobian(q[0])
    np.testing.assert_allclose(J, np.vstack([np.eye(3), np.zeros((3, 3))]), atol=1e-12)


def _circle(n=200, r=10.0):
    t = np.linspace(0, 2 * np.pi, n + 1)
    lines = ["G21 G90 G94", f"G0 X{r} Y0 Z0", "G1 F1200"]
    lines += [f"X{r * np.cos(a):.4f} Y{r * np.sin(a):.4f}" for a in t[1:]]
    return "\n".join([*lines, "M30"]) + "\n"


def test_ripple_shows_in_the_contour_error(mm):
    prog = parse_text(_circle(), "circle.nc", mm.kinematics.axes)
    with_r = run_program(prog, mm).metrics
    axes = tuple(dataclasses.replace(a, ripple=dataclasses.replace(a.ripple, harmonics=()))
                 for a in mm.axes)
    without = run_program(prog, dataclasses.replace(mm, axes=axes)).metrics
    assert np.isfinite(with_r["eps_p_max_um"])
    assert with_r["eps_o_max_rad"] == 0.0          # the tool never tilts
    assert with_r["eps_p_rms_um"] > without["eps_p_rms_um"]
