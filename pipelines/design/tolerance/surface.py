"""Predictions over a tolerance cloud: on the model, or on a cubic response surface of it.

``predict`` gives the model's means and stds of units (with the count of units outside the
trained space); ``ResponseSurface`` stands in for the per-CTQ champion inside one cloud
when it reproduces it to ``SURFACE_TOL`` of the model's own error.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from pipelines.design.tolerance.sampling import unit_cube_sample, units_from_cube

SURFACE_FIT = 512
SURFACE_CHECK = 256
SURFACE_TOL = 0.1
"""Largest error of the response surface against the model, as a share of the model's
median std (of the CTQ's spread for a model without one): well below the model's own
error, so the surface adds nothing to the answer's uncertainty."""


class ResponseSurface:
    """A full cubic polynomial in the toleranced fields' standard scores, fitted by least
    squares to the model's means (and stds) on ``SURFACE_FIT`` units of the tolerance
    distribution and checked on ``SURFACE_CHECK`` others: the per-CTQ champion costs
    about 0.5 ms a unit (the reduced model's balance), the surface a few microseconds,
    so that 10^6 units cost less CPU than one full-model design. ``check`` holds, per
    CTQ, the largest error on the check units; ``ok`` whether every CTQ meets
    ``SURFACE_TOL`` (else ``predict`` goes to the model itself)."""

    def __init__(self, model, tf, space, center: dict, seed: int = 0):
        from itertools import combinations_with_replacement
        self.model, self.tf, self.space, self.center = model, tf, space, center
        d = len(tf.tolerances)
        self.terms = [()] + [c for k in (1, 2, 3)
                             for c in combinations_with_replacement(range(d), k)]
        index = {t: k for k, t in enumerate(self.terms)}
        self._parent = [0] + [index[t[:-1]] for t in self.terms[1:]]
        self.x0 = np.array([center[t.field] for t in tf.tolerances])
        self.sd = np.array([t.sd(center[t.field]) for t in tf.tolerances])
        u = unit_cube_sample(d, SURFACE_FIT + SURFACE_CHECK, seed + 104729)
        X = units_from_cube(tf, space, center, u)
        P, _ = predict(model, X)
        self.columns = list(P.columns)
        A = self._features(self._scores(X)).T
        fit, chk = slice(0, SURFACE_FIT), slice(SURFACE_FIT, None)
        self.coef, *_ = np.linalg.lstsq(A[fit], P.to_numpy(float)[fit], rcond=None)
        err = np.abs(A[chk] @ self.coef - P.to_numpy(float)[chk])
        self.check, self.ok = {}, True
        from surrogate.data import CTQS
        for c in CTQS:
            j = self.columns.index(c)
            ref = (float(np.median(P[f"{c}_std"])) if f"{c}_std" in P
                   else float(P[c].std()) or 1.0)
            e = float(err[:, j].max())
            self.check[c] = {"max_error": e, "reference": ref, "ratio": e / ref}
            self.ok &= e <= SURFACE_TOL * ref
        self.n_model_evaluations = len(X)

    def _features(self, Z: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """(terms, n) monomials of the standard scores ``Z`` (n, d), each the product of a
        lower one (the term without its last factor) and one score (into ``out``)."""
        A = np.empty((len(self.terms), len(Z))) if out is None else out[:, :len(Z)]
        A[0] = 1.0
        Zt = np.ascontiguousarray(Z.T)
        for k, t in enumerate(self.terms[1:], 1):
            np.multiply(A[self._parent[k]], Zt[t[-1]], out=A[k])
        return A

    def _scores(self, X: pd.DataFrame) -> np.ndarray:
        return (X[[t.field for t in self.tf.tolerances]].to_numpy(float) - self.x0) / self.sd

    def predict(self, X: pd.DataFrame, chunk: int = 2048) -> pd.DataFrame:
        """The surface's means and stds of units ``X``, in chunks that stay in cache."""
        Z = self._scores(X)
        out = np.empty((len(Z), len(self.columns)))
        cT = np.ascontiguousarray(self.coef.T)
        buf = np.empty((len(self.terms), chunk))
        for i in range(0, len(Z), chunk):
            out[i:i + chunk] = (cT @ self._features(Z[i:i + chunk], buf)).T
        return pd.DataFrame(out, columns=self.columns)


def predict(model, X: pd.DataFrame, surface: "ResponseSurface | None" = None
            ) -> tuple[pd.DataFrame, int]:
    """(predictions with ``<ctq>_std`` where the model has them, units extrapolated): on
    ``surface`` when it is given and passed its check, else on the model itself.

    Parameters
    ----------
    model : Surrogate
    X : pandas.DataFrame
        The units.
    surface : ResponseSurface, optional

    Returns
    -------
    (pandas.DataFrame, int)
    """
    if surface is not None and surface.ok:     # only the toleranced fields move
        dims = {d.name: d for d in model.space_.dims}
        out = np.zeros(len(X), bool)
        for t in surface.tf.tolerances:
            x = X[t.field].to_numpy()
            out |= (x < dims[t.field].lo) | (x > dims[t.field].hi)
        return surface.predict(X), int(out.sum())
    P = model.predict(X, return_std=model.supports_std, extrapolate=True)
    n_out = int(P.pop("extrapolated").sum())
    return P.reset_index(drop=True), n_out
