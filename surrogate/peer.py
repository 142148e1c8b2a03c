"""The off-the-shelf peer every accuracy report scores beside the toolkit's models:
scikit-learn's ``GaussianProcessRegressor`` fitted the standard way.

One GP per CTQ on inputs mapped to the unit cube of the trained space, targets
standardised by the regressor itself (``normalize_y``), kernel
``ConstantKernel * RBF(ARD, one length scale per parameter) + WhiteKernel``, the marginal
likelihood maximised from the default start and ``n_restarts`` random ones (scikit-learn's
own optimiser). No reduced model, no log targets, no calibrated band: what a user who
reached for the library would get. It is scored, never saved, registered or chosen by the
champion (``pipelines.jobs.evaluation.evaluate_models``).
"""
from __future__ import annotations

import warnings

import numpy as np

from .base import Surrogate

PEER_NAME = "peer_sklearn_gp"


class SklearnGP(Surrogate):
    """scikit-learn's GP with an ARD RBF kernel, per CTQ (module docstring).

    Parameters
    ----------
    n_restarts : int, default 3
        Random restarts of the marginal-likelihood optimiser
        (``GaussianProcessRegressor(n_restarts_optimizer=...)``).
    random_state : int, default 0
        Seed of the restarts (CTQ k uses ``random_state + k``).

    Attributes
    ----------
    gprs_ : list of sklearn.gaussian_process.GaussianProcessRegressor
        The fitted regressor of each CTQ.
    """

    name = PEER_NAME
    supports_std = True

    def __init__(self, n_restarts: int = 3, random_state: int = 0):
        self.n_restarts = n_restarts
        self.random_state = random_state

    def _fit(self, X, Y):
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel
        U = self.space_.to_unit(X)
        d = U.shape[1]
        self.gprs_ = []
        for k in range(Y.shape[1]):
            kernel = ConstantKernel(1.0, (1e-3, 1e3)) * RBF(np.ones(d), (1e-2, 1e3)) \
                + WhiteKernel(1e-5, (1e-10, 1e-1))
            gpr = GaussianProcessRegressor(kernel, normalize_y=True,
                                           n_restarts_optimizer=self.n_restarts,
                                           random_state=self.random_state + k)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ConvergenceWarning)
                gpr.fit(U, Y[:, k])
            self.gprs_.append(gpr)

    def _predict(self, X, return_std):
        U = self.space_.to_unit(X)
        out = [g.predict(U, return_std=return_std) for g in self.gprs_]
        if return_std:
            return (np.column_stack([m for m, _ in out]), np.column_stack([s for _, s in out]))
        return np.column_stack(out), None

    def _save_state(self, path):
        raise NotImplementedError("the peer is scored, not saved")
