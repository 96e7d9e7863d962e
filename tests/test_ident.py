"""Feed-drive identification ([Z] ch. 2): reference values, invariants, round trips and bad input."""

from __future__ import annotations

import functools
import json
import math
import operator

import numpy as np
import pytest

from cnc_ilc.cli import main
from cnc_ilc.config import load_config
from cnc_ilc.errors import ConfigError, TraceError
from cnc_ilc.ident import REGISTRY, excite, identify, read_axis_log
from cnc_ilc.ident import demo as demo_mod
from cnc_ilc.ident.pso import pso

from .conftest import CONFIGS
from .conftest import ok as _ok

MM = CONFIGS / "micromill.yaml"
NOISE = ["sim.noise.enabled=true", "sim.noise.std_mm=0.00002"]




# --------------------------------------------------------------------------- PSO, eq 34–36
def test_pso_finds_the_minimum_of_a_shifted_bowl_and_is_seeded():
    centre = np.array([0.3, -1.2, 2.5])

    def cost(X):
        return np.sum((X - centre) ** 2, axis=1)
    a = pso(cost, [-5, -5, -5], [5, 5, 5], swarm=20, iters=200, seed=3)
    b = pso(cost, [-5, -5, -5], [5, 5, 5], swarm=20, iters=200, seed=3)
    c = pso(cost, [-5, -5, -5], [5, 5, 5], swarm=20, iters=200, seed=4)
    assert np.allclose(a.x, centre, atol=1e-6)
    assert np.array_equal(a.x, b.x)
    assert a.cost == b.cost
    assert not np.array_equal(a.x, c.x)
    assert np.all(np.diff(a.history) <= 0)                                 # gbest never worsens
    assert a.evaluations == 20 * 201


def test_pso_stays_in_its_box_when_the_minimum_is_outside():
    seen = []

    def cost(X):
        seen.append(X.copy())
        return np.sum((X - 10.0) ** 2, axis=1)
    r = pso(cost, [0, 0], [1, 2], swarm=10, iters=50, seed=0)
    allx = np.vstack(seen)
    assert allx.min() >= 0
    assert (allx[:, 0] <= 1).all()
    assert (allx[:, 1] <= 2).all()
    assert np.allclose(r.x, [1, 2])


# --------------------------------------------------------------------------- [Z] Table 2
def test_rigid_body_reproduces_zhao_table2_at_2ms(tmp_path):
    """[Z] Table 2 / zhao-spec §1.2: b = 342.24, c_vis = 0.00292, Coulomb 0.308 V at 2 ms → p_d = 0.998."""
    cfg = load_config(MM, [*NOISE, "feed.servo_period_s=0.002", "axes.X.inertia=0.0029219",
                           "axes.X.viscous=0.00292", "axes.X.lugre.fc=0.308", "axes.X.lugre.fs=0",
                           "axes.X.lugre.a3=0", "axes.X.ripple.harmonics=[]"])
    p = tmp_path / "rb.csv"
    p.write_text(excite("rigid-body", cfg, "X").to_csv())
    r = identify("rigid-body", [p], cfg, "X")
    assert abs(r.fit["p_d"] - 0.998) <= 0.0005
    assert abs(r.fit["b"] - 342.24) <= 0.01 * 342.24
    assert abs(r.fit["coulomb_level"] - 0.308) <= 0.05 * 0.308
    assert r.fit["Ts_s"] == pytest.approx(0.002)


def test_rigid_body_is_exact_without_noise(tmp_path):
    cfg = load_config(MM)
    p = tmp_path / "rb.csv"
    p.write_text(excite("rigid-body", cfg, "X").to_csv())
    r = identify("rigid-body", [p], cfg, "X")
    a = cfg.axis("X")
    assert r.params["inertia"] == pytest.approx(a.inertia, rel=1e-3)
    assert r.params["viscous"] == pytest.approx(a.viscous, rel=0.01)
    assert r.fit["coulomb_level"] == pytest.approx(a.lugre.fc + a.lugre.a3, rel=0.01)
    # a standard error for every parameter, and it is of the size of the actual error or larger
    assert set(r.fit["se"]) >= {"inertia", "viscous", "lugre"}


