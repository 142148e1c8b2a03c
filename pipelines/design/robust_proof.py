"""A robust design proven on the full model: its share outside spec from K full-model labels.

A plain sample cannot prove a small share: 0 of 500 units outside has a one-sided 95 %
upper bound of 0.6 %, 2 of 500 of 1.25 %. The proof therefore labels the units where the
share is decided: K units drawn from the same defensive mixture as the search's estimate
(``robust_share``: ``DEFENSIVE`` of them from the tolerance distribution itself, the rest
around the surrogate's most probable failure point of each spec'd CTQ), fresh random
numbers, each labelled by the full model on Dask
(``tolerance.full_model_units``: a data set of its own, resumable). The share is the
importance-sampling mean of the full model's verdicts, ``mean(w 1[outside])``, with
``w = phi / q <= 1 / DEFENSIVE``: unbiased whatever the surrogate's error, because the
mixture covers the whole distribution; the surrogate only decides where the labels go.

Its 95 % interval is the normal one, ``share +- 1.96 se``, while at least ``MIN_FAILED``
labelled units are outside spec (about half of them are, when the surrogate's failure
point is right). With fewer, the normal interval cannot be trusted, and the upper end is
the weight bound times the Clopper-Pearson upper end of the count:
``CP_hi(k, n) / DEFENSIVE``, valid whatever the weights of the units not seen.

The verdict (``status``): *confirmed* when the upper end is at most the target, *refuted*
when the lower end is above it, *undecided* otherwise. The surrogate's estimate on the same
units (its band edges) stands beside it; the two *disagree* when their intervals do not
overlap or when fewer than ``COVERAGE_MIN`` of the units' full-model values lie inside the
surrogate's 95 % band (``tolerance.surrogate_is_off``'s rule).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from pipelines.design.robust_share import DEFENSIVE
from surrogate.metrics import Z95
from surrogate.share import Share, clopper_pearson

MIN_FAILED = 10
"""Fewest labelled units outside spec for the normal interval of the share."""
COVERAGE_MIN = 0.90
"""Fewest units' full-model values inside the surrogate's 95 % band for agreement."""
STATUSES = ("confirmed", "refuted", "undecided")


@dataclass
class Proof:
    """The full model's share outside spec at one design, and the surrogate's beside it."""

    units: int                       # labelled units (ok)
    outside: int                     # of them outside spec on the full model
    share: float
    se: float
    lo: float
    hi: float
    status: str                      # confirmed / refuted / undecided
    target: float
    surrogate: dict = field(default_factory=dict)     # share, lo, hi on the same units
    inside_band: int = 0             # units whose full-model value lies in the 95 % band
    agrees: bool = True
    why: list = field(default_factory=list)
    failed: int = 0                  # units the full model could not label
    interval: str = "normal"         # or "weight bound" (fewer than MIN_FAILED outside)
    frame: pd.DataFrame | None = None   # the units: design, weight, full and surrogate CTQs

    def to_dict(self) -> dict:
        return {"units": self.units, "outside": self.outside, "share": self.share,
                "se": self.se, "lo": self.lo, "hi": self.hi, "status": self.status,
                "target": self.target, "surrogate": dict(self.surrogate),
                "inside_band": Share(self.inside_band, self.units).to_dict(),
                "agrees": self.agrees, "why": list(self.why), "failed": self.failed,
                "interval": self.interval}


def weighted_share(w: np.ndarray, bad: np.ndarray, w_max: float) -> tuple[float, float,
                                                                         float, float, str]:
    """(share, se, lo, hi, kind of interval) of an importance sample: weights ``w``,
    outside-spec verdicts ``bad``, ``w_max`` the weights' bound (module docstring).

    >>> w = np.ones(1000); bad = np.arange(1000) < 100
    >>> s, se, lo, hi, kind = weighted_share(w, bad, 1.0)
    >>> round(s, 3), round(se, 4), kind
    (0.1, 0.0095, 'normal')
    >>> weighted_share(np.ones(500), np.zeros(500, bool), 1.0)[3] > 0.0059
    True
    """
    n = len(w)
    f = w * bad
    share = float(f.mean())
    se = float(f.std(ddof=1) / math.sqrt(n)) if n > 1 else math.inf
    k = int(bad.sum())
    if k >= MIN_FAILED:
        return share, se, max(0.0, share - Z95 * se), min(1.0, share + Z95 * se), "normal"
    lo, hi = clopper_pearson(k, n)
    return share, se, 0.0, min(1.0, w_max * hi), "weight bound"


def verdict(lo: float, hi: float, target: float) -> str:
    """confirmed (hi <= target), refuted (lo > target) or undecided."""
    if hi <= target:
        return "confirmed"
    if lo > target:
        return "refuted"
    return "undecided"


def draw(cs, center: np.ndarray, n: int, seed: int, start=None) -> tuple[np.ndarray,
                                                                         np.ndarray]:
    """(designs (n, D), weights (n,)) of ``n`` proof units around ``center``: fresh random
    scores (seeded) from the defensive mixture at the surrogate's failure points."""
    zstar, _ = cs.failure_points(center[None, :], start)
    K = zstar.shape[1]
    rng = np.random.default_rng(seed)
    E = rng.standard_normal((n, cs.d))
    n0 = max(1, int(round(DEFENSIVE * n)))
    label = np.concatenate([np.zeros(n0, int), 1 + np.arange(n - n0) % K])
    Z, w = cs.unit_scores(zstar, E, label)
    return cs.designs(center[None, :], Z)[0], w[0]


