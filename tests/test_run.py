"""cncilc run end to end: calibration windows, the trace check, JSON, plot, progress."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from click.testing import CliRunner

from cnc_ilc.cli import main

from .conftest import CONFIGS, SAMPLES, saddle_contours


@pytest.fixture(scope="module")
def runner():
    return CliRunner()


def _run_json(runner, *args):
    res = runner.invoke(main, ["run", *args, "--json"])
    assert res.exit_code == 0, (res.stdout, res.stderr)
    assert res.stderr == ""              # no progress bar when stderr is not a terminal
    return json.loads(res.stdout)


def test_calibration_windows(runner):
    # within a factor 2 of the initial rows of [L] Tables I and II
    s = _run_json(runner, str(SAMPLES / "saddle.nc"))
    b = _run_json(runner, str(SAMPLES / "butterfly.nc"))
    assert 4.3 <= s["eps_p_max_um"] <= 17.3
    assert 1.6e-4 <= s["eps_o_max_rad"] <= 6.6e-4
    assert 25 <= b["eps_p_max_um"] <= 99
    for d in (s, b):
        for key in ("eps_p_max_um", "eps_p_rms_um", "eps_o_max_rad", "eps_o_rms_rad",
                    "tracking_max", "cycle_time_s", "samples", "config_sha256"):
            assert key in d
        assert set(d["tracking_max"]) == {"X", "Y", "Z", "B", "C"}
        assert d["eps_p_rms_um"] <= d["eps_p_max_um"]


def _seg_dist(p, A, B):
    u = B - A
    L2 = np.einsum("ij,ij->i", u, u)
    t = np.clip(np.einsum("ij,ij->i", p - A, u) / np.where(L2 > 0, L2, 1), 0, 1)
    return np.linalg.norm(A + t[:, None] * u - p, axis=1)


@pytest.mark.parametrize("name", ["saddle", "butterfly"])
def test_trace_eps_is_the_local_polyline_distance(runner, tmp_path, name):
    tr = tmp_path / f"{name}.csv"
    png = tmp_path / f"{name}.png"
    res = runner.invoke(main, ["run", str(SAMPLES / f"{name}.nc"), "--trace", str(tr),
                               "--plot", str(png), "--quiet"])
    assert res.exit_code == 0, res.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with tr.open() as fh:
        header = next(csv.reader(fh))
    for col in ("t_s", "s_mm", "xd_mm", "yd_mm", "zd_mm", "oxd", "oyd", "ozd", "xa_mm", "ya_mm",
                "za_mm", "oxa", "oya", "oza", "X_ref_mm", "Y_ref_mm", "Z_ref_mm", "B_ref_deg",
                "C_ref_deg", "X_act_mm", "Y_act_mm", "Z_act_mm", "B_act_deg", "C_act_deg",
                "eps_p_um", "eps_o_rad"):
        assert col in header
    data = np.loadtxt(tr, delimiter=",", skiprows=1)
    col = {c: data[:, i] for i, c in enumerate(header)}
    Pd = np.column_stack([col["xd_mm"], col["yd_mm"], col["zd_mm"]])
    Pa = np.column_stack([col["xa_mm"], col["ya_mm"], col["za_mm"]])
    sa = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(Pa, axis=0), axis=1))])
    exact = np.empty(len(Pd))
    for k in range(len(Pd)):
        lo = np.searchsorted(sa, sa[k] - 2.0)
        hi = np.searchsorted(sa, sa[k] + 2.0, side="right")
        idx = np.arange(max(lo - 1, 0), min(hi, len(Pa) - 1))
        exact[k] = _seg_dist(Pd[k], Pa[idx], Pa[idx + 1]).min() * 1e3
    got = col["eps_p_um"]
    assert np.all(np.abs(got - exact) <= np.maximum(0.01 * exact, 1e-3))
    # and the trace's own time base is the servo period
    np.testing.assert_allclose(np.diff(col["t_s"]), 0.002, atol=1e-9)


def test_run_is_deterministic(runner, tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    for p in (a, b):
        assert runner.invoke(main, ["run", str(SAMPLES / "saddle.nc"), "--trace", str(p),
                                    "--quiet"]).exit_code == 0
    assert a.read_bytes() == b.read_bytes()


def test_run_refuses_to_overwrite_its_input(runner, tmp_path):
    prog = tmp_path / "p.nc"
    prog.write_text((SAMPLES / "saddle.nc").read_text())
    res = runner.invoke(main, ["run", str(prog), "--trace", str(prog), "--quiet"])
    assert res.exit_code == 2
    assert "refusing to overwrite an input file" in res.stderr
    assert prog.read_text() == (SAMPLES / "saddle.nc").read_text()


def test_feed_override_scales_cycle_time(runner):
    a = _run_json(runner, str(SAMPLES / "saddle.nc"))
    b = _run_json(runner, str(SAMPLES / "saddle.nc"), "--feed-override", "50")
    assert b["cycle_time_s"] == pytest.approx(2 * a["cycle_time_s"], rel=0.02)


def test_run_log_measures_a_logged_run(runner, tmp_path):
    # the errors of a logged run equal those cncilc computed when it simulated that run (to the
    # trace's 12 significant digits: the noisy positions are not on the encoder's grid; noise off, they
    # are, and the figures agree to 1e-9)
    for sets, rel in (([], 1e-8), (["--set", "sim.noise.enabled=false"], 1e-9)):
        trace = tmp_path / f"t{len(sets)}.csv"
        sim = _run_json(runner, str(SAMPLES / "butterfly.nc"), *sets, "--trace", str(trace), "--quiet")
        got = _run_json(runner, str(SAMPLES / "butterfly.nc"), *sets, "--log", str(trace))
        for key in ("eps_p_max_um", "eps_p_rms_um", "eps_o_max_rad", "eps_o_rms_rad", "samples"):
            assert got[key] == pytest.approx(sim[key], rel=rel, abs=1e-12)
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,X_act_mm\n0,1\n0.002,1\n0.004,1\n0.006,1\n")
    res = runner.invoke(main, ["run", str(SAMPLES / "butterfly.nc"), "--log", str(bad)])
    assert res.exit_code == 2
    assert "missing column(s) Y_act_mm" in res.stderr


def test_jobs_give_byte_identical_runs(tmp_path):
    """-j 2 against -j 1 on a three-contour program: the same trace and metrics, bit for bit."""
    p = saddle_contours(tmp_path / "three.nc", 3)
    out = {}
    for j in (1, 2):
        tr = tmp_path / f"t{j}.csv"
        res = CliRunner().invoke(main, ["run", str(p), "--quiet", "-j", str(j), "--trace", str(tr), "--json"])
        assert res.exit_code == 0, res.stderr
        out[j] = (tr.read_bytes(), res.stdout)
    assert out[1] == out[2]
    assert out[1][0].count(b"\n2,") > 1000                         # the third contour is there


def test_streamed_run_equals_the_in_memory_run(tmp_path):
    """stream_program keeps one contour at a time, and gives run_program's metrics and trace exactly."""
    from cnc_ilc.config import load_config
    from cnc_ilc.gcode import read_program
    from cnc_ilc.run.simulate import run_program
    from cnc_ilc.run.stream import stream_program

    p = saddle_contours(tmp_path / "two.nc", 2)
    cfg = load_config(None)
    prog = read_program(p, cfg.kinematics.axes)
    a = run_program(prog, cfg)
    b = stream_program(prog, cfg, trace=tmp_path / "b.csv")
    assert b.contours == []
    assert len(b.stats) == 2
    assert a.metrics == b.metrics
    assert a.warnings == b.warnings
    assert a.to_csv() == (tmp_path / "b.csv").read_text()


