"""Shared fixtures: the default config, its machine, and paths to test data."""

from __future__ import annotations

from pathlib import Path

import pytest

from cnc_ilc.config import load_config
from cnc_ilc.machine import Machine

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
