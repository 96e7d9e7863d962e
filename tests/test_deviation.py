"""How far the reference leaves the programmed path (issue 21): ``inspect``'s
``reference_deviation_mm`` / ``_deg``, against independent measures."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cnc_ilc.cli import main
from cnc_ilc.config import load_config
from cnc_ilc.errors import ConfigError
from cnc_ilc.gcode import read_program
from cnc_ilc.machine.kinematics import Machine
from cnc_ilc.reference.feed import build_reference
from cnc_ilc.run.report import path_deviation, programmed_path

from .conftest import CONFIGS, SAMPLES
from .conftest import ok as _ok

SQUARE = "G21 G90 G94\nG0 X0 Y0 Z0\nG1 X10 Y0 F1000\nX10 Y10\nX0 Y10\nX0 Y0\nM2\n"


def _brute(c, coords, machine):
    """The largest distance (mm) of any sample from any chord of the programmed path: all pairs."""
    K, _ = programmed_path(c, coords, machine)
    a, d = K[:-1], np.diff(K, axis=0)
    rel = c.P[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("nmj,mj->nm", rel, d) / np.einsum("mj,mj->m", d, d), 0, 1)
    dist = np.linalg.norm(rel - t[..., None] * d[None], axis=2)
    return float(dist.min(axis=1).max())


# the square's corners, stops and blends, and smooth curves: tests/test_corners.py


@pytest.mark.parametrize(("name", "config"), [("square", "micromill.yaml"), ("saddle", None),
                                              ("butterfly", None)])
def test_the_windowed_deviation_is_the_all_pairs_one(tmp_path, name, config):
    """The search within a few segments of each sample's span finds what an all-pairs search finds."""
    cfg = load_config(CONFIGS / config if config else None)
    machine = Machine(cfg.kinematics)
    path = tmp_path / "square.nc" if name == "square" else SAMPLES / f"{name}.nc"
    if name == "square":
        path.write_text(SQUARE)
    prog = read_program(path, cfg.kinematics.axes)
    c = build_reference(prog, cfg, machine).contours[0]
    got = path_deviation(c, prog.coords, machine)
    assert got.mm == pytest.approx(_brute(c, prog.coords, machine), rel=1e-12, abs=1e-12)


def _vectorised(c, coords, machine, m=8, reach=3):
    """The numpy loop the compiled search replaced: one pass over every sample per chord offset."""
    from cnc_ilc.rows import row_angle

    K, KO = programmed_path(c, coords, machine, m)
    span = c.spline.block_of(c.s)
    best, best_o = np.full(len(c.P), np.inf), np.zeros(len(c.P))
    On = c.O / np.linalg.norm(c.O, axis=1)[:, None]
    for off in range(-reach * m, (reach + 1) * m):
        b = np.clip(span * m + off, 0, len(K) - 2)
        a, d = K[b], K[b + 1] - K[b]
        t = np.clip(np.einsum("ij,ij->i", c.P - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300), 0, 1)
        dist = np.linalg.norm(c.P - (a + t[:, None] * d), axis=1)
        closer = dist < best
        best = np.where(closer, dist, best)
        if KO is not None:
            o = KO[b] * (1 - t[:, None]) + KO[b + 1] * t[:, None]
            o /= np.linalg.norm(o, axis=1)[:, None]
            best_o = np.where(closer, row_angle(o, On), best_o)
    return best, best_o


