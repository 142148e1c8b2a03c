"""The one interface every CTQ model implements (reduced, learned or hybrid).

Shape (scikit-learn's estimator contract, SMT's public/private predict):

* ``__init__`` only stores hyper-parameters; ``fit(X, Y)`` learns, sets attributes that
  end in ``_`` and returns ``self``; randomness comes through ``random_state``.
* ``predict(X)`` is public and validates: X must be a DataFrame whose columns are
  exactly the design space the model was trained on (missing or unknown columns raise
  ``ValueError`` naming them), finite, and inside the trained box. Outside the box the
  model raises ``ExtrapolationError``, unless ``extrapolate=True``, which predicts and
  adds a boolean ``extrapolated`` column. Then it calls the private ``_predict`` on the
  validated array. The result is a DataFrame of the four CTQ columns, plus
  ``<ctq>_std`` when the model supports uncertainty and ``return_std=True``;
  ``ctqs=[...]`` asks for some of them only (a model whose CTQs are separate pieces of
  work, the reduced model's groups, then skips the others: ``skips_ctqs``).
* ``save(path)`` writes a directory: ``model.json`` (class, name, package version,
  design space, hyper-parameters, learned state) plus array files where needed; no
  pickle. ``surrogate.registry.load_model(path)`` reads it back (the class the file names,
  from the registry, then that class's ``load``) and warns when the package version
  differs.
"""
from __future__ import annotations

import pickle
import os
import warnings
import zipfile

import numpy as np
import pandas as pd

from highfid.version import package_version

from .data import CTQS
from .space import InputSpace
from .jsonable import write_json
from .model_json import FORMAT_VERSION, read_model_json


class ExtrapolationError(ValueError):
    """Inputs outside the design space the model was trained on.

    Raised by ``Surrogate.predict`` unless ``extrapolate=True``; a ``ValueError``, so a
    caller that catches bad inputs catches it too.
    """


class NotFittedError(RuntimeError):
    """``predict`` or ``save`` before ``fit``.

    Raised by ``Surrogate.predict`` and ``Surrogate.save`` on a model without
    ``space_`` (scikit-learn's ``NotFittedError`` contract).
    """


def _frame_columns(X, what: str) -> pd.DataFrame:
    if not isinstance(X, pd.DataFrame):
        raise TypeError(f"{what} must be a pandas DataFrame with named columns, got "
                        f"{type(X).__name__}")
    return X


