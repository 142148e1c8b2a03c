"""Gaussian-process baseline (scikit-learn), one GP per CTQ, tuned fairly.

Kernel: C * Matern(nu = 2.5, one length scale per design parameter: anisotropic)
+ White noise, on inputs mapped to the unit cube of the trained design space and on
targets transformed like the MLP's (log where a CTQ spans a decade, standardised).
Hyper-parameters maximise the log marginal likelihood from the default start plus
``n_restarts`` random starts (``random_state`` seeds them). Above ``max_hyper``
training designs the likelihood is maximised on a seeded random subset of that size
and the GP is then conditioned on every training design with those hyper-parameters
(each likelihood evaluation costs O(n^3): 800 designs would take ~10x the time of 400
for hyper-parameters that move little).

Prediction needs no refit and no pickle: the saved state is the fitted kernel's
hyper-parameters (JSON) and the arrays ``X_train``, ``alpha = K^-1 y`` and the Cholesky
factor ``L`` of K (``gp.npz``, read with ``allow_pickle=False``):
mean = k(x, X) alpha, var = k(x, x) - |L^-1 k(X, x)|^2 + noise (the variance of a new
label). The reported ``<ctq>_std`` is that std times a per-CTQ factor calibrated on the
closed-form leave-one-out residuals (Rasmussen & Williams 2006, sec. 5.4.2: r_i =
alpha_i / [K^-1]_ii, var_i = 1 / [K^-1]_ii), so that mean +- 1.96 std holds 95 % of
designs the GP did not see (``std_calibration.std_scale``).
"""
from __future__ import annotations

import os
import warnings

import numpy as np
from scipy.linalg import solve_triangular

from .base import Surrogate
from .std_calibration import std_scale
from .target_transform import TargetTransform

ARRAYS_FILE = "gp.npz"


def _kernel(constant, length_scale, nu, noise=None, fixed=False):
    from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel
    b = "fixed" if fixed else (1e-3, 1e3)
    k = ConstantKernel(constant, b) * Matern(length_scale=np.asarray(length_scale, float),
                                             length_scale_bounds="fixed" if fixed else (1e-2, 1e3),
                                             nu=nu)
    if noise is not None:
        k = k + WhiteKernel(noise, "fixed" if fixed else (1e-10, 1e-1))
    return k


