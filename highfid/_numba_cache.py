"""Point numba's on-disk cache at a folder keyed by the hash of this package's sources.

numba invalidates a cached kernel when the file that defines it changes, but not when a
function it calls from another file does: ``integrator.integrate`` would keep running a
stale ``circuit.evaluate``. Keying the cache folder by every source file of ``highfid``
makes any edit start a fresh cache, while unchanged sources reuse the compiled code
(only the first call compiles). Must run before any ``@njit(**JIT)`` is applied.
"""
import hashlib
import os
from pathlib import Path

import numba


def configure() -> str:
    """Point numba's cache at a folder keyed by every source file of ``highfid``.

    Returns
    -------
    str
        The folder: ``$HST_NUMBA_CACHE`` (default ``~/.cache/hst-highfid``) / the first 16
        hex digits of the sources' SHA-256.
    """
    here = Path(__file__).resolve().parent
    h = hashlib.sha256(numba.__version__.encode())
    for f in sorted(here.glob("*.py")):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    base = os.environ.get("HST_NUMBA_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "hst-highfid")
    path = os.path.join(base, h.hexdigest()[:16])
    os.makedirs(path, exist_ok=True)
    numba.config.CACHE_DIR = path
    return path


CACHE_DIR = configure()
