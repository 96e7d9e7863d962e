"""``cncilc compensate``: the learning loop, a program written per iteration."""

from __future__ import annotations

import click

from ..errors import LimitError
from .options import (
    Command,
    InputFile,
    OutputFile,
    Progress,
    config_from,
    emit,
    jobs_opt,
    law_choices,
    machine_options,
    method_help,
    model_config_opt,
    model_from,
    model_set_opt,
    overwrite_opt,
    refuse_existing,
)


@click.command(cls=Command)
@click.argument("program", type=InputFile())
@machine_options()
@click.option("--iters", type=click.IntRange(0, 100), default=None,
              help="Learning iterations after the first run (default: ilc.iters, 7 in bc5.yaml).")
@click.option("--method", type=click.Choice(law_choices()), default=None, help=method_help())
@click.option("--alpha", type=click.FloatRange(0, 2, min_open=True), default=None,
              help="Learning rate (default: ilc.alpha, 0.5).")
@click.option("--out-dir", "out_dir", type=click.Path(file_okay=False), default=None,
              help="Where the programs go (default: ./<stem>.cncilc/).")
@click.option("--target-um", "target_um", type=click.FloatRange(0, min_open=True), default=None,
              help="Stop once the tool-tip contour error MAX is at most this, µm.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@overwrite_opt
@click.option("--plot", "plot", type=OutputFile(), default=None,
              help="PNG of the contour errors of every iteration against arc length.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@model_config_opt
@model_set_opt
@jobs_opt
@click.option("--linuxcnc", "lcnc_ini", type=InputFile(), default=None,
              metavar="MACHINE.ini",
              help="Run every iteration on this LinuxCNC machine (cncilc linuxcnc config) instead of the "
                   "simulator; its logs go beside the programs.")
def compensate(program, config, sets, controller, coords, interpreter, iters, method, alpha, out_dir, target_um,
               as_json, plot, quiet, model_config, model_sets, jobs, lcnc_ini):
    """Learn a compensated program by sILC and write one G-code program per iteration.

    Iteration K simulates DIR/<stem>.iter<K>.nc, the program with K learning
    updates (iteration 0: the original), measures it against the original path
    and writes DIR/<stem>.iter<K+1>.nc; the last program written has not been
    run. The input file is never touched. With noise on, the original is run
    twice: the table gives each iteration's repeatable error beside the noise
    floor, and the run stops once it is at the floor (ilc.floor_stop).

    \b
    Example:
      cncilc compensate gcode_samples/saddle.nc --iters 7 --plot saddle-silc.png
      cncilc compensate gcode_samples/butterfly.nc --method tracking --iters 6
    """
    from pathlib import Path

    from ..ilc.compensate import compensate as run_compensate
    from ..ilc.compensate import out_dir_for

    stem = Path(program).stem
    refuse_existing(*sorted(out_dir_for(program, out_dir).glob(f"{stem}.iter*.nc")))   # an earlier run's, or another's
    cfg = config_from(config, sets, controller, interpreter)
    runner = None
    if lcnc_ini is not None:
        from pathlib import Path

        from ..linuxcnc.loop import LinuxcncRunner

        runner = LinuxcncRunner(Path(lcnc_ini).resolve())
    n = (cfg.ilc.iters if iters is None else iters) + 1
    bar = Progress(n, "learning", quiet)
    try:
        res = run_compensate(program, cfg, method=method, iters=iters, alpha=alpha,
                             out_dir=out_dir, target_um=target_um, coords=coords, progress=bar,
                             jobs=jobs, model=model_from(config, sets, model_config, model_sets), runner=runner)
    except LimitError as err:                # refused: the iterations that ran, then the one-line error
        bar.close()
        if err.partial is not None:
            _compensate_out(err.partial, program, plot, as_json)
        raise
    finally:
        bar.close()
    _compensate_out(res, program, plot, as_json)


def _compensate_out(res, program: str, plot: str | None, as_json: bool) -> None:
    """``compensate``'s plot (if asked for) and its table or JSON on stdout."""
    if plot:
        from ..plot import plot_curves

        plot_curves(res.curves, plot, title=f"{program}: {res.method}, alpha {res.alpha:g}",
                    protect=(program,))
    emit(res, as_json)
