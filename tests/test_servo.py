"""The servo cascade: exact steady states, stiff LuGre stability, determinism, settling."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cnc_ilc.config import LuGre
from cnc_ilc.servo.loop import simulate


def _cfg(cfg, **axis_changes):
    axes = tuple(dataclasses.replace(a, **axis_changes) for a in cfg.axes)
    return dataclasses.replace(cfg, axes=axes)


def _ramp(cfg, v, T=3.0):
    Ts = cfg.feed.servo_period
    t = np.arange(int(T / Ts)) * Ts
    # at rest for 0.2 s, then a constant-velocity ramp on every axis
    x = np.where(t > 0.2, (t - 0.2), 0.0)[:, None] * v[None, :]
    return x


def _ramp_lag(cfg, kff):
    """Steady lag (5,) on a constant-velocity ramp of a friction-free model, and v / Kv."""
    c = _cfg(cfg, kff=kff, lugre=LuGre(), encoder_res=0.0, disturbance=dataclasses.replace(
        cfg.axes[0].disturbance, terms=()))
    v = np.array([10.0, 10.0, 10.0, 0.05, 0.05])
    r = simulate(_ramp(c, v), c)
    k = int(2.5 / c.feed.servo_period)
    return r.q_ref[k] - r.q_act[k], v / np.array([a.kv for a in c.axes])


def test_ramp_lag_is_v_over_kv_without_feedforward(quiet):
    # P position loop + PI velocity loop, no friction: steady ramp error = v / Kv
    lag, v_over_kv = _ramp_lag(quiet, 0.0)
    np.testing.assert_allclose(lag, v_over_kv, rtol=2e-3)


def test_full_feedforward_removes_the_ramp_lag(quiet):
    # on a ramp the backward-difference feedforward is exact and the PI velocity
    # loop has no steady error, so the lag vanishes
    lag, v_over_kv = _ramp_lag(quiet, 1.0)
    assert np.all(np.abs(lag) < 1e-3 * v_over_kv)


def test_stiff_lugre_is_stable_and_matches_a_finer_step(cfg):
    stiff = LuGre(fc=150, fs=90, vs=0.5, sigma0=1e7, sigma1=300.0)   # 100× the default stiffness
    c = _cfg(cfg, lugre=stiff)
    v = np.array([5.0, -5.0, 2.0, 0.02, 0.05])
    q = _ramp(c, v, 1.5)
    r1 = simulate(q, c)
    fine = dataclasses.replace(c, sim=dataclasses.replace(c.sim, substep=c.sim.substep / 10))
    r2 = simulate(q, fine)
    assert np.all(np.isfinite(r1.q_act))
    n = min(len(r1.q_act), len(r2.q_act))
    err1 = r1.q_ref[:n] - r1.q_act[:n]
    err2 = r2.q_ref[:n] - r2.q_act[:n]
    scale = np.abs(err2).max(axis=0)
    assert np.all(np.abs(err1 - err2).max(axis=0) <= 0.05 * scale + 2 * np.array(
        [a.encoder_res for a in c.axes]))


def test_deterministic_and_seeded_noise(cfg):
    v = np.array([5.0, 5.0, 5.0, 0.05, 0.05])
    q = _ramp(cfg, v, 1.0)
    a = simulate(q, cfg)
    b = simulate(q, cfg)
    assert np.array_equal(a.q_act, b.q_act)
    noisy = dataclasses.replace(cfg, sim=dataclasses.replace(
        cfg.sim, noise=True, noise_std_mm=1e-4, noise_std_rad=1e-6, seed=11))
    n1 = simulate(q, noisy)
    n2 = simulate(q, noisy)
    n3 = simulate(q, dataclasses.replace(noisy, sim=dataclasses.replace(noisy.sim, seed=12)))
    assert np.array_equal(n1.q_act, n2.q_act)
    assert not np.array_equal(n1.q_act, n3.q_act)


def test_runs_on_until_settled(cfg):
    v = np.array([20.0, 20.0, 20.0, 0.1, 0.1])
    q = _ramp(cfg, v, 1.0)      # the reference ends at full speed: the axes must run out
    r = simulate(q, cfg)
    assert r.settled
    assert len(r.q_act) > len(q)
    res = np.array([a.encoder_res for a in cfg.axes])
    assert np.all(np.abs(r.q_act[-1] - q[-1]) <= np.maximum(2 * res, 1e-4))


@pytest.mark.parametrize("axis", range(5))
def test_encoder_quantisation(quiet, axis):
    cfg = quiet                 # the readings without sim.noise's encoder noise
    q = _ramp(cfg, np.array([3.0, 3.0, 3.0, 0.02, 0.02]), 0.5)
    r = simulate(q, cfg)
    res = cfg.axes[axis].encoder_res
    counts = r.q_act[:, axis] / res
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
