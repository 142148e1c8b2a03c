"""The version of the installed package: what a data set's labels and a saved model
record of the code that made them."""
from __future__ import annotations

from importlib import metadata


def package_version() -> str:
    """Version of the installed ``hst-surrogate`` package ('unknown' when not installed).

    Returns
    -------
    str
        The version, or ``'unknown'``.
    """
    try:
        return metadata.version("hst-surrogate")
    except metadata.PackageNotFoundError:
        return "unknown"
