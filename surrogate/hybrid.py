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
    ``gp_params`` / ``mlp_params`` are passed to that learner.

    y = ROM(x) + r(x) (module docstring).

    Parameters
    ----------
    learner : {'gp', 'mlp'}, default 'gp'
        The residual learner (``LEARNERS``).
    gp_params : dict, optional
        Keyword arguments of ``gp.GaussianProcess`` (over ``target_transform='none'``
        and ``random_state``).
    mlp_params : dict, optional
        Keyword arguments of ``mlp.MLPEnsemble``, likewise.
    rom_params : dict, optional
        Keyword arguments of ``rom.MeanValueROM`` (its ``oof_folds`` defaults to 0).
    random_state : int, default 0
        Seed of the learner.
    rom_inputs : bool, default False
        Give the learner the ROM's four CTQs as inputs as well (``features``).

    Attributes
    ----------
    rom_ : MeanValueROM
        The fitted reduced model.
    residual_ : GaussianProcess or MLPEnsemble
        The learner fitted on the ROM's residual (CTQ units).
    features_ : str
        'design' or 'design+rom'.
    rom_mean_, rom_scale_ : numpy.ndarray, shape (4,)
        Mean and std of the ROM's CTQs on the training designs (CTQ units).

    Raises
    ------
    ValueError
        ``learner`` is not one of ``LEARNERS``.
    """

    name = "hybrid"
    supports_std = True
    skips_ctqs = True

    def __init__(self, learner: str = "gp", gp_params: dict | None = None,
                 mlp_params: dict | None = None, rom_params: dict | None = None,
                 random_state: int = 0, rom_inputs: bool = False):
        if learner not in LEARNERS:
            raise ValueError(f"hybrid learner {learner!r} is not one of {sorted(LEARNERS)}")
        self.learner = learner
        self.rom_inputs = rom_inputs
        self.gp_params = gp_params
        self.mlp_params = mlp_params
        self.rom_params = rom_params
        self.random_state = random_state

    def _fit(self, X, Y):
        self.rom_ = MeanValueROM(**{"oof_folds": 0, **(self.rom_params or {})})
        self.rom_.space_, self.rom_.version_ = self.space_, self.version_
        self.rom_._fit(X, Y)
        rom_y = self.rom_._predict(X, False)[0]
        self.features_ = "design+rom" if self.rom_inputs else "design"
        self.rom_mean_ = rom_y.mean(axis=0)
        self.rom_scale_ = np.where(rom_y.std(axis=0) > 0, rom_y.std(axis=0), 1.0)
        params = {"target_transform": "none", "random_state": self.random_state}
        params.update((self.gp_params if self.learner == "gp" else self.mlp_params) or {})
        self.residual_ = LEARNERS[self.learner](**params)
        self.residual_.space_, self.residual_.version_ = self.space_, self.version_
        self._fit_learner(self.residual_, self.features(X, rom_y), Y - rom_y)
        self.oof_ = self._out_of_fold(X, Y)

    def features(self, X: np.ndarray, rom_y: np.ndarray) -> np.ndarray:
        """The residual learner's inputs: the design on the unit cube of the trained space
        and, with ``rom_inputs`` (``features_`` "design+rom"), the reduced model's four CTQs
        ``rom_y`` standardised on the training designs. The ROM's answer tells the learner
        where it stands in the physics (how far from the stall, how strong the line
        pulsation is against the motor's own ripple), which the design parameters carry
        only through the ROM's nonlinearity: on the 500-design set (``--n 500 --seed 3``,
        340 training designs) the ripple's R^2 rose from 0.9963 / 0.9949 (interior /
        boundary test designs) to 0.9969 / 0.9974 with them (scikit-learn GP, Matern 5/2
        ARD, on the residual).

        Parameters
        ----------
        X : numpy.ndarray, shape (n, d)
            Designs, columns in ``space_.names`` order, in the parameters' units.
        rom_y : numpy.ndarray, shape (n, 4)
            The fitted ROM's CTQs at those designs (psi, N m, %).

        Returns
        -------
        numpy.ndarray, shape (n, d) or (n, d + 4)
            The unit-cube coordinates [-], then (with ``rom_inputs``) the standardised
            ROM CTQs [-].
        """
        u = self.space_.to_unit(X)
        if getattr(self, "features_", "design") == "design":
            return u
        return np.hstack([u, (rom_y - self.rom_mean_) / self.rom_scale_])

    def _fit_learner(self, learner, F, R) -> None:
        if self.learner == "gp":
            learner._fit_unit(F, R)
        else:
            learner.inputs_ = "unit"
            learner._fit_targets(F, R)

    def _learner_predict(self, learner, F, return_std, wanted=None):
        if self.learner == "gp":
            return learner._predict_unit(F, return_std, wanted)
        return learner._predict_scaled(F, return_std)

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
            rom_tr, rom_te = rom._predict(X[tr], False)[0], rom._predict(X[te], False)[0]
            gp = self.residual_.conditioned_unit(self.features(X[tr], rom_tr), Y[tr] - rom_tr)
            corr, s = gp._predict_unit(self.features(X[te], rom_te), True)
            mean[te] = rom_te + corr
            std[te] = s
        return mean, std

    def _predict(self, X, return_std, wanted=None):
        if getattr(self, "features_", "design") == "design":
            base = self.rom_._predict(X, False, wanted)[0]
            corr, std = self.residual_._predict_wanted(X, return_std, wanted)
            return base + corr, std
        base = self.rom_._predict(X, False)[0]         # every CTQ: they are inputs
        corr, std = self._learner_predict(self.residual_, self.features(X, base), return_std,
                                          wanted)
        return base + corr, std

    def _save_state(self, path):
        self.rom_.save(os.path.join(path, "rom"))
        self.residual_.save(os.path.join(path, self.learner))
        state = {"parts": ["rom", self.learner], "learner": self.learner,
                 "rom_coefficients": self.rom_.coef_, "features": self.features_}
        if self.features_ != "design":
            state.update(rom_mean=self.rom_mean_.tolist(), rom_scale=self.rom_scale_.tolist())
        return state

    def _load_state(self, state, path):
        # a hybrid saved before the learner was selectable has parts ["rom", "mlp"]
        self.learner = state.get("learner", "mlp")
        self.rom_ = MeanValueROM.load(os.path.join(path, "rom"))
        self.residual_ = LEARNERS[self.learner].load(os.path.join(path, self.learner))
        self.features_ = state.get("features", "design")   # saved before ROM inputs
        if self.features_ != "design":
            self.rom_mean_ = np.asarray(state["rom_mean"], float)
            self.rom_scale_ = np.asarray(state["rom_scale"], float)
