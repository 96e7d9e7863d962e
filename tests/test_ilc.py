"""Learning through G-code: contraction, outputs that read back, learn == compensate, safety."""

from __future__ import annotations

import dataclasses
import itertools
import json
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from cnc_ilc.cli import main
from cnc_ilc.config import LuGre, load_config
from cnc_ilc.gcode import read_program
from cnc_ilc.ilc.compensate import compensate

from .conftest import CONFIGS, SAMPLES, saddle_contours, wild

SADDLE = str(SAMPLES / "saddle.nc")
BUTTERFLY = str(SAMPLES / "butterfly.nc")


def _linear(cfg):
    """bc5 with its nonlinearities removed: no friction, disturbance or quantisation."""
    axes = tuple(dataclasses.replace(a, lugre=LuGre(), encoder_res=0.0,
                                     disturbance=dataclasses.replace(a.disturbance, terms=()))
                 for a in cfg.axes)
    return dataclasses.replace(cfg, axes=axes)


@pytest.mark.parametrize("method", ["silc", "tracking"])
def test_both_laws_contract_on_a_linear_plant(cfg, tmp_path, method):
    res = compensate(SADDLE, _linear(cfg), method=method, iters=4, out_dir=tmp_path)
    rms = [it.metrics["eps_p_rms_um"] for it in res.iterations]
    orms = [it.metrics["eps_o_rms_rad"] for it in res.iterations]
    assert len(rms) == 5
    for a, b in itertools.pairwise(rms):
        assert b < 0.75 * a            # α = 0.5: about halves each time
    for a, b in itertools.pairwise(orms):
        assert b < 0.75 * a


def test_outputs_read_back_and_keep_pre_and_postamble(cfg, tmp_path):
    res = compensate(SADDLE, cfg, iters=2, out_dir=tmp_path)
    assert [p.rsplit("/", 1)[1] for p in res.outputs] == [
        "saddle.iter1.nc", "saddle.iter2.nc", "saddle.iter3.nc"]
    orig = read_program(SADDLE, cfg.kinematics.axes)
    for k, p in enumerate(res.outputs):
        prog = read_program(p, cfg.kinematics.axes)
        assert len(prog.contours) == 1
        text = Path(p).read_text()
        assert f"iteration {k + 1} after {k + 1} learning update{'s' if k else ''}, method silc, alpha 0.5" in text
        assert f"learned from the run of iteration {k}:" in text
        assert cfg.sha256 in text
        assert "eps_p MAX" in text
        for line in ("G21 G90 G94 G17 G40 G54", "M3 S8000", "M5", "M30"):
            assert line in text.splitlines()
        # the contour starts where the original's rapid put it, and ends near its end
        q, _, _ = prog.contour_knots(0)
        q0, _, _ = orig.contour_knots(0)
        np.testing.assert_allclose(q[0], q0[0])
        assert np.abs(q[-1, :3] - q0[-1, :3]).max() < 0.01
        assert 1000 < prog.motion_blocks < 6000   # reduced from the 8000 servo samples
    # deterministic: the same inputs give byte-identical programs
    again = compensate(SADDLE, cfg, iters=2, out_dir=tmp_path / "again")
    for a, b in zip(res.outputs, again.outputs, strict=False):
        assert Path(a).read_bytes() == Path(b).read_bytes()


@pytest.mark.parametrize("method", ["silc", "tracking", "model-silc"])
def test_learn_matches_compensate(cfg, tmp_path, method):
    runner = CliRunner()
    out = tmp_path / "c"
    res = runner.invoke(main, ["compensate", SADDLE, "--iters", "2", "--method", method,
                               "--out-dir", str(out), "--quiet", "--json"])
    assert res.exit_code == 0, res.stderr
    d = json.loads(res.stdout)
    assert [it["iter"] for it in d["iterations"]] == [0, 1, 2]
    cur = out / "saddle.iter1.nc"                 # run by compensate's iteration 1
    trace = tmp_path / "iter1.csv"
    assert runner.invoke(main, ["run", str(cur), "--trace", str(trace), "--quiet"]).exit_code == 0
    nxt = tmp_path / "saddle.iter2.nc"
    res = runner.invoke(main, ["learn", SADDLE, "--current", str(cur), "--log", str(trace),
                               "--method", method, "-o", str(nxt)])
    assert res.exit_code == 0, res.stderr
    if method != "model-silc":
        assert nxt.read_text() == (out / "saddle.iter2.nc").read_text()
        return
    # the model-based law re-reduces knots inside its model loop, which turns the trace's 12-digit
    # rounding into last-digit differences: the two programs' paths agree to the 0.1 µm resolution
    from cnc_ilc.machine.kinematics import Machine
    from cnc_ilc.reference.feed import build_reference

    m = Machine(cfg.kinematics)
    a, b = (build_reference(read_program(p, cfg.kinematics.axes), cfg, m).contours[0]
            for p in (nxt, out / "saddle.iter2.nc"))
    from cnc_ilc.contour.estimate import estimate

    assert abs(len(a.P) - len(b.P)) <= 2                     # the same time law, to a sample or two
    assert estimate(a.P, a.O, b.P, b.O).eps_p.max() < 3e-4    # one path within 0.3 µm of the other


def test_learn_accepts_other_rates_offsets_and_halsampler(cfg, tmp_path):
    runner = CliRunner()
    out = tmp_path / "c"
    assert runner.invoke(main, ["compensate", SADDLE, "--iters", "0", "--out-dir", str(out),
                                "--quiet"]).exit_code == 0
    trace = tmp_path / "t.csv"
    assert runner.invoke(main, ["run", SADDLE, "--trace", str(trace), "--quiet"]).exit_code == 0
    data = np.genfromtxt(trace, delimiter=",", names=True)
    t = data["t_s"]
    axes = ["X_act_mm", "Y_act_mm", "Z_act_mm", "B_act_deg", "C_act_deg"]
    q = np.column_stack([data[a] for a in axes])
    # 1 kHz, with 0.25 s of standstill logged before the program started
    t1 = np.arange(0, t[-1] + 1e-9, 0.001)
    q1 = np.column_stack([np.interp(t1, t, q[:, j]) for j in range(5)])
    pre = np.repeat(q1[:1], 250, axis=0)
    tt = np.concatenate([np.arange(250) * 0.001, 0.25 + t1]) + 12.0
    hal = tmp_path / "hal.txt"
    with hal.open("w") as fh:
        for ti, row in zip(tt, np.vstack([pre, q1]), strict=False):
            fh.write(f"{ti:.6f} " + " ".join(f"{v:.7f}" for v in row) + "\n")
    nxt = tmp_path / "next.nc"
    # a log placed by position is taken for a controller's (its runs include the approach): it would
    # learn the start and reduce to ilc.controller_reduce_tol_*; this one is cncilc's own run, resampled,
    # learned as compensate learns it
    same = ["--set", "ilc.start=fixed", "--set", "ilc.controller_reduce_tol_um=0.05",
            "--set", "ilc.controller_reduce_tol_o_rad=5e-7"]
    res = runner.invoke(main, ["learn", SADDLE, "--current", SADDLE, "--log", str(hal),
                               "-o", str(nxt), "--json", *same])
    assert res.exit_code == 0, res.stderr
    got = json.loads(res.stdout)
    ref = json.loads(runner.invoke(main, ["run", SADDLE, "--json"]).stdout)
    assert got["eps_p_rms_um"] == pytest.approx(ref["eps_p_rms_um"], rel=0.05)
    assert got["eps_o_rms_rad"] == pytest.approx(ref["eps_o_rms_rad"], rel=0.05)
    a = read_program(nxt, cfg.kinematics.axes).contour_knots(0)[0]
    b = read_program(out / "saddle.iter1.nc", cfg.kinematics.axes).contour_knots(0)[0]
    assert abs(len(a) - len(b)) < 0.2 * len(b)


def _set_field(line, i, value):
    f = line.split(",")
    f[i] = value
    return ",".join(f)


