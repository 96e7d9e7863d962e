"""Shared fixtures: the default config, its machine, and paths to test data."""

from __future__ import annotations

from pathlib import Path

import pytest

from cnc_ilc.config import load_config
from cnc_ilc.machine.kinematics import Machine

ROOT = Path(__file__).resolve().parents[1]
WILD = ROOT.parent / "shared" / "gcode-wild"
SAMPLES = ROOT / "gcode_samples"
CONFIGS = ROOT / "configs"


@pytest.fixture
def runner():
    """click's CliRunner, stdout and stderr apart."""
    from click.testing import CliRunner

    return CliRunner()


def ok(res):
    """A CliRunner result that must have exited 0 (shows its output otherwise)."""
    assert res.exit_code == 0, (res.stdout, res.stderr, res.exception)
    return res


@pytest.fixture(scope="session")
def cfg():
    return load_config(None)


@pytest.fixture(scope="session")
def quiet(cfg):
    """The default config with ``sim.noise`` off: for tests of deterministic physics."""
    return cfg.noise_free()


@pytest.fixture(scope="session")
def machine(cfg):
    return Machine(cfg.kinematics)


def wild(name: str) -> Path:
    p = WILD / name
    if not p.exists():
        pytest.skip(f"{p} not present (the shared/ test data sits beside the checkout)")
    return p


def saddle_contours(path: Path, n: int) -> Path:
    """The saddle sample with its contour (and the rapid to it) repeated n times: n contours."""
    lines = (SAMPLES / "saddle.nc").read_text().splitlines()
    i0 = next(i for i, ln in enumerate(lines) if ln.startswith("G0 "))
    i1 = next(i for i, ln in enumerate(lines) if ln.startswith("M5"))
    path.write_text("\n".join(lines[:i0] + lines[i0:i1] * n + lines[i1:]) + "\n")
    return path


# --------------------------------------------------------------------------- perturbation
# Issue 20's machine-independence proof: with ``--perturb-mm A`` every coordinate the reader
# takes from an axis word moves by a uniform amount in [-A, A] (mm; the same number in degrees on
# a rotary axis). The amount is a seeded hash of the word's value and axis, not a draw from a
# stream, so the same text read twice is perturbed the same way (tests that compare two readings
# byte for byte still compare like with like).
_MASK = (1 << 64) - 1


def _splitmix64(x: int) -> int:
    x = (x + 0x9E3779B97F4A7C15) & _MASK
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & _MASK
    return x ^ (x >> 31)


def perturbation(value: float, axis: int, seed: int) -> float:
    """A uniform number in [-1, 1), a function of (value, axis, seed) alone."""
    import struct

    bits = struct.unpack("<Q", struct.pack("<d", float(value)))[0]
    h = _splitmix64(bits ^ _splitmix64(axis + 1) ^ _splitmix64(seed + 0x51ED))
    return (h >> 11) / float(1 << 52) - 1.0


def pytest_addoption(parser):
    parser.addoption("--perturb-mm", type=float, default=0.0,
                     help="perturb every axis word the reader takes by a seeded uniform amount in "
                          "[-A, A] mm (issue 20's machine-independence check)")
    parser.addoption("--perturb-seed", type=int, default=1, help="seed of --perturb-mm")


def pytest_report_header(config):
    a = config.getoption("--perturb-mm")
    return f"cncilc: axis words perturbed by up to {a:g} mm (seed {config.getoption('--perturb-seed')})" if a else None


@pytest.fixture(autouse=True, scope="session")
def _perturbed_reader(request):
    amp = request.config.getoption("--perturb-mm")
    if not amp:
        yield
        return
    from cnc_ilc.gcode import reader

    seed = request.config.getoption("--perturb-seed")
    plain = reader._axis_target

    def perturbed(st, ln, ctx):
        new = list(plain(st, ln, ctx))
        for letter in ln.words.axes:
            i = ctx.axes.index(letter)
            unit = reader.DEG if reader.is_rotary(letter) else 1.0      # rad per degree, or mm per mm
            new[i] += amp * unit * perturbation(new[i], i, seed)
        return tuple(new)

    # lines of axis words alone are read in batches that never call _axis_target (the same blocks as
    # the line-by-line reading, tests/test_fast_io.py): perturbed, every line is read line by line
    batched = reader.plain_state
    reader._axis_target = perturbed
    reader.plain_state = lambda st: False
    yield
    reader._axis_target = plain
    reader.plain_state = batched


def three_axis_config(directory: Path) -> Path:
    """bc5's X, Y, Z as a three-axis (trivkins) machine, noise off: ``directory``/xyz3.yaml."""
    import yaml

    from cnc_ilc.config import default_config_text, parse_config

    raw = yaml.safe_load(default_config_text())
    raw["name"] = "xyz3 (bc5's linear axes)"
    raw["kinematics"] = {"type": "xyz"}
    raw["axes"] = {a: raw["axes"][a] for a in "XYZ"}
    raw["sim"]["noise"]["enabled"] = False
    raw["trace"]["columns"] = {a: f"{a}_act_mm" for a in "XYZ"}
    p = directory / "xyz3.yaml"
    p.write_text(yaml.safe_dump(raw, sort_keys=False))
    parse_config(p.read_text(), str(p))
    return p


def require_linuxcnc(why: str | None, what: str) -> None:
    """Skip the test when ``why`` (a reason LinuxCNC cannot run) is set; under CI=true, where the
    LinuxCNC tests must run (make test installs it), fail instead."""
    import os

    if why:
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI=true and {what} cannot run: {why} (make test installs it as root)")
        pytest.skip(f"needs {what}: {why}")
