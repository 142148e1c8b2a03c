"""A share counted on a sample, with its exact interval, and the verdicts drawn from it.

Every share the toolkit judges on a sample (the designs inside a model's 95 % band, the
built units above a spec, the confirmed optima) is ``k`` of ``n``; its 95 %
Clopper-Pearson interval (Clopper & Pearson 1934: the exact binomial interval, from the
beta quantiles) says what the sample can tell: 6 of 7 is 42-100 %, too few designs to
judge a 95 % band; 3 of 7 is 9.9-82 %, a band that misses 95 % even on so few.
``Share.text`` is the one way such a share is printed ("3 of 7 (9.9-82 %)"), and
``band_verdict`` the one way a band's coverage is judged: by its interval, never by the
bare ratio.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

LEVEL = 0.95
"""Confidence of the interval of a share."""
JUDGE_HALF_WIDTH = 0.05
"""A coverage whose interval holds the nominal level is said to hold it when the interval
is at most this wide on either side (about 75 designs at 95 %); wider, the designs at hand
are too few to judge."""


def clopper_pearson(k: int, n: int, level: float = LEVEL) -> tuple[float, float]:
    """Exact binomial interval of a share k / n (Clopper & Pearson 1934).

    lo = Beta^-1((1 - level) / 2; k, n - k + 1), hi = Beta^-1((1 + level) / 2; k + 1,
    n - k) (``scipy.stats.beta.ppf``), with lo = 0 at k = 0 and hi = 1 at k = n.

    Parameters
    ----------
    k : int
        Successes (e.g. designs inside the band).
    n : int
        Trials; n <= 0 gives the uninformative (0, 1).
    level : float, default ``LEVEL`` (0.95)
        Two-sided confidence.

    Returns
    -------
    lo, hi : float
        Bounds of the share [-].

    Examples
    --------
    At k = 0 the upper bound has the closed form 1 - (alpha / 2)^(1/n): for n = 10,
    1 - 0.025^0.1 = 0.3085:

    >>> round(clopper_pearson(0, 10)[1], 4)
    0.3085
    >>> lo, hi = clopper_pearson(3, 7)
    >>> round(lo, 3), round(hi, 3)
    (0.099, 0.816)
    >>> clopper_pearson(0, 0)
    (0.0, 1.0)
    """
    from scipy.stats import beta
    k, n = int(k), int(n)
    if n <= 0:
        return 0.0, 1.0
    a = 1.0 - level
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def upper_bound(k: int, n: int, level: float = LEVEL) -> float:
    """One-sided ``level`` upper bound of a share k / n (the Clopper-Pearson limit).

    Parameters
    ----------
    k : int
        Successes.
    n : int
        Trials; n <= 0 or k >= n gives 1.
    level : float, default ``LEVEL`` (0.95)
        One-sided confidence.

    Returns
    -------
    float
        Beta^-1(level; k + 1, n - k) [-].

    Examples
    --------
    At k = 0 it is 1 - (1 - level)^(1/n): 1 - 0.05^(1/500) = 0.0060 (the "rule of
    three", 3 / 500, to first order):

    >>> round(upper_bound(0, 500), 4), round(upper_bound(2, 500), 4)
    (0.006, 0.0125)
    """
    from scipy.stats import beta
    k, n = int(k), int(n)
    if n <= 0 or k >= n:
        return 1.0
    return float(beta.ppf(level, k + 1, n - k))


@dataclass(frozen=True)
class Share:
    """``k`` of ``n`` with its two-sided Clopper-Pearson interval.

    Parameters
    ----------
    k : int
        Successes.
    n : int
        Trials (0: no designs).
    """

    k: int
    n: int

    @property
    def value(self) -> float:
        """The share k / n [-] (NaN when n = 0).

        >>> Share(3, 4).value
        0.75
        """
        return self.k / self.n if self.n else math.nan

    @property
    def interval(self) -> tuple[float, float]:
        """(lo, hi) of ``clopper_pearson(k, n)`` [-]."""
        return clopper_pearson(self.k, self.n)

    @property
    def text(self) -> str:
        """``k of n (lo-hi %)``, the interval in percent.

        >>> Share(3, 7).text
        '3 of 7 (9.9-82 %)'
        >>> Share(285, 300).text
        '285 of 300 (92-97 %)'
        """
        if self.n == 0:
            return "0 of 0"
        lo, hi = self.interval
        return f"{self.k} of {self.n} ({_pct(lo)}-{_pct(hi)} %)"

    def to_dict(self) -> dict:
        """The JSON form.

        Returns
        -------
        dict
            ``{"k", "n", "share", "lo", "hi"}`` (share and bounds as fractions).
        """
        lo, hi = self.interval
        return {"k": self.k, "n": self.n, "share": self.value, "lo": lo, "hi": hi}


def _pct(v: float) -> str:
    p = 100.0 * v
    return f"{p:.0f}" if p >= 10 or p == 0 else f"{p:.1f}".rstrip("0").rstrip(".")


def band_verdict(share: Share, level: float = LEVEL,
                 half_width: float = JUDGE_HALF_WIDTH) -> str:
    """The verdict on a band meant to hold ``level`` of the errors, from the interval of
    the share it held: "holds", "too few designs to judge" (the interval holds ``level``
    but is wider than ``half_width`` on a side), "too narrow" (the interval lies below
    ``level``) or "wider than needed" (above it).

    Parameters
    ----------
    share : Share
        Designs inside the band, of those judged.
    level : float, default ``LEVEL`` (0.95)
        Share the band is meant to hold.
    half_width : float, default ``JUDGE_HALF_WIDTH`` (0.05)
        Widest distance from ``level`` to a bound of the interval that still judges.

    Returns
    -------
    str
        One of the four verdicts, or "no designs" when n = 0.

    Examples
    --------
    6 of 7 (42-100 %) and 3 of 7 (9.9-82 %, below 95 %); 285 of 300 (92-97 %) holds,
    240 of 300 (75-84 %) is too narrow:

    >>> band_verdict(Share(6, 7)), band_verdict(Share(3, 7))
    ('too few designs to judge', 'too narrow')
    >>> band_verdict(Share(285, 300)), band_verdict(Share(240, 300))
    ('holds', 'too narrow')
    """
    if share.n == 0:
        return "no designs"
    lo, hi = share.interval
    if hi < level:
        return "too narrow"
    if lo > level:
        return "wider than needed"
    if max(level - lo, hi - level) > half_width:
        return "too few designs to judge"
    return "holds"