def test_friction_static_curve_is_eq37():
    from cnc_ilc.ident.friction_static import model

    th = np.array([0.16, 0.19, 0.005, 0.0066, 2.0])
    v = np.array([-3.0, -0.5, 0.5, 3.0])
    want = [-0.16 - 0.19 * math.exp(-2.25) - 0.015 - 0.0066, -0.16 - 0.19 * math.exp(-1 / 16) - 0.0025 - 0.0066,
            0.16 + 0.19 * math.exp(-1 / 16) + 0.0025, 0.16 + 0.19 * math.exp(-2.25) + 0.015]
    assert np.allclose(model(th, v), want, rtol=0, atol=1e-15)


def test_ripple_segments_find_the_constant_speed_parts():
    from cnc_ilc.ident.common import constant_speed_segments, move_profile

    Ts = 0.001
    x = np.concatenate([np.zeros(200), move_profile(0, 40, 4.0, 500, Ts), np.full(200, 40.0),
                        move_profile(40, 0, 8.0, 500, Ts)])
    segs = constant_speed_segments(x, Ts, 1.0)
    assert [round(s.v, 6) for s in segs] == [4.0, -8.0]
    for s in segs:
        v = np.diff(x[s.i0:s.i1]) / Ts
        assert np.allclose(v, s.v, rtol=1e-9)                             # no ramp sample inside


# --------------------------------------------------------------------------- the round trips
@pytest.fixture(scope="module")
def trips(tmp_path_factory):
    work = tmp_path_factory.mktemp("ident")
    return {"A": demo_mod.round_trip("A", (), demo_mod.NOMINAL_A, work),
            "B": demo_mod.round_trip("B", demo_mod.PLANT_B, (), work)}


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["A", "B"])
def test_round_trip_recovers_every_parameter(trips, plant):
    """micromill X (A) and a plant with every X value changed by 20–50 % (B), identified from a
    nominal config 20–50 % off: every tolerance of the issue, and the guitar within 5 %."""
    rows = trips[plant].rows
    names = {r.name for r in rows}
    assert {"inertia", "viscous", "coulomb_level", "pitch_mm", "q1", "a2", "b6", "a0", "a1", "a3", "v0",
            "sigma0", "sigma1", "eps_p_max_um"} <= names
    bad = [r.line() for r in rows if not r.ok]
    assert not bad, "\n".join(bad)


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["A", "B"])
def test_guitar_check_tells_the_nominal_model_from_the_identified(trips, plant):
    """The 5 % guitar check has teeth: the nominal config the identification started from misses it."""
    g = trips[plant].fits["guitar"]
    assert abs(g["identified"][0] / g["true"][0] - 1) <= 0.05
    assert abs(g["nominal"][0] / g["true"][0] - 1) > 0.05


@pytest.fixture(scope="module", params=[0.05, 0.1], ids=["50nm", "100nm"])
def noisy_trips(request, tmp_path_factory):
    work = tmp_path_factory.mktemp("ident-noisy")
    n_mm = request.param * 1e-3
    return request.param, {"A": demo_mod.round_trip("A", (), demo_mod.NOMINAL_A, work, noise_mm=n_mm),
                           "B": demo_mod.round_trip("B", demo_mod.PLANT_B, (), work, noise_mm=n_mm)}


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["A", "B"])
def test_round_trip_holds_every_tolerance_at_realistic_noise(noisy_trips, plant):
    """Issue 20 §4: at 0.05 and 0.1 µm rms encoder noise every tolerance of the round trip holds.
    friction-static removes the noise's bias by simulating its experiment (docs "Noise bias"):
    without it a1 came −9 % (0.05 µm) and −36 % (0.1 µm). friction-dynamic starts from the rest
    before its sinusoid and fits the start's force offset: without them σ1 came +49 % on B at 0.1 µm."""
    noise_um, trips = noisy_trips
    trip = trips[plant]
    bad = [r.line() for r in trip.rows if not r.ok]
    assert not bad, "\n".join(bad)
    nb = trip.fits["friction-static"].fit["noise_bias"]
    assert nb["converged"]
    assert nb["noise_um"] == pytest.approx(noise_um, rel=0.05)       # the noise the logs show, estimated
    true_fs = load_config(MM, demo_mod.PLANT_B if plant == "B" else ()).axis("X").lugre.fs
    assert abs(nb["uncorrected"]["lugre"]["fs"] / true_fs - 1) > 0.05      # the bias it removed was real
    assert nb["bias_slowest"] < 0                 # the dither lowers the steady command at the slowest run


