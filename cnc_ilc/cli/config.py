"""``cncilc config``: machine configs (the effective one shown, one from a LinuxCNC INI)."""

from __future__ import annotations

import click

from .options import Group, InputFile, OutputFile, config_opt, overwrite_opt, set_opt


@click.group("config", cls=Group)
def config_group():
    """Machine configs: the effective one shown, one from a LinuxCNC INI.

    \b
    Examples:
      cncilc config show
      cncilc config show -c configs/micromill.yaml --set ilc.alpha=0.3
      cncilc linuxcnc config configs/xyzbc-trt.yaml -o lcnc-xyzbc
      cncilc config from-ini lcnc-xyzbc/xyzbc-trt.ini -o my-mill.yaml
    """


@config_group.command("show")
@config_opt
@set_opt
def show(config, sets):
    """Print the effective config as YAML: every key cncilc reads, with the value it takes (the
    file's, after --set, or the default), in the YAML's units.

    It validates as the config does: an unknown key or a value out of range is one line, exit 2.
    The output is itself a config that gives the same machine.

    \b
    Example:
      cncilc config show -c configs/xyzbc-trt.yaml --set sim.noise.enabled=true
    """
    from ..config import effective_config

    click.echo(effective_config(config, sets), nl=False)


@config_group.command("from-ini")
@click.argument("ini", type=InputFile())
@overwrite_opt
@click.option("-o", "--output", "output", required=True, type=OutputFile(),
              help="The cncilc config to write (YAML).")
def from_ini(ini, output):
    """Read a LinuxCNC INI (kinematics and its parameters, joint and axis limits, servo period)
    into a cncilc config.

    \b
    Example:
      cncilc linuxcnc config configs/xyzbc-trt.yaml -o lcnc-xyzbc
      cncilc config from-ini lcnc-xyzbc/xyzbc-trt.ini -o my-mill.yaml

    Your own machine's INI takes the place of the one `linuxcnc config` wrote.
    """
    from ..io import write_atomic
    from ..linuxcnc.ini import config_from_ini

    write_atomic(output, config_from_ini(ini), protect=(ini,))
    click.echo(f"wrote {output}")
