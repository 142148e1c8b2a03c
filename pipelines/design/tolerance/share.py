"""The share of built units outside spec, with the model's error as one offset.

Inside a tolerance cloud a surrogate's error hardly changes from unit to unit: it is one
offset for all of them, not noise that averages out. The share's interval is therefore
taken with the whole cloud shifted to either edge of the model's 95 % band, ``[share(mean -
1.96 std), share(mean + 1.96 std)]``, widened by the sampling error of N units
(Clopper-Pearson); the expected share under the model's predictive law, ``mean(Phi((mean -
max) / std))``, is reported beside the share of the means. Cpk and the per-CTQ summary
(mean, sd, percentiles) go with it.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from surrogate.metrics import Z95
from surrogate.share import clopper_pearson

def outside(y: np.ndarray, lim: dict) -> np.ndarray:
    """Per unit: outside the spec limits ``lim`` ({"max", "min"})."""
    bad = np.zeros(len(y), bool)
    if "max" in lim:
        bad |= y > lim["max"]
    if "min" in lim:
        bad |= y < lim["min"]
    return bad


def share_outside(mean: np.ndarray, std: np.ndarray | None, lim: dict) -> dict:
    """The share of units outside spec: of the means (``share``), expected under the
    model's predictive law (``expected``), and its 95 % interval with the model's error
    as one offset (``lo``, ``hi``: module docstring) and the sampling error.

    Parameters
    ----------
    mean : numpy.ndarray
        The model's mean of each unit.
    std : numpy.ndarray or None
        Its standard deviation (None: a model without one; the interval is then the
        sampling error's alone).
    lim : dict
        ``{"max": ..., "min": ...}`` (either or both).

    Returns
    -------
    dict
        ``share, n_outside, n, expected, lo, hi, model_error``.
    """
    from scipy.special import ndtr
    n = len(mean)
    k = int(outside(mean, lim).sum())
    out = {"share": k / n, "n_outside": k, "n": n}
    if std is None:
        lo, hi = clopper_pearson(k, n)
        out.update(expected=k / n, lo=lo, hi=hi, model_error=False)
        return out
    s = np.maximum(std, 1e-300)
    p = np.zeros(n)
    if "max" in lim:
        p += ndtr((mean - lim["max"]) / s)
    if "min" in lim:
        p += ndtr((lim["min"] - mean) / s)
    # out at every offset inside the band (the lower end), at some offset (the upper)
    every, some = np.zeros(n, bool), np.zeros(n, bool)
    if "max" in lim:
        every |= mean - Z95 * s > lim["max"]
        some |= mean + Z95 * s > lim["max"]
    if "min" in lim:
        every |= mean + Z95 * s < lim["min"]
        some |= mean - Z95 * s < lim["min"]
    k_lo, k_hi = int(every.sum()), int(some.sum())
    out.update(expected=float(np.clip(p, 0, 1).mean()), lo=clopper_pearson(k_lo, n)[0],
               hi=clopper_pearson(k_hi, n)[1], model_error=True)
    return out


def cpk(y: np.ndarray, lim: dict) -> float | None:
    """Process capability against the limits: min(USL - mu, mu - LSL) / (3 sigma)."""
    mu, sd = float(np.mean(y)), float(np.std(y, ddof=1))
    if not sd > 0:
        return None
    sides = []
    if "max" in lim:
        sides.append((lim["max"] - mu) / (3 * sd))
    if "min" in lim:
        sides.append((mu - lim["min"]) / (3 * sd))
    return float(min(sides)) if sides else None


PERCENTILES = (1, 5, 50, 95, 99)


def ctq_summary(P: pd.DataFrame, specs: dict) -> pd.DataFrame:
    """Per CTQ of predictions ``P`` (``<ctq>`` and ``<ctq>_std``): mean, sd, percentiles,
    the model's median std, and against its spec the share outside and Cpk.

    Parameters
    ----------
    P : pandas.DataFrame
        Predictions of the units.
    specs : dict
        Spec limits per CTQ.

    Returns
    -------
    pandas.DataFrame
        A row per CTQ.
    """
    from surrogate.data import CTQS
    rows = []
    for c in CTQS:
        y = P[c].to_numpy(float)
        std = P[f"{c}_std"].to_numpy(float) if f"{c}_std" in P else None
        r = {"ctq": c, "mean": float(y.mean()), "sd": float(y.std(ddof=1)),
             **dict(zip((f"p{q}" for q in PERCENTILES),
                        map(float, np.percentile(y, PERCENTILES)))),
             "model_std": None if std is None else float(np.median(std))}
        lim = specs.get(c)
        r["spec"] = lim
        if lim:
            sh = share_outside(y, std, lim)
            r.update(share=sh["share"], share_expected=sh["expected"], share_lo=sh["lo"],
                     share_hi=sh["hi"], n_outside=sh["n_outside"], cpk=cpk(y, lim))
        rows.append(r)
    return pd.DataFrame(rows)


def margin(y: np.ndarray, lim: dict) -> np.ndarray:
    """Distance inside the spec (negative outside): min(max - y, y - min)."""
    m = np.full(len(y), np.inf)
    if "max" in lim:
        m = np.minimum(m, lim["max"] - y)
    if "min" in lim:
        m = np.minimum(m, y - lim["min"])
    return m