@pytest.mark.parametrize(("mutate", "needle"), [
    (lambda L: [L[0].replace("X_act_mm", "X_pos"), *L[1:]], "missing column(s) X_act_mm"),
    (lambda L: [*L[:10], L[12], *L[10:]], "time is not strictly increasing"),
    (lambda L: [*L[:5], _set_field(L[5], L[0].split(",").index("X_act_mm"), "nan"), *L[6:]],
     "NaN"),
    (lambda L: L[:2000], "the log covers"),
])
def test_bad_logs_are_refused(tmp_path, mutate, needle):
    runner = CliRunner()
    trace = tmp_path / "t.csv"
    assert runner.invoke(main, ["run", SADDLE, "--trace", str(trace), "--quiet"]).exit_code == 0
    lines = trace.read_text().splitlines()
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(mutate(lines)) + "\n")
    out = tmp_path / "next.nc"
    res = runner.invoke(main, ["learn", SADDLE, "--current", SADDLE, "--log", str(bad),
                               "-o", str(out)])
    assert res.exit_code == 2
    assert needle in res.stderr
    assert "Traceback" not in res.stderr
    assert not out.exists()


@pytest.mark.parametrize("method", ["silc", "tracking"])
def test_correction_beyond_clamp_is_refused(tmp_path, method):
    cfgp = tmp_path / "tight.yaml"
    cfgp.write_text((CONFIGS / "bc5.yaml").read_text().replace(
        "total_clamp_um: 500 ", "total_clamp_um: 1.0 "))
    src = tmp_path / "saddle.nc"
    src.write_text((SAMPLES / "saddle.nc").read_text())
    before = src.read_bytes()
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["compensate", str(src), "-c", str(cfgp), "--out-dir", str(out),
                                    "--quiet", "--method", method])
    assert res.exit_code == 2
    err = res.stderr.strip()
    assert "\n" not in err
    assert "beyond ilc.total_clamp_um = 1 µm" in err
    assert f"iteration 0 ({method})" in err       # tracking's time-base check leaves the refusal to its text
    assert f"{src}:" in err                # names the block
    assert not out.exists() or not list(out.iterdir())
    assert src.read_bytes() == before


def test_halve_takes_a_smaller_step_where_the_whole_one_breaks_the_clamp(tmp_path):
    """With ``ilc.divergence: halve`` a step beyond ilc.total_clamp_um is halved, not refused,
    and no written program's correction exceeds the clamp; ``stop`` still refuses it."""
    from cnc_ilc.errors import LimitError
    from cnc_ilc.ilc.laws import learned_state_contour
    from cnc_ilc.machine.kinematics import Machine
    from cnc_ilc.reference.feed import build_reference

    cfg = load_config(None, ["ilc.total_clamp_um=1", "ilc.divergence=halve", "sim.noise.enabled=false"])
    res = compensate(SADDLE, cfg, iters=2, out_dir=tmp_path / "h")
    assert "to 0.25, the step broke a limit" in res.stop
    assert len(res.outputs) == 3
    assert res.iterations[2].metrics.eps_p_rms_um < res.iterations[0].metrics.eps_p_rms_um
    machine = Machine(cfg.kinematics)
    o = build_reference(read_program(SADDLE, cfg.kinematics.axes), cfg, machine).contours[0]
    for out in res.outputs:
        c = build_reference(read_program(out, cfg.kinematics.axes), cfg, machine).contours[0]
        st = learned_state_contour("silc", o, c)
        # the nearest point of each written program's path to the original's: within the clamp
        # (and its 4-decimal rounding, 0.05 µm per axis)
        assert np.linalg.norm(st.P - o.P, axis=1).max() * 1e3 <= 1.0 + 0.05 * 3 ** 0.5
    stop = dataclasses.replace(cfg, ilc=dataclasses.replace(cfg.ilc, divergence="stop"))
    with pytest.raises(LimitError, match=r"beyond ilc\.total_clamp_um = 1 µm"):
        compensate(SADDLE, stop, iters=2, out_dir=tmp_path / "s")


def test_halve_gives_up_after_ten_halvings_with_one_line(tmp_path):
    # a clamp of 1 nm: iteration 0's step would need α / 2**15, beyond the 10 halvings allowed
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["compensate", SADDLE, "--iters", "1", "--out-dir", str(out),
                                    "--set", "ilc.total_clamp_um=0.001", "--set", "ilc.divergence=halve",
                                    "--set", "sim.noise.enabled=false", "--quiet"])
    assert res.exit_code == 2
    err = res.stderr.strip()
    assert "\n" not in err
    assert "Traceback" not in err
    assert err.endswith("alpha halved to 0.000488281 from the best program (iteration 0) is still beyond "
                        "it after 10 halvings")
    assert not out.exists() or not list(out.glob("*.nc"))


def test_halve_lets_a_refusal_stand_when_a_smaller_step_does_not_help(tmp_path):
    # where the best program, read back, is itself beyond the limit, a halved step asks for as
    # much: one halving, then the refusal stands, saying so
    from types import SimpleNamespace

    from cnc_ilc.errors import LimitError
    from cnc_ilc.ilc.compensate import CompensateResult, _Loop

    cfg = load_config(None, ["ilc.divergence=halve"])
    lp = _Loop(None, cfg, None, "silc", 1, None, tmp_path, Path(SADDLE), "",
               CompensateResult(SADDLE, "silc", 0.5), 0.5)
    texts = SimpleNamespace(close=lambda: None)
    calls = []

    def halve(ps, rec, why=""):
        calls.append(why)
        lp.alpha *= 0.5
        return SimpleNamespace(error=LimitError("x: needs 510 µm; nothing written", excess=10.0), texts=texts)

    lp.halve = halve
    with pytest.raises(LimitError, match=r"alpha halved to 0\.25 from the best program \(iteration 0\) "
                                         r"brings it no closer") as e:
        lp.settle(SimpleNamespace(error=LimitError("x: needs 505 µm", excess=5.0), texts=texts), None)
    assert calls == [", the step broke a limit"]
    assert e.value.excess == 10.0
    lp.cfg = load_config(None)                                   # stop: refused at once
    with pytest.raises(LimitError, match=r"^x: needs 505 µm$"):
        lp.settle(SimpleNamespace(error=LimitError("x: needs 505 µm", excess=5.0), texts=texts), None)
    assert len(calls) == 1
    # a program that breaks a travel only as written (its rounded words) is halved the same way
    lp.cfg = cfg
    tries = []

    def write_next(ps):
        tries.append(ps.error)
        if len(tries) == 1:
            raise LimitError("x.iter1.nc:9: axis X to 70.6603 mm ... as written", excess=3e-4)
        return Path("x.iter1.nc"), "program"

    lp.write_next = write_next
    lp.halve = lambda ps, rec, why="": (calls.append(why), SimpleNamespace(error=None, texts=texts))[1]
    ps, out, nxt = lp.settle(SimpleNamespace(error=None, texts=texts), None)
    assert (out, nxt, ps.error) == (Path("x.iter1.nc"), "program", None)
    assert len(tries) == 2
    assert calls == [", the step broke a limit"] * 2


def test_a_g94_tracking_program_is_clamped_by_its_distance_from_the_path(machine):
    # a G94 program carries no time base: a reference slid along the original path is no correction
    # (the G93 law's time-indexed clamp would call it one); one moved off the path by 2 µm is
    from cnc_ilc.errors import LimitError
    from cnc_ilc.ilc.learned import ContourState, tracking_contour_text
    from cnc_ilc.reference.feed import build_reference

    cfg = load_config(None, ["ilc.total_clamp_um=1", "sim.noise.enabled=false"])
    prog = read_program(SADDLE, cfg.kinematics.axes)
    o = build_reference(prog, cfg, machine).contours[0]
    slid = ContourState(o.P, o.O, np.vstack([o.q[5:], np.repeat(o.q[-1:], 5, axis=0)]))   # 10 ms
    assert np.linalg.norm(machine.fk(slid.q)[0] - o.P, axis=1).max() * 1e3 > 50     # in time: > 50 µm
    tracking_contour_text(prog, o, slid, cfg, machine, "g94", keep_time=False)       # accepted
    with pytest.raises(LimitError, match="tool-tip correction of"):
        tracking_contour_text(prog, o, slid, cfg, machine, "g93", keep_time=True)
    P, O = machine.fk(o.q)
    n = np.cross(np.gradient(P, axis=0), O)
    n /= np.linalg.norm(n, axis=1)[:, None]
    off = ContourState(o.P, o.O, machine.ik(P + 0.002 * n, O, q_prev=o.q[0]))
    with pytest.raises(LimitError, match=r"tool-tip correction of 2\.0"):
        tracking_contour_text(prog, o, off, cfg, machine, "g94", keep_time=False)


