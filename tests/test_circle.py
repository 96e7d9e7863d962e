"""The ISO 230-4 circular test: constructed paths with known figures, and the command."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cnc_ilc.cli import main
from cnc_ilc.config import load_config
from cnc_ilc.experiments.circle import CirclePath, analyse, lsq_circle

from .conftest import CONFIGS

R = 40.0


def _circle(r_of_theta, n=7200, c=(0.0, 0.0)):
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    r = r_of_theta(th)
    return np.column_stack([c[0] + r * np.cos(th), c[1] + r * np.sin(th)])


def test_a_constant_radius_offset_is_f_with_g_and_h_zero():
    d = 0.003                                         # 3 µm too large
    pts = _circle(lambda th: np.full_like(th, R + d))
    f = analyse([CirclePath(True, pts), CirclePath(False, pts[::-1])], R, (0.0, 0.0))
    assert f["F_max_um"] == pytest.approx(3.0, abs=1e-6)
    assert f["F_min_um"] == pytest.approx(3.0, abs=1e-6)
    assert f["G_cw_um"] == pytest.approx(0.0, abs=1e-6)
    assert f["G_b_um"] == pytest.approx(0.0, abs=1e-6)
    assert f["H_um"] == pytest.approx(0.0, abs=1e-6)


def test_an_ellipse_of_known_axes_has_g_a_minus_b():
    a, b = R + 0.002, R - 0.001                       # semi-axes: G = a - b = 3 µm
    th = np.linspace(0, 2 * np.pi, 7200, endpoint=False)
    pts = np.column_stack([a * np.cos(th), b * np.sin(th)]) + np.array([5.0, -2.0])   # off the centre
    f = analyse([CirclePath(True, pts[::-1]), CirclePath(False, pts)], R, (5.0, -2.0))
    assert f["G_cw_um"] == pytest.approx(3.0, abs=1e-3)
    assert f["G_ccw_um"] == pytest.approx(3.0, abs=1e-3)
    assert f["G_b_um"] == pytest.approx(3.0, abs=1e-3)
    assert f["F_max_um"] == pytest.approx(2.0, abs=1e-3)
    assert f["F_min_um"] == pytest.approx(-1.0, abs=1e-3)
    assert f["H_um"] == pytest.approx(0.0, abs=1e-6)


def test_a_pure_lag_of_one_axis_gives_hysteresis_r_delta():
    # X lags Y by a phase delta (one axis slower): the path is an ellipse tilted at 45 deg, the other
    # way for the other direction; the radial difference between them peaks at R delta
    delta = 1e-4
    th = np.linspace(0, 2 * np.pi, 36000, endpoint=False)
    ccw = np.column_stack([R * np.cos(th - delta), R * np.sin(th)])
    cw = np.column_stack([R * np.cos(-th + delta), R * np.sin(-th)])
    f = analyse([CirclePath(True, cw), CirclePath(False, ccw)], R, (0.0, 0.0))
    assert f["H_um"] == pytest.approx(R * delta * 1e3, rel=2e-3)
    assert f["G_cw_um"] == pytest.approx(R * delta * 1e3, rel=2e-3)     # the tilted ellipse's a - b


def test_least_squares_circle_recovers_a_noisy_circle():
    rng = np.random.default_rng(3)
    pts = _circle(lambda th: R + 1e-4 * rng.normal(size=th.size), c=(1.5, -0.5))
    c, r = lsq_circle(pts)
    np.testing.assert_allclose(c, [1.5, -0.5], atol=1e-5)
    assert r == pytest.approx(R, abs=1e-5)


def test_circle_test_on_bc5_reports_g_h_f_and_the_logs_give_the_same(runner, tmp_path):
    res = runner.invoke(main, ["circle-test", "--radius", "40", "--feed", "1000", "--json",
                               "--write-programs", str(tmp_path), "--plot", str(tmp_path / "c.png")])
    assert res.exit_code == 0, res.stderr
    d = json.loads(res.stdout)
    assert set(d["circular_deviation_um"]) == {"cw", "ccw", "bidirectional"}
    assert set(d["radial_deviation_um"]) == {"max", "min"}
    assert set(d["reversal_spikes_um"]["cw"]) == {"0", "90", "180", "270"}
    assert 0 < d["circular_deviation_um"]["cw"] < 50
    assert d["circular_hysteresis_um"] > 0
    assert d["radial_deviation_um"]["max"] > d["radial_deviation_um"]["min"]
    assert (tmp_path / "c.png").stat().st_size > 10_000
    # the written programs are G02/G03 circles; their traces, read as a machine's logs, give the same
    cw, ccw = tmp_path / "circle-cw.nc", tmp_path / "circle-ccw.nc"
    assert "G2 X40" in cw.read_text()
    assert "G3 X40" in ccw.read_text()
    for p in (cw, ccw):
        assert runner.invoke(main, ["run", str(p), "--trace", str(p.with_suffix(".csv")), "--quiet"]).exit_code == 0
    res = runner.invoke(main, ["circle-test", "--json", "--log", str(cw.with_suffix(".csv")),
                               "--log", str(ccw.with_suffix(".csv"))])
    assert res.exit_code == 0, res.stderr
    lg = json.loads(res.stdout)
    for key in ("cw", "ccw", "bidirectional"):
        assert lg["circular_deviation_um"][key] == pytest.approx(d["circular_deviation_um"][key], abs=1e-6)
    assert lg["circular_hysteresis_um"] == pytest.approx(d["circular_hysteresis_um"], abs=1e-6)


@pytest.mark.parametrize("plane", ["XZ", "YZ"])
def test_circle_test_runs_in_the_other_planes(runner, plane):
    res = runner.invoke(main, ["circle-test", "--plane", plane, "--radius", "20", "--center", "0,-50", "--json"])
    assert res.exit_code == 0, res.stderr
    d = json.loads(res.stdout)
    assert d["plane"] == plane
    assert math.isfinite(d["circular_hysteresis_um"])


def test_circle_test_wants_two_logs(runner, tmp_path):
    p = tmp_path / "one.csv"
    p.write_text("t_s\n0\n")
    res = runner.invoke(main, ["circle-test", "--log", str(p)])
    assert res.exit_code == 2
    assert "--log is given twice" in res.stderr


def test_circle_test_names_the_machine_it_simulated(runner):
    res = runner.invoke(main, ["circle-test", "--radius", "10", "-c", str(CONFIGS / "micromill.yaml")])
    assert res.exit_code == 0, res.stderr
    name = load_config(CONFIGS / "micromill.yaml").name
    assert f"machine: {name} ({CONFIGS / 'micromill.yaml'})" in res.stdout.splitlines()[1]
    d = json.loads(runner.invoke(main, ["circle-test", "--radius", "10", "--json"]).stdout)
    assert d["machine"] == f"{load_config(None).name} (<embedded bc5.yaml>)"