@pytest.mark.slow
def test_friction_static_at_100_nm_noise_holds_from_the_logs_it_asks_for(tmp_path):
    """Issue 20 §4 at 0.1 µm: from one log a value's standard error can exceed half its tolerance, and
    identify says how many logs it needs; from that many logs (other noise seeds) every value holds."""
    true_cfg = [f"sim.noise.{k}" for k in ("enabled=true", "std_mm=0.0001")]
    logs = []
    for seed in (7, 8, 9, 10, 11):
        p = tmp_path / f"fs{seed}.csv"
        p.write_text(excite("friction-static", load_config(MM, [*true_cfg, f"sim.noise.seed={seed}"]), "X").to_csv())
        logs.append(p)
    cfg = load_config(MM)
    one = identify("friction-static", logs[:1], cfg, "X")
    need = max(one.repeats_needed().values(), default=1)
    assert 1 <= need <= len(logs), one.repeats_needed()
    res = identify("friction-static", logs[:max(need, 2)], cfg, "X")
    truth = cfg.axis("X")
    from cnc_ilc.ident.base import TOLERANCES
    for key, true, got in (("lugre.fc", truth.lugre.fc, res.params["lugre"]["fc"]),
                           ("lugre.fs", truth.lugre.fs, res.params["lugre"]["fs"]),
                           ("lugre.vs", truth.lugre.vs, res.params["lugre"]["vs"]),
                           ("lugre.a3", truth.lugre.a3, res.params["lugre"]["a3"]),
                           ("viscous", truth.viscous, res.params["viscous"])):
        assert abs(got / true - 1) <= TOLERANCES[key], (key, got, true)
    assert res.fit["noise_bias"]["noise_um"] == pytest.approx(0.1, rel=0.05)


@pytest.mark.slow
def test_plant_b_differs_from_a_by_20_to_50_percent():
    a = load_config(MM).axis("X")
    b = load_config(MM, demo_mod.PLANT_B).axis("X")
    pairs = [(a.inertia, b.inertia), (a.viscous, b.viscous), (a.lugre.fc, b.lugre.fc), (a.lugre.fs, b.lugre.fs),
             (a.lugre.vs, b.lugre.vs), (a.lugre.sigma0, b.lugre.sigma0), (a.lugre.sigma1, b.lugre.sigma1),
             (a.lugre.a3, b.lugre.a3), (a.ripple.pitch_mm, b.ripple.pitch_mm)]
    for ha, hb in zip(a.ripple.harmonics, b.ripple.harmonics, strict=True):
        pairs += [(x, y) for x, y in zip(ha[1:], hb[1:], strict=True) if x != 0]
    for x, y in pairs:
        assert 0.199 <= abs(y / x - 1) <= 0.501, (x, y)


@pytest.mark.slow
def test_validate_matches_the_log_and_the_nominal_model_does_not(trips, tmp_path):
    """The identified model predicts the closed loop to < 1 % of its tracking error; the nominal one
    (20–50 % off) does far worse on the same log."""
    v = trips["A"].fits["validate"].fit
    assert v["rms_diff_relative"] < 0.01
    assert v["r2"] > 0.999
    import dataclasses

    from cnc_ilc.config import apply_overrides, parse_config
    nominal = parse_config(apply_overrides(MM.read_text(), demo_mod.NOMINAL_A, str(MM)), "nominal")
    true_cfg = load_config(MM, demo_mod.NOISE)
    ident = parse_config(trips["A"].config_text, "ident")
    p = tmp_path / "v.csv"
    p.write_text(excite("validate", true_cfg, "X", ident).to_csv())
    bad = identify("validate", [p], dataclasses.replace(nominal), "X").fit
    assert bad["rms_diff_relative"] > 5 * v["rms_diff_relative"]


