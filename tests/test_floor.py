"""The noise floor (issue 20 §2): the non-repeating part of a run's error, and learning down to it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cnc_ilc.cli import main
from cnc_ilc.config import load_config
from cnc_ilc.contour.floor import BATCH, NoiseFloor, floor_part
from cnc_ilc.ilc.compensate import compensate

from .conftest import SAMPLES
from .conftest import ok as _ok

SADDLE = str(SAMPLES / "saddle.nc")
BUTTERFLY = str(SAMPLES / "butterfly.nc")


def test_two_runs_with_a_common_part_give_the_floor_of_their_own_parts():
    # ε_a = r + n_a, ε_b = r + n_b with independent n of σ: floor = RMS(ε_a − ε_b)/√2 → σ, whatever r is
    rng = np.random.default_rng(4)
    K, sigma = 40 * BATCH, 0.07
    r = 3.0 + np.sin(np.linspace(0, 40, K))                 # the repeating part, µm
    a, b = r + sigma * rng.standard_normal(K), r + sigma * rng.standard_normal(K)
    zero = np.zeros(K)
    f = NoiseFloor.from_parts([floor_part(a, b, zero, zero)])
    # the estimate of σ from 8 000 samples has a relative standard error of 1/√(2·8000) = 0.8 %
    assert f.eps_p_um == pytest.approx(sigma, rel=0.03)
    assert f.eps_p_se_um == pytest.approx(sigma / np.sqrt(2 * K), rel=0.3)     # batch means ≈ the white-noise SE
    rms = float(np.sqrt(np.mean(a**2)))
    rep, _ = f.repeatable(rms, 0.0)
    assert rep == pytest.approx(np.sqrt(np.mean(r**2)), rel=1e-3)             # what learning can remove


def test_the_floor_combines_contours_and_a_short_batch():
    a = np.arange(BATCH + 30, dtype=float)
    b = a + 1.0                                              # every difference 1 µm: floor 1/√2
    z = np.zeros_like(a)
    parts = [floor_part(a, b, z, z), floor_part(a[:50], b[:50], z[:50], z[:50])]
    f = NoiseFloor.from_parts(parts, "test")
    assert f.samples == 2 * len(a) - len(a) + 50
    assert f.eps_p_um == pytest.approx(1 / np.sqrt(2), rel=1e-12)
    assert f.eps_p_se_um == 0.0                              # no scatter between batches
    assert NoiseFloor.from_parts([]).samples == 0


def test_at_the_floor_is_within_two_standard_errors_of_it():
    f = NoiseFloor(0.1, 0.002, 2e-6, 1e-7, 1000)
    sp, so = f.se2                                           # 4e-4 µm², 4e-13 rad²
    assert sp == pytest.approx(4e-4)
    assert f.at_floor(np.sqrt(0.01 + 1.9 * sp), np.sqrt(4e-12 + 1.9 * so))
    assert not f.at_floor(np.sqrt(0.01 + 2.1 * sp), np.sqrt(4e-12 + 1.9 * so))
    assert not f.at_floor(np.sqrt(0.01 + 1.9 * sp), np.sqrt(4e-12 + 2.1 * so))
    assert f.repeatable(0.05, 1e-6) == (0.0, 0.0)            # below the floor: nothing repeatable
    assert not NoiseFloor(0.0, 0.0, 0.0, 0.0, 0).at_floor(0.0, 0.0)


@pytest.mark.slow
def test_compensate_measures_the_floor_from_a_second_run_of_the_original(tmp_path):
    cfg = load_config(None)
    res = compensate(SADDLE, cfg, method="silc", iters=1, out_dir=tmp_path / "a")
    f = res.floor
    # one run's non-repeating ε_p on the saddle: 0.0731 µm measured; bc5's 0.02 µm encoder noise on
    # three linear axes alone gives √3·0.02 = 0.035 through the contour estimate, the drives'
    # disturbance the rest
    assert 0.04 < f.eps_p_um < 0.12
    assert 0 < f.eps_p_se_um < 0.1 * f.eps_p_um
    assert f.samples == res.iterations[0].metrics.samples
    d = res.to_dict()
    assert d["noise_floor"]["eps_p_floor_um"] == f.eps_p_um
    for it in d["iterations"]:
        want = np.sqrt(max(it["eps_p_rms_um"] ** 2 - f.eps_p_um**2, 0.0))
        assert it["eps_p_repeatable_um"] == pytest.approx(want, rel=1e-12)
        assert it["eps_p_floor_um"] == f.eps_p_um
    # the second run is the same program with another realisation: the first run's figures are
    # those of the run without the floor measurement, to the bit
    quiet = compensate(SADDLE, load_config(None, ["sim.noise.enabled=false"]), method="silc", iters=0,
                       out_dir=tmp_path / "b")
    assert quiet.floor is None
    # two logs of one program, on a machine: the same floor, from their difference
    logs = []
    for seed in (0, 7):
        t = tmp_path / f"run{seed}.csv"
        logs += ["--log", str(t)]
        _ok(_runner().invoke(main, ["run", SADDLE, "--quiet", "--trace", str(t), "--set", f"sim.noise.seed={seed}"]))
    d = json.loads(_ok(_runner().invoke(main, ["run", SADDLE, "--json", *logs])).stdout)
    assert d["noise_floor"]["eps_p_floor_um"] == pytest.approx(f.eps_p_um, rel=0.15)
    fl = d["noise_floor"]["eps_p_floor_um"]
    assert d["eps_p_repeatable_um"] == pytest.approx(np.sqrt(d["eps_p_rms_um"] ** 2 - fl**2))
    nxt = tmp_path / "next.nc"
    d = json.loads(_ok(_runner().invoke(main, ["learn", SADDLE, "--current", SADDLE, *logs, "-o", str(nxt),
                                              "--json"])).stdout)
    assert "noise_floor" in d
    assert nxt.exists()
    res = _runner().invoke(main, ["run", SADDLE, *logs, "--log", logs[1]])
    assert res.exit_code == 2
    assert "given 3 times" in res.stderr


def _runner():
    from click.testing import CliRunner

    return CliRunner()


@pytest.mark.slow
def test_learning_stops_at_the_noise_floor(tmp_path, monkeypatch):
    # the stop's wiring: the criterion itself is the unit test above. On bc5's samples no law reaches
    # it (what a law learns of each run's noise repeats in its program: sILC at α = 0.5 keeps about
    # √(α/(2−α)) = 0.58 of the floor, far beyond the floor's 2 % standard error; README), so the
    # criterion is made to hold from iteration 2 on
    calls = []

    def from_two(self, p, o):
        calls.append(p)
        return len(calls) >= 2

    monkeypatch.setattr(NoiseFloor, "at_floor", from_two)
    res = compensate(SADDLE, load_config(None), method="silc", iters=6, out_dir=tmp_path / "a")
    assert res.stop.startswith("at the noise floor: eps_p RMS"), res.stop
    assert len(res.iterations) == 3                          # runs 0, 1, 2; iteration 0 is never asked
    assert len(calls) == 2
    assert len(res.outputs) == 3                             # the program learned from the last run is written
    assert res.to_dict()["stop"] == res.stop
    calls.clear()
    off = compensate(SADDLE, load_config(None, ["ilc.floor_stop=false"]), method="silc", iters=3,
                     out_dir=tmp_path / "b")
    assert off.stop == "iterations done"
    assert not calls


@pytest.mark.slow
@pytest.mark.parametrize(("method", "iters", "share"), [("model-silc", 3, 0.01), ("silc", 7, 0.05)])
def test_the_butterfly_learns_to_its_floor(tmp_path, method, iters, share):
    # issue 20: repeatable ε_p RMS ≤ 1 % of the initial RMS after 3 model-silc runs, ≤ 5 % after 7 sILC
    # runs, bc5's noise on (measured 0.191 µm = 0.64 % and 0.545 µm = 1.8 % of 29.99)
    res = compensate(BUTTERFLY, load_config(None), method=method, iters=iters, out_dir=tmp_path)
    assert len(res.iterations) == iters + 1
    rows = res.to_dict()["iterations"]
    assert rows[-1]["eps_p_repeatable_um"] <= share * rows[0]["eps_p_rms_um"]


@pytest.mark.slow
def test_the_saddle_learns_to_five_percent_of_its_start_in_seven_silc_runs(tmp_path):
    # measured 0.118 µm repeatable of 4.071 (2.9 %). The 1 % after 3 model-silc runs is not reached on the
    # saddle (0.0997 µm, 2.4 %): docs "Learning to the noise floor" says why
    res = compensate(SADDLE, load_config(None), method="silc", iters=7, out_dir=tmp_path)
    rows = res.to_dict()["iterations"]
    assert rows[-1]["eps_p_repeatable_um"] <= 0.05 * rows[0]["eps_p_rms_um"]
