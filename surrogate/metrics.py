"""The comparison table: every model x CTQ on the same held-out designs, same metrics.

R^2 (coefficient of determination), RMSE and max |error| in the CTQ's unit, the
prediction time per design of one batched call (the whole held-out set at once), and,
for a model that reports ``<ctq>_std``, the coverage of its 95 % band (the fraction of
designs whose true value lies within mean +- 1.96 std: near 0.95 when the uncertainty
means what it says).
"""
from __future__ import annotations

import time

import numpy as np
import pandas as pd

from .data import CTQS


def r2_score(y, yhat) -> float:
    """1 - SS_res / SS_tot.

    The coefficient of determination: SS_res = sum (y - yhat)^2, SS_tot = sum
    (y - mean y)^2 (as ``sklearn.metrics.r2_score``).

    Parameters
    ----------
    y : array_like, shape (n,)
        True values, in the CTQ's unit.
    yhat : array_like, shape (n,)
        Predictions, same unit.

    Returns
    -------
    float
        R^2 [-]: 1 for a perfect prediction, 0 for predicting the mean, negative when
        worse; NaN when ``y`` is constant (SS_tot = 0).

    Examples
    --------
    A perfect prediction (SS_res = 0), the mean of y = 1, 2, 3 (SS_res = SS_tot), and
    y reversed (SS_res = 4 + 0 + 4 = 8 against SS_tot = 2: 1 - 4 = -3):

    >>> y = [1.0, 2.0, 3.0]
    >>> r2_score(y, y), r2_score(y, [2.0, 2.0, 2.0]), r2_score(y, [3.0, 2.0, 1.0])
    (1.0, 0.0, -3.0)
    """
    y, yhat = np.asarray(y, float), np.asarray(yhat, float)
    ss_tot = float(((y - y.mean()) ** 2).sum())
    ss_res = float(((y - yhat) ** 2).sum())
    return 1.0 - ss_res / ss_tot if ss_tot > 0 else float("nan")


def rmse(y, yhat) -> float:
    """Root-mean-square error sqrt(mean (y - yhat)^2).

    Parameters
    ----------
    y, yhat : array_like, shape (n,)
        True values and predictions, in the CTQ's unit.

    Returns
    -------
    float
        The RMSE, in the CTQ's unit.

    Examples
    --------
    Errors 3 and 4: sqrt((9 + 16) / 2) = sqrt(12.5) = 3.5355:

    >>> round(rmse([0.0, 0.0], [3.0, 4.0]), 4)
    3.5355
    """
    return float(np.sqrt(np.mean((np.asarray(y, float) - np.asarray(yhat, float)) ** 2)))


def max_error(y, yhat) -> float:
    """Largest absolute error max |y - yhat|.

    Parameters
    ----------
    y, yhat : array_like, shape (n,)
        True values and predictions, in the CTQ's unit.

    Returns
    -------
    float
        The largest |error|, in the CTQ's unit.

    Examples
    --------
    >>> max_error([1.0, 2.0, 3.0], [1.5, 2.0, -1.0])
    4.0
    """
    return float(np.max(np.abs(np.asarray(y, float) - np.asarray(yhat, float))))


Z95 = 1.959963984540054
"""Half-width of a two-sided 95 % normal band, in standard deviations."""


def coverage(y, mean, std, z: float = Z95) -> float:
    """Fraction of ``y`` inside ``mean +- z std`` (NaN without a finite std).

    Parameters
    ----------
    y, mean, std : array_like, shape (n,)
        True values, predicted means and standard deviations, in the CTQ's unit.
    z : float, default ``Z95``
        Half-width of the band in standard deviations (1.96: a two-sided 95 % normal
        band).

    Returns
    -------
    float
        The share of designs with |y - mean| <= z std [-]; NaN when ``std`` is empty
        or not finite.

    Examples
    --------
    0, 1 and 2 lie within 0 +- 1.96; 2 and 10 do not, so 2 of 4:

    >>> coverage([0.0, 1.0, 2.0, 10.0], [0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0])
    0.5
    """
    y, mean, std = (np.asarray(a, float) for a in (y, mean, std))
    if std.size == 0 or not np.all(np.isfinite(std)):
        return float("nan")
    return float(np.mean(np.abs(y - mean) <= z * std))


def mae(y, yhat) -> float:
    """Mean absolute error mean |y - yhat|.

    Parameters
    ----------
    y, yhat : array_like, shape (n,)
        True values and predictions, in the CTQ's unit.

    Returns
    -------
    float
        The MAE, in the CTQ's unit.

    Examples
    --------
    >>> mae([0.0, 0.0], [3.0, -4.0])
    3.5
    """
    return float(np.mean(np.abs(np.asarray(y, float) - np.asarray(yhat, float))))