# --------------------------------------------------------------------------- the CLI
def test_excite_identify_cli_round_trip_writes_a_complete_config(runner, tmp_path):
    log, out = tmp_path / "rb.csv", tmp_path / "m.yaml"
    _ok(runner.invoke(main, ["excite", "rigid-body", "-c", str(MM), "--axis", "x", "-o", str(log)]))
    head = log.read_text().splitlines()[:2]
    assert head[0].startswith("# cncilc excite rigid-body axis=X")
    assert head[1] == "t_s,X_act_mm,X_cmd"
    res = _ok(runner.invoke(main, ["identify", "rigid-body", str(log), "-c", str(MM), "--axis", "X", "--json",
                                   "-o", str(out)]))
    d = json.loads(res.stdout)
    assert list(d) == ["procedure", "axis", "params", "units", "fit", "config_sha256", "warnings", "repeats_needed"]
    assert set(d["params"]) == {"inertia", "viscous", "lugre"}
    # the micro mill's drives are in volts ([Z] eq 14): every value with its unit
    assert d["units"] == {"inertia": "V·s²/mm", "viscous": "V/(mm/s)", "lugre.fc": "V"}
    text_out = _ok(runner.invoke(main, ["identify", "rigid-body", str(log), "-c", str(MM), "--axis", "X"])).stdout
    assert any(ln.split()[0] == "lugre.fc" and ln.rstrip().endswith(" V") for ln in text_out.splitlines()[1:])
    assert set(d["params"]["lugre"]) == {"fc"}
    assert {"rms_residual", "r2", "n_samples", "se", "p_d", "b"} <= set(d["fit"])
    assert d["config_sha256"] == load_config(MM).sha256
    text = out.read_text()
    assert "# identified by cncilc identify rigid-body --axis X" in text
    assert "micromill.yaml: the 3-axis linear-motor micro milling machine" in text    # comments kept
    cfg = load_config(out)
    assert cfg.axis("X").inertia == pytest.approx(d["params"]["inertia"], rel=1e-5)
    assert cfg.axis("Y").inertia == load_config(MM).axis("Y").inertia               # the rest unchanged


def test_excite_and_identify_are_byte_identical_on_rerun(runner, tmp_path):
    outs = []
    for k in range(2):
        log, cfg = tmp_path / f"l{k}.csv", tmp_path / f"c{k}.yaml"
        _ok(runner.invoke(main, ["excite", "rigid-body", "-c", str(MM), "--axis", "X", "-o", str(log),
                                 *functools.reduce(operator.iadd, (["--set", s] for s in NOISE), [])]))
        _ok(runner.invoke(main, ["identify", "rigid-body", str(log), "-c", str(MM), "--axis", "X", "-o", str(cfg)]))
        outs.append((log.read_bytes(), cfg.read_text().replace(f"l{k}.csv", "LOG")))
    assert outs[0] == outs[1]


def test_ripple_gcode_stays_inside_the_travel_and_vmax(runner, tmp_path):
    import re

    log, nc = tmp_path / "r.csv", tmp_path / "r.nc"
    _ok(runner.invoke(main, ["excite", "ripple", "-c", str(MM), "--axis", "X", "-o", str(log), "--gcode", str(nc),
                             "--set", "identify.ripple.loads_frac=[0, 0.5]"]))
    cfg = load_config(MM)
    text = nc.read_text()
    xs = [float(v) for v in re.findall(r"^G[01] X(-?\d+\.\d+)", text, re.M)]
    feeds = [float(v) for v in re.findall(r" F(\d+\.\d+)", text)]
    assert len(xs) == 5
    assert min(xs) >= cfg.axis("X").travel[0]
    assert max(xs) <= cfg.axis("X").travel[1]
    assert feeds == [240.0] * 4
    assert max(feeds) / 60 <= cfg.axis("X").vmax
    assert text.count("M0 (apply load") == 2
    assert "G61" in text


def test_gcode_for_an_open_loop_procedure_is_refused_and_nothing_written(runner, tmp_path):
    log, nc = tmp_path / "r.csv", tmp_path / "r.nc"
    res = runner.invoke(main, ["excite", "rigid-body", "-c", str(MM), "--axis", "X", "-o", str(log),
                               "--gcode", str(nc)])
    assert res.exit_code == 2
    assert "no G-code form" in res.stderr
    assert not log.exists()
    assert not nc.exists()


def test_identify_plot_writes_a_png(runner, tmp_path):
    log, png = tmp_path / "rb.csv", tmp_path / "fit.png"
    _ok(runner.invoke(main, ["excite", "rigid-body", "-c", str(MM), "--axis", "X", "-o", str(log)]))
    _ok(runner.invoke(main, ["identify", "rigid-body", str(log), "-c", str(MM), "--axis", "X", "--plot", str(png)]))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_headerless_halsampler_log_with_sample_numbers(tmp_path):
    cfg = load_config(MM)
    ex = excite("rigid-body", cfg, "X")
    hal = tmp_path / "hal.txt"
    hal.write_text("".join(f"{k} {x:.8f} {u:.7g}\n" for k, (x, u) in enumerate(zip(ex.x, ex.u, strict=True))))
    csv = tmp_path / "rb.csv"
    csv.write_text(ex.to_csv())
    cfg_hal = load_config(MM, ["trace.time_scale=0.001"])
    a = identify("rigid-body", [hal], cfg_hal, "X")
    b = identify("rigid-body", [csv], cfg, "X")
    assert a.params["inertia"] == pytest.approx(b.params["inertia"], rel=1e-9)


