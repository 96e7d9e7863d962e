"""``cncilc sweep``: a grid of programs x config overrides x a command, as Dask tasks."""

from __future__ import annotations

import sys

import click

from .options import Command, InputFile, OutputFile, echo_json, overwrite_opt


@click.command(cls=Command)
@click.argument("spec", type=InputFile())
@click.option("--scheduler", "scheduler", default=None, metavar="ADDRESS",
              help="A running Dask distributed scheduler (default: a local cluster sized to the machine).")
@click.option("--workers", "workers", type=click.IntRange(1, 1024), default=None,
              help="Worker processes of the local cluster (default: all cores).")
@click.option("-o", "--output", "output", type=click.Path(dir_okay=False), default=None,
              help="RESULTS.csv: rewritten after every cell; a rerun skips the cells done in it.")
@click.option("--json", "as_json", is_flag=True, help="Print the rows as one JSON list.")
@overwrite_opt
@click.option("--plot", "plot", type=OutputFile(), default=None,
              help="PNG of eps_p RMS against the first grid key, a line per value of the second.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def sweep(spec, scheduler, workers, output, as_json, plot, quiet):
    """Run a grid of programs x config overrides x a command as Dask tasks, one row per cell.

    \b
    Example spec (sweep.yaml):
      programs: [gcode_samples/saddle.nc]
      command: compensate
      options: {iters: 3}
      grid: {ilc.alpha: [0.3, 0.5, 0.7], ilc.q_filter_cutoff_mm: [0.25, 0.5, 1.0]}
    \b
      cncilc sweep docs/sweep-saddle.yaml -o results.csv --plot sweep.png
    """
    from pathlib import Path

    from ..experiments.sweep import METRICS, load_spec, run_sweep

    sp = load_spec(spec)
    show = not quiet and sys.stderr.isatty()
    bar = click.progressbar(length=len(sp.cells()), label="cells", file=sys.stderr) if show else None
    state = {"n": 0}

    def progress(done, total):
        if bar is not None:
            bar.update(done - state["n"])
        state["n"] = done
    try:
        rows = run_sweep(sp, output, scheduler=scheduler, workers=workers, progress=progress)
    finally:
        if bar is not None:
            bar.render_finish()
    if plot:
        from ..plot import plot_sweep

        plot_sweep(sp, rows, plot, protect=(spec, *sp.programs))
    if as_json:
        echo_json(rows)
        return
    keys = [k for k, _ in sp.grid]
    click.echo("  ".join(["program", *keys, "eps_p_max_um", "eps_p_rms_um", "eps_o_max_rad", "error"]))
    for r in rows:
        vals = [str(r.get(k, "")) for k in keys]
        nums = [f"{float(r[m]):.4g}" if r.get(m) not in (None, "") else "-" for m in METRICS[:3]]
        click.echo("  ".join([Path(r["program"]).name, *vals, *nums, r.get("error", "")]).rstrip())