def _b_extremes(path, cfg):
    """B's lowest value, degrees, on a program's sampled reference and among its words."""
    from cnc_ilc.gcode import read_program
    from cnc_ilc.machine.kinematics import Machine
    from cnc_ilc.reference.feed import build_reference

    prog = read_program(path, cfg.kinematics.axes)
    ref = build_reference(prog, cfg, Machine(cfg.kinematics), check=False)
    q = np.vstack([c.q for c in ref.contours])
    words = [b.target[3] for b in prog.blocks if b.motion == "feed"]
    return float(np.degrees(q[:, 3].min())), float(np.degrees(min(words)))


def test_travel_limit_is_refused(tmp_path):
    """A correction that would push B past a travel the original and program 1 fit is refused.

    The butterfly's learning lowers B's minimum a little each iteration (6.65595°, 6.65349°, 6.6528°
    as words of program 2). The travel is set from a first run, half-way between program 1's lowest
    reference sample and program 2's lowest word: 3.4e-4° either side, far beyond the words' 5e-5°
    rounding and any last bit. (The saddle's X, tried before, moved 0.15 µm at its extreme, and a
    travel 0.23 µm beyond the original sat on a knife edge: exit 2 on one machine, 0 on another.)
    """
    cfg0 = load_config(None)
    first = compensate(BUTTERFLY, cfg0, method="silc", iters=1, out_dir=tmp_path / "first")
    ref1, _ = _b_extremes(first.outputs[0], cfg0)
    _, words2 = _b_extremes(first.outputs[1], cfg0)
    assert ref1 - words2 > 2e-4, (ref1, words2)             # room for a travel between them
    lo = round(0.5 * (ref1 + words2), 5)
    cfgp = tmp_path / "short.yaml"
    cfgp.write_text((CONFIGS / "bc5.yaml").read_text().replace(
        "travel_deg: [-110, 110]", f"travel_deg: [{lo}, 110]"))
    out = tmp_path / "out"
    out.mkdir()
    stale = out / "butterfly.iter9.nc"            # left by an earlier, longer run
    stale.write_text("(cncilc 0.1.0: compensated program, iteration 9 after 9 learning updates)\nM30\n")
    res = CliRunner().invoke(main, ["compensate", BUTTERFLY, "-c", str(cfgp), "--out-dir", str(out),
                                    "--quiet", "--overwrite"])      # the stale program may be replaced
    assert res.exit_code == 2
    err = res.stderr.strip()
    assert "\n" not in err
    assert "would move axis B to" in err
    assert f"beyond its travel [{lo:g}, 110] deg" in err
    # the iterations that ran are printed before the error, and the stale program is gone
    k = int(re.search(r"refused at iteration (\d+): program (\d+) not written", res.stdout).group(1))
    assert f"iteration {k} (silc)" in err
    assert re.search(rf"^\s+{k}\s+\d", res.stdout, re.M)
    assert not stale.exists()
    # the iterations written before stay inside the travel; the refused one is not written
    from cnc_ilc.gcode import read_program
    from cnc_ilc.machine.kinematics import Machine
    from cnc_ilc.machine.limits import travel_violations

    cfg = load_config(cfgp)
    written = sorted(out.iterdir())
    assert k == 1
    assert [p.name for p in written] == [f"butterfly.iter{i}.nc" for i in range(1, k + 1)]
    for p in written:
        assert not travel_violations(read_program(p, cfg.kinematics.axes), cfg, Machine(cfg.kinematics)), p
    js = CliRunner().invoke(main, ["compensate", BUTTERFLY, "-c", str(cfgp), "--out-dir", str(out),
                                   "--quiet", "--json", "--overwrite"])     # the same out-dir again
    assert js.exit_code == 2
    d = json.loads(js.stdout)
    assert d["error"] == err.removeprefix("cncilc: error: ")
    assert f"to {lo:g} deg" not in err                 # the value shows its excess, not the limit
    assert len(d["iterations"]) == k + 1


def test_original_beyond_the_travel_is_refused_before_simulating(tmp_path):
    cfgp = tmp_path / "short.yaml"
    cfgp.write_text((CONFIGS / "bc5.yaml").read_text().replace(
        "travel_mm: [-300, 300]", "travel_mm: [-300, 70.0]"))
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["compensate", SADDLE, "-c", str(cfgp), "--out-dir", str(out),
                                    "--quiet"])
    assert res.exit_code == 2
    assert res.stderr.startswith(f"cncilc: error: {SADDLE}:268: axis X to 70.1253 mm, beyond its travel "
                                 f"[-300, 70] mm; nothing was simulated")
    assert not out.exists() or not list(out.iterdir())


def test_divergence_guard_stops_and_keeps_the_best(tmp_path):
    cfg = load_config(None)
    cfg = dataclasses.replace(cfg, ilc=dataclasses.replace(cfg.ilc, q_cutoff_mm=0.0))
    res = compensate(SADDLE, cfg, alpha=2.0, iters=8, out_dir=tmp_path)
    assert res.stop.startswith("divergence")
    rms = [it.metrics["eps_p_rms_um"] for it in res.iterations]
    assert rms[-1] > 1.1 * min(rms[:-1])
    assert all(r <= 1.1 * min(rms[:i + 1]) for i, r in enumerate(rms[:-1]))   # the first one above
    assert res.best_iter == int(np.argmin(rms))
    assert len(res.outputs) == len(res.iterations) - 1    # the diverged step is not written
    best = res.best_program
    assert best == SADDLE or best in res.outputs


def test_the_divergence_guard_compares_with_the_best_so_far(cfg, tmp_path):
    # a slow creep (+4 % a run) is caught once it is 10 % above the best, not only a 10 % step
    from types import SimpleNamespace

    from cnc_ilc.ilc.compensate import CompensateResult, _Loop

    lp = _Loop(None, cfg, None, "silc", 1, None, tmp_path, Path(SADDLE), "", CompensateResult(SADDLE, "silc", 0.5),
               0.5)
    lp.best_rms, lp.k = 1.0, 3
    creep = [1.04, 1.0816, 1.1249]
    assert [lp.diverged(SimpleNamespace(eps_p_rms_um=r)) for r in creep] == [False, False, True]
    lp.k = 0
    assert not lp.diverged(SimpleNamespace(eps_p_rms_um=5.0))        # iteration 0 has nothing to compare
    lp.k, lp.cfg = 3, load_config(None, ["ilc.divergence=continue"])
    assert not lp.diverged(SimpleNamespace(eps_p_rms_um=5.0))


def test_divergence_guard_can_halve_alpha(tmp_path):
    cfg = load_config(None)
    cfg = dataclasses.replace(cfg, ilc=dataclasses.replace(cfg.ilc, q_cutoff_mm=0.0,
                                                           divergence="halve"))
    res = compensate(SADDLE, cfg, alpha=2.0, iters=6, out_dir=tmp_path)
    alphas = [it.alpha for it in res.iterations]
    assert "alpha halved at iteration" in res.stop
    assert alphas[0] == 2.0
    assert min(alphas) < 2.0                           # halved once the RMS rose by > 10 %
    assert all(b in (a, a / 2) for a, b in itertools.pairwise(alphas))
    assert len(res.outputs) == len(res.iterations)     # it goes on and writes every step


def test_target_stops_early(cfg, tmp_path):
    res = compensate(SADDLE, cfg, iters=7, target_um=3.5, out_dir=tmp_path)
    assert res.stop.startswith("target met")
    assert res.iterations[-1].metrics["eps_p_max_um"] <= 3.5
    assert all(it.metrics["eps_p_max_um"] > 3.5 for it in res.iterations[:-1])


def test_tracking_without_time_base_slides_back(quiet, machine, tmp_path):
    # seed-notes §2: written as G94, the time-domain correction is re-timed along the
    # path and slides back where the feed changes (the butterfly's wing tips); G93
    # keeps the time base. Noise off, the figures this test was written with
    cfg = quiet
    src = str(SAMPLES / "butterfly.nc")
    g94 = compensate(src, cfg, method="tracking-g94", iters=3, out_dir=tmp_path / "g94")
    g93 = compensate(src, cfg, method="tracking", iters=3, out_dir=tmp_path / "g93")
    assert g94.iterations[3].metrics["eps_p_max_um"] > 2 * g93.iterations[3].metrics["eps_p_max_um"]
    from cnc_ilc.reference.feed import build_reference

    t0 = build_reference(read_program(src, cfg.kinematics.axes), cfg, machine)
    t1 = build_reference(read_program(g93.outputs[0], cfg.kinematics.axes), cfg, machine)
    # each G93 block lasts its programmed time: the time law is the original one
    np.testing.assert_allclose(t1.contours[0].t[-1], t0.contours[0].t[-1],
                               atol=2 * cfg.feed.servo_period)
    np.testing.assert_allclose(t1.contours[0].s[:: 50] / t1.contours[0].s[-1],
                               t0.contours[0].s[:: 50] / t0.contours[0].s[-1], atol=1e-4)


