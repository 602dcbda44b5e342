"""approxlab: fitted tables plus shader code for expensive rendering functions.

The cycle of Pesce & Iwanicki (SIGGRAPH 2015): acquire -> visualize -> model -> fit -> validate.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("approxlab")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
