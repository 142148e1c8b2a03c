"""Intervals that mean what they say: split-conformal scaling of a model's band per CTQ.

On designs no model trained on (a calibration half of the interior held-out designs and
of the boundary test set, ``pipelines.jobs.evaluation.Data``), the normalised errors
``|y - mean| / std`` of each CTQ are ranked and the ``ceil((n + 1) level) / n`` empirical
quantile ``q`` taken (Vovk et al. 2005; Angelopoulos & Bates 2021, eq. 1): a new
design of the same distribution lies inside ``mean +- q std`` with probability at least
``level``. The model's reported standard deviation becomes ``std q / Z95``, so that the
toolkit's 95 % band (``mean +- 1.96 std``) is that interval. A model without a standard
deviation (the reduced model) gets a constant one: ``std = 1`` before scaling.

Interior and boundary designs have different error scales, so the quantile is taken per
class of design (Mondrian conformal prediction, Vovk et al. 2005 sec. 4.5): a design is
of the boundary class when at least ``EDGE_COUNT`` of its coordinates lie within
``EDGE`` of a bound of the unit cube (``boundary_class``), else interior; each class
gets its own factor from the calibration designs of that class, so the band holds its
level on designs inside the space and on its faces and corners alike (one pooled factor
would be set by the boundary's larger errors and cover nearly all interior ones).
"""
from __future__ import annotations

import math

import numpy as np

from .data import CTQS
from .metrics import Z95

LEVEL = 0.95
"""Coverage the calibrated band aims at on each calibration set."""
EDGE = 0.01
"""Distance to a bound (unit cube) within which a coordinate counts as on the bound."""
EDGE_COUNT = 3
"""Coordinates on a bound that make a design of the boundary class: a Latin-hypercube
design of 12 coordinates has that with probability 1.6e-4, a design of the boundary
test set (each coordinate on a bound with probability 0.6) with 0.9997."""
CLASSES = ("interior", "boundary")
MIN_CALIBRATION = 10
"""Fewest calibration designs per set for a conformal quantile (below: the set is not
used; with no set left the model stays uncalibrated)."""


def conformal_quantile(scores: np.ndarray, level: float = LEVEL) -> float:
    """The split-conformal quantile of non-conformity ``scores``: the
    ``ceil((n + 1) level)``-th smallest (inf when n is too small for that rank).

    Parameters
    ----------
    scores : array_like, shape (n,)
        Non-conformity scores of the calibration designs (``normalised_errors``) [-].
    level : float, default ``LEVEL`` (0.95)
        Coverage aimed at.

    Returns
    -------
    float
        The quantile q [-] (Angelopoulos & Bates 2021, eq. 1); inf when
        ceil((n + 1) level) > n.

    Examples
    --------
    ceil(20 * 0.95) = 19 and ceil(40 * 0.95) = 38; with n = 18, ceil(19 * 0.95) = 19
    exceeds n:

    >>> conformal_quantile(np.arange(1.0, 20.0))    # n = 19: the 19th smallest
    19.0
    >>> conformal_quantile(np.arange(1.0, 40.0))    # n = 39: the 38th
    38.0
    >>> conformal_quantile(np.arange(1.0, 19.0))
    inf
    """
    s = np.sort(np.asarray(scores, float))
    k = math.ceil((len(s) + 1) * level)
    return float(s[k - 1]) if 1 <= k <= len(s) else math.inf


def normalised_errors(y: np.ndarray, mean: np.ndarray, std: np.ndarray | None) -> np.ndarray:
    """|y - mean| / std (std = 1 for a model without one; a zero std is floored).

    Parameters
    ----------
    y, mean : array_like, shape (n,)
        True values and predicted means, in the CTQ's unit.
    std : array_like, shape (n,), or None
        Predicted standard deviations (same unit), floored at 1e-12; None: 1.

    Returns
    -------
    numpy.ndarray, shape (n,)
        The scores [-] (CTQ unit without a std).
    """
    err = np.abs(np.asarray(y, float) - np.asarray(mean, float))
    if std is None:
        return err
    return err / np.maximum(np.asarray(std, float), 1e-12)


