"""Built units: draws of the tolerance distributions around a design.

A scrambled Sobol' sequence on the unit cube (``unit_cube_sample``) is mapped through a
Gaussian copula for correlated fields and each field's inverse CDF (``to_fields``; the
distributions are ``tolerance_file.Tolerance``'s) into units, one row each of the model's
design parameters (``units``).
"""
from __future__ import annotations

import numpy as np
import pandas as pd

def unit_cube_sample(d: int, n: int, seed: int) -> np.ndarray:
    """(n, d) points of a scrambled Sobol' sequence (Owen scrambling, seeded), strictly
    inside (0, 1)."""
    import warnings

    from scipy.stats import qmc
    with warnings.catch_warnings():      # n need not be a power of two
        warnings.simplefilter("ignore", UserWarning)
        u = qmc.Sobol(d, scramble=True, seed=seed).random(n)
    return np.clip(u, 1e-12, 1.0 - 1e-12)


def to_fields(tf, center: dict, u: np.ndarray) -> np.ndarray:
    """Unit-cube points ``u`` (columns in ``tf.fields`` order) to field values: the copula
    first (normal scores correlated by the Cholesky factor of ``tf.correlation_matrix``),
    then each field's inverse CDF."""
    from scipy.special import ndtr, ndtri
    if tf.correlation:
        L = np.linalg.cholesky(tf.correlation_matrix())
        u = np.clip(ndtr(ndtri(u) @ L.T), 1e-12, 1.0 - 1e-12)
    return np.column_stack([t.ppf(center[t.field], u[:, j])
                            for j, t in enumerate(tf.tolerances)])


def units(tf, space, center: dict, n: int, seed: int = 0) -> pd.DataFrame:
    """``n`` built units: one row each, the model's design parameters (``space.names``),
    the toleranced ones drawn, the others at the design's value.

    Parameters
    ----------
    tf : tolerance_file.ToleranceFile
    space : InputSpace
        The model's design space.
    center : dict
        The design.
    n, seed : int

    Returns
    -------
    pandas.DataFrame
    """
    return units_from_cube(tf, space, center, unit_cube_sample(len(tf.tolerances), n, seed))


def units_from_cube(tf, space, center: dict, u: np.ndarray) -> pd.DataFrame:
    """The units of unit-cube points ``u`` (``to_fields``), as ``units`` gives them."""
    vals = to_fields(tf, center, u)
    X = pd.DataFrame({nm: np.full(len(u), float(center[nm])) for nm in space.names})
    for j, t in enumerate(tf.tolerances):
        X[t.field] = vals[:, j]
    return X


def fields_of_normal(tf, center: dict, z: np.ndarray) -> np.ndarray:
    """Field values of standard-normal points ``z`` (the copula's independent scores)."""
    from scipy.special import ndtr
    if tf.correlation:
        z = z @ np.linalg.cholesky(tf.correlation_matrix()).T
    u = np.clip(ndtr(z), 1e-15, 1.0 - 1e-15)
    return np.column_stack([t.ppf(center[t.field], u[:, j])
                            for j, t in enumerate(tf.tolerances)])


def designs_of_fields(tf, space, center: dict, vals: np.ndarray) -> np.ndarray:
    """(n, d) designs of the model's parameters: the toleranced fields at ``vals``, the
    others at ``center``, clipped to the trained space."""
    X = np.tile([float(center[nm]) for nm in space.names], (len(vals), 1))
    for j, t in enumerate(tf.tolerances):
        X[:, space.names.index(t.field)] = vals[:, j]
    return np.clip(X, [d.lo for d in space.dims], [d.hi for d in space.dims])