def test_traces_hold_the_machines_joints_with_the_tool_length(tmp_path):
    """With a tools table, the trace's joint columns are the machine's (tool length added to Z), and a
    log in those joints measures to the same errors."""
    import numpy as np

    runner = CliRunner()
    p = tmp_path / "g43.nc"
    p.write_text("G21 G90 G94\nT1 M6\nG43 H1\nG0 X0 Y0 Z0\nG1 X10 Y5 F600\nX20 Y0\nG0 Z5\nM30\n")
    cfg = str(CONFIGS / "micromill.yaml")
    out = {}
    for name, sets in (("none", []), ("tool", ["--set", "tools.1.length_mm=10"])):
        tr = tmp_path / f"{name}.csv"
        res = runner.invoke(main, ["run", str(p), "-c", cfg, *sets, "--trace", str(tr), "--quiet", "--json"])
        assert res.exit_code == 0, res.stderr
        out[name] = (np.genfromtxt(tr, delimiter=",", names=True), json.loads(res.stdout))
        logged = json.loads(runner.invoke(main, ["run", str(p), "-c", cfg, *sets, "--log", str(tr), "--json"]).stdout)
        assert logged["eps_p_rms_um"] == pytest.approx(out[name][1]["eps_p_rms_um"], rel=1e-9)
    a, b = out["none"][0], out["tool"][0]
    np.testing.assert_allclose(b["Z_act_mm"] - a["Z_act_mm"], 10.0, atol=1e-9)
    np.testing.assert_allclose(b["X_act_mm"], a["X_act_mm"], atol=0)
    res = runner.invoke(main, ["run", str(p), "-c", cfg, "--set", "tools.2.length_mm=10", "--quiet"])
    assert res.exit_code == 2
    assert "tool 1 (G43 H1), which the config's tools table does not list" in res.stderr


