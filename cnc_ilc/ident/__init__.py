"""Identification of a feed drive's model from its logs ([Z] ch. 2): ``cncilc excite`` / ``cncilc identify``.

One module per procedure, each a :class:`~.base.Procedure` in :data:`REGISTRY`
(the CLI, the docs and the demo list from it). Run them in [Z]'s order, each on
the config the previous one wrote: ``ripple`` → ``rigid-body`` →
``friction-static`` → ``friction-dynamic`` → ``validate``.
"""

from __future__ import annotations

from pathlib import Path

from ..config import Config
from ..errors import IdentError
from . import friction_dynamic, friction_static, rigid_body, ripple, validate
from .base import AxisLog, Excitation, IdentResult, Procedure, read_axis_log

#: the procedures, in the order a machine is identified
REGISTRY: dict[str, Procedure] = {p.name: p for p in (
    ripple.PROCEDURE, rigid_body.PROCEDURE, friction_static.PROCEDURE, friction_dynamic.PROCEDURE,
    validate.PROCEDURE)}


def procedure(name: str) -> Procedure:
    try:
        return REGISTRY[name]
    except KeyError:
        raise IdentError(f"unknown procedure {name!r} (choose from {', '.join(REGISTRY)})") from None


def excite(name: str, cfg: Config, axis: str, model_cfg: Config | None = None) -> Excitation:
    """Run procedure ``name``'s excitation on the simulated machine ``cfg``.

    ``model_cfg`` (validate only) is the identified config whose feedforward and gains the
    experiment uses; by default the machine's own.
    """
    proc = procedure(name)
    if model_cfg is not None:
        if name != "validate":
            raise IdentError(f"--model is for validate only, not {name}")
        return validate.excite(cfg, axis, model_cfg)
    return proc.excite(cfg, axis)


def gcode(name: str, cfg: Config, axis: str) -> str:
    """The experiment as a G-code program (the constant-speed jogs)."""
    proc = procedure(name)
    if proc.gcode is None:
        raise IdentError(f"{name} is an open-loop (or special-loop) experiment with no G-code form; the docs "
                         f"says how to run it on LinuxCNC with halstreamer and halsampler")
    return proc.gcode(cfg, axis)


def identify(name: str, paths: list[str | Path], cfg: Config, axis: str) -> IdentResult:
    """Read the logs and fit procedure ``name``'s model."""
    import dataclasses

    from .base import param_units

    proc = procedure(name)
    logs = [read_axis_log(p, cfg, axis) for p in paths]
    res = proc.identify(logs, cfg, axis)
    ax = cfg.axis(axis)
    return dataclasses.replace(res, units=param_units(res.params, ax.rotary, ax.force_unit))


__all__ = ["REGISTRY", "AxisLog", "Excitation", "IdentResult", "Procedure", "excite", "gcode", "identify",
           "procedure", "read_axis_log"]
