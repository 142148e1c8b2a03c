"""The output transform of the learned models: per CTQ, the log of a positive CTQ whose
designs span a decade or more (``spans_decades``), then standardisation
(``TargetTransform``), and back to CTQ units with the std by the delta method.
"""
from __future__ import annotations

import numpy as np


def spans_decades(y: np.ndarray) -> bool:
    """A positive CTQ whose central 90% (5th to 95th percentile) spans a decade or more.

    The bulk, not the extremes: a CTQ whose designs mostly lie between 15 and 35 psi,
    with a few near 0.1 psi (data sets of an earlier model, whose centring preload
    returned some swashes exactly to neutral), is not log-scaled: a max/min rule took
    its log, and those few designs then dominated the standardised targets of every
    model.

    Parameters
    ----------
    y : array_like, shape (n,)
        Values of one CTQ over the designs, in its unit (any unit: only the ratio
        counts).

    Returns
    -------
    bool
        True when every value is positive and the 95th percentile is at least 10
        times the 5th (``numpy.quantile``, linear interpolation).

    Examples
    --------
    Three decades, and a range well inside one (15-35 psi with one design at 0.1 psi:
    the 5th percentile, by linear interpolation over 21 values, is 15):

    >>> spans_decades(np.array([1.0, 10.0, 100.0, 1000.0]))
    True
    >>> spans_decades(np.r_[0.1, np.linspace(15.0, 35.0, 20)])
    False
    >>> spans_decades(np.array([-1.0, 10.0, 1000.0]))     # not all positive
    False
    """
    y = np.asarray(y, float)
    if not np.all(y > 0):
        return False
    lo, hi = np.quantile(y, [0.05, 0.95])
    return bool(hi / lo >= 10.0)


class TargetTransform:
    """Per-CTQ output transform: log for positive CTQs spanning a decade or more
    (``spans_decades``), then standardisation. ``forward`` / ``inverse`` on (n, k)
    arrays; JSON round trip.

    Parameters
    ----------
    log : list of bool, length k
        Per output, whether it is log-transformed before standardising.
    mean : array_like, shape (k,)
        Mean of the (logged) outputs, subtracted by ``forward``.
    scale : array_like, shape (k,)
        Their standard deviation (1 where it is 0), divided by.

    Examples
    --------
    A column spanning three decades is logged, the other is not. By hand: ln y = 0,
    ln 10, 2 ln 10 has mean ln 10 and (population) std ln 10 sqrt(2/3); 2, 4, 6 has
    mean 4 and std sqrt(8/3); so both columns standardise to -sqrt(3/2), 0, +sqrt(3/2)
    = -1.2247, 0, 1.2247:

    >>> Y = np.array([[1.0, 2.0], [10.0, 4.0], [100.0, 6.0]])
    >>> t = TargetTransform.fit(Y)
    >>> t.log
    [True, False]
    >>> np.round(t.forward(Y), 4) + 0.0
    array([[-1.2247, -1.2247],
           [ 0.    ,  0.    ],
           [ 1.2247,  1.2247]])

    The round trip, through the JSON form as well, gives back Y:

    >>> back = TargetTransform.from_dict(t.to_dict())
    >>> bool(np.allclose(back.inverse(back.forward(Y))[0], Y))
    True
    """

    def __init__(self, log: list[bool], mean: np.ndarray, scale: np.ndarray):
        self.log = [bool(b) for b in log]
        self.mean = np.asarray(mean, float)
        self.scale = np.asarray(scale, float)

    @classmethod
    def fit(cls, Y: np.ndarray, mode: str = "auto") -> "TargetTransform":
        """The transform of training outputs ``Y``.

        Parameters
        ----------
        Y : array_like, shape (n, k)
            Training outputs, in their units.
        mode : {'auto', 'log', 'none'}, default 'auto'
            'auto': log where ``spans_decades``; 'log': every output (values are
            floored at 1e-300); 'none': standardise only.

        Returns
        -------
        TargetTransform

        Raises
        ------
        ValueError
            ``mode`` is not one of the three.
        """
        Y = np.asarray(Y, float)
        if mode == "auto":
            log = [spans_decades(y) for y in Y.T]
        elif mode in ("log", "none"):
            log = [mode == "log"] * Y.shape[1]
        else:
            raise ValueError(f"target transform {mode!r} is not 'auto', 'log' or 'none'")
        Z = np.where(log, np.log(np.where(log, np.maximum(Y, 1e-300), 1.0)), Y)
        scale = Z.std(axis=0)
        return cls(log, Z.mean(axis=0), np.where(scale > 0, scale, 1.0))

    def forward(self, Y: np.ndarray) -> np.ndarray:
        """Outputs to the transformed space: (log y or y - mean) / scale.

        Parameters
        ----------
        Y : array_like, shape (n, k)
            Outputs in their units.

        Returns
        -------
        numpy.ndarray, shape (n, k)
            Standardised values [-].
        """
        Y = np.asarray(Y, float)
        Z = np.where(self.log, np.log(np.where(self.log, np.maximum(Y, 1e-300), 1.0)), Y)
        return (Z - self.mean) / self.scale

    def inverse(self, Z: np.ndarray, Zstd: np.ndarray | None = None):
        """Back to CTQ units; a std in transformed space maps by the delta method.

        For a logged output y = exp(u), so std_y = y std_u (first order); otherwise
        std_y = std_u scale.

        Parameters
        ----------
        Z : numpy.ndarray, shape (n, k)
            Values in the transformed space [-].
        Zstd : numpy.ndarray, shape (n, k), optional
            Their standard deviations in the transformed space [-].

        Returns
        -------
        Y : numpy.ndarray, shape (n, k)
            Values in the outputs' units.
        Ystd : numpy.ndarray, shape (n, k) or None
            Their standard deviations (same units); None without ``Zstd``.

        Examples
        --------
        At Z = 0 a logged output is exp(mean) = 10 (here mean = ln 10), and a std of
        0.1 in the transformed space is 0.1 * scale * y = 0.1 * 0.5 * 10 = 0.5 by the
        delta method; the plain output maps 0.1 to 0.1 * scale = 0.2:

        >>> t = TargetTransform([True, False], [np.log(10.0), 3.0], [0.5, 2.0])
        >>> y, s = t.inverse(np.zeros((1, 2)), np.full((1, 2), 0.1))
        >>> np.round(y, 6) + 0.0, np.round(s, 6) + 0.0
        (array([[10.,  3.]]), array([[0.5, 0.2]]))
        """
        U = Z * self.scale + self.mean
        Y = np.where(self.log, np.exp(np.where(self.log, U, 0.0)), U)
        if Zstd is None:
            return Y, None
        S = Zstd * self.scale
        return Y, np.where(self.log, Y * S, S)

    def to_dict(self) -> dict:
        """The JSON form of the transform (``from_dict`` reads it back).

        Returns
        -------
        dict
            ``{"log": [bool], "mean": [float], "scale": [float]}``.
        """
        return {"log": self.log, "mean": self.mean.tolist(), "scale": self.scale.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> "TargetTransform":
        """The transform ``to_dict`` wrote.

        Parameters
        ----------
        d : dict
            ``{"log", "mean", "scale"}`` as ``to_dict`` gives.

        Returns
        -------
        TargetTransform

        Raises
        ------
        KeyError
            A key is missing.
        """
        return cls(d["log"], d["mean"], d["scale"])
