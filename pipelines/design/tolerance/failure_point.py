"""Small shares: the most probable failure point and importance sampling there.

Below ``SMALL_SHARE`` a plain sample of the cloud holds too few units outside spec; the
most probable failure point (FORM, Hasofer & Lind 1974) is found on the surrogate and the
share estimated by importance sampling around it, with the model's band as in
``share.share_outside``. ``near_limit_units`` are the units the full model checks there.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from pipelines.design.tolerance.sampling import designs_of_fields, fields_of_normal
from pipelines.design.tolerance.share import margin, outside
from pipelines.design.tolerance.surface import predict
from surrogate.metrics import Z95

SMALL_SHARE = 0.01
"""Below this share outside spec the plain sample is refined by importance sampling."""
IS_UNITS = 20_000
NEIGHBOURS = 4
"""Units around the most probable failure point labelled with the full model."""


def most_probable_failure(model, tf, space, center: dict, ctq: str, seed: int = 0) -> dict:
    """The most probable failure point (FORM, Hasofer & Lind 1974): the standard-normal
    point of least norm on the limit state, the surrogate's mean at the spec limit
    (SLSQP from several starts). Returns {"z", "beta", "design"} or None when the
    optimiser finds no point outside spec.

    Parameters
    ----------
    model : Surrogate
    tf : tolerance_file.ToleranceFile
    space : InputSpace
    center : dict
        The design.
    ctq : str
        A CTQ with a spec in ``tf``.
    seed : int
        Seed of the optimiser's random starts.

    Returns
    -------
    dict or None
    """
    from scipy.optimize import minimize

    from surrogate.data import CTQS
    lim, k, d = tf.specs[ctq], CTQS.index(ctq), len(tf.tolerances)

    def g(z):
        X = designs_of_fields(tf, space, center, fields_of_normal(tf, center, np.atleast_2d(z)))
        return float(margin(model.predict_array(X)[:, k], lim)[0])

    rng = np.random.default_rng(seed)
    best = None
    for z0 in [np.zeros(d)] + list(rng.normal(0.0, 2.0, (4, d))):
        r = minimize(lambda z: float(z @ z), z0, method="SLSQP",
                     constraints=[{"type": "ineq", "fun": lambda z: -g(z)}],
                     options={"maxiter": 200, "ftol": 1e-8})
        if g(r.x) <= 1e-6 and (best is None or r.x @ r.x < best @ best):
            best = r.x
    if best is None:
        return None
    vals = fields_of_normal(tf, center, best[None, :])
    return {"z": best, "beta": float(np.sqrt(best @ best)),
            "design": dict(zip(space.names, designs_of_fields(tf, space, center, vals)[0]))}


def importance_share(model, tf, space, center: dict, ctq: str, mpp: dict,
                     n: int = IS_UNITS, seed: int = 0) -> dict:
    """The share outside ``ctq``'s spec by importance sampling: standard-normal points
    drawn around the most probable failure point ``mpp`` (a unit normal shifted there)
    and weighted by phi(z) / phi(z - z*). Returns the share of the means and, with the
    model's std, of mean -+ 1.96 std (the same offsets as ``share_outside``), each with
    its standard error.

    Parameters
    ----------
    model, tf, space, center, ctq
        As ``most_probable_failure``.
    mpp : dict
        Its answer.
    n, seed : int
        The importance-sampling units and their seed.

    Returns
    -------
    dict
        ``share, se, share_lo, se_lo, share_hi, se_hi, lo, hi, n, beta, ctq``.
    """
    lim = tf.specs[ctq]
    zs = mpp["z"]
    rng = np.random.default_rng(seed)
    z = zs + rng.standard_normal((n, len(zs)))
    w = np.exp(-z @ zs + 0.5 * zs @ zs)
    X = pd.DataFrame(designs_of_fields(tf, space, center, fields_of_normal(tf, center, z)),
                     columns=space.names)
    P, _ = predict(model, X)
    y = P[ctq].to_numpy(float)
    s = P[f"{ctq}_std"].to_numpy(float) if f"{ctq}_std" in P else np.zeros(n)

    def est(yy):
        f = w * outside(yy, lim)
        return float(f.mean()), float(f.std(ddof=1) / math.sqrt(n))

    out = {"ctq": ctq, "n": n, "beta": mpp["beta"]}
    out["share"], out["se"] = est(y)
    sign = 1.0 if "max" in lim else -1.0
    out["share_lo"], out["se_lo"] = est(y - sign * Z95 * s)
    out["share_hi"], out["se_hi"] = est(y + sign * Z95 * s)
    out["lo"] = max(0.0, out["share_lo"] - Z95 * out["se_lo"])
    out["hi"] = out["share_hi"] + Z95 * out["se_hi"]
    return out


def near_limit_units(tf, space, center: dict, mpp: dict, k: int = NEIGHBOURS,
                     step: float = 0.25, seed: int = 0) -> pd.DataFrame:
    """The most probable failure point and ``k`` units around it (standard-normal steps
    of ``step``): the units the full model checks where the share is decided."""
    rng = np.random.default_rng(seed)
    z = mpp["z"] + np.vstack([np.zeros(len(mpp["z"])),
                              rng.normal(0.0, step, (k, len(mpp["z"])))])
    return pd.DataFrame(designs_of_fields(tf, space, center, fields_of_normal(tf, center, z)),
                        columns=space.names)


def small_shares(a, lm) -> dict:
    """For each spec'd CTQ whose share is below ``SMALL_SHARE``: the most probable failure
    point and the importance-sampling share (``a.small``)."""
    out = {}
    space = lm.model.space_
    for _, r in a.summary.iterrows():
        if not r["spec"] or r["share"] >= SMALL_SHARE:
            continue
        mpp = most_probable_failure(lm.model, a.tf, space, a.center, r["ctq"], a.seed)
        if mpp is None:
            out[r["ctq"]] = {"beta": math.inf, "share": 0.0, "lo": 0.0, "hi": 0.0,
                             "note": "no unit outside spec was found by the optimiser"}
            continue
        out[r["ctq"]] = {**importance_share(lm.model, a.tf, space, a.center, r["ctq"], mpp,
                                            seed=a.seed),
                         "mpp": mpp["design"], "z": mpp["z"].tolist()}
    return out

