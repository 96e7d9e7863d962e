"""The ``cncilc`` command line: parses arguments, calls the library, prints.

Every :class:`~cnc_ilc.errors.CncIlcError` becomes one line on stderr and exit
code 2; nothing else is caught.
"""

from __future__ import annotations

import sys

import click

from .. import __version__
from ..errors import CncIlcError
from . import circle, compensate, config, ident, inspect, learn, linuxcnc, run, sample, sweep


class _Group(click.Group):
    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except CncIlcError as exc:
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            click.echo(f"cncilc: error: {msg}", err=True)
            ctx.exit(2)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="cncilc")
def main():
    """Reduce five-axis contour errors by learning from repeated runs (sILC).

    \b
    Examples:
      cncilc sample saddle -o saddle.nc
      cncilc inspect saddle.nc --json
      cncilc run saddle.nc --trace saddle.csv
      cncilc compensate saddle.nc --iters 7
    """


for _cmd in (sample.sample, inspect.inspect, run.run, compensate.compensate, learn.learn, sweep.sweep,
             ident.excite, ident.identify, circle.circle_test, linuxcnc.linuxcnc, config.config_group):
    main.add_command(_cmd)

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
