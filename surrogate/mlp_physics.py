"""Physics-informed MLP: an MLP ensemble that also reads the reduced model's CTQs.

y = ROM(x) + N([u(x), s z_ROM(x)]), where u(x) are the design parameters on the unit
cube of the trained space, z_ROM(x) the reduced model's four CTQs and its parts
(``rom.ROM_PARTS``: the ripple's two parts, the start that no relief holds;
``rom_parts``) standardised on the training designs, s = ``rom_input_scale`` (how large
the ROM's answers enter the first layer: ``PhysicsMLP._features``), and N an
``mlp.MLPEnsemble``
trained on the residual y - ROM(x) (targets
standardised, no log: a residual changes sign). The reduced model knows the regime the
plain MLP has to learn from the data (the stalled motor's neutral pressure, the
relief-held start): its CTQs carry the kink as an input, and its prediction carries the
trend. The MLP corrects what the averaging misses; its ensemble spread, calibrated on its
cross-fitted groups' out-of-fold residuals (``MLPEnsemble``), is the reported
uncertainty.

The difference from ``hybrid.HybridROM(learner="mlp")``: the learner sees the reduced
model's answers as inputs as well as the design, so it can correct as a function of the
regime (a residual that depends on how far the motor is from stalling), not of the design
parameters alone.

Saved as a directory with ``model.json`` and the two parts in ``rom/`` and ``net/``.
"""
from __future__ import annotations

import os

import numpy as np

from .base import Surrogate
from .data import CTQS
from .mlp import MLPEnsemble
from .rom import MeanValueROM


NET_DEFAULTS = {"solver": "adam", "hidden": (64, 64), "per_target": True,
                "max_epochs": 3000, "patience": 300}
"""The residual network's settings (``mlp_params`` override them). Adam per CTQ was
chosen on out-of-fold NRMSE of a 500-design set among Adam 32 x 32 and L-BFGS 32 x 32 /
64 x 64 at alpha 1e-4, 1e-3, 1e-2 (0.0355 against 0.038-0.046). With the ROM's ripple
parts among the inputs (``rom_parts``), on the issue-37 set (``--n 500 --seed 21``, 340
training designs) the out-of-fold ripple R^2 of Adam 64 x 64 is 0.99177, of 32 x 32
0.99119 (0.98925 without the parts), 32 x 32 with 4 members 0.99165, 32 x 32 x 32
0.99169, full-batch L-BFGS 32 x 32 x 32 at the plain MLP's alphas 0.99044; the other
CTQs' within 1e-4 of each other. (All with the design on [-1, 1] and the ROM's answers
unscaled, before ``ROM_INPUT_SCALE``.)"""

ROM_INPUT_SCALE = 0.25
"""The factor on the standardised ROM answers the residual network reads, with the design
on the unit cube. Chosen on out-of-fold ripple R^2 (interior / boundary training designs,
mean of network seeds 0 and 1) of the issue-37 set's 340 training designs (``--n 500
--seed 21``), the neutral pressures' and start's within 1e-4 everywhere: the design on
[-1, 1] with the ROM's answers as they are (before) 0.99199 / 0.99044; on the unit cube
with factor 0.5 0.99415 / 0.99353, 0.25 0.99492 / 0.99388, 0.125 0.99503 / 0.99361; the
design on [-0.5, 0.5] with 0.5 0.99359 / 0.99250 (seed 0). Smaller inputs start the tanh
units in their linear range, so Adam with early stopping ends on a smoother correction
(the unit cube helped the plain MLP the same way: ``MLPEnsemble._inputs``). Full-data
members (Adam on every design for the groups' median stopping epoch, a prototype not
kept) did not help the inputs of before: 2, 5, 10 of them against the groups' mean, the
30 interior / 50 boundary test designs' ripple R^2 within 0.0012 (seed 0). Held out
(``python benchmarks/peers.py --dataset d500 --models m500s --seeds 3 --verify v300 --fit
mlp_physics``), the ripple's R^2 on d500's 30 interior / 50 boundary test designs went
from 0.9920 / 0.9886 to 0.9940 / 0.9929, on the 150 / 150 designs of a set made only to
check (``--n 300 --seed 77 --boundary-share 0 --boundary-test 0.5``) from 0.9935 / 0.9886
to 0.9955 / 0.9932; the other CTQs' within 1e-4."""


