"""Hybrid model: the mean-value reduced model plus an MLP ensemble on its residual.

y = ROM(x) + r(x), where r is learned by ``mlp.MLPEnsemble`` from the training designs'
residuals y - ROM(x) (targets standardised, no log: a residual changes sign). The
physics carries the trends and the extrapolation; the network corrects what the
averaging misses. The ensemble's spread is the reported uncertainty.

Saved as a directory with ``model.json`` and the two parts in ``rom/`` and ``mlp/``.
"""
from __future__ import annotations

import os

from .base import Surrogate
from .mlp import MLPEnsemble
from .rom import MeanValueROM


class HybridROM(Surrogate):
    """ROM + MLP residual. ``mlp_params`` are passed to ``MLPEnsemble``."""

    name = "hybrid"
    supports_std = True

    def __init__(self, mlp_params: dict | None = None, rom_params: dict | None = None,
                 random_state: int = 0):
        self.mlp_params = mlp_params
        self.rom_params = rom_params
        self.random_state = random_state

    def _fit(self, X, Y):
        self.rom_ = MeanValueROM(**(self.rom_params or {}))
        self.rom_.space_, self.rom_.version_ = self.space_, self.version_
        self.rom_._fit(X, Y)
        resid = Y - self.rom_._predict(X, False)[0]
        params = {"target_transform": "none", "random_state": self.random_state}
        params.update(self.mlp_params or {})
        self.mlp_ = MLPEnsemble(**params)
        self.mlp_.space_, self.mlp_.version_ = self.space_, self.version_
        self.mlp_._fit(X, resid)

    def _predict(self, X, return_std):
        base = self.rom_._predict(X, False)[0]
        corr, std = self.mlp_._predict(X, return_std)
        return base + corr, std

    def _save_state(self, path):
        self.rom_.save(os.path.join(path, "rom"))
        self.mlp_.save(os.path.join(path, "mlp"))
        return {"parts": ["rom", "mlp"], "rom_coefficients": self.rom_.coef_}

    def _load_state(self, state, path):
        self.rom_ = MeanValueROM.load(os.path.join(path, "rom"))
        self.mlp_ = MLPEnsemble.load(os.path.join(path, "mlp"))
