"""The version of the installed distribution, for modules that record it (``hsc.__version__`` is this one).

A module below the package's top (trial.py, the study store) imports it from here rather than
``import hsc``, which would load the whole public API for one string.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from hsc.extras import DISTRIBUTION

try:
    __version__ = version(DISTRIBUTION)
except PackageNotFoundError:  # running from a source tree
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