@pytest.mark.parametrize(("name", "coords"), [("saddle", None), ("butterfly", None), ("butterfly", "tcp")])
def test_the_compiled_deviation_search_gives_the_vectorised_ones_figures(name, coords):
    """``inspect``'s deviation search, compiled (it was 56 numpy passes over every sample: 16 x
    slower on long programs), gives the figures of the loop it replaced, sample for sample and
    bit for bit (its dot products summed as numpy's einsum sums three terms)."""
    from cnc_ilc.run.report import DEVIATION_REACH, DEVIATION_SUB, _deviation

    cfg = load_config(None)
    machine = Machine(cfg.kinematics)
    prog = read_program(SAMPLES / f"{name}.nc", cfg.kinematics.axes, coords=coords or "axis")
    c = build_reference(prog, cfg, machine).contours[0]
    best, best_o = _vectorised(c, prog.coords, machine, DEVIATION_SUB, DEVIATION_REACH)
    K, KO = programmed_path(c, prog.coords, machine, DEVIATION_SUB)
    On = c.O / np.linalg.norm(c.O, axis=1)[:, None]
    got, got_o = _deviation(c.P, On, K, KO, True, c.spline.block_of(c.s).astype(np.int64), DEVIATION_SUB,
                            DEVIATION_REACH)
    np.testing.assert_array_equal(got, best)
    np.testing.assert_array_equal(got_o, best_o)
    dev = path_deviation(c, prog.coords, machine)
    assert (dev.mm, dev.rad, dev.sample) == (best.max(), best_o.max(), int(np.argmax(best)))


def test_a_straight_line_of_points_deviates_by_nothing(tmp_path):
    p = tmp_path / "line.nc"
    p.write_text("G21 G90 G94\nG0 X0 Y0 Z0\nG1 X3 Y1 F600\nX6 Y2\nX9 Y3\nX12 Y4\nM2\n")
    cfg = load_config(CONFIGS / "micromill.yaml")
    machine = Machine(cfg.kinematics)
    prog = read_program(p, cfg.kinematics.axes)
    c = build_reference(prog, cfg, machine).contours[0]
    assert path_deviation(c, prog.coords, machine).mm < 1e-9


def test_the_saddle_stays_within_the_tolerance_and_a_tighter_one_warns(runner):
    """The saddle's dense points: the spline stays within 0.01 mm of the programmed path (its chords'
    sag, about 1 µm); the tolerance is live: below that deviation it warns."""
    d = json.loads(_ok(runner.invoke(main, ["inspect", str(SAMPLES / "saddle.nc"), "--json"])).stdout)
    assert 0 < d["reference_deviation_mm"] <= 0.01
    assert not [w for w in d["warnings"] if "leaves the programmed path" in w]
    tight = d["reference_deviation_mm"] / 2
    d2 = json.loads(_ok(runner.invoke(main, ["inspect", str(SAMPLES / "saddle.nc"), "--json", "--set",
                                             f"feed.path_tolerance_mm={tight}"])).stdout)
    assert [w for w in d2["warnings"] if "leaves the programmed path" in w]


@pytest.mark.parametrize("value", ["0", "-0.01", "11"])
def test_path_tolerance_out_of_range_names_the_key(value):
    with pytest.raises(ConfigError, match=r"feed\.path_tolerance_mm: .*\(0, 10\]"):
        load_config(None, [f"feed.path_tolerance_mm={value}"])


def test_the_travel_warning_names_the_extreme_the_axis_table_shows_and_its_line(runner, tmp_path):
    """Issue 21: a program to X80 on a 50 mm travel warned "reaches 50.0011 mm" (the first sample past
    the limit) while the table said 80.0000; the warning now gives the extreme and its block."""
    p = tmp_path / "x80.nc"
    p.write_text("G21 G90 G94\nG0 X0 Y0 Z0\nG1 X20 F1000\nX80\nM2\n")
    d = json.loads(_ok(runner.invoke(main, ["inspect", str(p), "-c", str(CONFIGS / "micromill.yaml"),
                                            "--json"])).stdout)
    w = [x for x in d["warnings"] if x.startswith("contour at line 3: axis X leaves its travel")]
    assert len(w) == 1
    assert f"reaches {d['axis_max']['X']:.4f} mm at line 4)" in w[0]
    assert d["axis_max"]["X"] == pytest.approx(80.0, abs=1e-9)
