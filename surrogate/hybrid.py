"""Hybrid model: the mean-value reduced model plus a learner on its residual.

y = ROM(x) + r(x), where r is learned from the training designs' residuals y - ROM(x)
(targets standardised, no log: a residual changes sign). The physics carries the trends,
the kinks it models (the relief-held start, the stalled neutral) and the extrapolation;
the learner corrects what the averaging misses, and its spread is the reported
uncertainty.

The learner (``learner``) is a Gaussian process (``gp.GaussianProcess``, the default) or
an MLP ensemble (``mlp.MLPEnsemble``). Measured on a 400-design data set
(``--n 400 --seed 3``, 340 training designs) against 396 interior and 298 boundary designs
of two other data sets: ROM + GP starting torque R^2 0.99991 / 0.99994, ROM + MLP 0.99953 /
0.99974, the GP alone 0.99984 / 0.99988 (its stationary kernel rounds the kink where the
IPOR relief starts to hold the start); the neutral pressures as the ROM's (0.9998-0.9999 /
0.9994-0.9996).

Saved as a directory with ``model.json`` and the two parts in ``rom/`` and ``gp/`` (or
``mlp/``).
"""
from __future__ import annotations

import os
import warnings

import numpy as np

from .base import Surrogate
from .gp import GaussianProcess
from .mlp import MLPEnsemble
from .rom import MeanValueROM

LEARNERS = {"gp": GaussianProcess, "mlp": MLPEnsemble}
"""The residual learners a hybrid can use, by name."""


class HybridROM(Surrogate):
    """ROM + a learner on its residual. ``learner``: 'gp' (default) or 'mlp';
    ``gp_params`` / ``mlp_params`` are passed to that learner."""

    name = "hybrid"
    supports_std = True
    skips_ctqs = True

    def __init__(self, learner: str = "gp", gp_params: dict | None = None,
                 mlp_params: dict | None = None, rom_params: dict | None = None,
                 random_state: int = 0):
        if learner not in LEARNERS:
            raise ValueError(f"hybrid learner {learner!r} is not one of {sorted(LEARNERS)}")
        self.learner = learner
        self.gp_params = gp_params
        self.mlp_params = mlp_params
        self.rom_params = rom_params
        self.random_state = random_state

    def _fit(self, X, Y):
        self.rom_ = MeanValueROM(**{"oof_folds": 0, **(self.rom_params or {})})
        self.rom_.space_, self.rom_.version_ = self.space_, self.version_
        self.rom_._fit(X, Y)
        resid = Y - self.rom_._predict(X, False)[0]
        params = {"target_transform": "none", "random_state": self.random_state}
        params.update((self.gp_params if self.learner == "gp" else self.mlp_params) or {})
        self.residual_ = LEARNERS[self.learner](**params)
        self.residual_.space_, self.residual_.version_ = self.space_, self.version_
        self.residual_._fit(X, resid)
        self.oof_ = self._out_of_fold(X, Y)

    def _out_of_fold(self, X, Y):
        """(mean, std): each design predicted by the hybrid refitted without its fold
        (``OOF_FOLDS``, the reduced model's seeded folds): the reduced model refitted, the
        GP learner conditioned on that fold-ROM's residuals with its fitted
        hyper-parameters (``GaussianProcess.conditioned``). Taking the learner's own
        leave-one-out on the ROM fitted to every design instead was optimistic where the
        ROM's refit moves more than the GP's std: on a 500-design set the starting
        torque's band, calibrated so, held 43 of 50 boundary test designs (73-94 %).
        An MLP learner keeps its own cross-fitted residual (its groups) on the full ROM."""
        from .rom import OOF_FOLDS
        oof = self.residual_.out_of_fold()
        k = OOF_FOLDS
        if self.learner != "gp" or len(X) < 5 * k:
            return None if oof is None else (self.rom_._predict(X, False)[0] + oof[0], oof[1])
        fold = np.empty(len(X), int)
        fold[np.random.default_rng(0).permutation(len(X))] = np.arange(len(X)) % k
        mean, std = np.empty_like(Y), np.empty_like(Y)
        for g in range(k):
            tr, te = fold != g, fold == g
            rom = MeanValueROM(**{"oof_folds": 0, **(self.rom_params or {})})
            rom.space_, rom.version_ = self.space_, self.version_
            with warnings.catch_warnings():    # a fold's coefficient at its bound
                warnings.simplefilter("ignore", RuntimeWarning)
                rom._fit(X[tr], Y[tr])
            gp = self.residual_.conditioned(X[tr], Y[tr] - rom._predict(X[tr], False)[0])
            corr, s = gp._predict(X[te], True)
            mean[te] = rom._predict(X[te], False)[0] + corr
            std[te] = s
        return mean, std

    def _predict(self, X, return_std, wanted=None):
        base = self.rom_._predict(X, False, wanted)[0]
        corr, std = self.residual_._predict_wanted(X, return_std, wanted)
        return base + corr, std

    def _save_state(self, path):
        self.rom_.save(os.path.join(path, "rom"))
        self.residual_.save(os.path.join(path, self.learner))
        return {"parts": ["rom", self.learner], "learner": self.learner,
                "rom_coefficients": self.rom_.coef_}

    def _load_state(self, state, path):
        # a hybrid saved before the learner was selectable has parts ["rom", "mlp"]
        self.learner = state.get("learner", "mlp")
        self.rom_ = MeanValueROM.load(os.path.join(path, "rom"))
        self.residual_ = LEARNERS[self.learner].load(os.path.join(path, self.learner))
