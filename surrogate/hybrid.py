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
from .data import CTQS
from .gp import GaussianProcess
from .mlp import ALPHA, MLPEnsemble
from .rom import MeanValueROM

LEARNERS = {"gp": GaussianProcess, "mlp": MLPEnsemble}
"""The residual learners a hybrid can use, by name."""

ROM_INPUT_CTQS = ("starting_torque_nm", "torque_ripple_pct")
"""The CTQs whose residual learner reads the reduced model's CTQs besides the design
(``HybridROM.features``); the neutral pressures' learner reads the design alone."""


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
    rom_inputs : sequence of str or bool, default ROM_INPUT_CTQS
        The CTQs whose residual learner reads the ROM's four CTQs as inputs as well
        (``features``); True for every CTQ, False or () for none.
    rom_parts : bool, default True
        Those learners also read the ROM's parts (``rom.ROM_PARTS``, ``features``); a
        model saved before this option reads none (``params_before``).

    Attributes
    ----------
    rom_ : MeanValueROM
        The fitted reduced model.
    parts_ : list of (list of int, bool)
        Per residual learner: its CTQ columns and whether it reads the ROM's CTQs.
    learners_ : list of GaussianProcess or MLPEnsemble
        The learners fitted on the ROM's residual of their columns (CTQ units).
    rom_mean_, rom_scale_ : numpy.ndarray, shape (4,)
        Mean and std of the ROM's CTQs on the training designs (CTQ units).
    parts_mean_, parts_scale_ : numpy.ndarray, shape (3,), or None
        Mean and std of the ROM's parts on the training designs [%, %, N m]
        (``rom_parts``).

    Raises
    ------
    ValueError
        ``learner`` is not one of ``LEARNERS``; ``rom_inputs`` names a CTQ that is not one.
    """

    name = "hybrid"
    supports_std = True
    skips_ctqs = True
    params_before = {"rom_parts": False}

    def __init__(self, learner: str = "gp", gp_params: dict | None = None,
                 mlp_params: dict | None = None, rom_params: dict | None = None,
                 random_state: int = 0, rom_inputs=ROM_INPUT_CTQS, rom_parts: bool = True):
        if learner not in LEARNERS:
            raise ValueError(f"hybrid learner {learner!r} is not one of {sorted(LEARNERS)}")
        self.learner = learner
        self.rom_inputs = rom_inputs
        self.rom_parts = rom_parts
        self.gp_params = gp_params
        self.mlp_params = mlp_params
        self.rom_params = rom_params
        self.random_state = random_state

    def _rom_columns(self) -> list[int]:
        """The CTQ columns whose learner reads the ROM's CTQs (``rom_inputs``: CTQ names,
        True for all, False or () for none)."""
        if self.rom_inputs is True:
            return list(range(len(CTQS)))
        unknown = [c for c in (self.rom_inputs or ()) if c not in CTQS]
        if unknown:
            raise ValueError(f"hybrid rom_inputs names {unknown}, not CTQs ({', '.join(CTQS)})")
        return [k for k, c in enumerate(CTQS) if c in (self.rom_inputs or ())]

    def _fit(self, X, Y):
        self.rom_ = MeanValueROM(**{"oof_folds": 0, **(self.rom_params or {})})
        self.rom_.space_, self.rom_.version_ = self.space_, self.version_
        self.rom_._fit(X, Y)
        with_rom = self._rom_columns()
        rom_y, parts = self.rom_.predict_parts(X, parts=self._reads_parts(with_rom))
        self.rom_mean_ = rom_y.mean(axis=0)
        self.rom_scale_ = np.where(rom_y.std(axis=0) > 0, rom_y.std(axis=0), 1.0)
        self.parts_mean_ = None if parts is None else parts.mean(axis=0)
        self.parts_scale_ = None if parts is None else \
            np.where(parts.std(axis=0) > 0, parts.std(axis=0), 1.0)
        plain = [k for k in range(Y.shape[1]) if k not in with_rom]
        self.parts_ = [(cols, rom) for cols, rom in ((plain, False), (with_rom, True)) if cols]
        params = {"target_transform": "none", "random_state": self.random_state}
        params.update((self.gp_params if self.learner == "gp" else self.mlp_params) or {})
        self.learners_ = []
        for cols, rom in self.parts_:
            learner = LEARNERS[self.learner](**self._learner_params(params, cols))
            learner.space_, learner.version_ = self.space_, self.version_
            self._fit_learner(learner, self.features(X, rom_y, rom, parts),
                              (Y - rom_y)[:, cols])
            self.learners_.append(learner)
        self.oof_ = self._out_of_fold(X, Y)

    def _reads_parts(self, with_rom=None) -> bool:
        """Whether the learners that read the ROM's CTQs read its parts too."""
        cols = self._rom_columns() if with_rom is None else with_rom
        return bool(self.rom_parts) and bool(cols)

    def _learner_params(self, params: dict, cols) -> dict:
        """The hyper-parameters of the learner of the CTQ columns ``cols``: an MLP's
        ``alpha`` given per CTQ (its default ``mlp.ALPHA``) cut to those CTQs, one
        penalty per residual network."""
        if self.learner != "mlp":
            return params
        alpha = np.atleast_1d(np.asarray(params.get("alpha", ALPHA), float))
        if len(alpha) != len(CTQS):
            return params
        return {**params, "alpha": [float(alpha[k]) for k in cols]}

    def features(self, X: np.ndarray, rom_y: np.ndarray, with_rom: bool,
                 parts: np.ndarray | None = None) -> np.ndarray:
        """A residual learner's inputs: the design on the unit cube of the trained space
        and, ``with_rom``, the reduced model's four CTQs ``rom_y`` and (``rom_parts``) its
        ``rom.ROM_PARTS`` ``parts``, standardised on the training designs. The ROM's answer
        tells the learner where it stands in the physics
        (how strong the line pulsation is against the motor's own ripple, how close the
        relief is to holding the start), which the design parameters carry only through
        the ROM's nonlinearity. On the 500-design set (``--n 500 --seed 3``, 340 training
        designs; 30 interior / 50 boundary test designs) with the ROM's CTQs for every
        residual, the ripple's R^2 rose from 0.9963 / 0.9949 to 0.9969 / 0.9973 and the
        starting torque's from 0.9999 / 0.9999 to 1.0000 / 1.0000, but the neutral
        pressures' boundary R^2 fell from 0.9998 to 0.9996 (max error 0.41 -> 0.69 psi):
        hence ``ROM_INPUT_CTQS``. The ROM's parts tell it how the ROM's answer is made up:
        the ripple's parts (``ripple_beat.RIPPLE_PARTS``: the motor's own ripple, the lines'),
        where the ripple's residual lives, and the start that no relief holds, how far a
        design is from the relief's cap, where the starting torque has its kink. On the
        issue-37 set (``--n 500 --seed 21``, 340 training designs; each CTQ's GP alone, the
        ROM fitted on every training design), with the ripple's parts the ripple's log
        marginal likelihood rose from -141.6 to -119.2, its leave-one-out R^2 from 0.99703
        to 0.99758, the held-out 30 interior / 50 boundary designs' from 0.99504 / 0.99705
        to 0.99547 / 0.99723; with the free start the starting torque's likelihood rose
        from -112.0 to -13.4, its leave-one-out R^2 from 0.99995 to 0.99998, the held-out
        designs' from 0.99994 / 0.99998 to 0.99997 / 0.99999.

        Parameters
        ----------
        X : numpy.ndarray, shape (n, d)
            Designs, columns in ``space_.names`` order, in the parameters' units.
        rom_y : numpy.ndarray, shape (n, 4)
            The fitted ROM's CTQs at those designs (psi, N m, %).
        with_rom : bool
            Append the standardised ROM CTQs.
        parts : numpy.ndarray, shape (n, 3), optional
            The ROM's ``rom.ROM_PARTS`` at those designs [%, %, N m]
            (``MeanValueROM.predict_parts``); appended standardised with ``with_rom``
            where the model reads them.

        Returns
        -------
        numpy.ndarray, shape (n, d), (n, d + 4) or (n, d + 7)
            The unit-cube coordinates [-], then (``with_rom``) the standardised ROM
            CTQs and parts [-].
        """
        u = self.space_.to_unit(X)
        if not with_rom:
            return u
        cols = [u, (rom_y - self.rom_mean_) / self.rom_scale_]
        if getattr(self, "parts_mean_", None) is not None:
            cols.append((parts - self.parts_mean_) / self.parts_scale_)
        return np.hstack(cols)

    def _fit_learner(self, learner, F, R) -> None:
        if self.learner == "gp":
            learner._fit_unit(F, R)
        else:
            learner.inputs_ = "unit"
            learner._fit_targets(F, R)

    def _learner_predict(self, learner, F, return_std):
        if self.learner == "gp":
            return learner._predict_unit(F, return_std)
        return learner._predict_scaled(F, return_std)

    def _out_of_fold(self, X, Y):
        """(mean, std): each design predicted by the hybrid refitted without its fold
        (``OOF_FOLDS``, the reduced model's seeded folds): the reduced model refitted, the
        GP learners conditioned on that fold-ROM's residuals (and, where they read them,
        its CTQs) with their fitted hyper-parameters (``GaussianProcess.conditioned_unit``).
        Taking the learner's own leave-one-out on the ROM fitted to every design instead
        was optimistic where the ROM's refit moves more than the GP's std: on a 500-design
        set the starting torque's band, calibrated so, held 43 of 50 boundary test designs
        (73-94 %). An MLP learner keeps its own cross-fitted residual (its groups) on the
        full ROM."""
        from .rom import OOF_FOLDS
        k = OOF_FOLDS
        if self.learner != "gp" or len(X) < 5 * k:
            parts = [lr.out_of_fold() for lr in self.learners_]
            if any(o is None for o in parts):
                return None
            mean = self.rom_._predict(X, False)[0].copy()
            std = np.full_like(mean, np.nan) if any(o[1] is not None for o in parts) else None
            for (cols, _), (m, sd) in zip(self.parts_, parts):
                mean[:, cols] += m
                if std is not None and sd is not None:
                    std[:, cols] = sd
            return mean, std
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
            rp = self._reads_parts()
            rom_tr, parts_tr = rom.predict_parts(X[tr], parts=rp)
            rom_te, parts_te = rom.predict_parts(X[te], parts=rp)
            for (cols, with_rom), learner in zip(self.parts_, self.learners_):
                gp = learner.conditioned_unit(self.features(X[tr], rom_tr, with_rom, parts_tr),
                                              (Y[tr] - rom_tr)[:, cols])
                corr, s = gp._predict_unit(self.features(X[te], rom_te, with_rom, parts_te),
                                           True)
                mean[np.ix_(te, cols)] = rom_te[:, cols] + corr
                std[np.ix_(te, cols)] = s
        return mean, std

    def _predict(self, X, return_std, wanted=None):
        if getattr(self, "legacy_", False):      # saved before the learners per CTQ group
            base = self.rom_._predict(X, False, wanted)[0]
            corr, std = self.learners_[0]._predict_wanted(X, return_std, wanted)
            return base + corr, std
        # the ROM's every CTQ and its parts where a wanted learner reads them, else only
        # the wanted CTQs (a champion that asks this model for a neutral pressure alone
        # does not pay for the ROM's ripple and start)
        reads = any(r and (wanted is None or np.any(np.asarray(wanted)[cols]))
                    for cols, r in self.parts_)
        base, parts = self.rom_.predict_parts(
            X, None if reads else wanted,
            parts=reads and getattr(self, "parts_mean_", None) is not None)
        mean = base.copy()
        std = np.full_like(base, np.nan) if return_std else None
        for (cols, with_rom), learner in zip(self.parts_, self.learners_):
            if wanted is not None and not np.any(np.asarray(wanted)[cols]):
                continue
            corr, s = self._learner_predict(learner, self.features(X, base, with_rom, parts),
                                            return_std)
            mean[:, cols] += corr
            if return_std:
                std[:, cols] = s
        return mean, std

    def _save_state(self, path):
        self.rom_.save(os.path.join(path, "rom"))
        dirs = []
        for (cols, with_rom), learner in zip(self.parts_, self.learners_):
            dirs.append(f"{self.learner}_rom" if with_rom else self.learner)
            learner.save(os.path.join(path, dirs[-1]))
        return {"parts": ["rom", *dirs], "learner": self.learner,
                "rom_coefficients": self.rom_.coef_,
                "learners": [{"dir": d, "ctqs": [CTQS[k] for k in cols], "rom_inputs": r}
                             for d, (cols, r) in zip(dirs, self.parts_)],
                "rom_mean": self.rom_mean_.tolist(), "rom_scale": self.rom_scale_.tolist(),
                "parts_mean": None if self.parts_mean_ is None else self.parts_mean_.tolist(),
                "parts_scale": None if self.parts_scale_ is None else self.parts_scale_.tolist()}

    def _load_state(self, state, path):
        # a hybrid saved before the learner was selectable has parts ["rom", "mlp"]
        self.learner = state.get("learner", "mlp")
        self.rom_ = MeanValueROM.load(os.path.join(path, "rom"))
        if "learners" not in state:      # one learner on the design for every CTQ
            self.legacy_ = True
            self.parts_ = [(list(range(len(CTQS))), False)]
            self.learners_ = [LEARNERS[self.learner].load(os.path.join(path, self.learner))]
            return
        self.parts_ = [([CTQS.index(c) for c in d["ctqs"]], bool(d["rom_inputs"]))
                       for d in state["learners"]]
        self.learners_ = [LEARNERS[self.learner].load(os.path.join(path, d["dir"]))
                          for d in state["learners"]]
        self.rom_mean_ = np.asarray(state["rom_mean"], float)
        self.rom_scale_ = np.asarray(state["rom_scale"], float)
        pm, ps = state.get("parts_mean"), state.get("parts_scale")
        self.parts_mean_ = None if pm is None else np.asarray(pm, float)
        self.parts_scale_ = None if ps is None else np.asarray(ps, float)