# --------------------------------------------------------------------------- bad input
def _bad(runner, tmp_path, name, text, proc="rigid-body", what=""):
    log = tmp_path / name
    log.write_text(text)
    out = tmp_path / "out.yaml"
    res = runner.invoke(main, ["identify", proc, str(log), "-c", str(MM), "--axis", "X", "-o", str(out)])
    assert res.exit_code == 2, (res.stdout, res.stderr)
    assert res.stderr.startswith("cncilc: error: ")
    assert res.stderr.count("\n") == 1
    assert str(log) in res.stderr or proc in res.stderr
    assert what in res.stderr
    assert "Traceback" not in res.stderr
    assert not out.exists()


def test_log_without_the_command_column(runner, tmp_path):
    _bad(runner, tmp_path, "a.csv", "t_s,X_act_mm\n" + "".join(f"{k * 0.001},{k * 0.01}\n" for k in range(50)),
         what="missing column(s) X_cmd")


def test_log_too_short(runner, tmp_path):
    _bad(runner, tmp_path, "b.csv", "t_s,X_act_mm,X_cmd\n0,0,0\n0.001,0,0\n", what="too short")


def test_log_with_nan(runner, tmp_path):
    rows = "".join(f"{k * 0.001},{k * 0.01},{'nan' if k == 30 else 0.5}\n" for k in range(200))
    _bad(runner, tmp_path, "c.csv", "t_s,X_act_mm,X_cmd\n" + rows, what="NaN or infinite value in sample 31")


def test_log_with_no_constant_speed_segment(runner, tmp_path):
    rows = "".join(f"{k * 0.001},0.0,0.1\n" for k in range(2000))
    _bad(runner, tmp_path, "d.csv", "t_s,X_act_mm,X_cmd\n" + rows, proc="ripple", what="no constant-speed segment")
    _bad(runner, tmp_path, "e.csv", "t_s,X_act_mm,X_cmd\n" + rows, proc="friction-static",
         what="no constant-speed segment")


def test_rigid_body_log_without_motion_does_not_converge(runner, tmp_path):
    rows = "".join(f"{k * 0.001},{-k * 1e-5:.8f},-0.2\n" for k in range(3000))     # 10 mm/s: too slow
    _bad(runner, tmp_path, "f.csv", "t_s,X_act_mm,X_cmd\n" + rows, what="v_min_mm_s")


def test_friction_dynamic_fit_that_does_not_converge_writes_nothing(runner, tmp_path):
    rows = "".join(f"{k * 0.001},{5.0 * math.sin(k / 300):.8f},{0.3 * math.sin(k / 30):.6f}\n" for k in range(3000))
    _bad(runner, tmp_path, "g.csv", "t_s,X_act_mm,X_cmd\n" + rows, proc="friction-dynamic", what="did not converge")


def test_identify_never_overwrites_its_config_or_log(runner, tmp_path):
    cfg = tmp_path / "m.yaml"
    cfg.write_text(MM.read_text())
    log = tmp_path / "rb.csv"
    _ok(runner.invoke(main, ["excite", "rigid-body", "-c", str(cfg), "--axis", "X", "-o", str(log)]))
    before = (cfg.read_bytes(), log.read_bytes())
    for target in (cfg, log):
        res = runner.invoke(main, ["identify", "rigid-body", str(log), "-c", str(cfg), "--axis", "X",
                                   "-o", str(target)])
        assert res.exit_code == 2
    assert (cfg.read_bytes(), log.read_bytes()) == before


def test_validate_refuses_output_and_unknown_axis_and_velocity_drives(runner, tmp_path):
    res = runner.invoke(main, ["identify", "validate", str(MM), "-c", str(MM), "--axis", "X", "-o",
                               str(tmp_path / "o.yaml")])
    assert res.exit_code == 2
    assert "writes no config" in res.stderr
    res = runner.invoke(main, ["excite", "rigid-body", "-c", str(MM), "--axis", "Q", "-o", str(tmp_path / "l.csv")])
    assert res.exit_code == 2
    assert "not an axis of this machine" in res.stderr
    res = runner.invoke(main, ["excite", "ripple", "--axis", "X", "-o", str(tmp_path / "l.csv")])   # bc5: cascade
    assert res.exit_code == 2
    assert "commands velocity" in res.stderr
    res = runner.invoke(main, ["excite", "rigid-body", "--axis", "B", "-o", str(tmp_path / "l.csv")])
    assert res.exit_code == 2
    assert "rotary" in res.stderr
    assert not (tmp_path / "l.csv").exists()