def test_metrics_are_a_named_type_and_the_json_keys():
    from cnc_ilc.config import load_config
    from cnc_ilc.contour.measure import Metrics
    from cnc_ilc.gcode import read_program
    from cnc_ilc.run.simulate import run_program

    cfg = load_config(None)
    m = run_program(read_program(SAMPLES / "saddle.nc", cfg.kinematics.axes), cfg).metrics
    assert isinstance(m, Metrics)
    assert m.eps_p_max_um == m["eps_p_max_um"] > 0
    assert "frame_cost_max" not in m                      # only for a moving-frame controller
    assert list(m)[:4] == ["eps_p_max_um", "eps_p_rms_um", "eps_o_max_rad", "eps_o_rms_rad"]
    with pytest.raises(KeyError):
        m["eps_p_max"]
    with pytest.raises(AttributeError):
        m.eps_p_max_um = 0.0                               # frozen: a run's figures do not change


def test_a_program_measured_against_an_original_of_other_contours_is_refused(tmp_path):
    p = saddle_contours(tmp_path / "two.nc", 2)
    res = CliRunner().invoke(main, ["run", str(p), "--original", str(SAMPLES / "saddle.nc"), "--quiet"])
    assert res.exit_code == 2
    assert "has 2 contour(s), its original" in res.stderr
    assert "pair one to one" in res.stderr


def test_the_progress_of_a_one_contour_run_moves_with_its_servo_samples(quiet):
    # a one-contour program's bar went from 0 % to 100 % at its end; it now moves every
    # simulation chunk, and adds up to the samples simulated
    from cnc_ilc.gcode.programs import read
    from cnc_ilc.run.stream import stream_program

    prog = read(SAMPLES / "saddle.nc", quiet)
    calls = []
    res = stream_program(prog, quiet, progress=calls.append, jobs=2)
    samples = res.stats[0].n
    assert len(calls) >= 4                                     # 2000-period chunks of 8108 samples
    assert samples <= sum(calls) <= samples + quiet.sim.settle_max / quiet.feed.servo_period
