"""cncilc: spatial iterative learning control of five-axis contour errors, through G-code."""

from .errors import CncIlcError

__all__ = ["CncIlcError", "__version__"]
__version__ = "0.1.0"