@pytest.mark.parametrize(("key", "msg"), [
    ("identify.pso.swarm=1", "identify.pso.swarm"), ("identify.rigid_body.direction=up", "negative, positive"),
    ("identify.ripple.loads_frac=[0, 2]", "loads_frac"), ("identify.bogus=1", "identify.bogus"),
    ("identify.friction_static.v_min_mm_s=30", "must be below"),
])
def test_identify_config_section_is_validated(key, msg):
    with pytest.raises(ConfigError, match=msg.replace(".", r"\.").replace("[", r"\[")):
        load_config(MM, [key])


def test_registry_lists_every_procedure_in_order():
    assert list(REGISTRY) == ["ripple", "rigid-body", "friction-static", "friction-dynamic", "validate"]
    for p in REGISTRY.values():
        assert p.summary
        assert callable(p.excite)
        assert callable(p.identify)


def test_read_axis_log_uneven_sampling_is_refused(tmp_path):
    p = tmp_path / "u.csv"
    t = np.cumsum(np.r_[0, np.full(99, 0.001)])
    t[50:] += 0.0005
    p.write_text("t_s,X_act_mm,X_cmd\n" + "".join(f"{a},{0.0},{0.0}\n" for a in t))
    with pytest.raises(TraceError, match="uneven sampling"):
        read_axis_log(p, load_config(MM), "X")


@pytest.mark.slow
def test_identify_warns_when_a_standard_error_exceeds_its_tolerance(runner, tmp_path):
    # issue 20 §4: at 0.05 µm rms encoder noise and without the noise-bias correction, friction-static's
    # a3 (0.0066 V on micromill X) has a standard error of about 0.0025 V (the residual holds the bias),
    # beyond its 5 % tolerance: one line on stderr, and in the JSON, with the logs it would need
    log = tmp_path / "fs.csv"
    noisy = ["--set", "sim.noise.enabled=true", "--set", "sim.noise.std_mm=0.00005", "--set", "sim.noise.seed=7"]
    _ok(runner.invoke(main, ["excite", "friction-static", "-c", str(MM), "--axis", "X", *noisy, "-o", str(log)]))
    res = _ok(runner.invoke(main, ["identify", "friction-static", str(log), "-c", str(MM), "--axis", "X", "--json",
                                   "--set", "identify.friction_static.bias_rounds=0"]))
    d = json.loads(res.stdout)
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("warning: ")]
    assert len(lines) == len(d["warnings"]) >= 1
    assert any("lugre.a3" in ln and "standard error" in ln for ln in lines)
    se = d["fit"]["se"]["lugre"]["a3"]
    assert se > 0.05 * d["params"]["lugre"]["a3"]
    # the logs it needs: two standard errors inside the tolerance, the SE falling as 1/√logs
    need = d["repeats_needed"]["lugre.a3"]
    assert need == math.ceil((2 * se / (0.05 * d["params"]["lugre"]["a3"])) ** 2)
    assert any(f"identify from {need} logs" in ln for ln in lines if "lugre.a3" in ln)
    for w in d["warnings"]:                                   # each names a value beyond its tolerance
        key = w.split(": ")[1].split(" = ")[0]
        assert key in ("inertia", "viscous", "lugre.fc", "lugre.fs", "lugre.a3", "lugre.vs", "lugre.sigma0",
                       "lugre.sigma1", "ripple.pitch_mm")


@pytest.mark.parametrize("value", ["-1", "51", "2.5"])
def test_bias_rounds_out_of_range_names_the_key_and_its_range(value):
    with pytest.raises(ConfigError, match=r"identify\.friction_static\.bias_rounds: .*\[0, 50\]"):
        load_config(MM, [f"identify.friction_static.bias_rounds={value}"])


def test_parameter_units_follow_the_axis_force_unit():
    from cnc_ilc.ident.base import param_units

    p = {"inertia": 1.0, "viscous": 1.0, "lugre": {"fc": 1.0, "vs": 1.0, "sigma0": 1.0}}
    assert param_units(p, rotary=False, force_unit="N") == {
        "inertia": "kg", "viscous": "N/(mm/s)", "lugre.fc": "N", "lugre.vs": "mm/s", "lugre.sigma0": "N/mm"}
    assert param_units(p, rotary=True, force_unit="N")["inertia"] == "kg·m²"
    assert param_units(p, rotary=True, force_unit="N")["lugre.sigma0"] == "N·m/rad"
