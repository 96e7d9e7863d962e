"""The whole validated config, :class:`Config`: the sections' frozen dataclasses, and the run-wide
facts derived from them (tool lengths, axis lookup)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError
from .controller import ControllerCfg
from .feed import FeedCfg
from .gcode import GcodeCfg
from .identify import IdentCfg
from .ilc import IlcCfg
from .machine import (
    Axis,
    Kinematics,
)
from .sim import SimCfg
from .trace import TraceCfg


@dataclass(frozen=True)
class Config:
    """A complete, validated machine + run description."""

    name: str
    kinematics: Kinematics
    axes: tuple[Axis, ...]
    coords: str               # axis | tcp
    decimals: int
    feed: FeedCfg
    sim: SimCfg
    ilc: IlcCfg
    trace: TraceCfg
    source: str               # file path or "<embedded bc5.yaml>"
    sha256: str               # of the YAML text (after any --set overrides)
    controller: ControllerCfg = field(default_factory=lambda: ControllerCfg("cascade"))
    identify: IdentCfg = field(default_factory=IdentCfg)
    overrides: tuple[str, ...] = ()   # the KEY.PATH=VALUE overrides applied to the file
    home: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)   # G28/G30 position, program coords, mm and rad
    tools: tuple[tuple[int, float], ...] = ()    # (tool number, length mm) of the ``tools`` table
    gcode: GcodeCfg = field(default_factory=GcodeCfg)

    def tool_length(self, tool: int) -> float:
        """Length (mm) of tool ``tool`` (0: no length offset). Without a ``tools`` table every
        length is 0: the joints are then the tool tip's, as cncilc's chain models them.

        Raises
        ------
        ConfigError
            A tool the table does not list.
        """
        if tool == 0 or not self.tools:
            return 0.0
        for n, length in self.tools:
            if n == tool:
                return length
        raise ConfigError(f"tools: the program applies the length of tool {tool} (G43 H{tool}), which the "
                          f"config's tools table does not list (it lists {', '.join(str(n) for n, _ in self.tools)})")

    def joint_offset(self, tool: int) -> np.ndarray:
        """What the tool length adds to the joints (n,), mm: +length on Z, as LinuxCNC's joints are
        the spindle's gauge point (its trt kinematics take the length as ``tool_offset``)."""
        off = np.zeros(len(self.axes))
        off[2] = self.tool_length(tool)
        return off

    def noise_free(self) -> Config:
        """This config with ``sim.noise`` off: a learning model predicts the expected response."""
        if not self.sim.noise:
            return self
        return dataclasses.replace(self, sim=dataclasses.replace(self.sim, noise=False))

    def axis(self, name: str) -> Axis:
        for a in self.axes:
            if a.name == name:
                return a
        raise KeyError(name)

    @property
    def axis_names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes)

    def __repr__(self) -> str:  # reproducible: names the file, the overrides and the hash
        sets = "".join(f", set={o!r}" for o in self.overrides)
        return f"Config(source={self.source!r}{sets}, sha256={self.sha256[:12]}…)"
