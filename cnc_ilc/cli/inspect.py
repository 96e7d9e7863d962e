"""``cncilc inspect``: a program read, mapped through the kinematics and summarised."""

from __future__ import annotations

import click

from .options import Command, InputFile, emit, jobs_opt, load_program, machine_options


@click.command(cls=Command)
@click.argument("program", type=InputFile())
@machine_options(controller=False)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@jobs_opt
def inspect(program, config, sets, coords, interpreter, as_json, jobs):
    """Read a program, map it through the kinematics, and summarise its reference motion.

    \b
    Example:
      cncilc inspect gcode_samples/saddle.nc --json
      cncilc inspect gcode_samples/oword-pocket.ngc --interpreter linuxcnc
    """
    from ..run.report import inspect_program

    cfg, prog = load_program(config, program, coords, sets, interpreter=interpreter)
    emit(inspect_program(prog, cfg, jobs=jobs), as_json)