class Surrogate:
    """Base class: validation, persistence and the public API of every CTQ model.

    The contract is scikit-learn's estimator contract (module docstring): ``__init__``
    stores hyper-parameters only, ``fit`` learns and sets the attributes ending in
    ``_``. A subclass implements ``_fit``, ``_predict``, ``_save_state`` and
    ``_load_state``, and is registered in ``surrogate.registry``.

    Attributes
    ----------
    name : str
        Registry name of the model class (``surrogate.registry``).
    supports_std : bool
        Whether ``predict(X, return_std=True)`` gives ``<ctq>_std`` columns.
    skips_ctqs : bool
        Whether ``_predict`` leaves out the work of CTQs not asked for.
    space_ : InputSpace
        The design space of the last ``fit`` (set by ``fit`` or ``load``).
    version_ : str
        Package version that fitted the model.
    interval_ : dict or None
        Calibration record of the 95 % band (``set_interval``), when attached.
    oof_ : tuple or None
        Out-of-fold predictions of the training designs (``out_of_fold``).
    """

    name: str = "base"
    supports_std: bool = False
    """Whether ``predict(X, return_std=True)`` gives ``<ctq>_std`` columns."""

    params_before: dict = {}
    """Hyper-parameters that a model saved before they were among its saved ``params`` was
    trained with: the behaviour of its time, where today's default differs. ``load`` and
    ``saved_params`` fill them in where ``model.json`` has none, so a changed default
    changes neither what an old model reports nor what a refit of its ``params`` fits."""

    # --- hyper-parameters (sklearn-style get_params from the __init__ signature) ------
    @classmethod
    def saved_params(cls, params: dict) -> dict:
        """The hyper-parameters of a saved model: its ``model.json`` ``params`` over
        ``params_before``.

        Parameters
        ----------
        params : dict
            The ``params`` of a ``model.json`` (``read_model_json``).

        Returns
        -------
        dict
            Keyword arguments of ``__init__`` that make the model the file describes.
        """
        return {**cls.params_before, **params}

    def get_params(self) -> dict:
        """Hyper-parameters, read from the ``__init__`` signature (scikit-learn style).

        Returns
        -------
        dict
            ``{name: value}`` of every ``__init__`` argument, as stored on the model;
            what ``save`` writes as ``params`` and ``load`` passes back to ``__init__``.
        """
        import inspect
        sig = inspect.signature(type(self).__init__)
        return {k: getattr(self, k) for k in sig.parameters if k != "self"}

    def __repr__(self):
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"

    # --- fit ---------------------------------------------------------------------------
    def fit(self, X: pd.DataFrame, Y: pd.DataFrame, space: InputSpace | None = None):
        """Learn from designs ``X`` (one column per design parameter) and CTQs ``Y``.

        ``space`` is the design space the data were sampled from (the data set's
        manifest); without it, the bounding box of ``X`` is the trained space.

        Parameters
        ----------
        X : pandas.DataFrame, shape (n, d)
            Training designs, one column per design parameter in the unit its
            ``Dim.unit`` names (SI unless the name says otherwise, e.g. ``_rpm``).
        Y : pandas.DataFrame, shape (n, >= 4)
            The CTQs of those designs: the columns ``CTQS`` (psi, N m, %), finite.
        space : InputSpace, optional
            The sampled design space; default ``InputSpace.from_frame(X)``.

        Returns
        -------
        Surrogate
            ``self``, fitted (``space_``, ``version_`` and the model's own state set).

        Raises
        ------
        TypeError
            ``X`` or ``Y`` is not a DataFrame.
        ValueError
            ``Y`` lacks a CTQ column or holds a non-finite value, ``X`` and ``Y``
            differ in length, fewer than 2 designs, or ``X`` has a column outside
            ``space`` (or misses one, or holds a non-finite or non-numeric value).
        """
        X = _frame_columns(X, "X")
        Y = _frame_columns(Y, "Y")
        missing = [c for c in CTQS if c not in Y.columns]
        if missing:
            raise ValueError(f"Y lacks the CTQ columns {missing}; expected {list(CTQS)}")
        if len(X) != len(Y):
            raise ValueError(f"X has {len(X)} rows but Y has {len(Y)}")
        if len(X) < 2:
            raise ValueError(f"need at least 2 training designs, got {len(X)}")
        space = space if space is not None else InputSpace.from_frame(X)
        extra = [c for c in X.columns if c not in space.names]
        if extra:
            raise ValueError(f"X has columns {extra} that are not in the design space "
                             f"{space.names}")
        Xa = self._check_array(X, space)
        Ya = Y[list(CTQS)].to_numpy(float)
        if not np.all(np.isfinite(Ya)):
            i, j = np.argwhere(~np.isfinite(Ya))[0]
            raise ValueError(f"Y holds non-finite CTQ values, e.g. row {i}: {CTQS[j]} = "
                             f"{Ya[i, j]}; drop failed designs first")
        self.space_ = space
        self.version_ = package_version()
        self._fit(Xa, Ya)
        return self

    def _fit(self, X: np.ndarray, Y: np.ndarray) -> None:
        raise NotImplementedError

    # --- predict -----------------------------------------------------------------------
    skips_ctqs = False
    """True when ``_predict`` takes ``wanted`` (a mask over CTQS) and leaves out the work
    of the CTQs not wanted (their columns come back NaN)."""

    def predict(self, X: pd.DataFrame, return_std: bool = False,
                extrapolate: bool = False, ctqs=None) -> pd.DataFrame:
        """CTQ predictions for the designs ``X`` (validated; see the module docstring);
        ``ctqs``: the CTQ columns wanted (default all four).

        Parameters
        ----------
        X : pandas.DataFrame, shape (n, d)
            Designs whose columns are exactly ``space_.names`` (any order), finite, in
            the units of the trained space.
        return_std : bool, default False
            Add ``<ctq>_std`` columns (CTQ units): the calibrated band's standard
            deviation when ``set_interval`` attached one, else the model's own.
        extrapolate : bool, default False
            Predict designs outside the trained box too, and add a boolean
            ``extrapolated`` column.
        ctqs : str or sequence of str, optional
            The CTQ columns wanted (names of ``CTQS``); default all four.

        Returns
        -------
        pandas.DataFrame
            One row per design (``X``'s index): the wanted CTQ columns (psi, N m, %),
            then their ``_std`` columns, then ``extrapolated`` when asked.

        Raises
        ------
        NotFittedError
            The model is not fitted.
        TypeError
            ``X`` is not a DataFrame.
        ValueError
            Missing, unknown, non-numeric or non-finite columns, no rows, an unknown
            CTQ in ``ctqs``, or ``return_std`` on a model with no uncertainty.
        ExtrapolationError
            A design lies outside the trained box and ``extrapolate`` is False.
        """
        wanted = _wanted_mask(ctqs)
        space = self._fitted_space()
        X = _frame_columns(X, "X")
        Xa = self._check_array(X, space)
        out_mask = space.outside(Xa)
        flagged = out_mask.any(axis=1)
        if flagged.any() and not extrapolate:
            i, j = np.argwhere(out_mask)[0]
            d = space.dims[j]
            raise ExtrapolationError(
                f"{int(flagged.sum())} of {len(Xa)} designs lie outside the trained design "
                f"space, e.g. row {i}: {d.name} = {Xa[i, j]:g} not in [{d.lo:g}, {d.hi:g}]"
                f"{' ' + d.unit if d.unit else ''}; pass extrapolate=True to predict anyway "
                "with an 'extrapolated' flag")
        if return_std and not self.supports_std:
            raise ValueError(f"model {self.name!r} gives no uncertainty (supports_std is "
                             "False); call predict without return_std")
        mean, std = self._predict_calibrated(Xa, return_std, wanted)
        cols = [k for k in range(len(CTQS)) if wanted is None or wanted[k]]
        # one frame of one block: four column inserts into a frame cost 3 ms (its string
        # index is rebuilt at each), more than a one-design prediction's own work
        names = [CTQS[k] for k in cols]
        values = mean[:, cols]
        if return_std:
            names += [f"{CTQS[k]}_std" for k in cols]
            values = np.hstack([values, std[:, cols]])
        out = pd.DataFrame(values, columns=names, index=X.index)
        if extrapolate:
            out["extrapolated"] = flagged
        return out

    def _predict_calibrated(self, Xa: np.ndarray, return_std: bool, wanted=None):
        """``_predict`` with the standard deviation of the calibrated interval
        (``surrogate.conformal``) when the model has one: its own std times the
        conformal factor, or that factor alone for a model that has no std.
        ``wanted``: a mask over CTQS, passed on when the model ``skips_ctqs``."""
        iv = getattr(self, "interval_", None)
        if iv is None or not return_std:
            return self._predict_wanted(Xa, return_std, wanted)
        from .conformal import interval_factor
        own = iv["kind"] == "scaled"
        mean, std = self._predict_wanted(Xa, own, wanted)
        factor = interval_factor(iv, np.clip(self.space_.to_unit(Xa), 0.0, 1.0))
        return mean, (std * factor if own else factor)

    def set_interval(self, interval: dict | None) -> None:
        """Attach a calibration record (``surrogate.conformal.fit_interval``): the model
        then reports that interval's std (a model without its own std gains one).

        Parameters
        ----------
        interval : dict or None
            The record ``fit_interval`` returns; None detaches it (``supports_std``
            goes back to the class's own).

        Returns
        -------
        None
        """
        self.interval_ = interval
        if interval is not None:
            self.supports_std = True
        else:
            self.__dict__.pop("supports_std", None)     # back to the class's own

    def out_of_fold(self):
        """Out-of-sample predictions of the designs of the last ``fit``, in their order:
        (mean (n, 4), std (n, 4) or None) in CTQ units, each design predicted by a model
        that did not see it (the GP's closed-form leave-one-out, the MLP's cross-fitted
        groups, the reduced model's K-fold refits). They add the training designs to the
        held-out ones an interval is calibrated on (``pipelines.jobs.training.calibrate_interval``:
        cross-conformal, Vovk 2015). None for a model that keeps none (a loaded one).

        Returns
        -------
        tuple of (numpy.ndarray, numpy.ndarray or None) or None
            ``(mean, std)``, each of shape (n, 4) in CTQ units (psi, N m, %), std None
            for a model without one; None when the model kept no out-of-fold
            predictions.
        """
        return getattr(self, "oof_", None)

    def predict_array(self, Xa: np.ndarray) -> np.ndarray:
        """Means for a validated array in ``space_.names`` order (benchmarks' fast path).

        No validation, no calibration, no DataFrame: the caller vouches for the array.

        Parameters
        ----------
        Xa : numpy.ndarray, shape (n, d)
            Designs, columns in ``space_.names`` order, inside the trained box.

        Returns
        -------
        numpy.ndarray, shape (n, 4)
            CTQ means in ``CTQS`` order (psi, N m, %).
        """
        return self._predict(np.ascontiguousarray(Xa, float), False)[0]

    def _predict(self, X: np.ndarray, return_std: bool):
        """(mean (n, 4), std (n, 4) or None) for a validated array."""
        raise NotImplementedError

    def _predict_wanted(self, X, return_std, wanted):
        if wanted is None or not self.skips_ctqs:
            return self._predict(X, return_std)
        return self._predict(X, return_std, wanted=wanted)

    def _fitted_space(self) -> InputSpace:
        space = getattr(self, "space_", None)
        if space is None:
            raise NotFittedError(f"model {self.name!r} is not fitted; call fit(X, Y) first")
        return space

    @staticmethod
    def _check_array(X: pd.DataFrame, space: InputSpace) -> np.ndarray:
        names = space.names
        missing = [c for c in names if c not in X.columns]
        unknown = [c for c in X.columns if c not in names]
        if missing or unknown:
            parts = []
            if missing:
                parts.append(f"missing columns {missing}")
            if unknown:
                parts.append(f"unknown columns {unknown}")
            raise ValueError(f"X has {' and '.join(parts)}; the model takes exactly the "
                             f"design parameters {names}")
        if len(X) == 0:
            raise ValueError("X holds no designs (0 rows)")
        for c in names:
            try:
                X[c].to_numpy(float)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"X column {c} holds non-numeric values ({exc})") from None
        Xa = X[names].to_numpy(float)
        bad = ~np.isfinite(Xa)
        if bad.any():
            i, j = np.argwhere(bad)[0]
            raise ValueError(f"X holds non-finite values, e.g. row {i}: {names[j]} = "
                             f"{Xa[i, j]}")
        return Xa

    # --- persistence -------------------------------------------------------------------
    def save(self, path: str) -> str:
        """Write the fitted model into directory ``path`` (created); returns ``path``.

        Parameters
        ----------
        path : str
            Directory to write ``model.json`` (and any array files) into; created if
            missing, files of the same name overwritten.

        Returns
        -------
        str
            ``path``.

        Raises
        ------
        NotFittedError
            The model is not fitted.
        """
        space = self._fitted_space()
        os.makedirs(path, exist_ok=True)
        doc = {"format": FORMAT_VERSION, "class": type(self).__name__, "name": self.name,
               "version": self.version_, "space": space.to_dict(),
               "params": self.get_params(), "state": self._save_state(path),
               "interval": getattr(self, "interval_", None)}
        write_json(os.path.join(path, "model.json"), doc, strict=True)
        return path

    def _save_state(self, path: str) -> dict:
        """JSON-able learned state; may write array files into ``path``."""
        raise NotImplementedError

    def _load_state(self, state: dict, path: str) -> None:
        raise NotImplementedError

    @classmethod
    def load(cls, path: str) -> "Surrogate":
        """Read a model of this class saved by ``save`` (a model of any class:
        ``surrogate.registry.load_model``). A missing, truncated or foreign file is a
        ValueError that names ``path``.

        Parameters
        ----------
        path : str
            Directory written by ``save``.

        Returns
        -------
        Surrogate
            The fitted model, with its calibration record when one was saved.

        Raises
        ------
        ValueError
            ``path`` holds no readable saved model, or one of another class.

        Warns
        -----
        UserWarning
            The model was saved by another package version.
        """
        try:
            return cls._load(path)
        except (ValueError, KeyError, TypeError, OSError, EOFError, RuntimeError,
                pickle.UnpicklingError, zipfile.BadZipFile, AttributeError) as exc:
            if str(path) in str(exc):
                raise
            raise ValueError(f"{path}: not a readable saved model ({type(exc).__name__}: "
                             f"{exc})") from None

    @classmethod
    def _load(cls, path: str) -> "Surrogate":
        doc = read_model_json(path)
        if cls is Surrogate:
            raise ValueError(f"{path}: load a saved model of any class with "
                             "surrogate.registry.load_model")
        if doc.get("name") != cls.name:
            raise ValueError(f"{path} holds a {doc.get('class')}, not a {cls.__name__}")
        klass = cls
        model = klass(**klass.saved_params(doc.get("params", {})))
        model.space_ = InputSpace.from_dict(doc["space"])
        model.version_ = doc.get("version", "0+unknown")
        if model.version_ != package_version():
            warnings.warn(f"model {path} was saved by hst-surrogate {model.version_}, "
                          f"loaded by {package_version()}", UserWarning, stacklevel=2)
        model._load_state(doc["state"], path)
        if doc.get("interval") is not None:
            model.set_interval(doc["interval"])
        return model


def _wanted_mask(ctqs):
    """None for every CTQ, else a boolean mask over CTQS of the names in ``ctqs``
    (ValueError naming an unknown one and the choices)."""
    if ctqs is None:
        return None
    names = [ctqs] if isinstance(ctqs, str) else list(ctqs)
    unknown = [c for c in names if c not in CTQS]
    if unknown or not names:
        raise ValueError(f"ctqs = {names!r}: choose one or more of {', '.join(CTQS)}")
    return np.array([c in names for c in CTQS])
