"""The ``cncilc`` command line: one module per command group, the options they share in
:mod:`.options`, the group and its error handling in :mod:`.main`.

The commands parse arguments, call the library and print; the library never imports click.
"""

from .main import main

__all__ = ["main"]
