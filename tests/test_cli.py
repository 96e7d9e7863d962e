"""The command line through click's CliRunner: exit codes, clean stdout, one-line errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.integrate import quad

from cnc_ilc.cli import main

from .conftest import CONFIGS, SAMPLES, wild
from .conftest import ok as _ok


@pytest.mark.parametrize(("name", "feed"), [("saddle", 1000), ("butterfly", 1500)])
def test_sample_regenerates_committed_file(runner, name, feed):
    res = _ok(runner.invoke(main, ["sample", name, "--feed", str(feed)]))
    assert res.stdout == (SAMPLES / f"{name}.nc").read_text()


def test_inspect_saddle_length_is_analytic(runner):
    res = _ok(runner.invoke(main, ["inspect", str(SAMPLES / "saddle.nc"), "--json"]))
    d = json.loads(res.stdout)
    # seed-notes §7: x = 40 cos θ, y = 40 sin θ, z = 10 cos 2θ → |r'| = sqrt(40² + (20 sin 2θ)²)
    L, _ = quad(lambda t: np.sqrt(1600 + (20 * np.sin(2 * t)) ** 2), 0, 2 * np.pi,
                epsabs=1e-12, epsrel=1e-12)
    assert abs(d["tip_path_length_mm"] - L) / L < 1e-3
    for key in ("motion_blocks", "rapid_blocks", "contours", "tip_path_length_mm",
                "cycle_time_s", "axis_min", "axis_max", "warnings"):
        assert key in d
    assert d["contours"] == 1
    assert d["rapid_blocks"] == 1
    assert set(d["axis_min"]) == {"X", "Y", "Z", "B", "C"}
    assert d["axis_max"]["C"] == pytest.approx(360.0, abs=1e-3)   # C turns once
    assert d["axis_min"]["B"] == pytest.approx(np.degrees(np.arctan(0.5)), abs=1e-3)
    assert d["warnings"] == []
    assert 16.0 < d["cycle_time_s"] < 17.5    # 266 mm at 1000 mm/min, plus the S-curves


def test_inspect_boat_tcp(runner):
    boat = wild("boat-xyzbc.ngc")
    res = _ok(runner.invoke(main, ["inspect", str(boat), "-c", str(CONFIGS / "xyzbc-trt.yaml"),
                                   "--coords", "tcp", "--json"]))
    d = json.loads(res.stdout)
    assert d["coords"] == "tcp"
    assert d["contours"] == 15
    assert d["motion_blocks"] == 1720
    assert d["tip_path_length_mm"] > 1000


def test_inspect_on_workers_is_byte_identical(runner):
    # inspect reduces each contour to a summary on -j workers: the same report as one process
    boat = wild("boat-xyzbc.ngc")
    args = ["inspect", str(boat), "-c", str(CONFIGS / "xyzbc-trt.yaml"), "--coords", "tcp", "--json"]
    one = _ok(runner.invoke(main, [*args, "-j", "1"])).stdout
    two = _ok(runner.invoke(main, [*args, "-j", "2"])).stdout
    assert one == two
    assert json.loads(one)["peak_velocity"]["C"] > 0


@pytest.mark.parametrize(("line", "needle"), [
    ("G2 X1 Y1 I1 J0", "radius to end of arc differs from radius to start"),
    ("G19 G5.2 X1", "G05.2 NURBS is only defined in the G17 plane"),
    ("G82 X1 Y1 Z-1 R1 P1", "G82 canned cycle is not supported"),
    ("O200 call", "O-word subroutines are not supported"),
    ("#5=1.0", "'#' parameters are not supported"),
    ("G1 A3", "axis word A is not supported"),
])
def test_refusal_exit_code_2_one_line(runner, tmp_path, line, needle):
    p = tmp_path / "bad.nc"
    p.write_text(f"G21 G90 G94\nG0 X0 Y0 Z0 B10 C0\nG1 X1 F100\n{line}\nM30\n")
    res = runner.invoke(main, ["inspect", str(p), "--json"])
    assert res.exit_code == 2
    assert res.stdout == ""
    err = res.stderr.strip()
    assert "\n" not in err
    assert "Traceback" not in err
    assert f"{p}:4: " in err
    assert needle in err


def test_bad_config_exit_2(runner, tmp_path):
    cfgp = tmp_path / "m.yaml"
    cfgp.write_text((CONFIGS / "bc5.yaml").read_text().replace("kv_1_s: 150", "kv_1_s: 9000"))
    res = runner.invoke(main, ["inspect", str(SAMPLES / "saddle.nc"), "-c", str(cfgp)])
    assert res.exit_code == 2
    assert "axes.X.kv_1_s: 9000 is out of range; allowed (0, 2000]" in res.stderr
    assert "Traceback" not in res.stderr


@pytest.mark.parametrize("model_opt", [["--model-set", "axes.X.inertia=650"],
                                       ["--model-config", str(CONFIGS / "bc5.yaml")]])
@pytest.mark.parametrize("cmd", ["compensate", "learn"])
def test_model_options_refused_for_a_law_without_a_model(runner, tmp_path, cmd, model_opt):
    # a learning model given to a law that simulates none would be ignored without a word
    saddle = str(SAMPLES / "saddle.nc")
    out = tmp_path / "out"
    args = (["compensate", saddle, "--iters", "1", "--out-dir", str(out), "--quiet"] if cmd == "compensate"
            else ["learn", saddle, "--current", saddle, "--log", saddle, "-o", str(out / "next.nc")])
    res = runner.invoke(main, [*args, "--method", "silc", *model_opt])
    assert res.exit_code == 2
    err = res.stderr.strip()
    assert "\n" not in err
    assert "Traceback" not in err
    assert "method silc uses no model of the machine; only model-silc does" in err
    assert not out.exists()                     # nothing run, nothing written


@pytest.mark.parametrize("cmd", ["sample", "inspect", "run", "compensate", "learn"])
def test_help_has_example(runner, cmd):
    res = _ok(runner.invoke(main, [cmd, "--help"]))
    assert "Example" in res.stdout


def test_inspect_warns_about_travel_and_singularity(runner, tmp_path):
    # a contour that tilts B through 0 (C free there) and leaves X's travel
    p = tmp_path / "w.nc"
    p.write_text("G21 G90 G94\nG0 X280 Y0 Z0 B-5 C30\nG1 X290 B-1 F600\nX300 B0.001\nX310 B5\nM30\n")
    d = json.loads(_ok(runner.invoke(main, ["inspect", str(p), "--json"])).stdout)
    text = " ".join(d["warnings"])
    assert "axis X leaves its travel [-300, 300] mm" in text
    assert "of the B = 0 singularity near line" in text


def test_programs_without_motion(runner, tmp_path):
    rapid = tmp_path / "rapid.nc"
    rapid.write_text("G21 G90\nG0 X1 Y2 Z3\nM30\n")
    res = runner.invoke(main, ["run", str(rapid)])
    assert res.exit_code == 2
    assert res.stderr.strip() == f"cncilc: error: {rapid}: no feed move (G01) moves the tool tip: " \
                                 "nothing to simulate"
    d = json.loads(_ok(runner.invoke(main, ["inspect", str(rapid), "--json"])).stdout)
    assert d["contours"] == 0
    assert d["tip_path_length_mm"] == 0.0
    # a zero-length contour is skipped with a warning, the rest still runs
    mixed = tmp_path / "mixed.nc"
    mixed.write_text("G21 G90\nG0 X1 Y2 Z3 B10 C0\nG1 X1 F600\nG0 Z10\nG1 X3\nX4\nM30\n")
    d = json.loads(_ok(runner.invoke(main, ["run", str(mixed), "--json"])).stdout)
    assert any("line 3" in w and "skipped" in w for w in d["warnings"])
    assert d["samples"] > 0


def test_outputs_follow_the_umask(runner, tmp_path):
    # programs, traces and plots get 0666 less the umask (0644 under 022), as any program's output
    import os

    old = os.umask(0o022)
    try:
        out = tmp_path / "c"
        assert runner.invoke(main, ["compensate", str(SAMPLES / "saddle.nc"), "--iters", "0", "--out-dir",
                                    str(out), "--quiet", "--plot", str(tmp_path / "c.png")]).exit_code == 0
        assert runner.invoke(main, ["run", str(SAMPLES / "saddle.nc"), "--quiet", "--trace",
                                    str(tmp_path / "t.csv")]).exit_code == 0
        for p in (out / "saddle.iter1.nc", tmp_path / "c.png", tmp_path / "t.csv"):
            assert p.stat().st_mode & 0o777 == 0o644, p
        os.umask(0o077)
        assert runner.invoke(main, ["run", str(SAMPLES / "saddle.nc"), "--quiet", "--trace",
                                    str(tmp_path / "u.csv")]).exit_code == 0
        assert (tmp_path / "u.csv").stat().st_mode & 0o777 == 0o600
    finally:
        os.umask(old)


@pytest.mark.parametrize(("name", "moves", "ok"), [
    ("one move", ["G1 F1000 X20"], True),
    ("two moves that reverse", ["G1 F1000 Z2", "G1 Z0"], True),      # a stop at the reversal
    ("a move that reverses in X", ["G1 F1000 X20", "X10"], True),
    ("zero-length moves", ["G1 F1000 X10", "G1 X20", "G1 X20"], True),
    ("a move back to its start", ["G1 F1000 X20", "Y10", "X10", "Y0"], True)])
def test_no_contour_shape_ends_in_a_traceback(runner, tmp_path, name, moves, ok):
    # issue 21's item of no traceback on any contour shape: exit 0, or one line and exit 2
    p = tmp_path / "shape.nc"
    p.write_text("\n".join(["G21 G90 G94", "G0 X10 Y0 Z0", *moves, "M2"]) + "\n")
    for cmd in (["run", str(p), "--quiet"], ["inspect", str(p)]):
        res = runner.invoke(main, [*cmd, "-c", str(CONFIGS / "micromill.yaml")])
        assert res.exit_code in ((0,) if ok else (2,)), (name, cmd[0], res.stdout, res.stderr, res.exception)
        assert "Traceback" not in res.stderr
        if not ok:
            err = res.stderr.strip()
            assert "\n" not in err
            assert err.startswith(f"cncilc: error: {p}:")
            assert "turns back on itself" in err


def test_a_reversal_on_the_one_spline_is_a_one_line_refusal(runner, tmp_path):
    # feed.corners=spline (the spline through every point) cannot follow a reversal: one line, exit 2
    p = tmp_path / "shape.nc"
    p.write_text("G21 G90 G94\nG0 X10 Y0 Z0\nG1 F1000 Z2\nG1 Z0\nM2\n")
    res = runner.invoke(main, ["inspect", str(p), "-c", str(CONFIGS / "micromill.yaml"),
                               "--set", "feed.corners=spline"])
    assert res.exit_code == 2
    err = res.stderr.strip()
    assert "\n" not in err
    assert err.startswith(f"cncilc: error: {p}:")
    assert "turns back on itself" in err


def test_user_errors_cross_a_process_pool_intact():
    import pickle

    from cnc_ilc.errors import GcodeError, LimitError

    g = pickle.loads(pickle.dumps(GcodeError("a.nc", 3, "bad")))
    assert (str(g), g.path, g.line_no, g.message) == ("a.nc:3: bad", "a.nc", 3, "bad")
    lim = pickle.loads(pickle.dumps(LimitError("beyond", 2.5)))
    assert (str(lim), lim.excess) == ("beyond", 2.5)


@pytest.mark.parametrize("args", [
    ["run", "{missing}"],
    ["compensate", "{missing}", "--iters", "1"],
    ["inspect", "{dir}"],
    ["learn", "{saddle}", "--current", "{saddle}", "--log", "{missing}", "-o", "{out}"],
    ["identify", "ripple", "{missing}", "--axis", "X"],
    ["linuxcnc", "run", "{saddle}", "--ini", "{missing}", "-o", "{out}"],
    ["config", "from-ini", "{missing}", "-o", "{out}"],
])
def test_a_missing_input_file_is_one_line(runner, tmp_path, args):
    # the one line of every user error, not click's usage block
    subs = {"missing": str(tmp_path / "nothere.nc"), "dir": str(tmp_path), "saddle": str(SAMPLES / "saddle.nc"),
            "out": str(tmp_path / "out.nc")}
    res = runner.invoke(main, [a.format(**subs) for a in args])
    assert res.exit_code == 2
    assert res.stdout == ""
    err = res.stderr
    assert err.count("\n") == 1
    assert err.startswith("cncilc: error: ")
    assert ("no such file" in err) or ("is a directory" in err)
    assert "Usage:" not in err
    assert not (tmp_path / "out.nc").exists()


def test_run_names_every_file_it_writes(runner, tmp_path):
    trace, plot = tmp_path / "s.csv", tmp_path / "s.png"
    res = runner.invoke(main, ["run", str(SAMPLES / "saddle.nc"), "--trace", str(trace), "--plot", str(plot),
                               "--quiet", "--json"])
    assert res.exit_code == 0, res.stderr
    json.loads(res.stdout)                       # --json: the run's object alone, the paths are the caller's
    assert res.stderr == ""
    text = runner.invoke(main, ["run", str(SAMPLES / "saddle.nc"), "--trace", str(trace), "--plot", str(plot),
                                "--quiet", "--overwrite"])
    assert text.stdout.rstrip().endswith(f"wrote {trace} (trace)\nwrote {plot} (plot)")
    assert trace.stat().st_size > 0
    assert plot.stat().st_size > 0


def test_an_output_that_exists_is_refused_without_overwrite(runner, tmp_path):
    out = tmp_path / "s.nc"
    out.write_text("keep me\n")
    res = runner.invoke(main, ["sample", "saddle", "-o", str(out)])
    assert res.exit_code == 2
    assert res.stderr == f"cncilc: error: {out}: exists; give --overwrite to replace it\n"
    assert out.read_text() == "keep me\n"                       # nothing lost
    ok = runner.invoke(main, ["sample", "saddle", "-o", str(out), "--overwrite"])
    assert ok.exit_code == 0, ok.stderr
    assert out.read_text().startswith("%")


def test_compensate_refuses_an_out_dir_holding_another_programs_iterations(runner, tmp_path):
    # before: the butterfly's iterations were replaced by the saddle's without a word
    d = tmp_path / "out"
    d.mkdir()
    other = d / "saddle.iter1.nc"
    other.write_text("% another saddle's program\n%\n")
    args = ["compensate", str(SAMPLES / "saddle.nc"), "--iters", "1", "--out-dir", str(d), "--quiet"]
    res = runner.invoke(main, args)
    assert res.exit_code == 2
    assert res.stderr == f"cncilc: error: {other}: exists; give --overwrite to replace it\n"
    assert sorted(p.name for p in d.iterdir()) == ["saddle.iter1.nc"]
    assert other.read_text() == "% another saddle's program\n%\n"
    ok = runner.invoke(main, [*args, "--overwrite"])
    assert ok.exit_code == 0, ok.stderr
    assert sorted(p.name for p in d.iterdir()) == ["saddle.iter1.nc", "saddle.iter2.nc"]


def test_every_output_option_follows_the_overwrite_policy():
    # one policy: every file option that is not an input is an OutputFile, on a command with --overwrite
    import click

    from cnc_ilc.cli.options import Command, InputFile, OutputFile

    def commands(cmd):
        if isinstance(cmd, click.Group):
            for sub in cmd.commands.values():
                yield from commands(sub)
        else:
            yield cmd

    exempt = {("sweep", "output"),          # RESULTS.csv is resumed, not replaced (documented)
              ("learn", "old_trace")}       # the former name of --log, refused with a message
    for cmd in commands(main):
        for p in cmd.params:
            if not isinstance(p.type, click.Path) or isinstance(p.type, InputFile) or p.name == "config":
                continue
            if (cmd.name, p.name) in exempt or not p.type.file_okay:
                continue
            assert isinstance(p.type, OutputFile), (cmd.name, p.name)
            assert isinstance(cmd, Command), cmd.name              # which checks them before it runs
            assert "overwrite" in {o.lstrip("-") for q in cmd.params for o in q.opts}, cmd.name
