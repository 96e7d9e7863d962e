"""Runaway programs and modal-group conflicts: refused before simulating, bounded in inspect."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cnc_ilc.cli import main
from cnc_ilc.config import load_config
from cnc_ilc.gcode import read_program
from cnc_ilc.machine.kinematics import Machine
from cnc_ilc.machine.limits import runaway_contours, travel_violations

from .conftest import SAMPLES
from .conftest import ok as _ok


def _mutated(tmp_path, insert_after: int, text: str, name="m.nc"):
    lines = (SAMPLES / "saddle.nc").read_text().splitlines()
    g1 = [i for i, ln in enumerate(lines) if ln.startswith(("G1", "X"))]
    k = g1[insert_after]
    p = tmp_path / name
    p.write_text("\n".join([*lines[:k + 1], text, *lines[k + 1:]]) + "\n")
    return p, k + 2          # the 1-based line of the inserted text


def test_g91_left_on_mid_program_is_refused_by_run_and_compensate(runner, tmp_path):
    p, line = _mutated(tmp_path, 100, "G91")
    for cmd in (["run", str(p), "--quiet"], ["compensate", str(p), "--quiet", "--out-dir", str(tmp_path / "o")]):
        res = runner.invoke(main, cmd)
        assert res.exit_code == 2, res.stderr
        assert res.stderr.startswith(f"cncilc: error: {p}:")
        assert "beyond its travel" in res.stderr
        assert "nothing was simulated" in res.stderr
        assert res.stderr.count("\n") == 1
        blk = int(res.stderr[len(f"cncilc: error: {p}:"):].split(":")[0])
        assert blk > line                              # a block after the G91 is the first to leave
    assert not (tmp_path / "o").exists() or not list((tmp_path / "o").iterdir())


def test_inspect_warns_on_the_runaway_program_and_does_not_sample_it(runner, tmp_path):
    p, _ = _mutated(tmp_path, 100, "G91")
    cfg = load_config(None)
    prog = read_program(p, cfg.kinematics.axes)
    assert runaway_contours(prog, cfg, Machine(cfg.kinematics)) == {0}
    d = json.loads(_ok(runner.invoke(main, ["inspect", str(p), "--json"])).stdout)
    text = " ".join(d["warnings"])
    assert "beyond its travel" in text
    assert "runs away beyond the travel; not sampled" in text
    assert d["cycle_time_s"] > 1000                   # hundreds of metres at F1000, estimated
    first = travel_violations(prog, cfg, Machine(cfg.kinematics))[0]
    assert d["warnings"][0].startswith(f"{p}:{first.line_no}: axis {first.axis} to ")


def test_a_kilometre_move_is_a_warning_in_inspect_and_a_refusal_in_run(runner, tmp_path):
    lines = (SAMPLES / "saddle.nc").read_text().splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.startswith("X")) + 50
    lines[k] = "X3491242"
    p = tmp_path / "km.nc"
    p.write_text("\n".join(lines) + "\n")
    d = json.loads(_ok(runner.invoke(main, ["inspect", str(p), "--json"])).stdout)
    assert any(w.startswith(f"{p}:{k + 1}: axis X to 3491242.0000 mm") for w in d["warnings"])
    res = runner.invoke(main, ["run", str(p), "--quiet"])
    assert res.exit_code == 2
    assert res.stderr == (f"cncilc: error: {p}:{k + 1}: axis X to 3491242.0000 mm, beyond its travel "
                          f"[-300, 300] mm; nothing was simulated\n")


def test_a_short_excursion_is_still_sampled_by_inspect(runner, tmp_path):
    """Only runaway contours go unsampled: a small one beyond the travel keeps every warning."""
    p = tmp_path / "w.nc"
    p.write_text("G21 G90 G94\nG0 X280 Y0 Z0 B-5 C30\nG1 X290 B-1 F600\nX300 B0.001\nX310 B5\nM30\n")
    d = json.loads(_ok(runner.invoke(main, ["inspect", str(p), "--json"])).stdout)
    text = " ".join(d["warnings"])
    assert "singularity" in text
    assert "leaves its travel" in text
    assert "not sampled" not in text


@pytest.mark.parametrize(("line", "codes"), [
    ("G90 G91 X1", "G90 and G91"), ("G0 G1 X1", "G0 and G1"), ("G93 G94 G1 X1 F100", "G93 and G94"),
    ("G20 G21", "G20 and G21"), ("G54 G55", "G54 and G55"), ("M3 M5", "M3 and M5"),
    ("G17 G18", "G17 and G18"),
])
def test_two_codes_of_one_modal_group_are_refused(runner, tmp_path, line, codes):
    p = tmp_path / "g.nc"
    p.write_text(f"G21 G90 G94\nG1 X1 F100\n{line}\nM30\n")
    res = runner.invoke(main, ["inspect", str(p)])
    assert res.exit_code == 2
    assert res.stderr.startswith(f"cncilc: error: {p}:3: {codes} are both in the ")
    assert "modal group" in res.stderr


def test_codes_of_different_groups_on_one_line_are_fine(runner, tmp_path):
    p = tmp_path / "g.nc"
    p.write_text("G21 G90 G94 G17 G54 G1 X1 F100 M3 S1000\nM30\n")
    _ok(runner.invoke(main, ["inspect", str(p)]))


def test_warnings_are_named_by_kind(tmp_path):
    # a warning is its text (printed, and listed by --json) with a kind from one table
    import pickle

    from cnc_ilc.config import load_config
    from cnc_ilc.gcode import read_program
    from cnc_ilc.notices import KINDS, Notice
    from cnc_ilc.run.report import inspect_program

    from .conftest import SAMPLES

    lines = (SAMPLES / "saddle.nc").read_text().splitlines()
    k = [i for i, ln in enumerate(lines) if ln.startswith(("G1", "X"))][100]
    p = tmp_path / "runaway.nc"
    p.write_text("\n".join([*lines[:k + 1], "G91", *lines[k + 1:]]) + "\n")
    cfg = load_config(None)
    rep = inspect_program(read_program(p, cfg.kinematics.axes), cfg)
    kinds = {w.kind for w in rep.warnings}
    assert {"travel", "runaway"} <= kinds <= set(KINDS)
    assert all(isinstance(w, Notice) and isinstance(w, str) for w in rep.warnings)
    w = rep.warnings[0]
    assert pickle.loads(pickle.dumps(w)).kind == w.kind          # crosses to workers and back
    with pytest.raises(ValueError, match="unknown warning kind"):
        Notice("oops", "text")


def _saddle_in_inches(tmp_path):
    """The saddle sample as a G20 program (X Y Z to 5 decimals of an inch): its X reaches
    70.65988 mm, and a learned knot there is written as X2.7819 (70.66026 mm) at 4 decimals."""
    import re

    out = []
    for ln in (SAMPLES / "saddle.nc").read_text().splitlines():
        if not ln.startswith("("):
            ln = re.sub(r"([XYZF])(-?\d+\.?\d*)", lambda m: f"{m.group(1)}{float(m.group(2)) / 25.4:.5f}",
                        ln.replace("G21", "G20"))
        out.append(ln)
    p = tmp_path / "saddle_in.nc"
    p.write_text("\n".join(out) + "\n")
    return p


def _max_x_word_mm(path) -> float:
    cfg = load_config(None)
    return max(b.target[0] for b in read_program(path, cfg.kinematics.axes).blocks if b.motion == "feed")


def test_a_program_whose_rounded_words_leave_the_travel_is_not_written(runner, tmp_path, monkeypatch):
    # the laws check their programs before rounding; in inches at 4 decimals a count is 2.54 µm, so a
    # word can be written up to 1.27 µm beyond the knot it rounds. The travel is set from the words
    # themselves (0.5 µm inside program 1's largest X as written), with the laws' own check (before
    # rounding) off, so that only the check as written can refuse: the outcome does not hang on
    # which way one knot rounds (issue 20; the test once pinned the knot X2.7819)
    import cnc_ilc.ilc.learned as ilc

    p = _saddle_in_inches(tmp_path)
    wide = tmp_path / "wide"
    _ok(runner.invoke(main, ["compensate", str(p), "--iters", "1", "--quiet", "--out-dir", str(wide)]))
    w1 = _max_x_word_mm(wide / "saddle_in.iter1.nc")
    w12 = max(w1, _max_x_word_mm(wide / "saddle_in.iter2.nc"))
    monkeypatch.setattr(ilc, "_check_travel", lambda *a, **k: None)
    t = w1 - 0.0005
    travel = ["--set", f"axes.X.travel_mm=[-300, {t:.6f}]"]
    out = tmp_path / "o"
    res = runner.invoke(main, ["compensate", str(p), "--iters", "2", "--quiet", "--out-dir", str(out), *travel])
    assert res.exit_code == 2
    err = res.stderr.strip()
    assert err.startswith(f"cncilc: error: {out / 'saddle_in.iter1.nc'}:")
    assert f"beyond its travel [-300, {t:g}] mm as written (its words rounded to 4 decimals); nothing written" in err
    assert "\n" not in err
    assert not out.exists() or not list(out.iterdir())            # no program, no temporary file
    # learn refuses it the same way (a log of the original's own run stands for the machine's)
    log = tmp_path / "run.csv"
    _ok(runner.invoke(main, ["run", str(p), "--quiet", "--trace", str(log), *travel]))
    nxt = tmp_path / "next.nc"
    res = runner.invoke(main, ["learn", str(p), "--current", str(p), "--log", str(log), "-o", str(nxt), *travel])
    assert res.exit_code == 2
    assert "as written (its words rounded to 4 decimals); nothing written" in res.stderr
    assert not nxt.exists()
    # with the laws' check back and the travel more than half a count beyond every word, the same
    # programs are written, and stay inside it
    monkeypatch.undo()
    t = w12 + 0.0013
    res = _ok(runner.invoke(main, ["compensate", str(p), "--iters", "1", "--quiet", "--out-dir", str(out),
                                   "--set", f"axes.X.travel_mm=[-300, {t:.6f}]"]))
    written = sorted(out.iterdir())
    assert [w.name for w in written] == ["saddle_in.iter1.nc", "saddle_in.iter2.nc"]
    def body(f):                                  # the blocks, without the header (which names the travel)
        return [ln for ln in f.read_text().splitlines() if not ln.startswith("(")]

    assert all(body(w) == body(wide / w.name) for w in written)
    assert max(_max_x_word_mm(w) for w in written) <= t


def test_a_check_that_raises_leaves_nothing_behind(tmp_path):
    from cnc_ilc.io import write_lines_atomic

    seen = []

    def refuse(tmp):
        seen.append(Path(tmp).read_text())
        raise ValueError("no")

    with pytest.raises(ValueError, match="no"):
        write_lines_atomic(tmp_path / "a.nc", ["G1 X1", "M30"], check=refuse)
    assert seen == ["G1 X1\nM30\n"]              # the check read the whole file
    assert list(tmp_path.iterdir()) == []
    write_lines_atomic(tmp_path / "a.nc", ["G1 X1"], check=lambda tmp: None)
    assert (tmp_path / "a.nc").read_text() == "G1 X1\n"
