"""sim.noise: encoder noise and a non-repeating drive disturbance, one realisation per program run."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from cnc_ilc.cli import main
from cnc_ilc.config import load_config
from cnc_ilc.ilc.compensate import compensate
from cnc_ilc.servo.loop import NoiseSource, measurement_noise, run_key

from .conftest import CONFIGS, SAMPLES
from .conftest import ok as _ok

SADDLE = str(SAMPLES / "saddle.nc")


def _noisy(cfg, **kw):
    sim = dataclasses.replace(cfg.sim, noise=True, **kw)
    return dataclasses.replace(cfg, sim=sim)


def test_bc5_turns_noise_on_at_its_documented_levels(cfg):
    s = cfg.sim
    assert s.noise
    assert (s.noise_std_mm, s.noise_std_rad, s.noise_force_std, s.noise_torque_std, s.noise_bandwidth_hz) == (
        2.0e-5, 5.0e-7, 2.0, 0.3, 50.0)
    assert not cfg.noise_free().sim.noise
    assert cfg.noise_free().axes == cfg.axes


def test_noise_off_gives_the_noise_free_figures_exactly(runner):
    # exact by construction: noise switched off and noise switched on at zero amplitude add the same
    # zeros to the same loop, so every figure has the same bits on any machine
    def run(*sets):
        args = ["run", SADDLE, "--json", "--quiet"]
        for s in sets:
            args += ["--set", s]
        return json.loads(_ok(runner.invoke(main, args)).stdout)

    keys = ("eps_p_max_um", "eps_p_rms_um", "eps_o_max_rad", "eps_o_rms_rad", "cycle_time_s")
    off = run("sim.noise.enabled=false")
    zero = run("sim.noise.std_mm=0", "sim.noise.std_rad=0", "sim.noise.force_std=0", "sim.noise.torque_std=0")
    assert [off[k] for k in keys] == [zero[k] for k in keys]
    # the saddle's noise-free row as printed by commit 0c60b40 (before sim.noise had a disturbance):
    # to 3e-5 relative, not to the bit. The figures come out of 8 108 servo periods of a closed loop
    # whose kernels (numba for the host CPU, OpenBLAS by core type) differ in their last bits from one
    # machine to another (measured: 45.784619090 against 45.784618934 on the butterfly, 3.4e-9
    # relative), and a 1e-9 mm perturbation of every coordinate (the suite's --perturb-mm) moves the
    # RMS by 2.9e-6 relative; 3e-5 covers both and is 7 times below what bc5's noise does (2.1e-4)
    want = (6.415413160562664, 4.070019453065362, 0.00043414026084797697, 0.00030139370685889)
    assert [off[k] for k in keys[:4]] == pytest.approx(want, rel=3e-5)
    noisy = run()
    # bc5's noise is on by default: it moves the RMS by about 1e-3 um, far beyond the 4e-6 allowed above
    assert abs(noisy["eps_p_rms_um"] - off["eps_p_rms_um"]) > 1e-4


def test_noise_source_chunks_concatenate_and_the_identification_stream_is_kept(cfg):
    c = _noisy(cfg, seed=3)
    whole_m, whole_f = NoiseSource(c, 5, 77).next(3000)
    ns = NoiseSource(c, 5, 77)
    parts = [ns.next(m) for m in (1000, 1, 1999)]
    assert np.array_equal(whole_m, np.vstack([p[0] for p in parts]))
    np.testing.assert_allclose(whole_f, np.vstack([p[1] for p in parts]), rtol=0, atol=1e-12)
    # without a run key: the stream seed + offset the identification procedures were fitted on
    std = np.array([c.sim.noise_std_rad if a.rotary else c.sim.noise_std_mm for a in c.axes])
    want = np.random.default_rng(3 + 5).standard_normal((400, len(c.axes))) * std
    assert np.array_equal(measurement_noise(c, 400, 5), want)


def test_disturbance_has_its_rms_and_bandwidth(cfg):
    c = _noisy(cfg, seed=1, noise_force_std=2.0, noise_torque_std=0.3, noise_bandwidth_hz=50.0)
    _, f = NoiseSource(c, 0, 1).next(200_000)
    want = np.array([0.3 if a.rotary else 2.0 for a in c.axes])
    np.testing.assert_allclose(f.std(axis=0), want, rtol=0.03)
    a = np.exp(-2 * np.pi * 50.0 * c.feed.servo_period)          # AR(1) pole of a 50 Hz first-order lag
    lag1 = np.array([np.corrcoef(f[1:, i], f[:-1, i])[0, 1] for i in range(f.shape[1])])
    np.testing.assert_allclose(lag1, a, atol=0.01)
    off = NoiseSource(cfg.noise_free(), 0, 1).next(10)
    assert not off[0].any()
    assert not off[1].any()


def test_every_program_run_draws_its_own_realisation(cfg):
    # a run's key names the run (iteration, repeat), not its samples: one key, one realisation
    assert run_key(3) == run_key(3, 0)
    keys = [run_key(0), run_key(1), run_key(0, 1), run_key(1, 1)]
    draws = [NoiseSource(cfg, 0, key).next(100) for key in keys]
    for i in range(len(keys)):
        for j in range(i):
            assert not np.array_equal(draws[i][0], draws[j][0]), (keys[i], keys[j])
            assert not np.array_equal(draws[i][1], draws[j][1]), (keys[i], keys[j])
    again = NoiseSource(cfg, 0, run_key(1)).next(100)
    assert np.array_equal(again[0], draws[1][0])
    assert np.array_equal(again[1], draws[1][1])


def test_a_last_bit_change_of_the_program_keeps_its_noise(runner, tmp_path):
    # the noise of a run does not hang on the reference's bits: 1e-9 mm on one coordinate moves the
    # noisy run's ε_p RMS by what the physics does (≪ one run's noise σ, 0.0015 µm on the saddle),
    # where the earlier content-hash key drew another realisation
    lines = Path(SADDLE).read_text().splitlines()
    i = next(i for i, ln in enumerate(lines) if ln.startswith("X"))
    x = float(lines[i].split()[0][1:])
    lines[i] = lines[i].replace(lines[i].split()[0], f"X{x + 1e-9:.10f}", 1)
    moved = tmp_path / "saddle_moved.nc"
    moved.write_text("\n".join(lines) + "\n")
    a, b = (json.loads(_ok(runner.invoke(main, ["run", str(p), "--json", "--quiet"])).stdout)
            for p in (SADDLE, moved))
    assert a["eps_p_rms_um"] == pytest.approx(b["eps_p_rms_um"], abs=1e-4)
    assert a["eps_o_rms_rad"] == pytest.approx(b["eps_o_rms_rad"], rel=1e-4)


def test_a_noisy_run_is_deterministic_and_a_compensated_program_reruns_its_iteration(runner, tmp_path):
    t1, t2 = tmp_path / "a.csv", tmp_path / "b.csv"
    for t in (t1, t2):
        _ok(runner.invoke(main, ["run", SADDLE, "--quiet", "--trace", str(t)]))
    assert t1.read_bytes() == t2.read_bytes()
    res = compensate(SADDLE, load_config(None), method="silc", iters=1, out_dir=tmp_path / "c")
    d = json.loads(_ok(runner.invoke(main, ["run", res.outputs[0], "--json", "--quiet"])).stdout)
    m1 = res.iterations[1].metrics
    assert d["eps_p_rms_um"] == m1.eps_p_rms_um
    assert d["eps_o_max_rad"] == m1.eps_o_max_rad
    # and it is not the noise-free run of that program
    q = json.loads(_ok(runner.invoke(main, ["run", res.outputs[0], "--json", "--quiet", "--set",
                                            "sim.noise.enabled=false"])).stdout)
    assert abs(q["eps_p_rms_um"] - d["eps_p_rms_um"]) > 1e-4     # measured 1.6e-3 µm


def test_noise_keys_are_validated(runner):
    res = runner.invoke(main, ["run", SADDLE, "--set", "sim.noise.bandwidth_hz=0"])
    assert res.exit_code == 2
    assert "sim.noise.bandwidth_hz" in res.stderr
    assert "Traceback" not in res.stderr
    res = runner.invoke(main, ["run", SADDLE, "--set", "sim.noise.force_std=-1"])
    assert res.exit_code == 2
    assert "sim.noise.force_std" in res.stderr


def test_contours_know_where_their_approach_started(tmp_path):
    from cnc_ilc.gcode import read_program

    p = tmp_path / "two.nc"
    p.write_text("G21 G90 G94\nG0 X10 Y0 Z5 B0 C0\nG1 X11 F600\nG0 Z10\nG0 X20 Y3\nG1 X21 F600\n")
    prog = read_program(p, ("X", "Y", "Z", "B", "C"))
    # coordinates as read: to 1e-6 mm, far above a reading's rounding (and the suite's --perturb-mm)
    assert prog.contour_approach(0) == pytest.approx((0.0, 0.0, 0.0, 0.0, 0.0), abs=1e-6)  # the start position
    assert prog.contour_approach(1) == pytest.approx((11.0, 0.0, 10.0, 0.0, 0.0), abs=1e-6)  # second rapid's start


def test_an_axis_arriving_loaded_holds_still_and_breaks_away_sooner(quiet):
    from cnc_ilc.servo.loop import simulate

    cfg = quiet
    K = 400
    hold = np.tile(np.array([10.0, 0.0, 0.0, 0.0, 0.0]), (K, 1))
    for d in (1.0, -1.0):
        arrive = np.array([d, d, d, d, d])
        r = simulate(hold, cfg, arrive=arrive)
        # the loaded start is an equilibrium: the bristle force is held by the integrator
        assert np.abs(r.q_act[:K] - hold).max(axis=0)[0] <= 2 * cfg.axes[0].encoder_res
    # a ramp in +X after arriving moving +X lags less at first than from rest, and from rest less than
    # after arriving moving −X (the drive must then swing its force through zero)
    t = np.arange(K) * cfg.feed.servo_period
    ramp = hold.copy()
    ramp[:, 0] += 5.0 * np.maximum(t - 0.1, 0.0) ** 2          # mm, from rest at t = 0.1 s
    lag = {}
    for name, arrive in (("with", np.array([1.0, 0, 0, 0, 0])), ("rest", None),
                         ("against", np.array([-1.0, 0, 0, 0, 0]))):
        r = simulate(ramp, cfg, arrive=arrive)
        lag[name] = np.abs(ramp[:150, 0] - r.q_act[:150, 0]).max()
    assert lag["with"] < lag["rest"] < lag["against"]


def test_approach_start_needs_a_velocity_drive(runner):
    res = runner.invoke(main, ["run", SADDLE, "--quiet", "-c", str(CONFIGS / "micromill.yaml"),
                               "--set", "sim.start=approach"])        # micromill: PID, current drives
    assert res.exit_code == 2
    assert "sim.start" in res.stderr
    assert "Traceback" not in res.stderr
    res = runner.invoke(main, ["run", SADDLE, "--quiet", "--set", "sim.start=later"])
    assert res.exit_code == 2
    assert "sim.start" in res.stderr