def prove(cs, lm, center: dict, target: float, n: int, directory, seed: int = 1,
          workers: int | None = None, scheduler: str | None = None,
          progress: bool | None = None, labeller=None) -> Proof:
    """Label ``n`` proof units of design ``center`` with the full model into
    ``directory`` and judge its share outside spec against ``target`` (module
    docstring). ``labeller(X) -> frame of CTQs and status`` replaces the full model
    (tests); default ``tolerance.full_model_units`` on Dask."""
    from pipelines.design.tolerance.full_model import full_model_units
    names = cs.names
    c = np.array([float(center[k]) for k in names])
    X, w = draw(cs, c, n, seed)
    Xdf = pd.DataFrame(X, columns=names)
    if labeller is None:
        F = full_model_units(lm, Xdf, directory, workers=workers, scheduler=scheduler,
                             progress=progress)
    else:
        F = labeller(Xdf)
    ok = (F["status"] == "ok").to_numpy()
    Y_full = F[cs.ctqs].to_numpy(float)[ok]
    Y_sur, S_sur = cs._predict(X[ok])
    wk = w[ok]
    w_max = n / max(1, int(round(DEFENSIVE * n)))
    bad = (cs.margins(Y_full) < 0).any(axis=-1)
    share, se, lo, hi, kind = weighted_share(wk, bad, w_max)
    status = verdict(lo, hi, target)
    sur = {}
    for key, shift in (("share", None), ("lo", -Z95 * S_sur), ("hi", Z95 * S_sur)):
        sur[key] = weighted_share(wk, (cs.margins(Y_sur, shift) < 0).any(axis=-1),
                                  w_max)[{"share": 0, "lo": 2, "hi": 3}[key]]
    inside = int((np.abs(Y_full - Y_sur) <= Z95 * S_sur).all(axis=-1).sum())
    why = []
    if sur["hi"] < lo or sur["lo"] > hi:
        why.append(f"the shares disagree: full model {100 * share:.3g} % "
                   f"({100 * lo:.3g}-{100 * hi:.3g} %), surrogate {100 * sur['share']:.3g} % "
                   f"({100 * sur['lo']:.3g}-{100 * sur['hi']:.3g} %) on the same units")
    if ok.sum() and inside < COVERAGE_MIN * ok.sum():
        why.append(f"only {Share(inside, int(ok.sum())).text} units' full-model values lie "
                   "inside the surrogate's 95 % band")
    frame = Xdf.copy()
    frame["weight"] = w
    frame["status"] = F["status"].to_numpy()
    for j, ctq in enumerate(cs.ctqs):
        frame[ctq] = F[ctq].to_numpy(float)
        frame[f"{ctq}_surrogate"] = np.nan
        frame.loc[ok, f"{ctq}_surrogate"] = Y_sur[:, j]
        frame[f"{ctq}_std"] = np.nan
        frame.loc[ok, f"{ctq}_std"] = S_sur[:, j]
    frame["outside_full"] = False
    frame.loc[ok, "outside_full"] = bad
    return Proof(int(ok.sum()), int(bad.sum()), share, se, lo, hi, status, target, sur,
                 inside, not why, why, int((~ok).sum()), kind, frame)


def near_limit_ids(proof: Proof, cs, k: int) -> pd.DataFrame:
    """The ``k`` labelled units nearest the limit state on the full model (smallest
    |margin|) and every unit the surrogate puts on the other side of it: what an infill
    batch should teach the model."""
    f = proof.frame[proof.frame.status == "ok"]
    Y = f[cs.ctqs].to_numpy(float)
    Ys = f[[f"{c}_surrogate" for c in cs.ctqs]].to_numpy(float)
    m_full, m_sur = cs.margins(Y).min(axis=-1), cs.margins(Ys).min(axis=-1)
    pick = set(np.argsort(np.abs(m_full))[:k]) | set(np.flatnonzero((m_full < 0) != (m_sur < 0)))
    return f.iloc[sorted(pick)]