def test_compensated_programs_keep_the_feed_profile(cfg, machine, tmp_path):
    # µm-level corrections and 4-decimal rounding must not slow the planned feed down:
    # the planner's limits follow the path at the scale the servo sees
    from cnc_ilc.reference.feed import build_reference

    src = str(SAMPLES / "butterfly.nc")
    res = compensate(src, cfg, iters=3, out_dir=tmp_path)
    t0 = build_reference(read_program(src, cfg.kinematics.axes), cfg, machine).cycle_time_s
    for out in res.outputs:
        t = build_reference(read_program(out, cfg.kinematics.axes), cfg, machine).cycle_time_s
        assert t == pytest.approx(t0, rel=0.005)


def test_incremental_multi_contour_program(cfg, tmp_path):
    # G91 with two contours: the compensated program keeps every rapid target
    lines = ["%", "G21 G91 G94", "G0 X60 Y0 Z-10 B20 C0"]
    prev = (60.0, 0.0)
    first = True
    for i in range(1, 121):
        a = 2 * np.pi * i / 120
        x, y = 55 + 5 * np.cos(a), 5 * np.sin(a)
        word = f"X{x - prev[0]:.4f} Y{y - prev[1]:.4f}"
        lines.append(("G1 " + word + " F600") if first else word)
        first, prev = False, (x, y)
    lines += ["G0 Z5", "X10", "G1 X5 F300", "Y5", "G0 Z5", "M30", "%"]
    src = tmp_path / "inc.nc"
    src.write_text("\n".join(lines) + "\n")
    res = compensate(str(src), cfg, iters=1, out_dir=tmp_path / "o")
    orig = read_program(src, cfg.kinematics.axes)
    rapids = [b.target for b in orig.blocks if b.motion == "rapid"]
    for out in res.outputs:
        prog = read_program(out, cfg.kinematics.axes)
        assert len(prog.contours) == 2
        got = [b.target for b in prog.blocks if b.motion == "rapid"]
        # every original rapid target is still reached (plus the full-target fix-ups); to 1e-6 mm:
        # the words are written to 4 decimals, so a target within 1e-6 mm is the same word
        for t in rapids:
            assert any(np.allclose(t, g, atol=1e-6) for g in got)
        np.testing.assert_allclose(prog.blocks[-3].target, orig.blocks[-3].target, atol=1e-6)
    assert res.iterations[1].metrics["eps_p_rms_um"] < res.iterations[0].metrics["eps_p_rms_um"]


def test_learn_matches_compensate_on_an_ac_machine(tmp_path):
    # the same loop on an A-cradle machine (AC table-tilting kinematics)
    text = (CONFIGS / "bc5.yaml").read_text().replace("type: bc_trt", "type: ac_trt")
    text = text.replace("\n  B:\n", "\n  A:\n").replace("B: B_act_deg", "A: A_act_deg")
    cfgp = tmp_path / "ac.yaml"
    cfgp.write_text(text)
    runner = CliRunner()
    prog = tmp_path / "saddle_ac.nc"
    assert runner.invoke(main, ["sample", "saddle", "-c", str(cfgp), "-o", str(prog)]).exit_code == 0
    assert " A26.5651 " in prog.read_text()
    out = tmp_path / "c"
    res = runner.invoke(main, ["compensate", str(prog), "-c", str(cfgp), "--iters", "1",
                               "--out-dir", str(out), "--quiet"])
    assert res.exit_code == 0, res.stderr
    cur = out / "saddle_ac.iter1.nc"
    trace = tmp_path / "t.csv"
    assert runner.invoke(main, ["run", str(cur), "-c", str(cfgp), "--trace", str(trace),
                                "--quiet"]).exit_code == 0
    nxt = tmp_path / "next.nc"
    res = runner.invoke(main, ["learn", str(prog), "-c", str(cfgp), "--current", str(cur),
                               "--log", str(trace), "-o", str(nxt)])
    assert res.exit_code == 0, res.stderr
    assert nxt.read_text() == (out / "saddle_ac.iter2.nc").read_text()


def test_compensate_jobs_give_byte_identical_programs(tmp_path):
    p = saddle_contours(tmp_path / "two.nc", 2)
    outs = []
    for j in (1, 2):
        d = tmp_path / f"o{j}"
        res = CliRunner().invoke(main, ["compensate", str(p), "--iters", "2", "--quiet", "-j", str(j),
                                        "--out-dir", str(d)])
        assert res.exit_code == 0, res.stderr
        outs.append({f.name: f.read_bytes() for f in sorted(d.iterdir())})
    assert outs[0] == outs[1]
    assert len(outs[0]) == 3


def test_streamed_learning_pass_writes_the_in_memory_program():
    """The contour-by-contour pass learns the same next program as the whole-program path."""
    from cnc_ilc.gcode import read_program, render_program
    from cnc_ilc.ilc.compensate import file_sha256, header_lines, learning_pass, next_program
    from cnc_ilc.machine.kinematics import Machine
    from cnc_ilc.reference.feed import build_reference
    from cnc_ilc.run.simulate import run_program

    cfg = load_config(None)
    machine = Machine(cfg.kinematics)
    prog = read_program(SADDLE, cfg.kinematics.axes)
    for method in ("silc", "tracking"):
        ref = build_reference(prog, cfg, machine)
        run = run_program(prog, cfg, machine, original=ref, ref=ref)
        whole = next_program(method, prog, ref, ref, run, cfg, machine, 0.5, 0)
        ps = learning_pass(method, prog, prog, cfg, machine, 0.5, 0)
        streamed = render_program(prog, ps.texts, header_lines(prog.path, cfg, method, 0.5, 0, ps.run.metrics,
                                                                file_sha256(prog.path)),
                                  cfg.decimals)
        assert streamed == whole.text


def test_text_spool_gives_back_the_arrays_bit_for_bit():
    # program K+1's blocks wait on disk, not in memory, until the program is rendered
    from cnc_ilc.gcode import ContourText
    from cnc_ilc.ilc.passes import TextSpool

    rng = np.random.default_rng(4)
    texts = {k: ContourText(rng.normal(size=(int(rng.integers(1, 50)), 5)), rng.uniform(1, 30, 60)[:0 + 1 + k],
                            bool(k % 2)) for k in (0, 3, 7)}
    texts[5] = ContourText(rng.normal(size=(9, 5)), rng.uniform(1, 30, 9), False,    # with its targets
                           rng.normal(size=(9, 3)), rng.normal(size=(9, 3)))
    spool = TextSpool()
    for k, t in texts.items():
        spool.add(k, t)
    assert sorted(spool) == [0, 3, 5, 7]
    assert len(spool) == 4
    for k in (7, 0, 5, 3, 7):                     # in any order, and more than once
        got = spool[k]
        assert np.array_equal(got.q, texts[k].q)
        assert np.array_equal(got.feed, texts[k].feed)
        assert got.inverse_time == texts[k].inverse_time
        for a, b in ((got.target_tip, texts[k].target_tip), (got.target_axis, texts[k].target_axis)):
            assert (a is None and b is None) or np.array_equal(a, b)
    spool.close()


