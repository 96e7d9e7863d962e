"""The options and helpers the commands share (rasterio's ``rio/options.py`` is the model).

Nothing here is a command; every command module imports what it needs from here, and this module
imports no command.
"""

from __future__ import annotations

import json
import sys

import click

from ..errors import CncIlcError, InputError


class InputFile(click.Path):
    """An input file argument or option: one that does not exist, or is a directory, is refused
    in the one line of every user error (``cncilc: error: …``, exit 2), not click's usage block."""

    name = "file"

    def __init__(self):
        super().__init__(exists=True, dir_okay=False)

    def convert(self, value, param, ctx):
        try:
            return super().convert(value, param, ctx)
        except click.BadParameter:
            import os

            what = "is a directory" if os.path.isdir(value) else "no such file"
            name = param.human_readable_name if param is not None else "input"
            raise InputError(f"{value}: {what} ({name})") from None


config_opt = click.option("-c", "--config", "config", type=click.Path(dir_okay=False),
                           default=None, help="Machine YAML (default: embedded bc5.yaml).")
set_opt = click.option("--set", "sets", multiple=True, metavar="KEY.PATH=VALUE",
                        help="Override one config value (repeatable), validated as in the YAML; "
                             "e.g. --set controller.type=pid --set sim.noise.enabled=false.")


def controller_choices() -> list[str]:
    """The servo controllers' names, from their registry."""
    from ..servo.controllers import REGISTRY

    return list(REGISTRY)


def law_choices() -> list[str]:
    """The learning laws' names, from their registry."""
    from ..laws import REGISTRY

    return list(REGISTRY)


def method_help() -> str:
    """``--method``'s help: every law with its one-line summary."""
    from ..laws import REGISTRY

    return "Learning law (default: ilc.method): " + "; ".join(f"{n}: {law.summary}" for n, law in REGISTRY.items())


def _model_users() -> str:
    from ..laws import model_laws

    return ", ".join(model_laws())


model_config_opt = click.option("--model-config", "model_config", type=InputFile(),
                                 default=None, help=f"The config a model-based law ({_model_users()}) simulates "
                                                    "(default: the machine's own, -c with its --set).")
model_set_opt = click.option("--model-set", "model_sets", multiple=True, metavar="KEY.PATH=VALUE",
                              help="Override one value of the learning model only (repeatable; "
                                   f"{_model_users()}), e.g. --model-set axes.X.inertia=650.")


def model_from(config, sets, model_config, model_sets):
    """The learning model's config, or None for the machine's own."""
    if model_config is None and not model_sets:
        return None
    base, base_sets = (model_config, ()) if model_config is not None else (config, tuple(sets))
    return config_from(base, base_sets + tuple(model_sets))


controller_opt = click.option("--controller", "controller", type=click.Choice(controller_choices()),
                               default=None, help="Servo controller (sets controller.type; default from "
                                                  "the config).")


def config_from(config, sets=(), controller=None, interpreter=None):
    """The validated config: ``-c`` (None: the embedded bc5.yaml) with ``--set`` overrides, and the
    ``--controller`` and ``--interpreter`` shortcuts as the overrides they stand for."""
    from ..config import load_config

    sets = tuple(sets) + ((f"controller.type={controller}",) if controller else ())
    sets += (f"gcode.interpreter={interpreter}",) if interpreter else ()
    return load_config(config, sets)


def _jobs_callback(_ctx, _param, value):
    if value is None:
        from ..parallel import default_jobs

        return default_jobs()
    return value


jobs_opt = click.option("-j", "--jobs", "jobs", type=click.IntRange(1, 1024), default=None,
                         callback=_jobs_callback,
                         help="Worker processes for the contours (default: all cores); results do not "
                              "depend on it.")

interpreter_opt = click.option(
    "--interpreter", type=click.Choice(["native", "linuxcnc"]), default=None,
    help="Read the program with cncilc's reader (native) or LinuxCNC's own interpreter (linuxcnc: "
         "O-words, # parameters, cutter compensation, offsets, canned cycles); sets "
         "gcode.interpreter, default from the config.")

coords_opt = click.option("--coords", type=click.Choice(["axis", "tcp"]), default=None,
                           help="Read X Y Z as joints (axis) or as the tool tip (tcp); "
                                "default from the config.")


def load_program(config, program_path, coords, sets=(), controller=None, interpreter=None):
    """The config (:func:`config_from`) and the program read with it."""
    from ..programs import read

    cfg = config_from(config, sets, controller, interpreter)
    return cfg, read(program_path, cfg, coords)


def echo_json(obj) -> None:
    """One JSON object on stdout (NaN refused: every figure is a number)."""
    click.echo(json.dumps(obj, indent=2, sort_keys=False, allow_nan=False))


def emit(result, as_json: bool) -> None:
    """A result object on stdout: one JSON object, or its text table."""
    if as_json:
        echo_json(result.to_dict())
    else:
        click.echo(result.to_text())


class Progress:
    """A click progress bar on stderr, silent with --quiet or when stderr is not a terminal."""

    def __init__(self, total: int, label: str, quiet: bool):
        self.bar = None
        if not quiet and sys.stderr.isatty():
            self.bar = click.progressbar(length=max(int(total), 1), label=label, file=sys.stderr)
            self.bar.__enter__()

    def __call__(self, n: int) -> None:
        if self.bar is not None:
            self.bar.update(n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.__exit__(None, None, None)
            self.bar = None


def two_logs(logs: tuple[str, ...]) -> tuple[str, ...]:
    """One log, or two of the same program (the noise floor); more are refused."""
    if len(logs) > 2:
        raise CncIlcError(f"--log was given {len(logs)} times: give one log, or two logs of the same "
                          f"program (their difference measures the noise floor)")
    return logs


def machine_options(controller: bool = True):
    """The options every command that reads a program with a machine takes, in one decorator:
    ``-c``, ``--set``, (``--controller``,) ``--coords`` and ``--interpreter``."""
    stack = [config_opt, set_opt, *([controller_opt] if controller else []), coords_opt, interpreter_opt]

    def apply(f):
        for opt in reversed(stack):
            f = opt(f)
        return f
    return apply