def boundary_class(U: np.ndarray) -> np.ndarray:
    """Per design (rows of unit-cube coordinates ``U``): of the boundary class
    (``EDGE_COUNT`` or more coordinates within ``EDGE`` of a bound).

    Parameters
    ----------
    U : array_like, shape (n, d) or (d,)
        Unit-cube coordinates [-] (``InputSpace.to_unit``).

    Returns
    -------
    numpy.ndarray of bool, shape (n,)
        True for the boundary class (with d < ``EDGE_COUNT``: every coordinate on a
        bound).

    Examples
    --------
    Three coordinates within 0.01 of 0 or 1 make a boundary design, two do not:

    >>> boundary_class([[0.0, 1.0, 0.995, 0.5], [0.0, 1.0, 0.5, 0.5]])
    array([ True, False])
    """
    U = np.atleast_2d(np.asarray(U, float))
    near = (U <= EDGE) | (U >= 1.0 - EDGE)
    return near.sum(axis=1) >= min(EDGE_COUNT, U.shape[1])


def fit_interval(U: np.ndarray, Y, P, level: float = LEVEL) -> dict | None:
    """The calibration record of a model (``Surrogate.interval_``) from calibration
    designs: ``U`` their unit-cube coordinates, ``Y`` their CTQs, ``P`` the model's
    predictions (with ``<ctq>_std`` columns when it has them).

    Returns {"level", "kind": "scaled" | "constant", "scale": {class: {ctq: factor}},
    "quantile": {class: {ctq: q}}, "n": {class: n}, "inside": {class: {ctq: k}}}: ``k``
    of the ``n`` calibration designs of a class lie inside the calibrated band (the pool's
    own coverage, at least ``level`` by construction where the quantile is finite); a
    class with fewer than ``MIN_CALIBRATION`` designs takes the larger factor of the
    other; None when neither has enough.

    Parameters
    ----------
    U : numpy.ndarray, shape (n, d)
        Unit-cube coordinates of the calibration designs [-].
    Y : pandas.DataFrame
        Their true CTQs (columns ``CTQS``).
    P : pandas.DataFrame
        The model's predictions of them, with ``<ctq>_std`` columns when it has them.
    level : float, default ``LEVEL``
        Coverage aimed at per class.

    Returns
    -------
    dict or None
        The record above (also ``"edge"`` and ``"edge_count"``), or None.
    """
    cls = boundary_class(U)
    has_std = all(f"{c}_std" in P for c in CTQS)
    quant, n, inside = {}, {}, {}
    for k, mask in zip(CLASSES, (~cls, cls)):
        n[k] = int(mask.sum())
        if n[k] < MIN_CALIBRATION:
            continue
        errs = {c: normalised_errors(
            Y[c].to_numpy(float)[mask], P[c].to_numpy(float)[mask],
            P[f"{c}_std"].to_numpy(float)[mask] if has_std else None) for c in CTQS}
        quant[k] = {c: conformal_quantile(e, level) for c, e in errs.items()}
        inside[k] = {c: int((e <= quant[k][c]).sum()) for c, e in errs.items()}
    if not quant:
        return None
    scale = {k: {c: q[c] / Z95 for c in CTQS} for k, q in quant.items()}
    for k in CLASSES:
        if k not in scale:
            other = next(iter(scale.values()))
            scale[k] = dict(other)
    return {"level": level, "kind": "scaled" if has_std else "constant", "scale": scale,
            "quantile": quant, "n": n, "inside": inside, "edge": EDGE,
            "edge_count": EDGE_COUNT}


def interval_factor(interval: dict, U: np.ndarray) -> np.ndarray:
    """(n, 4) factors of a calibration record for designs at unit coordinates ``U``.

    Parameters
    ----------
    interval : dict
        A record of ``fit_interval``.
    U : numpy.ndarray, shape (n, d)
        Unit-cube coordinates of the designs [-].

    Returns
    -------
    numpy.ndarray, shape (n, 4)
        Per design and CTQ, the factor q / Z95 of the design's class (multiplies the
        model's std, or is the std of a model without one, in CTQ units).
    """
    cls = boundary_class(U)
    a = np.array([interval["scale"]["interior"][c] for c in CTQS])
    b = np.array([interval["scale"]["boundary"][c] for c in CTQS])
    return np.where(cls[:, None], b[None, :], a[None, :])
