"""Reduced (mean-value) models and learned surrogates of the HST CTQs."""
from . import _numba_cache  # noqa: F401  (must precede every compiled module)
