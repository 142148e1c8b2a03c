"""A local correction of the champion inside one tolerance cloud, from full-model units.

Where the full model contradicts the per-CTQ champion over the units of a tolerance
analysis, the cause can be a CTQ that varies on a finer scale than the global training
set resolves: at 710 rpm the torque ripple of the example file spreads by 0.0147 %-pt
over the units, of which a quadratic in the toleranced fields explains 13 %, while a
halved step or smoothing moves a unit's ripple by 0.002-0.003 %-pt. Adding those units to
the global data set fixes the cloud but spoils the ripple everywhere else (the GP's length
scales follow the dense cloud: hybrid R^2 0.995 -> 0.969). A correction that lives only in
the cloud does neither harm: a GP per CTQ on the residual ``full model - champion`` of
units already labelled in the cloud (an earlier ``--verify`` with another ``--seed``),
over the toleranced fields' standard scores (anisotropic Matern 5/2 plus white noise,
scikit-learn). Its standard deviation is calibrated on the GP's closed-form leave-one-out
residuals (split-conformal quantile of |r| / sd at 95 %), so that the corrected band means
what it says inside the cloud; outside the cloud the correction is not meant to be used.
"""
from __future__ import annotations

import warnings

import numpy as np
import pandas as pd

from surrogate.conformal import conformal_quantile
from surrogate.metrics import Z95

MIN_UNITS = 30
"""Fewest labelled units a local correction is fitted on."""


class LocalCorrection:
    """``model`` plus a GP of its residual over the units of data set ``units`` (a frame
    with the design parameters, the CTQs and ``status``), for tolerance file ``tf``
    centred on ``center``. Behaves as a model for ``pipelines.design.tolerance``: ``predict``,
    ``predict_array``, ``space_``, ``supports_std``, ``name``."""

    supports_std = True

    def __init__(self, model, tf, center: dict, units: pd.DataFrame, seed: int = 0):
        from scipy.linalg import solve_triangular
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

        from surrogate.data import CTQS
        self.model, self.tf, self.space_ = model, tf, model.space_
        self.name = f"{getattr(model, 'name', 'model')} + local correction"
        self.fields = [t.field for t in tf.tolerances]
        self.x0 = np.array([center[f] for f in self.fields])
        self.sd = np.array([t.sd(center[t.field]) for t in tf.tolerances])
        ok = units[units.status == "ok"]
        if len(ok) < MIN_UNITS:
            raise ValueError(f"a local correction needs at least {MIN_UNITS} labelled units "
                             f"of the cloud; the data set gives {len(ok)}")
        Z = self._scores(ok)
        P = model.predict(ok[self.space_.names], return_std=False, extrapolate=True)
        self.gps, self.scale, self.n_units = [], [], len(ok)
        self.loo = {}
        for c in CTQS:
            r = ok[c].to_numpy(float) - P[c].to_numpy(float)
            mu, sig = float(r.mean()), float(r.std()) or 1.0
            kern = (ConstantKernel(1.0, (1e-4, 1e2))
                    * Matern(np.ones(len(self.fields)), (1e-2, 1e2), nu=2.5)
                    + WhiteKernel(0.1, (1e-8, 1.0)))
            gp = GaussianProcessRegressor(kern, normalize_y=False, n_restarts_optimizer=1,
                                          random_state=seed)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ConvergenceWarning)
                gp.fit(Z, (r - mu) / sig)
            Linv = solve_triangular(gp.L_, np.eye(len(Z)), lower=True)
            kinv = np.einsum("ij,ij->j", Linv, Linv)
            loo_err = gp.alpha_ / kinv                     # residual of leave-one-out
            loo_sd = 1.0 / np.sqrt(kinv)
            q = conformal_quantile(np.abs(loo_err) / loo_sd)
            self.gps.append((gp, mu, sig))
            self.scale.append(q / Z95)
            self.loo[c] = {"rmse": float(sig * np.sqrt(np.mean(loo_err ** 2))),
                           "raw_rmse": float(np.sqrt(np.mean(r ** 2))),
                           "std_factor": q / Z95}

    def _scores(self, X) -> np.ndarray:
        return (np.asarray(X[self.fields], float) - self.x0) / self.sd

    def _correct(self, X: pd.DataFrame):
        from surrogate.data import CTQS
        Z = self._scores(X)
        mean, std = np.empty((len(X), len(CTQS))), np.empty((len(X), len(CTQS)))
        for k, ((gp, mu, sig), f) in enumerate(zip(self.gps, self.scale)):
            m, s = gp.predict(Z, return_std=True)
            mean[:, k], std[:, k] = mu + sig * m, sig * s * f
        return mean, std

    def predict(self, X: pd.DataFrame, return_std: bool = False,
                extrapolate: bool = False) -> pd.DataFrame:
        from surrogate.data import CTQS
        P = self.model.predict(X, return_std=False, extrapolate=True)
        flag = P.pop("extrapolated") if "extrapolated" in P else None
        mean, std = self._correct(X)
        out = pd.DataFrame(P[list(CTQS)].to_numpy(float) + mean, columns=list(CTQS),
                           index=X.index)
        if return_std:
            for k, c in enumerate(CTQS):
                out[f"{c}_std"] = std[:, k]
        if extrapolate:
            out["extrapolated"] = flag if flag is not None else False
        return out

    def predict_array(self, Xa: np.ndarray) -> np.ndarray:
        X = pd.DataFrame(Xa, columns=self.space_.names)
        return self.predict(X).to_numpy(float)

    def describe(self) -> str:
        parts = ", ".join(f"{c} {r['raw_rmse']:.3g} -> {r['rmse']:.3g}"
                          for c, r in self.loo.items())
        return (f"local correction on {self.n_units} full-model units of the cloud "
                f"(leave-one-out RMSE, champion -> corrected: {parts})")


def load_units(directory) -> pd.DataFrame:
    """The labelled units of a units data set (a full-model check's ``verify_units``).

    Raises
    ------
    OptionError
        Of ``local_correction``: ``directory`` is not such a data set.
    """
    import os

    from dataset import store
    if not os.path.isfile(os.path.join(directory, store.MANIFEST)):
        from pipelines.jobs.options import OptionError
        raise OptionError(f"{{local_correction}} {directory}: not a data set of labelled "
                          "units (give the verify_units directory of an earlier {verify})",
                          "local_correction", "verify")
    return store.load_dataset(directory)
