"""Which tolerance to tighten first: Sobol indices of the tolerances on the surrogate.

First-order and total indices of each toleranced field for each CTQ over the tolerance
distribution (SALib's Saltelli/Sobol' design on the unit cube, mapped by
``sampling.to_fields``), on the response surface when it passed its check.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from pipelines.design.tolerance.sampling import to_fields

SOBOL_N = 2048
"""Base samples of the tolerance Sobol indices (SALib: N (d + 2) model evaluations; at
2048 the total index of a field that carries 1 % of the variance is resolved to about
+-0.005, its bootstrap confidence, which ranks every tolerance that matters)."""


def tolerance_sobol(model, tf, space, center: dict, n: int = SOBOL_N, seed: int = 0,
                    ctqs=None, surface=None) -> pd.DataFrame:
    """First-order and total Sobol indices of each tolerance for each CTQ over the
    tolerance distribution (SALib's Saltelli/Sobol' design on the unit cube, mapped by
    ``to_fields``). The indices assume independent fields: with correlations the copula
    is applied to the design (the variance shares then include the correlated part).

    Parameters
    ----------
    model : Surrogate
    tf : tolerance_file.ToleranceFile
    space : InputSpace
        The model's design space.
    center : dict
        The design.
    n : int
        SALib's base samples (a power of two).
    seed : int
    ctqs : list of str, optional
        Only these CTQs (default all).
    surface : surface.ResponseSurface, optional
        Predict on it when it passed its check.

    Returns
    -------
    pandas.DataFrame
        Rows ``ctq, field, S1, S1_conf, ST, ST_conf``, the largest ``ST`` first per CTQ;
        ``attrs["n_evaluations"]``.
    """
    from SALib.analyze import sobol as sobol_analyze
    from SALib.sample import sobol as sobol_sample

    from surrogate.data import CTQS
    names = tf.fields
    problem = {"num_vars": len(names), "names": names, "bounds": [[0.0, 1.0]] * len(names)}
    U = np.clip(sobol_sample.sample(problem, n, calc_second_order=False, seed=seed),
                1e-12, 1 - 1e-12)
    vals = to_fields(tf, center, U)
    X = np.tile([float(center[nm]) for nm in space.names], (len(U), 1))
    for j, nm in enumerate(names):
        X[:, space.names.index(nm)] = vals[:, j]
    X = np.clip(X, [d.lo for d in space.dims], [d.hi for d in space.dims])
    if surface is not None and surface.ok:
        Y = surface.predict(pd.DataFrame(X, columns=space.names))[list(CTQS)].to_numpy(float)
    else:
        Y = model.predict_array(X)
    rows = []
    for c in ctqs or CTQS:
        y = Y[:, CTQS.index(c)]
        if not np.std(y) > 0:
            continue
        S = sobol_analyze.analyze(problem, y, calc_second_order=False, num_resamples=100,
                                  seed=seed)
        for j, nm in enumerate(names):
            rows.append({"ctq": c, "field": nm, "S1": float(S["S1"][j]),
                         "S1_conf": float(S["S1_conf"][j]), "ST": float(S["ST"][j]),
                         "ST_conf": float(S["ST_conf"][j])})
    t = pd.DataFrame(rows)
    if len(t):
        t = t.sort_values(["ctq", "ST"], ascending=[True, False]).reset_index(drop=True)
    t.attrs["n_evaluations"] = int(len(U))
    return t


def ranking(sobol: pd.DataFrame, ctq: str) -> list[str]:
    """The fields of one CTQ, largest total index first."""
    t = sobol[sobol.ctq == ctq].sort_values("ST", ascending=False)
    return list(t.field)

