"""The options and helpers the commands share (rasterio's ``rio/options.py`` is the model).

Nothing here is a command; every command module imports what it needs from here, and this module
imports no command.
"""

from __future__ import annotations

import json
import sys

import click

from ..errors import CncIlcError, InputError, OutputError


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


_OVERWRITE = "cncilc.overwrite"


def _overwrite_cb(ctx, _param, value):
    ctx.meta[_OVERWRITE] = bool(value)


#: one overwrite policy for every output (rasterio's): an output file that exists is refused,
#: naming it, unless --overwrite is given; read before any other option (is_eager)
overwrite_opt = click.option("--overwrite", is_flag=True, is_eager=True, expose_value=False,
                             callback=_overwrite_cb,
                             help="Replace output files that exist (without it, an output that exists "
                                  "is refused, naming it).")


def overwrite_allowed() -> bool:
    """Whether this command was given ``--overwrite``."""
    ctx = click.get_current_context(silent=True)
    return bool(ctx is not None and ctx.meta.get(_OVERWRITE))


def refuse_existing(*paths) -> None:
    """Refuse outputs that exist, unless ``--overwrite`` (the files a command writes into a
    directory, which no option names one by one).

    Raises
    ------
    OutputError
        Naming the first that exists.
    """
    import os

    if overwrite_allowed():
        return
    for p in paths:
        if p is not None and os.path.exists(p):
            raise OutputError(f"{p}: exists; give --overwrite to replace it")


class OutputFile(click.Path):
    """An output file option: one that exists is refused unless ``--overwrite``, and one that is
    an input of the command always (checked by :class:`Command` once every option is read)."""

    def __init__(self):
        super().__init__(dir_okay=False)


class Command(click.Command):
    """A cncilc command: before it runs, its outputs (:class:`OutputFile` options) are checked
    against its inputs (:class:`InputFile`) and, without ``--overwrite``, against the files there."""

    def invoke(self, ctx):
        import os

        inputs = []
        for p in self.params:
            given = ctx.params.get(p.name)
            if isinstance(p.type, InputFile) and given:
                inputs += list(given) if isinstance(given, (tuple, list)) else [given]
        for p in self.params:
            out = ctx.params.get(p.name)
            if not isinstance(p.type, OutputFile) or not out:
                continue
            if os.path.exists(out) and any(os.path.samefile(out, i) for i in inputs):
                raise OutputError(f"{out}: refusing to overwrite an input file")
            refuse_existing(out)
        return super().invoke(ctx)


class Group(click.Group):
    """A group of cncilc commands (:class:`Command`)."""

    command_class = Command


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
    from ..ilc.laws import REGISTRY

    return list(REGISTRY)


def method_help() -> str:
    """``--method``'s help: every law with its one-line summary."""
    from ..ilc.laws import REGISTRY

    return "Learning law (default: ilc.method): " + "; ".join(f"{n}: {law.summary}" for n, law in REGISTRY.items())


def _model_users() -> str:
    from ..ilc.laws import model_laws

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
        from ..run.parallel import default_jobs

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
    from ..gcode.programs import read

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
        self.left = max(int(total), 1)          # a run's settling may add periods past the planned total
        if not quiet and sys.stderr.isatty():
            self.bar = click.progressbar(length=self.left, label=label, file=sys.stderr)
            self.bar.__enter__()

    def __call__(self, n: int) -> None:
        if self.bar is not None:
            step = min(int(n), self.left)
            self.left -= step
            self.bar.update(step)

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