def test_run_of_a_compensated_program_is_measured_against_the_part(tmp_path):
    """run saddle.iterK.nc reports what compensate measured for iteration K: against the original
    named (with its sha256) in the header, not against the compensated program's own path."""
    import shutil

    runner = CliRunner()
    src = tmp_path / "saddle.nc"
    shutil.copy(SADDLE, src)
    out = tmp_path / "c"
    d = json.loads(runner.invoke(main, ["compensate", str(src), "--iters", "1", "--out-dir", str(out),
                                        "--quiet", "--json"]).stdout)
    assert [Path(p).name for p in d["outputs"]] == ["saddle.iter1.nc", "saddle.iter2.nc"]
    assert d["best_iter"] == 1
    assert d["best_program"].endswith("saddle.iter1.nc")
    it1 = out / "saddle.iter1.nc"
    head = it1.read_text()[:2000]
    assert "iteration 1 after 1 learning update, method silc" in head
    assert "source sha256: " in head
    assert "not run when written: its run is iteration 1" in head
    res = runner.invoke(main, ["run", str(it1), "--json", "--quiet"])
    assert res.exit_code == 0, res.stderr
    got = json.loads(res.stdout)
    assert got["measured_against"] == str(src)
    for key in ("eps_p_max_um", "eps_p_rms_um", "eps_o_max_rad", "eps_o_rms_rad"):
        assert got[key] == d["iterations"][1][key]
    # the same with the original given explicitly
    given = json.loads(runner.invoke(main, ["run", str(it1), "--original", str(src), "--json", "--quiet"]).stdout)
    assert given["eps_p_rms_um"] == got["eps_p_rms_um"]
    # a logged run of the compensated program is measured against the part too
    trace = tmp_path / "t.csv"
    assert runner.invoke(main, ["run", str(it1), "--trace", str(trace), "--quiet"]).exit_code == 0
    logged = json.loads(runner.invoke(main, ["run", str(it1), "--log", str(trace), "--json"]).stdout)
    assert logged["eps_p_rms_um"] == pytest.approx(got["eps_p_rms_um"], rel=1e-9)
    assert logged["measured_against"] == str(src)
    # the source moved away, or changed: an error naming --original, exit 2, one line
    moved = tmp_path / "elsewhere.nc"
    shutil.move(src, moved)
    res = runner.invoke(main, ["run", str(it1), "--quiet"])
    assert res.exit_code == 2
    assert "cannot be found; give it with --original FILE" in res.stderr
    assert res.stderr.count("\n") == 1
    assert runner.invoke(main, ["run", str(it1), "--original", str(moved), "--quiet"]).exit_code == 0
    moved.write_text(moved.read_text().replace("F1000", "F999"))
    res = runner.invoke(main, ["run", str(it1), "--original", str(moved), "--quiet"])
    assert res.exit_code == 2
    assert "not the original of this program" in res.stderr


def test_learn_reads_the_log_with_log_not_trace(tmp_path):
    res = CliRunner().invoke(main, ["learn", SADDLE, "--current", SADDLE, "--trace", SADDLE,
                                    "-o", str(tmp_path / "n.nc")])
    assert res.exit_code == 2
    assert "learn reads the measured log with --log" in res.stderr
    assert not (tmp_path / "n.nc").exists()


