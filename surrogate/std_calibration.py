"""How far a model's own standard deviation must grow to describe its out-of-sample
errors: one factor per output (``std_scale``, the GP's leave-one-out), or a variance
model of the members' spread plus a constant part (``spread_variance_model``, the MLP
ensemble's out-of-fold residuals), each widened until mean +- 1.96 std holds 95 % of the
residuals.
"""
from __future__ import annotations

import numpy as np

from .metrics import Z95


def std_scale(residuals: np.ndarray, std: np.ndarray, floor: float = 1e-12) -> np.ndarray:
    """Per-output factor s by which a model's std must grow to describe out-of-sample
    errors: the larger of the root-mean-square of residual / std (the variance scaling
    that maximises the Gaussian likelihood of the residuals) and the 95 % quantile of
    |residual| / std over 1.96 (what a band of mean +- 1.96 s std must hold when the
    errors have heavier tails than a normal law). A raw ensemble spread or a GP's latent
    variance understates the error of a new design.

    Parameters
    ----------
    residuals : array_like, shape (n, k)
        Out-of-sample errors y - mean, in each output's unit.
    std : array_like, shape (n, k)
        The model's standard deviations of those predictions, same unit.
    floor : float, default 1e-12
        Smallest std divided by (same unit).

    Returns
    -------
    numpy.ndarray, shape (k,)
        The factor s per output [-], at least 1e-6.

    Examples
    --------
    The root-mean-square term wins: z = 1, -2, 3, -4 has rms sqrt(30 / 4) = 2.739,
    while its 95 % quantile of |z| (linear interpolation: 3.85) over 1.96 is 1.96:

    >>> r = np.array([[1.0], [-2.0], [3.0], [-4.0]])
    >>> round(float(std_scale(r, np.ones((4, 1)))[0]), 3)     # sqrt(30 / 4) > 3.85 / 1.96
    2.739

    Every residual exactly twice its std: rms = 2, the quantile term 2 / 1.96 = 1.02:

    >>> s = np.array([[0.5], [1.0], [2.0]])
    >>> round(float(std_scale(2.0 * s, s)[0]), 6)
    2.0

    Heavy tails, the quantile term wins: 18 of 20 errors 0 and two of 3 std give rms
    sqrt(18 / 20) = 0.949 but a 95 % quantile of 3 (both interpolation points are 3),
    and 3 / 1.959964 = 1.5306:

    >>> r = np.r_[np.zeros(18), 3.0, 3.0][:, None]
    >>> round(float(std_scale(r, np.ones_like(r))[0]), 4)
    1.5306
    """
    z = np.asarray(residuals, float) / np.maximum(np.asarray(std, float), floor)
    rms = np.sqrt(np.mean(z * z, axis=0))
    q95 = np.quantile(np.abs(z), 0.95, axis=0) / Z95
    return np.maximum(np.maximum(rms, q95), 1e-6)


SPREAD_MIX_GRID = np.linspace(0.0, 1.0, 101)
"""Shares of the spread-proportional part tried by ``spread_variance_model``."""


def spread_variance_model(residuals: np.ndarray, spread: np.ndarray,
                          floor: float = 1e-12) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per output, the predictive variance ``c^2 (a s^2 + b)`` of a model whose members
    spread by ``s`` at a design: a part that grows with the spread (what the model does
    not know) and a constant part (label noise and the misfit every member shares, which
    a spread-only band misses where the members agree). ``a`` and ``b`` maximise the
    Gaussian likelihood of the out-of-sample ``residuals`` (for each share of the spread
    part on ``SPREAD_MIX_GRID`` the overall level has a closed form); ``c >= 1`` then
    widens the band just enough that mean +- 1.96 std holds 95 % of the residuals
    (heavier tails than a normal law). Returns (a, b, c).

    Parameters
    ----------
    residuals : array_like, shape (n, k)
        Out-of-sample errors y - mean of the model, in each output's unit.
    spread : array_like, shape (n, k)
        The members' spread s (standard deviation) at the same designs, same unit.
    floor : float, default 1e-12
        Smallest spread and variance used (same unit, squared for the variance).

    Returns
    -------
    a : numpy.ndarray, shape (k,)
        Weight of the spread part [-].
    b : numpy.ndarray, shape (k,)
        Constant variance part [output unit^2], >= 0.
    c : numpy.ndarray, shape (k,)
        Widening factor [-], >= 1.

    Examples
    --------
    Residuals exactly twice the spread: all in the spread part, a = 2^2 = 4, b = 0,
    and mean +- 1.96 std then holds every residual (c = 1):

    >>> s = np.array([[1.0], [1.0], [2.0], [2.0]]); r = 2.0 * s     # all in the spread
    >>> a, b, c = spread_variance_model(r, s)
    >>> round(float(a[0]), 3), round(float(b[0]), 3), round(float(c[0]), 3)
    (4.0, 0.0, 1.0)
    """
    r2 = np.asarray(residuals, float) ** 2
    s2 = np.maximum(np.asarray(spread, float), floor) ** 2
    s2n = s2 / s2.mean(axis=0)
    k = r2.shape[1]
    a, b, c = np.zeros(k), np.zeros(k), np.ones(k)
    for j in range(k):
        best = None
        for lam in SPREAD_MIX_GRID:
            u = np.maximum(lam * s2n[:, j] + (1.0 - lam), floor)
            level = float(np.mean(r2[:, j] / u))
            loglik = -float(np.sum(np.log(level * u)))
            if best is None or loglik > best[0]:
                best = (loglik, lam, level)
        _, lam, level = best
        a[j] = level * lam / s2[:, j].mean()
        b[j] = level * (1.0 - lam)
        z = np.sqrt(r2[:, j] / np.maximum(a[j] * s2[:, j] + b[j], floor))
        c[j] = max(1.0, float(np.quantile(z, 0.95)) / Z95)
    return a, np.maximum(b, 0.0), c