def score_frame(model_name: str, Y: pd.DataFrame, P: pd.DataFrame) -> pd.DataFrame:
    """Rows (model, ctq, n, r2, rmse, mae, max_error, nrmse, coverage95) of predictions
    ``P`` against ``Y``: the one scoring of the toolkit (``hst evaluate``, the pipeline's
    evaluate stage, the report, the spot check, the registry's champion rule and the
    benchmarks). ``nrmse`` is the RMSE over the CTQ's standard deviation on these
    designs; ``coverage95`` needs ``<ctq>_std`` columns in ``P``.

    Parameters
    ----------
    model_name : str
        Name written in the ``model`` column.
    Y : pandas.DataFrame
        True CTQs (columns ``CTQS``: psi, N m, %).
    P : pandas.DataFrame
        Predictions of the same designs in the same order, optionally with
        ``<ctq>_std`` columns.

    Returns
    -------
    pandas.DataFrame
        One row per CTQ: ``model``, ``ctq``, ``n``, ``r2`` [-], ``rmse``, ``mae``,
        ``max_error`` (CTQ unit), ``nrmse`` [-] and ``coverage95`` [-] (NaN without
        std).
    """
    rows = []
    for c in CTQS:
        y, p = Y[c].to_numpy(float), P[c].to_numpy(float)
        sd = float(np.std(y))
        e = rmse(y, p)
        cov = coverage(y, p, P[f"{c}_std"]) if f"{c}_std" in P else float("nan")
        rows.append({"model": model_name, "ctq": c, "n": len(y), "r2": r2_score(y, p),
                     "rmse": e, "mae": mae(y, p), "max_error": max_error(y, p),
                     "nrmse": e / sd if sd > 0 else float("nan"), "coverage95": cov})
    return pd.DataFrame(rows)


def predict_time(model, X: pd.DataFrame, repeats: int = 3) -> tuple[float, float]:
    """(seconds per design of one batched ``predict`` of ``X``, seconds of a one-design
    ``predict``): the best of ``repeats`` after a warm-up (compiled kernels, caches).

    Parameters
    ----------
    model : Surrogate
        A fitted model.
    X : pandas.DataFrame
        Designs to predict (inside the trained space).
    repeats : int, default 3
        Timed calls of each kind; the fastest counts (``time.perf_counter``).

    Returns
    -------
    per_design : float
        Wall time of the batched call over the number of designs [s].
    one : float
        Wall time of a one-design call [s].
    """
    model.predict(X.iloc[:1])
    batch = one = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        model.predict(X)
        batch = min(batch, time.perf_counter() - t0)
    for _ in range(repeats):
        t0 = time.perf_counter()
        model.predict(X.iloc[:1])
        one = min(one, time.perf_counter() - t0)
    return batch / len(X), one


def score_model(model, X: pd.DataFrame, Y: pd.DataFrame, repeats: int = 3) -> pd.DataFrame:
    """``score_frame`` of one model on (X, Y), its predictions with their std where the
    model gives one, plus ``us_per_design`` (``predict_time`` on X).

    Parameters
    ----------
    model : Surrogate
        A fitted model.
    X : pandas.DataFrame
        Held-out designs.
    Y : pandas.DataFrame
        Their true CTQs.
    repeats : int, default 3
        Timed calls (``predict_time``).

    Returns
    -------
    pandas.DataFrame
        ``score_frame``'s rows plus ``us_per_design`` [microseconds per design].
    """
    per_design, _ = predict_time(model, X, repeats)
    P = model.predict(X, return_std=model.supports_std)
    t = score_frame(model.name, Y, P)
    t["us_per_design"] = per_design * 1e6
    return t


def comparison_table(models, X: pd.DataFrame, Y: pd.DataFrame) -> pd.DataFrame:
    """All models' rows, in the order given.

    Parameters
    ----------
    models : iterable of Surrogate
        Fitted models.
    X, Y : pandas.DataFrame
        Held-out designs and their true CTQs.

    Returns
    -------
    pandas.DataFrame
        ``score_model``'s rows of every model, one after the other.
    """
    return pd.concat([score_model(m, X, Y) for m in models], ignore_index=True)


def format_table(table: pd.DataFrame) -> str:
    """Plain-text table: model x CTQ with R^2, RMSE, max error, time per design, the
    designs inside the 95 % band as k of n with its Clopper-Pearson interval
    (``surrogate.share``) and the R^2 ceiling when the table has an ``r2_ceiling``
    column.

    Parameters
    ----------
    table : pandas.DataFrame
        Rows of ``comparison_table`` (``score_model``), optionally with ``r2_ceiling``.

    Returns
    -------
    str
        The table, one header line and one line per row.
    """
    from .share import Share
    t = table.copy()
    ceiling = "r2_ceiling" in t
    cov = "coverage95" in t and bool(np.isfinite(t["coverage95"].to_numpy(float)).any())
    lines = [f"{'model':<8} {'ctq':<26} {'R^2':>8} {'RMSE':>10} {'max err':>10} "
             f"{'us/design':>10}" + (f" {'inside 95% band (CP)':>22}" if cov else "")
             + (f" {'R^2 ceiling':>11}" if ceiling else "")]
    for _, r in t.iterrows():
        c95 = (f" {Share(int(round(r['coverage95'] * r['n'])), int(r['n'])).text:>22}"
               if cov and np.isfinite(r["coverage95"]) else (f" {'-':>22}" if cov else ""))
        lines.append(f"{r['model']:<8} {r['ctq']:<26} {r['r2']:>8.4f} {r['rmse']:>10.4g} "
                     f"{r['max_error']:>10.4g} {r['us_per_design']:>10.3g}" + c95
                     + (f" {r['r2_ceiling']:>11.4f}" if ceiling else ""))
    return "\n".join(lines)
