"""Config loading and validation: every bad key is named with what is allowed."""

from __future__ import annotations

import math

import pytest
import yaml

from cnc_ilc.config import default_config_text, load_config, parse_config
from cnc_ilc.errors import ConfigError

from .conftest import CONFIGS


def _mutate(path, value):
    data = yaml.safe_load(default_config_text())
    node = data
    for k in path[:-1]:
        node = node[k]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return yaml.safe_dump(data)


def test_default_is_bc5_of_li(cfg):
    # [L] §IV.A: Kv = 150, 199, 107 (X, Y, Z) and 75, 50 (B, C) 1/s; 500 Hz servo
    assert [a.kv for a in cfg.axes] == [150, 199, 107, 75, 50]
    assert cfg.feed.servo_period == pytest.approx(0.002)
    assert cfg.kinematics.axes == ("X", "Y", "Z", "B", "C")
    assert cfg.axis("B").travel == pytest.approx((-110 * math.pi / 180, 110 * math.pi / 180))
    assert cfg.ilc.alpha == 0.5
    assert cfg.ilc.iters == 7


def test_configs_dir_matches_embedded():
    assert (CONFIGS / "bc5.yaml").read_text() == default_config_text()
    for p in CONFIGS.glob("*.yaml"):
        load_config(p)   # every shipped config validates


def test_frozen(cfg):
    with pytest.raises(AttributeError):
        cfg.axes[0].kv = 1.0


@pytest.mark.parametrize(("path", "value", "needle"), [
    (("axes", "X", "kv_1_s"), -3, "axes.X.kv_1_s: -3 is out of range; allowed (0, 2000]"),
    (("axes", "X", "kvv"), 3, "axes.X.kvv: unknown key; allowed keys here:"),
    (("axes", "Y", "vmax_mm_s"), "fast", "axes.Y.vmax_mm_s: expected a number"),
    (("axes", "B", "travel_deg"), [10, -10], "axes.B.travel_deg"),
    (("kinematics", "type"), "xyzab", "kinematics.type: 'xyzab' is not allowed; one of bc_trt"),
    (("ilc", "alpha"), 5, "ilc.alpha: 5 is out of range; allowed (0, 2]"),
    (("ilc", "iters"), 2.5, "ilc.iters: expected an integer"),
    (("sim", "substep_s"), 0.0003, "sim.substep_s: 0.0003 must divide"),
    (("bogus",), 1, "bogus: unknown key"),
    (("axes", "Z", "inertia"), KeyError, "axes.Z.inertia: missing"),
])
def test_bad_keys_are_named(path, value, needle):
    with pytest.raises(ConfigError) as ei:
        parse_config(_mutate(path, value), "t.yaml")
    assert needle in str(ei.value)


def test_malformed_yaml():
    with pytest.raises(ConfigError, match="not valid YAML"):
        parse_config("a: [1, 2\n", "t.yaml")


def test_sha256_tracks_text(cfg):
    other = parse_config(default_config_text() + "\n# comment\n", "x")
    assert other.sha256 != cfg.sha256
    assert parse_config(default_config_text(), "y").sha256 == cfg.sha256


def test_yaml_1_2_numbers_are_numbers():
    # YAML 1.1 (PyYAML) reads 1e5 as a string; cncilc reads it as the number it is, in files and --set
    from cnc_ilc.config import default_config_text, parse_config

    text = default_config_text().replace("sigma0: 1.0e+5", "sigma0: 1e5")
    assert "sigma0: 1e5" in text
    assert parse_config(text, "t.yaml").axes[0].lugre.sigma0 == 100000.0
    assert load_config(None, ["axes.X.lugre.sigma0=2E-3"]).axes[0].lugre.sigma0 == 0.002


def test_a_key_nothing_reads_is_refused_by_name():
    with pytest.raises(ConfigError, match=r"feed\.default_feed_mm_min: no longer read"):
        load_config(None, ["feed.default_feed_mm_min=1000"])


def test_the_configs_directory_holds_files_not_links():
    # a copied configs/ must keep working: bc5.yaml is a copy of the embedded file (the test above
    # keeps the two equal), not a link into the package
    for p in CONFIGS.glob("*.yaml"):
        assert not p.is_symlink(), p


@pytest.mark.parametrize("name", [None, "bc5.yaml", "micromill.yaml", "xyzbc-trt.yaml", "xyzac-trt.yaml"])
@pytest.mark.parametrize("sets", [(), ("sim.noise.enabled=true", "ilc.alpha=0.3")])
def test_the_effective_config_is_a_config_of_the_same_machine(name, sets):
    # every key read, defaults filled in: parsed again it gives the same Config, field for field
    import dataclasses

    from cnc_ilc.config import effective_config

    path = None if name is None else CONFIGS / name
    text = effective_config(path, sets)
    cfg, again = load_config(path, sets), parse_config(text, "effective")
    strip = {"source": "", "sha256": "", "overrides": ()}
    assert dataclasses.replace(again, **strip) == dataclasses.replace(cfg, **strip)
    shown = yaml.safe_load(text)
    assert shown["ilc"]["floor_stop"] is cfg.ilc.floor_stop           # a default the file leaves out
    assert shown["feed"]["servo_period_s"] == cfg.feed.servo_period
    assert text.startswith(f"# effective config of {cfg.source}")


def test_config_show_prints_defaults_and_overrides(runner):
    from cnc_ilc.cli import main

    from .conftest import ok

    res = ok(runner.invoke(main, ["config", "show", "--set", "ilc.alpha=0.3"]))
    shown = yaml.safe_load(res.stdout)
    assert shown["ilc"]["alpha"] == 0.3
    assert shown["ilc"]["start"] == "auto"                              # not in bc5.yaml: its default
    bad = runner.invoke(main, ["config", "show", "--set", "ilc.alphaa=0.3"])
    assert bad.exit_code == 2
    assert bad.stderr.count("\n") == 1
    assert "ilc.alphaa: unknown key" in bad.stderr


def test_a_controller_without_gains_in_the_config_says_where_they_are():
    with pytest.raises(ConfigError) as ei:
        load_config(None, ["controller.type=pid"])
    msg = str(ei.value)
    assert msg.startswith("controller.pid.X.kp: missing")
    assert "has no controller.pid section" in msg
    assert "configs/micromill.yaml" in msg
    assert "\n" not in msg
