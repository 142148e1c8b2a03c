"""Model names -> classes: the one registry of the CTQ models of ``surrogate`` (making one,
``make_model``; loading a saved one, ``Surrogate.load`` and ``load_model``)."""
from __future__ import annotations

import importlib

_MODELS = {
    "rom": ("surrogate.rom", "MeanValueROM"),
    "mlp": ("surrogate.mlp", "MLPEnsemble"),
    "gp": ("surrogate.gp", "GaussianProcess"),
    "hybrid": ("surrogate.hybrid", "HybridROM"),
    "mlp_physics": ("surrogate.mlp_physics", "PhysicsMLP"),
    "champion": ("surrogate.champion", "PerCTQChampion"),
    "peer_sklearn_gp": ("surrogate.peer", "SklearnGP"),
}
MODEL_NAMES: tuple[str, ...] = ("rom", "mlp", "gp", "hybrid", "mlp_physics")
"""The models ``hst train`` can fit (``--model all`` fits every one); ``champion`` is
composed of those it fitted (``surrogate.champion``)."""
DEFAULT_MODELS: tuple[str, ...] = ("rom", "mlp", "gp", "hybrid", "mlp_physics")
"""The models ``hst train`` and ``hst run`` fit unless told otherwise: every one of
``MODEL_NAMES``. ``mlp_physics`` joined them once the champion chose each CTQ's model on
the out-of-fold scores of every training design (issue 37, item 1): before, on the main
job's ten training designs the champion, chosen on a few calibration designs, took it for
every CTQ, and its residual network was too rough there for ``hst tolerance``'s cubic
response surface; on the main job's data set now (``hst run --models all``: 60 designs,
seed 0, 41 of them training) the per-CTQ champion chose the hybrid for every CTQ, and
``mlp_physics`` took 4.0 s to fit against the hybrid's 7.2 s."""
SAVED_NAMES: tuple[str, ...] = (*MODEL_NAMES, "champion")
"""The sub-directories of a models directory ``hst train`` writes, in report order."""


def model_class(name: str):
    """The class registered under ``name`` (ValueError listing the names otherwise).

    Parameters
    ----------
    name : str
        A registered model name (``MODEL_NAMES``, 'champion' or the peer's).

    Returns
    -------
    type
        The ``Surrogate`` subclass (its module imported on demand).

    Raises
    ------
    ValueError
        ``name`` is not registered.

    Examples
    --------
    >>> model_class("rom").__name__
    'MeanValueROM'
    """
    try:
        mod, cls = _MODELS[name]
    except KeyError:
        raise ValueError(f"unknown model {name!r}; choose from {', '.join(MODEL_NAMES)}") from None
    return getattr(importlib.import_module(mod), cls)


def make_model(name: str, **params):
    """A new, unfitted model of kind ``name`` with hyper-parameters ``params``.

    Parameters
    ----------
    name : str
        A registered model name.
    **params
        Keyword arguments of that class's ``__init__``.

    Returns
    -------
    Surrogate
        The unfitted model.

    Raises
    ------
    ValueError
        ``name`` is not registered.
    TypeError
        An argument the class does not take.
    """
    return model_class(name)(**params)


def load_model(path: str):
    """Load any saved model: the class its ``model.json`` names, from this registry, then
    that class's ``Surrogate.load`` (a ValueError naming ``path`` when it is none).

    Parameters
    ----------
    path : str
        Directory written by ``Surrogate.save``.

    Returns
    -------
    Surrogate
        The fitted model.

    Raises
    ------
    ValueError
        ``path`` holds no readable saved model, or one of an unregistered class.
    """
    from .model_json import read_model_json
    name = read_model_json(path).get("name")
    try:
        klass = model_class(name)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    return klass.load(path)
