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
    """1 - SS_res / SS_tot."""
    y, yhat = np.asarray(y, float), np.asarray(yhat, float)
    ss_tot = float(((y - y.mean()) ** 2).sum())
    ss_res = float(((y - yhat) ** 2).sum())
    return 1.0 - ss_res / ss_tot if ss_tot > 0 else float("nan")


def rmse(y, yhat) -> float:
    return float(np.sqrt(np.mean((np.asarray(y, float) - np.asarray(yhat, float)) ** 2)))


def max_error(y, yhat) -> float:
    return float(np.max(np.abs(np.asarray(y, float) - np.asarray(yhat, float))))


Z95 = 1.959963984540054
"""Half-width of a two-sided 95 % normal band, in standard deviations."""


def coverage(y, mean, std, z: float = Z95) -> float:
    """Fraction of ``y`` inside ``mean +- z std`` (NaN without a finite std).

    >>> coverage([0.0, 1.0, 2.0, 10.0], [0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0])
    0.5
    """
    y, mean, std = (np.asarray(a, float) for a in (y, mean, std))
    if std.size == 0 or not np.all(np.isfinite(std)):
        return float("nan")
    return float(np.mean(np.abs(y - mean) <= z * std))


def score_model(model, X: pd.DataFrame, Y: pd.DataFrame, repeats: int = 3) -> pd.DataFrame:
    """Rows (model, ctq, r2, rmse, max_error, us_per_design) of one model on (X, Y)."""
    model.predict(X.iloc[:1])          # warm-up (compiled kernels, caches)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        pred = model.predict(X)
        best = min(best, time.perf_counter() - t0)
    with_std = model.predict(X, return_std=True) if model.supports_std else None
    rows = []
    for c in CTQS:
        cov = (coverage(Y[c], with_std[c], with_std[f"{c}_std"]) if with_std is not None
               else float("nan"))
        rows.append({"model": model.name, "ctq": c, "r2": r2_score(Y[c], pred[c]),
                     "rmse": rmse(Y[c], pred[c]), "max_error": max_error(Y[c], pred[c]),
                     "us_per_design": best / len(X) * 1e6, "coverage95": cov})
    return pd.DataFrame(rows)


def comparison_table(models, X: pd.DataFrame, Y: pd.DataFrame) -> pd.DataFrame:
    """All models' rows, in the order given."""
    return pd.concat([score_model(m, X, Y) for m in models], ignore_index=True)


def format_table(table: pd.DataFrame) -> str:
    """Plain-text table: model x CTQ with R^2, RMSE, max error, time per design (and the
    R^2 ceiling when the table has an ``r2_ceiling`` column)."""
    t = table.copy()
    ceiling = "r2_ceiling" in t
    cov = "coverage95" in t and bool(np.isfinite(t["coverage95"].to_numpy(float)).any())
    lines = [f"{'model':<8} {'ctq':<26} {'R^2':>8} {'RMSE':>10} {'max err':>10} "
             f"{'us/design':>10}" + (f" {'95% cover':>9}" if cov else "")
             + (f" {'R^2 ceiling':>11}" if ceiling else "")]
    for _, r in t.iterrows():
        c95 = f" {r['coverage95']:>9.3f}" if cov and np.isfinite(r["coverage95"]) else \
            (f" {'-':>9}" if cov else "")
        lines.append(f"{r['model']:<8} {r['ctq']:<26} {r['r2']:>8.4f} {r['rmse']:>10.4g} "
                     f"{r['max_error']:>10.4g} {r['us_per_design']:>10.3g}" + c95
                     + (f" {r['r2_ceiling']:>11.4f}" if ceiling else ""))
    return "\n".join(lines)