def test_a_headerless_log_is_placed_by_position_whatever_its_time_column(tmp_path):
    # halsampler's first column is the sample number; the samples are placed on the path by
    # position, so a wrong time scale changes nothing (issue 22: the time-span check became a
    # coverage check), and a log of half the program is refused with the fraction it covers
    runner = CliRunner()
    trace = tmp_path / "t.csv"
    sim = json.loads(runner.invoke(main, ["run", SADDLE, "--trace", str(trace), "--quiet", "--json"]).stdout)
    data = np.genfromtxt(trace, delimiter=",", names=True)
    axes = ["X_act_mm", "Y_act_mm", "Z_act_mm", "B_act_deg", "C_act_deg"]
    rows = np.column_stack([data[a] for a in axes])
    hal = tmp_path / "hal.txt"
    with hal.open("w") as fh:
        for n, row in enumerate(rows):
            fh.write(f"{n + 100} " + " ".join(f"{v:.9f}" for v in row) + "\n")
    for sets in ([], ["--set", "trace.time_scale=0.5"]):
        res = runner.invoke(main, ["run", SADDLE, "--log", str(hal), "--json", *sets])
        assert res.exit_code == 0, res.stderr
        assert json.loads(res.stdout)["eps_p_rms_um"] == pytest.approx(sim["eps_p_rms_um"], rel=1e-3)
    half = tmp_path / "half.txt"
    half.write_text("".join(ln + "\n" for ln in hal.read_text().splitlines()[: len(rows) // 2]))
    res = runner.invoke(main, ["learn", SADDLE, "--current", SADDLE, "--log", str(half),
                               "-o", str(tmp_path / "n.nc")])
    assert res.exit_code == 2
    assert "the log covers" in res.stderr
    assert "% of contour 0" in res.stderr
    covered = float(res.stderr.split("the log covers ")[1].split(" %")[0])
    assert 40.0 < covered < 60.0
    assert res.stderr.count("\n") == 1
    assert not (tmp_path / "n.nc").exists()


def test_the_divergence_guard_stops_before_a_limit_of_the_next_program(cfg, tmp_path, monkeypatch):
    # the saddle's sILC at α = 2 (the law's error factor 1 − α = −1, which the servo's lag tips over):
    # ε_p RMS 4.071, 4.092, 4.104, 4.142, 4.272, 4.766 µm, so run 5 is the first more than 10 % above
    # the best (4.478; runs 4 and 5 are 5 % and 6 % from it). The program learned from run 5 is made to
    # need a correction beyond the clamp: the guard stops on the run, and the clamp is never reached.
    # (Before issue 20 this was tracking ILC on the butterfly, whose G93 program lost its time base at
    # iteration 6 all at once; the planner now stretches such blocks continuously and it no longer
    # diverges.)
    import cnc_ilc.ilc.learned as ilc
    from cnc_ilc.errors import LimitError

    plain = ilc._check_correction

    def clamp_at_5(program, ref, P, O, cfg_, what):
        if what.startswith("iteration 5 "):
            raise LimitError(f"{what} needs a tool-tip correction beyond ilc.total_clamp_um", excess=1.0)
        return plain(program, ref, P, O, cfg_, what)

    monkeypatch.setattr(ilc, "_check_correction", clamp_at_5)
    res = compensate(SADDLE, cfg, method="silc", iters=8, alpha=2.0, out_dir=tmp_path)
    assert res.stop.startswith("divergence: eps_p RMS rose"), res.stop
    assert len(res.iterations) == 6
    assert res.best_iter == 0
    assert len(res.outputs) == 5                          # iter1 … iter5; nothing learned from run 5
    assert not (tmp_path / "saddle.iter6.nc").exists()
    # with the guard off, the same run reaches the clamp and is refused at iteration 5
    monkeypatch.setattr(ilc, "_check_correction", clamp_at_5)
    go_on = load_config(None, ["ilc.divergence=continue"])
    with pytest.raises(LimitError, match="iteration 5 "):
        compensate(SADDLE, go_on, method="silc", iters=8, alpha=2.0, out_dir=tmp_path / "on")


def test_tracking_keeps_its_time_base_at_the_axis_limits(cfg, tmp_path):
    # butterfly: from iteration 6 a whole tracking step asks C for more than its acceleration at a
    # body notch (1.10 × amax); the step is halved until the G93 feeds need no slowing, so no run
    # loses its time base and the error does not jump (before: 1.04 → 6.57 µm RMS at iteration 6)
    c = load_config(None, ["ilc.divergence=continue"])
    res = compensate(BUTTERFLY, c, method="tracking", iters=8, out_dir=tmp_path)
    r = [it.metrics.eps_p_rms_um for it in res.iterations]
    assert not [w for w in res.warnings if w.kind == "feed"]
    # no jump: from iteration 5 the step fits only in part (λ 0.078 at 5, under 0.01 after), and the
    # error stays where it is (measured 1.055 µm at 5, then within 0.5 % of it)
    assert r[6] <= 1.02 * r[5]
    assert max(r[6:]) <= 1.1 * min(r)


def test_learning_laws_are_listed_from_one_registry(runner):
    from cnc_ilc.errors import ConfigError
    from cnc_ilc.ilc.laws import REGISTRY, LearningLaw

    assert list(REGISTRY) == ["silc", "tracking", "tracking-g94", "model-silc"]
    assert all(isinstance(law, LearningLaw) for law in REGISTRY.values())
    with pytest.raises(ConfigError) as ei:
        load_config(None, ["ilc.method=p-type"])
    assert str(ei.value).endswith("one of " + ", ".join(REGISTRY))
    helptext = runner.invoke(main, ["compensate", "--help"]).stdout
    for name in REGISTRY:
        assert name in helptext
    res = runner.invoke(main, ["learn", SADDLE, "--current", SADDLE, "--log", SADDLE, "--method", "p-type",
                               "-o", "x.nc"])
    assert res.exit_code == 2


def _scaled_model_sets(cfg, f):
    """--model-set items: every axis's inertia, Kv and friction levels (fc, fs) times f."""
    out = []
    for a in cfg.axes:
        out += [f"axes.{a.name}.inertia={a.inertia * f:.9g}", f"axes.{a.name}.kv_1_s={a.kv * f:.9g}",
                f"axes.{a.name}.lugre.fc={a.lugre.fc * f:.9g}", f"axes.{a.name}.lugre.fs={a.lugre.fs * f:.9g}"]
    return out


def test_the_model_based_law_learns_in_one_run(cfg, tmp_path):
    # P-type sILC halves the error per run; inverting the model takes it to the programs' resolution
    res = compensate(SADDLE, cfg, method="model-silc", iters=1, out_dir=tmp_path)
    m0, m1 = (it.metrics for it in res.iterations)
    assert m1.eps_p_rms_um < 0.05 * m0.eps_p_rms_um          # measured −96.6 % (noise on)
    assert m1.eps_o_rms_rad < 0.05 * m0.eps_o_rms_rad
    assert m1.eps_p_rms_um < 0.755                            # [L]'s 7-iteration sILC row, after one run


@pytest.mark.parametrize("f", [1.3, 0.7])
def test_the_model_based_law_is_robust_to_a_30_percent_model_error(cfg, tmp_path, f):
    # the learning model's inertias, Kv and friction levels 30 % off the plant's, both signs;
    # bc5's noise on (the plant's), the model noise-free
    model = load_config(None, _scaled_model_sets(cfg, f))
    assert model.axes[0].inertia == pytest.approx(cfg.axes[0].inertia * f)
    assert cfg.sim.noise
    res = compensate(SADDLE, cfg, method="model-silc", iters=3, out_dir=tmp_path, model=model)
    r = [it.metrics.eps_p_rms_um for it in res.iterations]
    assert r[1] < 0.05 * r[0]                    # measured −96.6 % (+30 %), −96.4 % (−30 %)
    assert r[2] < r[1]                           # measured 0.140, 0.128 / 0.148, 0.130
    assert r[3] < 0.05 * r[0]                    # measured −96.9 %, −96.8 %
    # from iteration 2 the saddle is at the noise floor, and one run's RMS scatters by about 1 %
    # (σ 0.0015 µm over 12 seeds); whether program 3 is better than program 2 is a question about
    # the program, so each is run on 6 noise realisations and their mean ε_p RMS compared
    # (measured −30 %: one run each 0.1300, 0.1315; means 0.1299, 0.1290; +30 %: 0.1285, 0.1278)
    means = [_mean_rms(out, cfg, seeds=range(6)) for out in res.outputs[:3]]
    assert means[2] < means[1] < means[0], means
    head = Path(res.outputs[0]).read_text()[:3000]
    assert "method model-silc" in head


def _mean_rms(program: str, cfg, seeds) -> float:
    """Mean ε_p RMS, µm, of runs of ``program`` (against the saddle) on noise realisations ``seeds``."""
    from cnc_ilc.machine.kinematics import Machine
    from cnc_ilc.reference.feed import build_reference
    from cnc_ilc.run.simulate import run_program

    machine = Machine(cfg.kinematics)
    orig = build_reference(read_program(SADDLE, cfg.kinematics.axes), cfg, machine)
    prog = read_program(program, cfg.kinematics.axes)
    rms = []
    for sd in seeds:
        c = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, seed=sd))
        rms.append(run_program(prog, c, machine, original=orig).metrics.eps_p_rms_um)
    return float(np.mean(rms))


def test_the_model_based_law_meets_the_seven_iteration_rows_in_two_with_noise(cfg, tmp_path):
    # [L] Table I's 7-iteration sILC row: ε_p RMS 0.755 µm, ε_o RMS 6.845e-6 rad; and the saddle's
    # start-up ε_o peak (the C table breaking away at t = 24 ms) down by 90 %
    res = compensate(SADDLE, cfg, method="model-silc", iters=4, out_dir=tmp_path)
    m = [it.metrics for it in res.iterations]
    assert m[2].eps_p_rms_um <= 0.755                  # measured 0.127 µm
    assert m[2].eps_o_rms_rad <= 6.845e-6              # measured 5.09e-6 rad
    assert m[2].eps_o_max_rad < 0.15 * m[0].eps_o_max_rad    # measured −90.6 % at iteration 2
    peaks = [x.eps_o_max_rad for x in m[1:]]
    assert min(peaks) <= 0.10 * m[0].eps_o_max_rad     # measured −89.0, −90.6, −90.1, −91.3 %
    # ε_p MAX −90 % from the first run on: measured −92.4, −92.1, −93.5, −93.0 %
    assert max(x.eps_p_max_um for x in m[1:]) <= 0.10 * m[0].eps_p_max_um


def test_the_model_based_law_takes_the_butterfly_down_99_percent_in_three(cfg, tmp_path):
    # issue 11: ε_p RMS −99 % after 3 iterations, noise on; the phase lead (LEAD_S) is what reaches
    # it at the body notches (without it: 0.371 µm, −98.7 %)
    res = compensate(str(SAMPLES / "butterfly.nc"), cfg, method="model-silc", iters=3, out_dir=tmp_path)
    r = [it.metrics.eps_p_rms_um for it in res.iterations]
    assert r[3] <= 0.01 * r[0]                         # measured 0.237 µm of 29.66, −99.2 %
    assert r[3] < r[2] < r[1]                          # 0.370, 0.262, 0.237 µm
    assert res.iterations[3].metrics.eps_p_max_um <= 0.05 * res.iterations[0].metrics.eps_p_max_um


def test_the_model_based_law_takes_the_saddle_down_99_percent_in_three_on_an_ideal_chain(tmp_path):
    # what keeps the saddle from −99 % with bc5 is its measurement chain, not the law: with ideal
    # encoders, no noise and 6-decimal programs it reaches it (docs "Noise"; bc5's encoder counts
    # alone leave −98.5 %, its noise −96.9 %)
    sets = ["sim.noise.enabled=false", "decimals=6", "ilc.reduce_tol_um=0.005"]
    sets += [f"axes.{a}.encoder_res_mm=0" for a in "XYZ"]
    sets += [f"axes.{a}.encoder_counts_rev=1073741824" for a in "BC"]
    res = compensate(SADDLE, load_config(None, sets), method="model-silc", iters=3, out_dir=tmp_path)
    r = [it.metrics.eps_p_rms_um for it in res.iterations]
    assert r[3] <= 0.01 * r[0]                         # measured 0.0207 µm of 4.07, −99.5 %
    assert r[3] < r[2] < r[1]                          # 0.048, 0.027, 0.021


def test_the_model_based_law_removes_the_butterfly_start_up_peak(cfg, tmp_path):
    # [L] Table II's 6-iteration sILC row after two runs (0.896 µm, 1.285e-5 rad), and the ε_p peak
    # of the B cradle's break-away (45.95 µm uncompensated; 6.7 µm while the tip's update was
    # filtered along s alone) down by 90 %: the update's time-domain band reaches it
    res = compensate(BUTTERFLY, cfg, method="model-silc", iters=3, out_dir=tmp_path)
    m = [it.metrics for it in res.iterations]
    assert m[2].eps_p_rms_um <= 0.896                  # measured 0.262 µm
    assert m[2].eps_o_rms_rad <= 1.285e-5              # measured 4.52e-6 rad
    assert m[2].eps_p_max_um <= 0.10 * m[0].eps_p_max_um     # measured −95.8 %
    assert m[3].eps_p_max_um <= 0.10 * m[0].eps_p_max_um     # measured −96.3 %


def test_the_model_based_law_on_the_boat_with_noise(tmp_path):
    # issue 11: the same law on xyzbc-trt.yaml with boat-xyzbc.ngc (15 contours, TCP, a 50 mm tool),
    # ε_p RMS −90 % after 2 iterations, with bc5's noise levels switched on (xyzbc-trt has none).
    # On the reference issue 11 had: one spline through every point (feed.corners=spline). With the
    # controller's corners (issue 21) the boat's passes stop and blend at their ends, and this law
    # reaches −63 % and is refused at iteration 2 (a 0.055 rad tool-axis correction): not yet met
    sets = ["feed.corners=spline", "sim.noise.enabled=true", "sim.noise.std_mm=2e-5", "sim.noise.std_rad=5e-7",
            "sim.noise.force_std=2", "sim.noise.torque_std=0.3", "sim.noise.bandwidth_hz=50"]
    cfg = load_config(CONFIGS / "xyzbc-trt.yaml", sets)
    res = compensate(str(wild("boat-xyzbc.ngc")), cfg, method="model-silc", iters=2, out_dir=tmp_path)
    r = [it.metrics.eps_p_rms_um for it in res.iterations]
    assert r[2] <= 0.10 * r[0]                         # measured 0.217 µm of 3.227, −93.3 %
    assert r[2] < r[1] < r[0]                          # 0.278 µm after one run
    assert len(res.outputs) == 3                       # programs 1, 2 and the unrun 3


def test_the_model_based_law_on_the_boat_with_controller_corners(tmp_path):
    # issue 21: the boat on the controller's corners (its passes blend and stop at their ends, its
    # 0.007 mm moves between passes are corners): a learned program carries each blended corner as
    # the corner moved with its lines (the controller re-blends it), so the blends' own shape is not
    # corrected: measured 2.492, 1.453, 1.302 µm (−48 %; −93 % on the one spline above). Every run
    # better than the one before, and nothing refused
    sets = ["sim.noise.enabled=true", "sim.noise.std_mm=2e-5", "sim.noise.std_rad=5e-7",
            "sim.noise.force_std=2", "sim.noise.torque_std=0.3", "sim.noise.bandwidth_hz=50"]
    cfg = load_config(CONFIGS / "xyzbc-trt.yaml", sets)
    res = compensate(str(wild("boat-xyzbc.ngc")), cfg, method="model-silc", iters=2, out_dir=tmp_path)
    r = [it.metrics.eps_p_rms_um for it in res.iterations]
    assert len(r) == 3
    assert len(res.outputs) == 3
    assert r[2] < r[1] < r[0]
    assert r[2] <= 0.6 * r[0]


def test_the_model_law_gain_is_the_running_mean_then_holds():
    from cnc_ilc.ilc.laws.model import GAIN_WINDOW, gain

    # the running mean's 1/(K+1) for the first GAIN_WINDOW runs, then 1/GAIN_WINDOW for good
    assert GAIN_WINDOW == 3
    assert [gain(0.5, k) for k in range(6)] == [1.0, 0.5, 1 / 3, 1 / 3, 1 / 3, 1 / 3]
    assert gain(0.5, 99) == 1 / 3
    assert gain(0.25, 0) == 0.5
    assert gain(0.25, 7) == 0.5 / 3
    assert gain(2.0, 1) == 0.5


@pytest.mark.parametrize("method", ["silc", "tracking", "tracking-g94", "model-silc"])
def test_twenty_noisy_iterations_stay_bounded(cfg, tmp_path, method):
    # bc5's noise on, no divergence guard; silc and the tracking laws with the time-domain Q-filter
    # at 2 min(Kv)/2π (without it silc creeps up on the butterfly and tracking reaches the clamp)
    sets = [] if method == "model-silc" else ["ilc.q_filter_cutoff_hz=15.9"]
    c = load_config(None, [*sets, "ilc.divergence=continue"])
    res = compensate(SADDLE, c, method=method, iters=20, out_dir=tmp_path)
    r = [it.metrics.eps_p_rms_um for it in res.iterations]
    assert len(r) == 21
    assert r[-1] <= 1.5 * min(r)      # measured 1.175 silc, 1.026 tracking, 1.068 g94, 1.077 model-silc
    if method == "model-silc":        # the gain window: 1.277 while γ_K fell as 1/(K+1)
        assert r[-1] <= 1.15 * min(r)
    assert min(r) < 0.05 * r[0]


@pytest.mark.parametrize("method", ["silc", "tracking", "tracking-g94", "model-silc"])
def test_twenty_noisy_iterations_on_the_butterfly_stay_bounded_with_halve(tmp_path, method):
    # bc5's own settings (no time-domain Q-filter) with the guard halving α
    c = load_config(None, ["ilc.divergence=halve"])
    res = compensate(BUTTERFLY, c, method=method, iters=20, out_dir=tmp_path)
    r = [it.metrics.eps_p_rms_um for it in res.iterations]
    assert len(r) == 21
    assert r[-1] <= 1.5 * min(r)      # measured 1.01 silc, 1.005 tracking, 1.06 g94, 1.091 model-silc
    if method == "model-silc":        # with the gain window it never needs the guard (1.125 before)
        assert all(it.alpha == 0.5 for it in res.iterations)
    # it learns: tracking-g94, the law that loses its time base, to −78.3 % (6.51 µm; −86.7 %, 3.94 µm,
    # before issue 20's planner, which no longer lets the words' rounding lower the jerk limit and so
    # re-times a G94 program differently), the others below −97 %
    assert min(r) < (0.25 if method == "tracking-g94" else 0.05) * r[0]


def test_on_a_linear_plant_one_run_of_the_model_based_law_reaches_the_floor(tmp_path):
    # friction, periodic disturbances and linear-scale quantisation off: the loop is linear (up to
    # its current limit, not reached), the model exact, and one run takes the error to the floor of
    # the programs' resolution (4 decimals: 0.1 µm steps)
    base = load_config(None)
    sets = []
    for a in base.axes:
        sets += [f"axes.{a.name}.lugre.fc=0", f"axes.{a.name}.lugre.fs=0", f"axes.{a.name}.lugre.sigma0=0",
                 f"axes.{a.name}.lugre.sigma1=0", f"axes.{a.name}.disturbance.terms=[]"]
        if not a.rotary:
            sets.append(f"axes.{a.name}.encoder_res_mm=0")
    cfg = load_config(None, [*sets, "sim.noise.enabled=false"])
    res = compensate(SADDLE, cfg, method="model-silc", iters=1, out_dir=tmp_path)
    m0, m1 = (it.metrics for it in res.iterations)
    assert m0.saturated_samples == 0
    assert m1.eps_p_rms_um < 0.1                               # measured 0.078 µm (−98.1 %)
    assert m1.eps_p_max_um < 0.05 * m0.eps_p_max_um            # measured −96.3 %
    assert m1.eps_o_rms_rad < 0.02 * m0.eps_o_rms_rad          # measured −99.1 %


def test_learn_knows_the_iteration_of_a_renamed_program(cfg, tmp_path):
    # the model law's gain depends on K: a compensated program says its iteration in its header,
    # whatever it has been renamed to on the way to the machine
    from cnc_ilc.ilc.compensate import _iteration_of

    res = compensate(SADDLE, cfg, method="silc", iters=1, out_dir=tmp_path)
    moved = tmp_path / "for-the-machine.nc"
    moved.write_text(Path(res.outputs[1]).read_text())
    assert _iteration_of(res.outputs[1]) == 2
    assert _iteration_of(moved) == 2
    assert _iteration_of(SADDLE) == 0
    plain = tmp_path / "part.iter5.nc"
    plain.write_text(Path(SADDLE).read_text())
    assert _iteration_of(plain) == 5
    out = CliRunner().invoke(main, ["learn", "--help"])
    assert "--iteration" in out.stdout


@pytest.mark.slow
def test_the_model_law_at_f3000_stays_near_its_best_over_twenty_runs(tmp_path):
    # issue 20: Table III's butterfly at F3000 with the model law and no guard. Before, its programs'
    # own rounding slowed their plans by 2–5 % (the jerk limit, see feed.DERIV3_WINDOW_MM) and it rose
    # to 3.9 × its best; measured now: best 0.210 µm at run 9, last 0.221 (1.05 ×), at most 1.11 × after
    # the best
    from cnc_ilc.experiments.samples import sample_program

    c = load_config(None, ["ilc.divergence=continue"])
    src = tmp_path / "butterfly3000.nc"
    src.write_text(sample_program("butterfly", c, 3000.0))
    res = compensate(str(src), c, method="model-silc", iters=20, out_dir=tmp_path / "o")
    r = [it.metrics.eps_p_rms_um for it in res.iterations]
    assert len(r) == 21
    best = min(r[1:])
    assert max(r[r.index(best):]) <= 1.5 * best
    assert r[-1] <= 1.5 * best


def _written_and_unrounded_corrections(cfg):
    """Saddle, sILC from one run: the largest tool-tip correction (µm) of program 1's knots before
    rounding and as written (read back from its text), and the program's text."""
    from cnc_ilc.gcode.reader import parse_text
    from cnc_ilc.ilc.compensate import next_program
    from cnc_ilc.machine.kinematics import Machine, program_to_pose
    from cnc_ilc.reference.feed import build_reference
    from cnc_ilc.run.simulate import run_program

    machine = Machine(cfg.kinematics)
    prog = read_program(SADDLE, cfg.kinematics.axes)
    ref = build_reference(prog, cfg, machine)
    run = run_program(prog, cfg, machine, original=ref, ref=ref)
    nxt = next_program("silc", prog, ref, ref, run, cfg, machine, cfg.ilc.alpha, 0)
    written = parse_text(nxt.text, "saddle.iter1.nc", cfg.kinematics.axes, prog.coords, compact_blocks=True,
                         home=cfg.home)
    before = after = 0.0
    for i, t in nxt.texts.items():
        P0, _, _ = program_to_pose(prog, machine, np.asarray(t.q))
        P1, _, _ = program_to_pose(written, machine, written.contour_knot_data(i)[0][-len(t.q):])
        before = max(before, 1e3 * np.linalg.norm(P0 - t.target_tip, axis=1).max())
        after = max(after, 1e3 * np.linalg.norm(P1 - t.target_tip, axis=1).max())
    return before, after, nxt, written, machine


def test_the_total_clamp_holds_for_the_words_as_written(tmp_path):
    """ilc.total_clamp_um bounds the correction as written, the words' rounding included (issue 20 §2).

    At 2 decimals a count is 10 µm of a linear word and 0.01° of a rotary one (the saddle is written
    in machine axes, so B and C swing the tip by up to 0.005° × their lever arm), far more than
    sILC's first step on the saddle (about 3 µm). The two maxima are measured, not recorded, and the
    clamp is put half-way between them: the check before rounding passes it, the words as written do
    not, and nothing is written.
    """
    from cnc_ilc.errors import LimitError
    from cnc_ilc.ilc.learned import check_written_corrections

    cfg = load_config(None, ["decimals=2", "sim.noise.enabled=false"])
    before, after, nxt, written, machine = _written_and_unrounded_corrections(cfg)
    assert after > before + 1.0, (before, after)         # rounding to 10 µm counts adds over 1 µm
    clamp = round(0.5 * (before + after), 3)
    tight = load_config(None, ["decimals=2", "sim.noise.enabled=false", f"ilc.total_clamp_um={clamp}"])
    with pytest.raises(LimitError, match=r"as written \(its words rounded to 2 decimals\)") as err:
        check_written_corrections(written, nxt.texts, tight, machine)
    line = int(re.match(r"saddle\.iter1\.nc:(\d+): ", str(err.value)).group(1))
    assert re.match(r"(G1 )?X", nxt.text.splitlines()[line - 1])       # a motion line of program 1
    assert err.value.excess == pytest.approx(after - clamp, abs=1e-6)
    roomy = load_config(None, ["decimals=2", "sim.noise.enabled=false", f"ilc.total_clamp_um={after * 1.01:.4f}"])
    check_written_corrections(written, nxt.texts, roomy, machine)      # within it: no refusal

    # through compensate: refused in one line, exit 2, program 1 not written
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["compensate", SADDLE, "--iters", "1", "--out-dir", str(out), "--quiet",
                                    "--set", "decimals=2", "--set", "sim.noise.enabled=false",
                                    "--set", f"ilc.total_clamp_um={clamp}"])
    assert res.exit_code == 2, res.output
    assert "\n" not in res.stderr.strip()
    assert "as written" in res.stderr
    assert f"ilc.total_clamp_um = {clamp:g} µm" in res.stderr
    assert not (out / "saddle.iter1.nc").exists()


