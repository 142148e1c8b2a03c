"""Options of every compiled kernel of ``highfid``.

cache: compiled code is kept on disk (``_numba_cache``), so only the first call compiles.
error_model="numpy": a division by zero gives inf/nan (caught by the integrator's
finiteness check) instead of a Python exception, which removes a branch from every
division in the inner loop. fastmath allows contraction (FMA) and reciprocal/approximate
math but keeps IEEE semantics for NaN and inf, which the integrator relies on.
"""
JIT = dict(cache=True, error_model="numpy", fastmath={"contract", "arcp", "afn", "nsz"})
