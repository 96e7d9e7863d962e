"""The controller/plant split and the controllers of [Z] ch. 3–4.

Layers: each controller on a linear plant (friction, ripple and encoder off)
against a known closed-loop pole or steady state; the moving-frame recursion
against a brute-force minimisation of [Z] eq 96; a tracking test per
controller on the eq 85 circle; the plant fixes of zhao-spec §5; bad input.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from click.testing import CliRunner

from cnc_ilc.cli import main
from cnc_ilc.config import LuGre, Ripple, load_config
from cnc_ilc.errors import ConfigError
from cnc_ilc.experiments.samples import sample_program
from cnc_ilc.gcode import parse_text
from cnc_ilc.run.simulate import run_program
from cnc_ilc.servo.controllers import REGISTRY
from cnc_ilc.servo.controllers.task_frame import frame_cost, optimal_frames
from cnc_ilc.servo.loop import frenet_frames, simulate

from .conftest import CONFIGS

MM = CONFIGS / "micromill.yaml"


def _linear(cfg):
    """The micro mill as a pure double integrator b/s² with viscous friction: nothing else."""
    axes = tuple(dataclasses.replace(a, lugre=LuGre(), ripple=Ripple(), encoder_res=0.0) for a in cfg.axes)
    return dataclasses.replace(cfg, axes=axes)


def _hold(cfg, q0, T=1.0):
    n = int(T / cfg.feed.servo_period)
    return np.tile(q0, (n, 1))


# ------------------------------------------------------------------ linear plant, known answers
def test_pid_steady_state_under_a_constant_force_is_zero_error():
    # a PID on b/s² rejects a constant force exactly: the integral ends up holding it
    cfg = _linear(load_config(MM, ("controller.type=pid", "controller.pid.X.ki=20000",
                                   "sim.disturbances=[{axis: X, start_s: 0.0, end_s: 100.0, force: 0.5}]")))
    cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, settle_max=0.0))
    r = simulate(_hold(cfg, np.zeros(3), 3.0), cfg)
    assert abs(r.q_act[-1, 0]) < 1e-6
    # and the drive command then equals the force it holds (u = −d)
    assert r.cmd[-1, 0] == pytest.approx(-0.5, abs=1e-3)


def test_pid_proportional_step_matches_the_continuous_pole():
    # P only (kd = ki = 0): x'' = b (kp (r − x)) − c x'… with viscous c: the step response's
    # oscillation frequency is sqrt(b kp − (c/2)²) ([Z] eq 42: ±j sqrt(342.238 P) for c = 0)
    cfg = _linear(load_config(MM, ("controller.type=pid", "controller.pid.X.kp=2", "controller.pid.X.kd=0",
                                   "controller.pid.X.ki=0", "controller.pid.Y.kd=0", "controller.pid.Y.ki=0",
                                   "controller.pid.Z.kd=0", "controller.pid.Z.ki=0", "sim.substep_s=0.00001")))
    cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, settle_max=0.0))
    q = _hold(cfg, np.array([0.01, 0.0, 0.0]), 2.0)
    q[0] = 0.0                      # the plant starts at rest at 0, the reference steps to 10 µm
    r = simulate(q, cfg)
    x = r.q_act[:, 0] - 0.01
    crossings = np.flatnonzero(np.diff(np.sign(x)) != 0)
    period = 2 * np.mean(np.diff(crossings)) * cfg.feed.servo_period
    a = cfg.axis("X")
    b = 1 / a.inertia
    c = a.viscous * b
    w = np.sqrt(b * 2 - (c / 2) ** 2)
    assert 2 * np.pi / period == pytest.approx(w, rel=0.01)


def test_dsmcc_error_decays_with_the_surface_pole():
    # on s = 0 the error obeys φ_h(k+1) = C1p φ_h(k) ([Z] eq 76): an initial offset normal to a
    # straight path decays by c22 = 0.6 per period once the state reaches the surface
    # a near-deadbeat reaching law (q·Ts = 0.999) puts the state on the surface in one period; [Z]'s
    # law, without the disturbance estimate (which adds a state of its own)
    cfg = _linear(load_config(MM, ("controller.type=dsmcc", "controller.dsmcc.eta=[0, 0]",
                                   "controller.dsmcc.q_1_s=[999, 999]", "controller.dsmcc.disturbance_cutoff_hz=0",
                                   "controller.dsmcc.d_lower=[0, 0]", "controller.dsmcc.d_upper=[0, 0]")))
    cfg = dataclasses.replace(cfg, axes=tuple(dataclasses.replace(a, viscous=0.0) for a in cfg.axes))
    q = _hold(cfg, np.array([0.0, 0.002, 0.0]), 0.05)     # 2 µm off in y; the path runs along x
    q[:2, 1] = 0.0                  # the plant starts at 0
    frames = np.tile(np.array([1.0, 0, 0, 0, 1, 0, 0, 0, 1]), (len(q), 1))
    r = simulate(q, cfg, frames=frames)
    e = np.abs(q[:, 1] - r.q_act[:, 1])
    ratios = e[7:12] / e[6:11]
    np.testing.assert_allclose(ratios, 0.6, rtol=0.03)


def test_task_frame_error_follows_the_table7_dynamics():
    # linear error, no inner loop, exact model: a normal offset decays as e'' + k_dn e' + k_pn e = 0,
    # ω = sqrt(150000) = 387 rad/s, ζ = 0.645: after 0.02 s it is below 1 % and it never overshoots much
    cfg = _linear(load_config(MM, ("controller.type=task_frame", "controller.task_frame.error=linear",
                                   "controller.task_frame.inner=none")))
    q = _hold(cfg, np.array([0.0, 0.001, 0.0]), 0.1)
    q[:2, 1] = 0.0
    frames = np.tile(np.array([1.0, 0, 0, 0, 1, 0, 0, 0, 1]), (len(q), 1))
    r = simulate(q, cfg, frames=frames)
    e = q[:, 1] - r.q_act[:, 1]
    k20 = int(0.02 / cfg.feed.servo_period)
    assert abs(e[k20]) < 0.01 * 0.001
    # the envelope exp(−ζ ω t) = exp(−250 t): at 10 ms below 0.082 of the start (with margin)
    k10 = int(0.01 / cfg.feed.servo_period)
    assert np.abs(e[k10:]).max() < 0.15 * 0.001
    # and the binormal and tangent stay untouched
    assert np.abs(r.q_act[:, [0, 2]]).max() < 1e-9


def test_cascade_ramp_lag_is_v_over_kv(cfg):
    # the cascade on the velocity drive: ramp error v/Kv without feedforward (kept from before)
    c = dataclasses.replace(cfg, axes=tuple(dataclasses.replace(a, kff=0.0, lugre=LuGre(), encoder_res=0.0,
                                                                 disturbance=dataclasses.replace(
                                                                     a.disturbance, terms=()))
                                           for a in cfg.axes))
    t = np.arange(1500) * c.feed.servo_period
    v = np.array([10.0, 10.0, 10.0, 0.05, 0.05])
    q = np.where(t > 0.2, t - 0.2, 0.0)[:, None] * v
    r = simulate(q, c)
    k = 1400
    np.testing.assert_allclose(r.q_ref[k] - r.q_act[k], v / np.array([a.kv for a in c.axes]), rtol=3e-3)


# ------------------------------------------------------------------ moving frame
def _helix_with_straight(n=400):
    s = np.linspace(0, 1, n)
    P = np.column_stack([np.cos(4 * s), np.sin(4 * s) * (s < 0.5) + np.sin(2.0) * (s >= 0.5), s])
    return P


def test_optimal_frame_minimises_eq96_against_brute_force():
    rng = np.random.default_rng(7)
    u = np.linspace(0, 1, 300)
    P = np.column_stack([np.sin(3 * u), np.sin(5 * u) * u, u**3]) + 1e-3 * rng.standard_normal((300, 3))
    d1 = np.gradient(P, axis=0)
    d2 = np.gradient(d1, axis=0)
    geo = frenet_frames(d1, d2)
    opt = optimal_frames(np.ascontiguousarray(geo))
    th = np.linspace(-np.pi, np.pi, 20001)
    for k in rng.integers(1, len(geo), 25):
        nf, bf = geo[k, 3:6], geo[k, 6:9]
        n1, b1 = opt[k - 1, 3:6], opt[k - 1, 6:9]
        n = np.cos(th)[:, None] * nf - np.sin(th)[:, None] * bf
        b = np.sin(th)[:, None] * nf + np.cos(th)[:, None] * bf
        g = np.sum((n - n1) ** 2, axis=1) + np.sum((b - b1) ** 2, axis=1)
        ours = np.sum((opt[k, 3:6] - n1) ** 2) + np.sum((opt[k, 6:9] - b1) ** 2)
        assert ours <= g.min() + 1e-8
    # the frame stays orthonormal and keeps the tangent
    F = opt.reshape(-1, 3, 3)
    np.testing.assert_allclose(np.einsum("kij,klj->kil", F, F), np.tile(np.eye(3), (len(F), 1, 1)), atol=1e-9)
    np.testing.assert_allclose(opt[:, :3], geo[:, :3])


def test_frenet_flips_at_an_inflection_and_the_optimal_frame_does_not():
    # a planar S curve: the principal normal turns over where the curvature changes sign
    u = np.linspace(-1, 1, 401)
    P = np.column_stack([u, u**3, np.zeros_like(u)])
    d1 = np.gradient(P, axis=0)
    d2 = np.gradient(d1, axis=0)
    geo = frenet_frames(d1, d2)
    assert frame_cost(geo).max() > 1.0
    assert frame_cost(optimal_frames(np.ascontiguousarray(geo))).max() < 1e-3


# ------------------------------------------------------------------ tracking on the circle
@pytest.fixture(scope="module")
def circle_runs():
    out = {}
    for ctl in ("cascade", "pid", "dsmcc", "task_frame"):
        cfg = load_config(MM, (f"controller.type={ctl}",))
        prog = parse_text(sample_program("circle", cfg), "circle.nc", cfg.kinematics.axes)
        out[ctl] = run_program(prog, cfg)
    return out


@pytest.mark.parametrize("ctl", ["cascade", "pid", "dsmcc", "task_frame"])
def test_every_controller_tracks_the_eq85_circle(circle_runs, ctl):
    m = circle_runs[ctl].metrics
    assert m["controller"] == ctl
    assert m["saturated_samples"] == 0
    # every controller holds the 2 mm circle at 37.7 mm/s to within 15 µm (the PID of [Z]: 7.95)
    assert m["eps_p_max_um"] < 15.0
    # and follows the whole path: the axes end at the path's end
    c = circle_runs[ctl].contours[0]
    assert np.abs(c.q_act[-1, :2] - c.q_ref[-1, :2]).max() < 5e-3


def test_dsmcc_beats_pid_on_the_circle(circle_runs):
    # [Z] §3.4.4 case A: PID 7.95 µm, DSMCC 1.11 µm
    pid = circle_runs["pid"].metrics
    ds = circle_runs["dsmcc"].metrics
    assert pid["eps_p_max_um"] == pytest.approx(7.95, rel=1.0)     # within ×2
    assert ds["eps_p_max_um"] <= 0.3 * pid["eps_p_max_um"]


def test_circle_signed_mean_is_outward_for_pid(circle_runs):
    # the PID's circle grows (|T(jω)| > 1 below the loop's bandwidth): the actual path lies outside,
    # which is to the left of clockwise travel: a positive signed mean near the max
    m = circle_runs["pid"].metrics
    assert circle_runs["pid"].planar
    assert m["eps_p_mean_um"] > 0.5 * m["eps_p_max_um"]


# ------------------------------------------------------------------ plant fixes (zhao-spec §5)
def _one_axis_force(cfg, v):
    """Steady drive force of X at constant speed v, mm/s, under PID (a long constant-speed move)."""
    c = load_config(MM, ("controller.type=pid", "controller.pid.X.ki=20000"))
    axes = tuple(dataclasses.replace(a, ripple=Ripple(), encoder_res=0.0) for a in c.axes)
    c = dataclasses.replace(c, axes=axes)
    t = np.arange(int(1.5 / c.feed.servo_period)) * c.feed.servo_period
    q = np.zeros((len(t), 3))
    q[:, 0] = v * t
    r = simulate(q, c)
    return float(np.mean(r.cmd[len(t) // 2:len(t), 0]))


def test_asymmetric_friction_acts_in_one_direction_only():
    # eq 37: |f| = a0 + a1 e^{-(v/v0)²} + a2|v| + a3 for v < 0, without a3 for v > 0
    cfg = load_config(MM)
    a = cfg.axis("X")
    fp = _one_axis_force(cfg, 5.0)
    fn = _one_axis_force(cfg, -5.0)
    static = a.lugre.fc + a.lugre.fs * np.exp(-(5.0 / a.lugre.vs) ** 2) + a.viscous * 5.0
    assert fp == pytest.approx(static, rel=0.02)
    assert -fn == pytest.approx(static + a.lugre.a3, rel=0.02)
    assert -fn - fp == pytest.approx(a.lugre.a3, abs=0.003)


def test_ripple_has_the_pitch_in_mm():
    # eq 16 with 2π: the force ripple repeats every p = 31.95 mm of travel
    from cnc_ilc.servo.plant import advance_axis, plant_params
    cfg = load_config(MM)
    par, rip, dist, steps = plant_params(cfg, "current")
    par[:, 7:13] = 0.0     # no friction
    par[:, 4] = 0.0        # no viscous
    acc = []
    for x in (9.0, 9.0 + 31.95, 9.0 + 31.95 / 2):
        st = np.zeros((3, 4))
        st[0, 0] = x
        advance_axis(0, 0.0, 0.0, par, rip, dist, steps, st, 1, 1e-6)
        acc.append(st[0, 1] / 1e-6)
    assert acc[0] == pytest.approx(acc[1], rel=1e-6, abs=1e-9)
    assert abs(acc[0] - acc[2]) > 10.0      # b · 2 b_1 ≈ 40 mm/s² at the first harmonic's crest


def test_step_disturbance_acts_in_its_window_only():
    cfg = _linear(load_config(MM, ("controller.type=pid",
                                   "sim.disturbances=[{axis: Y, start_s: 0.2, end_s: 0.4, force: 1.0}]")))
    r = simulate(_hold(cfg, np.zeros(3), 0.6), cfg)
    k = lambda t: int(t / cfg.feed.servo_period)  # noqa: E731
    assert np.abs(r.q_act[:k(0.2), 1]).max() == 0.0
    assert np.abs(r.q_act[k(0.2):k(0.4), 1]).max() > 1e-4      # 1 V on b_y = 341.7 at kp 400: ~2.5 µm
    assert np.abs(r.q_act[:, 0]).max() == 0.0                    # X untouched


# ------------------------------------------------------------------ config and CLI
def test_registry_lists_every_controller():
    assert set(REGISTRY) == {"cascade", "pid", "dsmcc", "task_frame"}
    assert {c.drive for c in REGISTRY.values()} == {"velocity", "current"}


@pytest.mark.parametrize(("sets", "key"), [
    (("controller.type=lqr",), "controller.type"),
    (("controller.pid.X.kp=-1",), "controller.pid.X.kp"),
    (("controller.dsmcc.c1p=[0.8, 1.2]",), "controller.dsmcc.c1p"),
    (("controller.task_frame.frame=bishop",), "controller.task_frame.frame"),
    (("controller.dsmcc.q_1_s=[200, 4000]", "controller.type=dsmcc"), "controller.dsmcc.q_1_s"),
    (("sim.disturbances=[{axis: W, start_s: 0, end_s: 1, force: 1}]",), "sim.disturbances[0].axis"),
    (("sim.disturbances=[{axis: X, start_s: 1, end_s: 0.5, force: 1}]",), "sim.disturbances[0].end_s"),
    (("controller.pid.X.kq=1",), "controller.pid.X.kq"),
])
def test_bad_controller_settings_name_the_key(sets, key):
    with pytest.raises(ConfigError, match=key.replace("[", r"\[").replace("]", r"\]")):
        load_config(MM, sets)


def test_missing_gain_names_the_key(tmp_path):
    text = (MM).read_text().replace("    X: {kp: 600, kd: 2.5, ki: 50}\n", "    X: {kp: 600, kd: 2.5}\n", 1)
    p = tmp_path / "mm.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=r"controller\.pid\.X\.ki: missing"):
        load_config(p)


def test_dsmcc_on_a_five_axis_machine_is_refused():
    with pytest.raises(ConfigError, match=r"controller\.type: dsmcc .* three-axis"):
        load_config(None, ("controller.type=dsmcc",))


def test_set_changes_the_sha_and_repr():
    base = load_config(MM)
    a = load_config(MM, ("controller.type=dsmcc",))
    b = load_config(MM, ("controller.type=dsmcc",))
    assert a.sha256 == b.sha256 != base.sha256
    assert a.controller.type == "dsmcc"
    assert "controller.type=dsmcc" in repr(a)
    # numbers in exponent form are numbers
    c = load_config(MM, ("axes.X.lugre.sigma0=1e5",))
    assert c.axis("X").lugre.sigma0 == 1e5


def test_cli_controller_and_set(tmp_path):
    runner = CliRunner()
    prog = tmp_path / "circle.nc"
    r = runner.invoke(main, ["sample", "circle", "-c", str(MM), "-o", str(prog)])
    assert r.exit_code == 0, r.output
    r = runner.invoke(main, ["run", str(prog), "-c", str(MM), "--controller", "dsmcc", "--json", "--quiet"])
    assert r.exit_code == 0, r.output
    assert '"controller": "dsmcc"' in r.output
    assert '"saturated_samples"' in r.output
    assert '"eps_p_std_um"' in r.output
    r = runner.invoke(main, ["run", str(prog), "-c", str(MM), "--set", "controller.pid.X.kp=abc", "--quiet"])
    assert r.exit_code == 2
    assert "controller.pid.X.kp" in r.output
    assert "Traceback" not in r.output
    r = runner.invoke(main, ["run", str(prog), "-c", str(MM), "--set", "nokey", "--quiet"])
    assert r.exit_code == 2
    assert "KEY.PATH=VALUE" in r.output
    r = runner.invoke(main, ["run", "gcode_samples/saddle.nc", "--controller", "dsmcc", "--quiet"])
    assert r.exit_code == 2
    assert "three-axis" in r.output


def test_task_frame_reports_frame_cost(tmp_path):
    cfg = load_config(MM, ("controller.type=task_frame",))
    prog = parse_text(sample_program("circle", cfg), "circle.nc", cfg.kinematics.axes)
    m = run_program(prog, cfg).metrics
    assert "frame_cost_max" in m
    assert m["frame_cost_max"] < 1e-3