def test_written_corrections_at_four_decimals_stay_within_the_unrounded_ones_and_half_a_count():
    """At the default 4 decimals, a knot as written is within half a count per word of the knot
    before rounding: 0.05 µm for each of X Y Z and 0.5e-4° for B and C, which swing the tip by that
    angle times their lever arm (under 150 mm on the saddle's bc5)."""
    cfg = load_config(None, ["sim.noise.enabled=false"])
    before, after, *_ = _written_and_unrounded_corrections(cfg)
    bound = np.sqrt(3) * 0.05 + 2 * np.deg2rad(0.5e-4) * 150.0 * 1e3
    assert after <= before + bound, (before, after, bound)


def test_knots_near_the_clamp_are_pulled_in_so_that_their_words_stay_within_it():
    """Seeded knots whose corrections lie between 0.5 and 1 µm of a 1 µm clamp: those within the
    words' rounding bound of the clamp are pulled in along their correction to the clamp less that
    bound, the others are untouched; then the words rounded to 4 decimals (as the writer rounds
    them, in mm and degrees) leave every knot within the clamp."""
    from cnc_ilc.ilc.learned import _pulled_in, rounding_bound
    from cnc_ilc.machine.kinematics import Machine, pose_to_program, program_to_pose
    from cnc_ilc.reference.feed import build_reference
    from cnc_ilc.units import DEG, is_rotary

    cfg = load_config(None, ["ilc.total_clamp_um=1"])
    machine = Machine(cfg.kinematics)
    prog = read_program(SADDLE, cfg.kinematics.axes)
    ref = build_reference(prog, cfg, machine).contours[0]
    rng = np.random.default_rng(20)
    k = np.sort(rng.choice(len(ref.P), 400, replace=False))
    tP, tO = ref.P[k], ref.O[k]
    d = rng.normal(size=(len(k), 3))
    P = tP + d / np.linalg.norm(d, axis=1)[:, None] * rng.uniform(0.5e-3, 1.0e-3, len(k))[:, None]
    q = machine.ik(P, tO, q_prev=ref.knots_q[0])
    q2 = _pulled_in(prog, machine, q, P, tO, tP, tO, cfg)
    bp, _ = rounding_bound(prog, machine, pose_to_program(prog, machine, q), cfg.kinematics.axes, cfg.decimals)
    before = np.linalg.norm(P - tP, axis=1)
    P2, _, _ = program_to_pose(prog, machine, pose_to_program(prog, machine, q2))
    after = np.linalg.norm(P2 - tP, axis=1)
    near = before > 1e-3 - bp
    assert 0 < near.sum() < len(k)                        # both kinds are in the sample
    assert np.array_equal(q2[~near], q[~near])            # the others bit for bit
    assert np.all(after[near] <= 1e-3 - bp[near] + 1e-9)
    along = np.einsum("ij,ij->i", P2[near] - tP[near], P[near] - tP[near]) / (after[near] * before[near])
    assert np.all(along > 1 - 1e-6)                       # along the correction, not across it

    def as_written(qq):                                   # the words as the writer rounds them
        w = pose_to_program(prog, machine, qq)
        for j, a in enumerate(cfg.kinematics.axes):
            sc = DEG if is_rotary(a) else 1.0
            w[:, j] = np.array([float(f"{v / sc:.4f}") for v in w[:, j]]) * sc
        return np.linalg.norm(program_to_pose(prog, machine, w)[0] - tP, axis=1)
    assert as_written(q).max() > 1e-3                     # unpulled, some words round past the clamp
    assert as_written(q2).max() <= 1e-3