class GaussianProcess(Surrogate):
    """Anisotropic Matern GP per CTQ.

    Kernel C * Matern(nu, ARD) + White on the unit cube (module docstring; Rasmussen &
    Williams 2006, eq 4.14 and 2.25-2.26 for the predictive mean and variance).

    Parameters
    ----------
    nu : float, default 2.5
        Matern smoothness (0.5, 1.5, 2.5 or inf).
    n_restarts : int, default 5
        Random restarts of the marginal-likelihood optimiser.
    noise : float or None, default 1e-4
        Initial white-noise level (standardised targets) [-]; None: no noise term
        (only a jitter of 1e-10).
    target_transform : {'auto', 'log', 'none'}, default 'auto'
        ``target_transform.TargetTransform``.
    random_state : int, default 0
        Seed of the restarts (and of the hyper-parameter subset).
    max_hyper : int or None, default 400
        Largest number of designs the marginal likelihood is maximised on
        (None: all of them).

    Attributes
    ----------
    kernels_ : list of dict
        Per CTQ: ``constant``, ``length_scale`` (per input, unit-cube units) and
        ``noise`` of the fitted kernel (standardised targets).
    alpha_ : list of numpy.ndarray
        Per CTQ, K^-1 z of the training designs.
    L_ : list of numpy.ndarray
        Per CTQ, the lower Cholesky factor of K.
    X_train_ : numpy.ndarray, shape (n, d)
        The training inputs (unit cube, or a hybrid's features).
    transform_ : TargetTransform
        The target transform.
    std_scale_ : numpy.ndarray, shape (k,)
        Leave-one-out factor on the predictive std [-] (``std_calibration.std_scale``).
    log_marginal_likelihood_ : list of float
        Per CTQ, at the fitted hyper-parameters.
    """

    name = "gp"
    supports_std = True
    skips_ctqs = True

    def __init__(self, nu: float = 2.5, n_restarts: int = 5, noise: float | None = 1e-4,
                 target_transform: str = "auto", random_state: int = 0,
                 max_hyper: int | None = 400):
        self.max_hyper = max_hyper
        self.nu = nu
        self.n_restarts = n_restarts
        self.noise = noise
        self.target_transform = target_transform
        self.random_state = random_state

    def _fit(self, X, Y):
        self._fit_unit(self.space_.to_unit(X), Y)

    def _fit_unit(self, U: np.ndarray, Y: np.ndarray) -> None:
        """Fit on input features ``U`` (the design on the unit cube, or those and more
        columns of a similar scale, e.g. a hybrid's ``HybridROM.features``) and CTQs
        ``Y``."""
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.gaussian_process import GaussianProcessRegressor
        self.transform_ = TargetTransform.fit(Y, self.target_transform)
        Z = self.transform_.forward(Y)
        d = U.shape[1]
        self.kernels_, self.alpha_, self.L_ = [], [], []
        self.log_marginal_likelihood_ = []
        n = len(U)
        sub = np.arange(n)
        if self.max_hyper is not None and n > self.max_hyper:
            rng = np.random.default_rng(self.random_state)
            sub = np.sort(rng.choice(n, size=int(self.max_hyper), replace=False))
        for k in range(Z.shape[1]):
            gpr = GaussianProcessRegressor(
                kernel=_kernel(1.0, np.full(d, 0.5), self.nu, self.noise),
                alpha=1e-10, normalize_y=False, n_restarts_optimizer=self.n_restarts,
                random_state=self.random_state + k)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ConvergenceWarning)
                gpr.fit(U[sub], Z[sub, k])
                if len(sub) < n:   # condition on every design, hyper-parameters kept
                    gpr = GaussianProcessRegressor(kernel=gpr.kernel_, alpha=1e-10,
                                                   normalize_y=False, optimizer=None)
                    gpr.fit(U, Z[:, k])
            kp = gpr.kernel_.get_params()
            if self.noise is not None:
                hyper = {"constant": float(kp["k1__k1__constant_value"]),
                         "length_scale": np.atleast_1d(kp["k1__k2__length_scale"]).tolist(),
                         "noise": float(kp["k2__noise_level"])}
            else:
                hyper = {"constant": float(kp["k1__constant_value"]),
                         "length_scale": np.atleast_1d(kp["k2__length_scale"]).tolist(),
                         "noise": 0.0}
            self.kernels_.append(hyper)
            self.log_marginal_likelihood_.append(float(gpr.log_marginal_likelihood_value_))
            self.alpha_.append(np.asarray(gpr.alpha_, float))
            self.L_.append(np.asarray(gpr.L_, float))
        self.X_train_ = U
        # leave-one-out calibration of the predictive std (module docstring)
        scales = []
        z_loo, s_loo = np.empty_like(Z), np.empty_like(Z)
        for k in range(Z.shape[1]):
            Linv = solve_triangular(self.L_[k], np.eye(n), lower=True, check_finite=False)
            kinv_diag = np.einsum("ij,ij->j", Linv, Linv)
            scales.append(float(std_scale((self.alpha_[k] / kinv_diag)[:, None],
                                          (1.0 / np.sqrt(kinv_diag))[:, None])[0]))
            z_loo[:, k] = Z[:, k] - self.alpha_[k] / kinv_diag
            s_loo[:, k] = scales[-1] / np.sqrt(kinv_diag)
        self.std_scale_ = np.array(scales)
        # the leave-one-out predictions themselves (hyper-parameters kept): what the
        # conformal calibration adds to the held-out designs (``Surrogate.out_of_fold``)
        self.oof_ = self.transform_.inverse(z_loo, s_loo)

    def conditioned(self, X: np.ndarray, Y: np.ndarray) -> "GaussianProcess":
        """A copy of this fitted GP conditioned on other designs ``X``, ``Y`` (arrays in
        the space's order and CTQ units): the same kernels, hyper-parameters, target
        transform and std scale, no optimiser run (a Cholesky per CTQ). What a
        cross-fitted out-of-fold prediction needs: the GP as it was fitted, without the
        designs of the fold.

        Parameters
        ----------
        X : numpy.ndarray, shape (m, d)
            Designs, columns in ``space_.names`` order, in the parameters' units.
        Y : numpy.ndarray, shape (m, k)
            Their CTQs, in CTQ units.

        Returns
        -------
        GaussianProcess
            A new fitted GP; this one is unchanged.
        """
        return self.conditioned_unit(self.space_.to_unit(np.asarray(X, float)), Y)

    def conditioned_unit(self, U: np.ndarray, Y: np.ndarray) -> "GaussianProcess":
        """``conditioned`` on input features ``U`` (as ``_fit_unit``'s).

        Parameters
        ----------
        U : numpy.ndarray, shape (m, d)
            Input features (the unit cube, or a hybrid's ``HybridROM.features``).
        Y : numpy.ndarray, shape (m, k)
            Targets, in CTQ units (or the hybrid's residual units).

        Returns
        -------
        GaussianProcess
            A new fitted GP: alpha and L recomputed on ``U`` (K + (noise + 1e-10) I,
            its Cholesky factor and K^-1 z), everything else shared with this one.

        Raises
        ------
        numpy.linalg.LinAlgError
            K is not positive definite (e.g. repeated designs without noise).
        """
        from scipy.linalg import cho_solve, cholesky
        new = GaussianProcess(**self.get_params())
        new.space_, new.version_ = self.space_, self.version_
        new.transform_, new.std_scale_ = self.transform_, self.std_scale_
        new.kernels_ = self.kernels_
        new.log_marginal_likelihood_ = self.log_marginal_likelihood_
        Z = self.transform_.forward(np.asarray(Y, float))
        new.X_train_, new.alpha_, new.L_ = U, [], []
        for k, hyper in enumerate(self.kernels_):
            K = _kernel(hyper["constant"], hyper["length_scale"], self.nu, fixed=True)(U)
            K[np.diag_indices_from(K)] += hyper["noise"] + 1e-10
            L = cholesky(K, lower=True, check_finite=False)
            new.L_.append(L)
            new.alpha_.append(cho_solve((L, True), Z[:, k], check_finite=False))
        return new

    def _predict(self, X, return_std, wanted=None):
        """Each CTQ's own GP (``wanted``: a mask over CTQS, the others left NaN)."""
        return self._predict_unit(self.space_.to_unit(X), return_std, wanted)

    def _predict_unit(self, U, return_std, wanted=None, chunk: int = 4096):
        """``_predict`` on input features ``U`` (as ``_fit_unit``'s)."""
        if len(U) > chunk:    # bound the memory of k(x, X_train)
            parts = [self._predict_unit(U[i:i + chunk], return_std, wanted)
                     for i in range(0, len(U), chunk)]
            mean = np.concatenate([m for m, _ in parts])
            return mean, (np.concatenate([s for _, s in parts]) if return_std else None)
        k_out = len(self.kernels_)
        Zm = np.full((len(U), k_out), np.nan)
        Zs = np.full((len(U), k_out), np.nan) if return_std else None
        for k, hyper in enumerate(self.kernels_):
            if wanted is not None and not wanted[k]:
                continue
            kern = _kernel(hyper["constant"], hyper["length_scale"], self.nu, fixed=True)
            Ks = kern(U, self.X_train_)
            Zm[:, k] = Ks @ self.alpha_[k]
            if return_std:
                V = solve_triangular(self.L_[k], Ks.T, lower=True, check_finite=False)
                var = hyper["constant"] - np.einsum("ij,ij->j", V, V) + hyper["noise"]
                Zs[:, k] = np.sqrt(np.maximum(var, 0.0)) * self.std_scale_[k]
        return self.transform_.inverse(Zm, Zs)

    def _save_state(self, path):
        arrays = {"X_train": self.X_train_}
        for k in range(len(self.kernels_)):
            arrays[f"alpha_{k}"] = self.alpha_[k]
            arrays[f"L_{k}"] = self.L_[k]
        np.savez(os.path.join(path, ARRAYS_FILE), **arrays)
        return {"kernels": self.kernels_, "transform": self.transform_.to_dict(),
                "arrays_file": ARRAYS_FILE,
                "log_marginal_likelihood": self.log_marginal_likelihood_,
                "std_scale": np.asarray(self.std_scale_).tolist(),
                "kernel_form": f"C * Matern(nu={self.nu}, anisotropic) + White"}

    def _load_state(self, state, path):
        with np.load(os.path.join(path, state["arrays_file"]), allow_pickle=False) as z:
            self.X_train_ = z["X_train"]
            n = len(state["kernels"])
            self.alpha_ = [z[f"alpha_{k}"] for k in range(n)]
            self.L_ = [z[f"L_{k}"] for k in range(n)]
        self.kernels_ = state["kernels"]
        self.transform_ = TargetTransform.from_dict(state["transform"])
        self.log_marginal_likelihood_ = state.get("log_marginal_likelihood")
        self.std_scale_ = np.asarray(state.get("std_scale", [1.0] * len(self.kernels_)))
