"""Loading a config: the YAML text (a file, or the embedded ``bc5.yaml``), ``--set`` overrides
applied to it, and every section validated once into a :class:`~.model.Config`."""

from __future__ import annotations

import dataclasses
import hashlib
from importlib import resources
from pathlib import Path

import yaml

from ..errors import ConfigError
from .controller import ControllerCfg
from .feed import parse_feed
from .gcode import INTERPRETERS, GcodeCfg
from .identify import parse_identify
from .ilc import parse_ilc
from .machine import (
    parse_axis,
    parse_home,
    parse_kinematics,
    parse_tools,
)
from .model import Config
from .schema import Section, yaml_load
from .sim import parse_sim
from .trace import parse_trace


def parse_config(text: str, source: str, record: dict | None = None, spec: dict | None = None) -> Config:
    """Validate YAML text into a :class:`Config`.

    ``record``: a dict that receives the effective config, every key read with the value it takes
    (given or default), in the YAML's units; ``spec``: one that receives every key's kind, range,
    default and meaning, by path (:class:`~.schema.Section`).

    Raises
    ------
    ConfigError
        Naming the key path, the value and what is allowed.
    """
    try:
        data = yaml_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{source}:{where} is not valid YAML ({getattr(exc, 'problem', exc)})") from None
    root = Section(data, "", record, spec)
    name = root.text("name", "machine", doc="the machine's name, shown in reports")
    km = root.sub("kinematics", doc="the kinematic chain")
    kin = parse_kinematics(km)
    axs = root.sub("axes", doc="one section per axis of the chain, by name")
    axes = []
    for ax in kin.axes:
        axes.append(parse_axis(ax, axs.sub(ax, doc="one axis: travel, limits, servo model")))
    axs.done()
    home = parse_home(root.sub("home", doc="where G28/G30 go, per axis, program coordinates"), axes)
    tools = parse_tools(root.raw("tools", {},
        doc="tool number -> {length_mm: L}: the lengths G43 H applies (none: lengths 0)"))
    coords = root.choice("coords", ("axis", "tcp"), "axis",
        doc="how a program's X Y Z are read: as joints (axis) or as the tool tip in the workpiece frame (tcp)")
    decimals = root.num("decimals", 4, lo=1, hi=8, integer=True,
        doc="digits after the point in the programs cncilc writes")
    gc = root.sub("gcode", doc="how programs are read")
    gcode = GcodeCfg(gc.choice("interpreter", INTERPRETERS, "native",
        doc="cncilc's reader of the RS274NGC subset (native) or LinuxCNC 2.9's interpreter, the whole language "
            "(linuxcnc)"))
    gc.done()
    feed = parse_feed(root.sub("feed", doc="feed planning"))
    sim = parse_sim(root.sub("sim", doc="the servo simulation"), kin, feed)
    ilc = parse_ilc(root.sub("ilc", doc="the learning law"))
    trace = parse_trace(root.sub("trace",
        doc="the columns of a controller's log (learn, run --log, circle-test --log, identify)"), kin)
    controller_sec = root.sub("controller", doc="the servo controller and its gains")
    ident = parse_identify(root.sub("identify",
        doc="the identification experiments and fits of excite and identify ([Z] ch. 2)"))
    root.done()
    cfg = Config(
        name=name, kinematics=kin, axes=tuple(axes), coords=coords, decimals=decimals, feed=feed,
        sim=sim, ilc=ilc, trace=trace, source=source, identify=ident, home=home, tools=tools,
        gcode=gcode, sha256=hashlib.sha256(text.encode("utf-8")).hexdigest(),
    )
    return dataclasses.replace(cfg, controller=parse_controller(controller_sec, cfg))


def apply_overrides(text: str, overrides: tuple[str, ...] | list[str], source: str) -> str:
    """The YAML text with ``KEY.PATH=VALUE`` overrides applied (values read as YAML).

    A key path that does not exist is created, so that validation reports it
    as the YAML would (unknown key, allowed range).
    """
    try:
        data = yaml_load(text)
    except yaml.YAMLError:
        return text                # parse_config reports it
    if data is None:
        data = {}
    for item in overrides:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key or any(not part for part in key.split(".")):
            raise ConfigError(f"--set {item!r}: expected KEY.PATH=VALUE")
        node = data
        parts = key.split(".")
        for depth, part in enumerate(parts[:-1]):
            nxt = node.get(part) if isinstance(node, dict) else None
            if nxt is None:
                nxt = {}
                node[part] = nxt
            if not isinstance(nxt, dict):
                raise ConfigError(f"--set {key}: {'.'.join(parts[:depth + 1])} is not a mapping")
            node = nxt
        node[parts[-1]] = _yaml_value(value)
    return yaml.safe_dump(data, sort_keys=False, allow_unicode=True)


