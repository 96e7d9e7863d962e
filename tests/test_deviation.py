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
