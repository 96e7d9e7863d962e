"""``cncilc learn``: one learning step from a real machine's log."""

from __future__ import annotations

import click

from ..errors import CncIlcError
from .options import (
    Command,
    InputFile,
    OutputFile,
    config_from,
    echo_json,
    law_choices,
    machine_options,
    method_help,
    model_config_opt,
    model_from,
    model_set_opt,
    overwrite_opt,
    two_logs,
)


@click.command(cls=Command)
@click.argument("original", type=InputFile())
@click.option("--current", "current", type=InputFile(), required=True,
              help="The program that was run on the machine (iteration K).")
@click.option("--log", "log", type=InputFile(), multiple=True,
              help="The controller's log of that run (CSV or halsampler text), as for run --log; given "
                   "twice (two runs of --current), the step learns from the first and reports the "
                   "noise floor the two measure.")
@click.option("--trace", "old_trace", type=click.Path(), default=None, hidden=True,
              help="Former name of --log.")
@machine_options(controller=False)
@click.option("--method", type=click.Choice(law_choices()), default=None, help=method_help())
@click.option("--alpha", type=click.FloatRange(0, 2, min_open=True), default=None)
@overwrite_opt
@click.option("-o", "--output", "output", type=OutputFile(), required=True,
              help="The next program (iteration K+1).")
@click.option("--json", "as_json", is_flag=True, help="Print the run's metrics as JSON.")
@click.option("--iteration", "iteration", type=click.IntRange(0, None), default=None,
              help="K, the iteration --current is (default: from its cncilc header, else from a name "
                   "like saddle.iter3.nc, else 0). model-silc's gain depends on it.")
@model_config_opt
@model_set_opt
def learn(original, current, log, old_trace, config, sets, coords, interpreter, method, alpha, output, as_json,
          iteration, model_config, model_sets):
    """One learning iteration from a real machine's log: measure it, write the next program.

    The log's columns are named in the config (trace.columns, trace.time);
    it may be sampled at another rate than the servo period and start early.

    \b
    Example:
      cncilc run gcode_samples/saddle.nc --trace run0.csv
      cncilc learn gcode_samples/saddle.nc --current gcode_samples/saddle.nc --log run0.csv -o saddle.iter1.nc

    A log of a real machine's run takes the place of run0.csv (its columns mapped in trace:).
    """
    from ..ilc.compensate import learn as run_learn

    if old_trace is not None:
        raise CncIlcError("learn reads the measured log with --log (as run --log does); "
                          "--trace is the CSV that run writes")
    if not log:
        raise CncIlcError("learn needs --log MEASURED.csv, the controller's log of the run of --current")
    logs = two_logs(log)
    cfg = config_from(config, sets, interpreter=interpreter)
    _, run = run_learn(original, current, logs[0], cfg, output, method=method, alpha=alpha,
                       coords=coords, iteration=iteration, model=model_from(config, sets, model_config, model_sets),
                       second_log=logs[1] if len(logs) == 2 else None)
    if as_json:
        echo_json({**run.to_dict(), "output": output})
    else:
        click.echo(run.to_text())
        click.echo(f"wrote {output}")
