"""``cncilc sample``: [L]'s and [Z]'s sample paths as G-code."""

from __future__ import annotations

import click

from .options import Command, OutputFile, config_from, config_opt, overwrite_opt, set_opt


def _sample_names() -> list[str]:
    from ..experiments.samples import SAMPLES

    return list(SAMPLES)


@click.command(cls=Command)
@click.argument("name", type=click.Choice(_sample_names()))
@config_opt
@set_opt
@click.option("--feed", "feed", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Feed, mm/min (default: saddle 1000, butterfly 1500, guitar and dog bones 1200, "
                   "circle 2261.9467 = 37.699 mm/s).")
@click.option("--step", "step", type=click.FloatRange(min=0.001, max=10), default=None,
              help="Chord step between knots, mm (default: 0.5 saddle and butterfly, 0.1 guitar and "
                   "dog bones, 0.05 circle).")
@click.option("--radius", "radius", type=click.FloatRange(min=0.01, max=1000), default=2.0,
              show_default=True, help="Circle radius, mm (circle only).")
@overwrite_opt
@click.option("-o", "--output", "output", type=OutputFile(), default=None,
              help="Output file (default: stdout).")
def sample(name, config, sets, feed, step, radius, output):
    """Write a sample path as an axis-coordinate G01 program.

    saddle and butterfly are [L]'s five-axis paths (seed-notes §7); guitar,
    dogbone, dogbone3d and circle are [Z]'s micro-mill paths (docs/controllers.md).

    \b
    Example:
      cncilc sample butterfly --feed 1500 -o butterfly.nc
      cncilc sample guitar -c configs/micromill.yaml --feed 1800 -o guitar.nc
    """
    from ..experiments.samples import sample_program
    from ..io import write_atomic

    cfg = config_from(config, sets)
    text = sample_program(name, cfg, feed, step, radius)
    if output:
        write_atomic(output, text)
    else:
        click.echo(text, nl=False)
