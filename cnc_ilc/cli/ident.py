"""``cncilc excite`` and ``cncilc identify``: the identification commands ([Z] ch. 2).

They parse arguments and call :mod:`cnc_ilc.ident`; every output is written
atomically and never over an input.
"""

from __future__ import annotations

import json

import click

from ..ident import REGISTRY
from .options import Command, InputFile, OutputFile, config_from, config_opt, overwrite_opt, set_opt

_proc_arg = click.argument("procedure", type=click.Choice(list(REGISTRY)))
_axis_opt = click.option("--axis", "axis", required=True, metavar="AXIS",
                         callback=lambda _c, _p, v: v.upper() if v else v,
                         help="The axis to excite or identify (X, Y, Z …).")


_EXCITE_HELP = ("Run an identification experiment on the simulated machine and log it.\n\n"
                "The procedures, in the order a machine is identified:\n\n\b\n"
                + "\n".join(f"  {n:<17} {p.summary}" for n, p in REGISTRY.items())
                + "\n\n\b\nExample:\n"
                "  cncilc excite ripple -c configs/micromill.yaml --axis X -o rip.csv --gcode rip.nc")


@click.command(cls=Command, help=_EXCITE_HELP)
@_proc_arg
@config_opt
@set_opt
@_axis_opt
@overwrite_opt
@click.option("-o", "--output", "output", type=OutputFile(), required=True,
              help="The log to write (CSV: t_s, <AXIS>_act_mm, <AXIS>_cmd[, <AXIS>_ref_mm]).")
@click.option("--gcode", "gcode_out", type=OutputFile(), default=None,
              help="Also write the experiment as a G-code program (ripple, friction-static).")
@click.option("--model", "model", type=InputFile(), default=None,
              help="validate: the identified config whose feedforward and gains the loop uses "
                   "(default: the machine's config).")
def excite(procedure, config, sets, axis, output, gcode_out, model):
    from ..config import load_config
    from ..ident import excite as run_excite
    from ..ident import gcode as make_gcode
    from ..io import write_atomic

    cfg = config_from(config, sets)
    program = make_gcode(procedure, cfg, axis) if gcode_out else None
    model_cfg = load_config(model) if model else None
    ex = run_excite(procedure, cfg, axis, model_cfg)
    protect = tuple(p for p in (config, model) if p)
    write_atomic(output, ex.to_csv(), protect=protect)
    if program is not None:
        write_atomic(gcode_out, program, protect=(*protect, output))
    click.echo(f"wrote {output} ({len(ex.x)} samples, {len(ex.x) * ex.Ts:.1f} s)"
               + (f" and {gcode_out}" if gcode_out else ""), err=True)


@click.command(cls=Command)
@_proc_arg
@click.argument("logs", nargs=-1, required=True, type=InputFile())
@config_opt
@set_opt
@_axis_opt
@click.option("--json", "as_json", is_flag=True,
              help='Print one JSON object: {"procedure", "axis", "params", "fit", "config_sha256", '
                   '"warnings"}.')
@overwrite_opt
@click.option("-o", "--output", "output", type=OutputFile(), default=None,
              help="Write the complete config with the identified values (never over the input).")
@click.option("--plot", "plot", type=OutputFile(), default=None,
              help="PNG of measured against fitted, and the residual.")
def identify(procedure, logs, config, sets, axis, as_json, output, plot):
    """Fit a procedure's model to logs and print the parameters with their fit figures.

    \b
    Example (the micro mill's X, in [Z]'s order):
      cncilc excite ripple -c configs/micromill.yaml --axis X -o rip.csv
      cncilc identify ripple rip.csv -c configs/micromill.yaml --axis X -o m1.yaml
      cncilc excite rigid-body -c configs/micromill.yaml --axis X -o rb.csv
      cncilc identify rigid-body rb.csv -c m1.yaml --axis X -o m2.yaml
    """
    from ..errors import IdentError
    from ..ident import identify as run_identify
    from ..ident.configout import identified_config_text, source_text
    from ..io import write_atomic

    if output and procedure == "validate":
        raise IdentError("validate identifies nothing; it writes no config (drop -o)")
    cfg = config_from(config, sets)
    res = run_identify(procedure, list(logs), cfg, axis)
    protect = tuple(logs) + ((config,) if config else ())
    text = identified_config_text(source_text(config), sets, res) if output else None
    if plot:
        from ..plot import plot_fit

        plot_fit(res, plot, protect=protect + ((output,) if output else ()))
    if text is not None:
        write_atomic(output, text, protect=protect)
    if as_json:
        click.echo(json.dumps(res.to_json(), indent=2, allow_nan=False))
    else:
        click.echo(res.summary())
    for w in res.se_warnings():
        click.echo(f"warning: {w}", err=True)
    if output:
        click.echo(f"wrote {output}", err=True)