def _yaml_value(value: str):
    """A --set value as YAML reads it, with numbers such as ``1e5`` read as numbers."""
    try:
        v = yaml_load(value)
    except yaml.YAMLError:
        return value
    if isinstance(v, str):
        try:
            return float(v)
        except ValueError:
            return v
    return v


def default_config_text() -> str:
    """The YAML text of the embedded default machine ``bc5.yaml``."""
    return resources.files("cnc_ilc").joinpath("data/bc5.yaml").read_text(encoding="utf-8")


def load_config(path: str | Path | None = None, overrides: tuple[str, ...] | list[str] = (),
                record: dict | None = None) -> Config:
    """Load and validate a config file; ``None`` gives the embedded ``bc5.yaml``.

    Parameters
    ----------
    path : str or Path, optional
    overrides : sequence of str
        ``KEY.PATH=VALUE`` items (the CLI's ``--set``), applied before validation;
        the config's sha256 is then that of the resulting YAML text.
    record : dict, optional
        Receives the effective config (:func:`parse_config`).

    Raises
    ------
    ConfigError
        If the file cannot be read or does not validate.
    """
    if path is None:
        text, source = default_config_text(), "<embedded bc5.yaml>"
    else:
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(f"{p}: cannot read config ({exc.strerror})") from None
        source = str(p)
    overrides = tuple(overrides)
    if overrides:
        text = apply_overrides(text, overrides, source)
    cfg = parse_config(text, source, record)
    return dataclasses.replace(cfg, overrides=overrides) if overrides else cfg


def effective_config(path: str | Path | None = None, overrides: tuple[str, ...] | list[str] = ()) -> str:
    """The config as cncilc reads it, as YAML: every key it reads, with the value it takes — the
    file's (after ``overrides``) or the default — in the YAML's units and reading order, headed by
    the source and the sha256 that compensated programs record. Parsing it again gives the same
    config (the effective config has every default written out).

    Raises
    ------
    ConfigError
        As :func:`load_config`.
    """
    rec: dict = {}
    cfg = load_config(path, overrides, rec)
    head = [f"# effective config of {cfg.source}" + "".join(f" --set {o}" for o in cfg.overrides),
            f"# sha256 {cfg.sha256} (of the file's text with the overrides)",
            "# every key cncilc reads, defaults filled in; units in the key names (YAML units)"]
    return "\n".join(head) + "\n" + yaml.dump(rec, Dumper=_FlowLists, sort_keys=False, allow_unicode=True, width=100)


class _FlowLists(yaml.SafeDumper):
    """YAML with lists of numbers (and lists of such lists) on one line, as the configs write them."""


def _list(dumper, data):
    flat = all(not isinstance(x, (dict, list)) or (isinstance(x, list) and
               all(not isinstance(y, (dict, list)) for y in x)) for x in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flat)


_FlowLists.add_representer(list, _list)


def parse_controller(sec: Section, cfg: Config) -> ControllerCfg:
    """``controller: {type, <type>: {...}}``: every sub-section present is validated by its
    controller; the chosen type's must be complete and fit the machine."""
    from ..servo.controllers import REGISTRY

    kind = sec.choice("type", tuple(REGISTRY), "cascade",
        doc="the servo controller: cascade (position P + velocity PI per axis, the axes' gains), pid, dsmcc or "
            "task_frame (their sub-sections)")
    ctl = REGISTRY[kind]
    if ctl.kinematics and cfg.kinematics.type not in ctl.kinematics:
        raise ConfigError(f"controller.type: {kind} {ctl.needs}; this config's kinematics.type is "
                          f"{cfg.kinematics.type}")
    settings = {}
    given = {name for name in REGISTRY if name in sec.data}
    for name, ctl in REGISTRY.items():
        if name in given or name == kind:
            try:
                settings[name] = ctl.parse(sec.sub(name, doc="the gains of one controller type"), cfg.kinematics.axes)
            except ConfigError as exc:
                if name in given:             # its own section: the error as it stands
                    raise
                raise ConfigError(f"{exc}: this config ({cfg.source}) has no controller.{name} section; "
                                  f"it has gains for {', '.join(sorted(given | {'cascade'}))} only. Give them "
                                  f"(the {name} sub-section of configs/micromill.yaml shows every key) "
                                  f"in the YAML or with --set controller.{name}.<KEY>=...") from None
    sec.done()
    REGISTRY[kind].check(settings[kind], cfg)
    if cfg.sim.start == "approach" and REGISTRY[kind].drive != "velocity":
        raise ConfigError(f"sim.start: approach loads the velocity loops' integrators; controller.type "
                          f"{kind} drives current; allowed with it: rest")
    return ControllerCfg(kind, settings[kind])
