"""Key numba's on-disk cache of this package's compiled functions by its sources.

numba invalidates a cached function when its own file changes, not when a compiled
function it calls from another file does (``ripple.ripple_kernel`` calls
``low_side.low_side_pulsation``). ``highfid._numba_cache`` keys the cache by the sources
of ``highfid``; this adds a sub-folder keyed by every source file of ``surrogate``, so an
edit of either package starts a fresh cache. Must run before any ``@njit`` of this
package is applied (``surrogate/__init__.py`` imports it first).
"""
import hashlib
import os
from pathlib import Path

import numba

from highfid import _numba_cache as _highfid_cache


def configure() -> str:
    """Point numba's cache at ``highfid``'s folder / the hash of ``surrogate``'s sources.

    Returns
    -------
    str
        The folder: ``highfid._numba_cache.CACHE_DIR`` / ``surrogate-`` and the first 16
        hex digits of the SHA-256 of this package's sources.
    """
    h = hashlib.sha256()
    for f in sorted(Path(__file__).resolve().parent.glob("*.py")):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    path = os.path.join(_highfid_cache.CACHE_DIR, "surrogate-" + h.hexdigest()[:16])
    os.makedirs(path, exist_ok=True)
    numba.config.CACHE_DIR = path
    return path


CACHE_DIR = configure()
