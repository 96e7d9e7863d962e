"""``cncilc circle-test``: the ISO 230-4 circular test (simulated, or from a real machine's logs)."""

from __future__ import annotations

import click

from ..errors import CncIlcError
from .options import (
    Command,
    InputFile,
    OutputFile,
    config_from,
    config_opt,
    emit,
    overwrite_opt,
    refuse_existing,
    set_opt,
)


def _center(_ctx, _param, value):
    if value is None:
        return (0.0, 0.0)
    try:
        a, b = (float(v) for v in value.split(","))
    except ValueError:
        raise click.BadParameter(f"{value!r}: expected two numbers, A,B (mm)") from None
    return (a, b)


@click.command("circle-test", cls=Command)
@config_opt
@set_opt
@click.option("--radius", "radius", type=click.FloatRange(0, 1e4, min_open=True), default=40.0, show_default=True,
              help="Circle radius, mm.")
@click.option("--feed", "feed", type=click.FloatRange(0, 1e6, min_open=True), default=1000.0, show_default=True,
              help="Feed, mm/min.")
@click.option("--plane", type=click.Choice(["XY", "XZ", "YZ"]), default="XY", show_default=True)
@click.option("--center", "center", default=None, callback=_center, metavar="A,B",
              help="Centre in the plane's two axes, mm (default 0,0); other axes at 0.")
@click.option("--log", "logs", multiple=True, type=InputFile(),
              help="Twice: the logs of a real machine's CW and CCW runs of the written programs, in that order.")
@click.option("--write-programs", "write_dir", type=click.Path(file_okay=False), default=None,
              help="Write the two test programs (circle-cw.nc, circle-ccw.nc) to this directory.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout.")
@overwrite_opt
@click.option("--plot", "plot", type=OutputFile(), default=None,
              help="Write the polar plot of both directions (deviation magnified) as PNG.")
def circle_test(config, sets, radius, feed, plane, center, logs, write_dir, as_json, plot):
    """Circular test of ISO 230-4: circular deviation G (CW, CCW, bidirectional), hysteresis H,
    radial deviation F and the reversal spikes, on a CW and a CCW circle (G02/G03) with lead-in
    and lead-out arcs.

    \b
    Example:
      cncilc circle-test --radius 40 --feed 1000 --plot circle.png
      cncilc circle-test --radius 40 --feed 1000 --write-programs circle
      cncilc run circle/circle-cw.nc --trace cw.csv
      cncilc run circle/circle-ccw.nc --trace ccw.csv
      cncilc circle-test --radius 40 --feed 1000 --log cw.csv --log ccw.csv --json

    A real machine's logs of the two written programs take the place of cw.csv and ccw.csv.
    """
    from ..experiments.circle import circle_test as run_test

    if logs and len(logs) != 2:
        raise CncIlcError(f"circle-test: --log is given twice (the CW log, then the CCW log), not {len(logs)} time(s)")
    cfg = config_from(config, sets)
    if write_dir is not None:
        from pathlib import Path

        refuse_existing(Path(write_dir) / "circle-cw.nc", Path(write_dir) / "circle-ccw.nc")
    res = run_test(cfg, radius, feed, plane, center, tuple(logs) if logs else None, write_dir)
    if plot:
        from ..plot import plot_circle

        plot_circle(res, plot, protect=tuple(logs))
    emit(res, as_json)