class PhysicsMLP(Surrogate):
    """ROM + an MLP ensemble on [design, ROM CTQs] learning the ROM's residual.
    ``mlp_params`` go to the ``MLPEnsemble``, ``rom_params`` to the reduced model.

    y = ROM(x) + N([u(x), z_ROM(x)]) (module docstring).

    Parameters
    ----------
    mlp_params : dict, optional
        Keyword arguments of ``mlp.MLPEnsemble``, over ``NET_DEFAULTS``,
        ``target_transform='none'`` and ``random_state``.
    rom_params : dict, optional
        Keyword arguments of ``rom.MeanValueROM`` (its ``oof_folds`` defaults to 0).
    random_state : int, default 0
        Seed of the networks.
    rom_parts : bool, default True
        The network also reads the ROM's parts (``rom.ROM_PARTS``); a model saved before
        this option reads none (``params_before``).
    design_inputs : {'unit', 'pm1'}, default 'unit'
        The design enters on the unit cube of the trained space, or on [-1, 1] (a model
        saved before this option: ``params_before``).
    rom_input_scale : float, default ``ROM_INPUT_SCALE``
        Factor on the standardised ROM answers the network reads (1.0 for a model saved
        before this option).

    Attributes
    ----------
    rom_ : MeanValueROM
        The fitted reduced model.
    net_ : MLPEnsemble
        The ensemble fitted on the ROM's residual (CTQ units).
    rom_mean_, rom_scale_ : numpy.ndarray, shape (4,) or (7,)
        Mean and std of the ROM's CTQs (and parts, ``rom_parts``) on the training
        designs (CTQ units, %).
    """

    name = "mlp_physics"
    supports_std = True
    params_before = {"rom_parts": False, "design_inputs": "pm1", "rom_input_scale": 1.0}

    def __init__(self, mlp_params: dict | None = None, rom_params: dict | None = None,
                 random_state: int = 0, rom_parts: bool = True, design_inputs: str = "unit",
                 rom_input_scale: float = ROM_INPUT_SCALE):
        self.mlp_params = mlp_params
        self.rom_params = rom_params
        self.random_state = random_state
        self.rom_parts = rom_parts
        self.design_inputs = design_inputs
        self.rom_input_scale = rom_input_scale

    def _rom_answers(self, X: np.ndarray, parts: bool):
        """(the ROM's CTQs (n, 4), what the network reads of the ROM (n, 4) or (n, 7): its
        CTQs and, with ``parts``, its ``rom.ROM_PARTS``)."""
        rom_y, extra = self.rom_.predict_parts(X, parts=parts)
        return rom_y, (rom_y if extra is None else np.hstack([rom_y, extra]))

    def _features(self, X: np.ndarray, rom_in: np.ndarray) -> np.ndarray:
        """[u(x) on the unit cube (``design_inputs``), ``rom_input_scale`` times the ROM's
        answers ``rom_in`` standardised on the training designs] (``ROM_INPUT_SCALE``)."""
        u = self.space_.to_unit(X)
        if self.design_inputs == "pm1":
            u = 2.0 * u - 1.0
        z = (rom_in - self.rom_mean_) / self.rom_scale_
        return np.hstack([u, float(self.rom_input_scale) * z])

    def _fit(self, X, Y):
        if self.design_inputs not in ("unit", "pm1"):
            raise ValueError(f"design_inputs {self.design_inputs!r} is not 'unit' or 'pm1'")
        scale = self.rom_input_scale
        if isinstance(scale, bool) or not isinstance(scale, (int, float)) \
                or not np.isfinite(scale) or scale <= 0:
            raise ValueError(f"rom_input_scale must be a number > 0, got {scale!r}")
        self.rom_ = MeanValueROM(**{"oof_folds": 0, **(self.rom_params or {})})
        self.rom_.space_, self.rom_.version_ = self.space_, self.version_
        self.rom_._fit(X, Y)
        rom_y, rom_in = self._rom_answers(X, bool(self.rom_parts))
        self.rom_mean_ = rom_in.mean(axis=0)
        self.rom_scale_ = np.where(rom_in.std(axis=0) > 0, rom_in.std(axis=0), 1.0)
        params = {"target_transform": "none", "random_state": self.random_state,
                  **NET_DEFAULTS}
        params.update(self.mlp_params or {})
        self.net_ = MLPEnsemble(**params)
        self.net_.space_, self.net_.version_ = self.space_, self.version_
        self.net_._fit_targets(self._features(X, rom_in), Y - rom_y)
        oof = self.net_.out_of_fold()
        self.oof_ = None if oof is None else (rom_y + oof[0], oof[1])

    def _predict(self, X, return_std):
        # the fitted network reads the parts where its standardisation has their columns
        rom_y, rom_in = self._rom_answers(X, len(self.rom_mean_) > len(CTQS))
        corr, std = self.net_._predict_scaled(self._features(X, rom_in), return_std)
        return rom_y + corr, std

    def _save_state(self, path):
        self.rom_.save(os.path.join(path, "rom"))
        self.net_.save(os.path.join(path, "net"))
        return {"parts": ["rom", "net"], "rom_mean": self.rom_mean_.tolist(),
                "rom_scale": self.rom_scale_.tolist(), "rom_coefficients": self.rom_.coef_}

    def _load_state(self, state, path):
        self.rom_ = MeanValueROM.load(os.path.join(path, "rom"))
        self.net_ = MLPEnsemble.load(os.path.join(path, "net"))
        self.rom_mean_ = np.asarray(state["rom_mean"], float)
        self.rom_scale_ = np.asarray(state["rom_scale"], float)