def test_the_originals_references_are_built_once_for_the_whole_loop(cfg, tmp_path, monkeypatch):
    # each contour of the original is built in the first pass and read back in the others, bit for
    # bit; the store's directory goes with the loop
    import tempfile

    import cnc_ilc.reference.store as store
    from cnc_ilc.gcode.jobs import job_of
    from cnc_ilc.machine.kinematics import Machine

    built = []
    real = store.contour_reference
    monkeypatch.setattr(store, "contour_reference", lambda job, *a: built.append(job.k) or real(job, *a))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))          # where the store's directory goes
    prog = saddle_contours(tmp_path / "three.nc", 3)
    res = compensate(str(prog), cfg, iters=2, out_dir=tmp_path / "out")
    assert len(res.iterations) == 3
    assert sorted(built) == [0, 1, 2]                                 # once each, for three passes
    assert not list(tmp_path.glob("cncilc-refs-*"))                   # removed with the loop

    machine = Machine(cfg.kinematics)
    original = read_program(str(prog), cfg.kinematics.axes, home=cfg.home)
    refs = store.ReferenceStore(tmp_path / "refs")
    (tmp_path / "refs").mkdir()
    first = refs.get(job_of(original, 1), cfg, machine)
    again = refs.get(job_of(original, 1), cfg, machine)
    assert built[3:] == [1]
    fresh = real(job_of(original, 1), 1, cfg, machine)
    for name in ("t", "s", "P", "O", "q", "knots_q"):
        assert np.array_equal(getattr(again, name), getattr(fresh, name))
        assert np.array_equal(getattr(first, name), getattr(fresh, name))
    refs.close()
    assert not (tmp_path / "refs").exists()
