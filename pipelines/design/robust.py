"""Robust design: the design whose built units stay inside spec, found on the surrogate
and proven on the full model.

``search`` answers one of three questions about the share of built units outside any
spec limit of a tolerance file (``robust_share.CloudShares``: importance sampling at the
most probable failure points, common random numbers, the model's band in it), over the
design parameters a designer chooses (``movable``: the design space's ``kind = "design"``
parameters, less ``fixed``, plus what ``vary`` names):

* ``nearest`` (target P): the design nearest the start whose share's upper end is at most
  P. Distance is the L1 norm of the moves, each in its parameter's trained range (a move
  across the whole range is 1): of two designs that meet the target, the one that moves
  fewer parameters is usually the nearer. First every movable parameter alone, both ways,
  on a grid and then by bisection (all rays in one batch of candidates); then, from the
  best single move, COBYLA on the L1 distance with the share as constraint, kept only
  where it is more than ``MULTI_GAIN`` nearer; moves under ``SNAP`` of a range are
  taken back where the share still meets the target.
* ``minimize``: the design of least share: the reliability index beta of the band's
  edge (the failure points' distance, ``robust_share``; a model unsure of a design gets a
  small one there) maximised from the start and the best of a Latin
  hypercube over the movable box (L-BFGS-B), then its share estimated.
* ``pareto`` (a CTQ): the front of the share's upper end (on a log scale, so that the
  front spreads over its decades) against the CTQ's nominal value (NSGA-II, pymoo), at
  least ``FRONT_MIN`` designs along it.

A candidate's tolerance cloud must stay inside the trained space (at most
``tolerance_file.OUTSIDE_MAX`` of its units outside), so each toleranced parameter's search box
is narrowed by the spread its tolerance needs there (``box``).

The loop on the full model (search, prove, refit) is ``robust_rounds``.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from pipelines.design.robust_share import CloudShares, ShareEstimate

log = logging.getLogger("pipelines.design.robust")

GRID = 12
"""Points of each single-parameter ray before bisection."""
BISECT = 7
MULTI_GAIN = 0.05
"""A move of several parameters replaces the best single move only when it is this much
nearer (relative L1 distance)."""
SNAP = 0.01
FRONT_MIN = 5
MAXIMIZED = ("starting_torque_nm",)
"""CTQs a Pareto front maximises (the others are minimised)."""


# --- the problem ----------------------------------------------------------------------------
def kinds_of(lm) -> dict[str, str]:
    """Each design parameter's kind (``dataset.space.KINDS``): as the data set's space
    records it, else by its section of the parameter table."""
    from dataset.space import default_kind
    space = (lm.info.get("manifest") or {}).get("space") or []
    kinds = {e["name"]: e.get("kind") or default_kind(e["name"]) for e in space}
    return {n: kinds.get(n) or default_kind(n) for n in lm.model.space_.names}


def movable(lm, fixed: dict, vary=()) -> list[str]:
    """The parameters a search moves: the design choices, the fixed ones left out, plus
    those ``vary`` names (an operating condition or an oil property moves only then)."""
    names = list(lm.model.space_.names)
    bad = [v for v in vary if v not in names]
    if bad:
        raise ValueError(f"vary: {', '.join(bad)} is not a design parameter of the model "
                         f"(it takes {', '.join(names)})")
    both = sorted(set(vary) & set(fixed))
    if both:
        raise ValueError(f"{', '.join(both)} is both fixed and varied")
    kinds = kinds_of(lm)
    out = [n for n in names if n not in fixed and (kinds[n] == "design" or n in vary)]
    if not out:
        raise ValueError("no design parameter is left to move (every one is fixed, an "
                         "operating condition or a property of the oil; vary names more)")
    return out


def box(lm, tf, center: dict, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) in unit coordinates of each parameter of ``names``: the trained range,
    narrowed for a toleranced parameter so that its cloud stays inside (at most
    ``tolerance_file.OUTSIDE_MAX`` of the units outside on each side, at the edge's value)."""
    from pipelines.design.tolerance_file import OUTSIDE_MAX
    space = lm.model.space_
    dims = {d.name: d for d in space.dims}
    tol = {t.field: t for t in tf.tolerances}
    lo, hi = np.zeros(len(names)), np.ones(len(names))
    for j, n in enumerate(names):
        t = tol.get(n)
        if t is None:
            continue
        d = dims[n]
        grid = np.linspace(d.lo, d.hi, 401)
        ok = [x for x in grid if _cloud_inside(t, x, d, OUTSIDE_MAX)]
        if not ok:
            raise ValueError(f"the tolerance of {n} ({t.describe(center[n])}) is wider than "
                             "its trained range allows anywhere; no design keeps its "
                             "cloud inside the space")
        u = _unit(space, n, np.array([min(ok), max(ok)]))
        lo[j], hi[j] = u
    return lo, hi


def _cloud_inside(t, x, d, share) -> bool:
    dist = t.frozen(x)
    return float(dist.cdf(d.lo)) <= share / 2 and float(dist.sf(d.hi)) <= share / 2


def _unit(space, name: str, values: np.ndarray) -> np.ndarray:
    j = space.names.index(name)
    X = np.tile([0.5 * (d.lo + d.hi) for d in space.dims], (len(values), 1))
    X[:, j] = values
    return space.to_unit(X)[:, j]


@dataclass
class Candidate:
    """A design the search looked at, with its share on the surrogate."""

    design: dict
    estimate: ShareEstimate
    distance: float = 0.0                       # L1 in trained ranges, from the start
    moved: dict = field(default_factory=dict)   # name -> {"from", "to"}
    ctqs: dict = field(default_factory=dict)    # nominal CTQs on the surrogate

    def to_dict(self) -> dict:
        return {"design": dict(self.design), "share": self.estimate.to_dict(),
                "distance": self.distance, "moved": dict(self.moved),
                "ctqs": dict(self.ctqs)}


@dataclass
class SearchResult:
    """What ``search`` found: the start, the answer (``best``; a front for ``pareto``),
    what was asked, and what it cost."""

    mode: str
    start: Candidate
    best: Candidate | None
    front: list = field(default_factory=list)
    target: float | None = None
    ctq: str | None = None
    movable: list = field(default_factory=list)
    fixed: dict = field(default_factory=dict)
    feasible: bool = True
    note: str = ""
    candidates: int = 0
    model_evaluations: int = 0
    cpu_s: float = 0.0
    wall_s: float = 0.0


class Search:
    """The candidates of one search: unit coordinates of the movable parameters to
    designs, their shares (batched) and nominal CTQs."""

    def __init__(self, lm, tf, start: dict, names: list[str], fixed: dict,
                 seed: int = 0, progress=None):
        """``progress``: a callable given the candidates of each batch (a bar's update),
        or None."""
        self.lm, self.tf = lm, tf
        self.model = lm.model
        self.space = self.model.space_
        self.start = {**start, **fixed}
        self.names = names
        self.cs = CloudShares(self.model, tf, seed=seed)
        self.x0 = np.array([self.start[n] for n in self.space.names], float)
        self.u0 = self.space.to_unit(self.x0[None, :])[0]
        self.j = [self.space.names.index(n) for n in names]
        self.u_lo, self.u_hi = box(lm, tf, self.start, names)
        self.count = 0
        self.progress = progress

    def designs(self, U: np.ndarray) -> np.ndarray:
        """(m, D) designs of movable unit coordinates ``U`` (m, J), the rest at the
        start."""
        Uall = np.tile(self.u0, (len(U), 1))
        Uall[:, self.j] = np.clip(U, self.u_lo, self.u_hi)
        X = self.space.from_unit(Uall)
        keep = [k for k in range(len(self.x0)) if k not in self.j]
        X[:, keep] = self.x0[keep]          # exactly the start's values (no round trip)
        return X

    def shares(self, U: np.ndarray, chunk: int = 16) -> list[ShareEstimate]:
        out = []
        U = np.atleast_2d(U)
        for i in range(0, len(U), chunk):
            out += self.cs.estimate(self.designs(U[i:i + chunk]))
            if self.progress is not None:
                self.progress(min(len(U[i:i + chunk]), chunk))
        self.count += len(U)
        return out

    def upper(self, U: np.ndarray) -> np.ndarray:
        """The upper ends of the shares of candidates ``U``."""
        return np.array([e.hi for e in self.shares(U)])

    def candidate(self, u: np.ndarray, est: ShareEstimate | None = None) -> Candidate:
        X = self.designs(np.atleast_2d(u))
        est = est or self.cs.estimate(X)[0]
        design = dict(zip(self.space.names, map(float, X[0])))
        uu = np.clip(np.atleast_2d(u)[0], self.u_lo, self.u_hi)
        moved = {n: {"from": float(self.start[n]), "to": design[n]}
                 for k, n in enumerate(self.names)
                 if abs(uu[k] - self.u0[self.j[k]]) > 1e-9}
        P = self.model.predict(pd.DataFrame(X, columns=self.space.names), extrapolate=True)
        ctqs = {c: float(P[c].iloc[0]) for c in P.columns if c != "extrapolated"}
        return Candidate(design, est, float(np.abs(uu - self.u0[self.j]).sum()), moved, ctqs)


# --- the three questions ---------------------------------------------------------------------
def nearest(s: Search, target: float) -> tuple[Candidate | None, str]:
    """The nearest design whose share's upper end is at most ``target`` (module
    docstring); (None, why) when no design of the movable box reaches it."""
    from scipy.optimize import minimize
    u0 = s.u0[s.j]
    J = len(s.names)
    start = s.shares(u0[None, :])[0]
    if start.hi <= target:
        return s.candidate(u0, start), "the start design meets the target already"
    rays, ends = [], []                      # (parameter, direction) and its far end
    for k in range(J):
        for end in (s.u_lo[k], s.u_hi[k]):
            if abs(end - u0[k]) > 1e-9:
                rays.append(k)
                ends.append(end)
    t = np.linspace(0.0, 1.0, GRID + 1)[1:]
    U = np.repeat(u0[None, :], len(rays) * len(t), axis=0)
    for r, (k, end) in enumerate(zip(rays, ends)):
        U[r * len(t):(r + 1) * len(t), k] = u0[k] + t * (end - u0[k])
    his = s.upper(U).reshape(len(rays), len(t))
    best_single = None
    lo_t = np.zeros(len(rays))
    hi_t = np.full(len(rays), np.nan)
    for r in range(len(rays)):
        ok = np.flatnonzero(his[r] <= target)
        if len(ok):
            hi_t[r] = t[ok[0]]
            lo_t[r] = t[ok[0] - 1] if ok[0] > 0 else 0.0
    live = np.flatnonzero(np.isfinite(hi_t))
    if not len(live):
        return None, _lowest_note(s, his, rays, ends, t)
    for _ in range(BISECT):                   # every feasible ray at once
        mid = 0.5 * (lo_t[live] + hi_t[live])
        Ub = np.repeat(u0[None, :], len(live), axis=0)
        for i, r in enumerate(live):
            Ub[i, rays[r]] = u0[rays[r]] + mid[i] * (ends[r] - u0[rays[r]])
        h = s.upper(Ub)
        hi_t[live] = np.where(h <= target, mid, hi_t[live])
        lo_t[live] = np.where(h <= target, lo_t[live], mid)
    dist = np.array([hi_t[r] * abs(ends[r] - u0[rays[r]]) if np.isfinite(hi_t[r]) else np.inf
                     for r in range(len(rays))])
    r = int(np.argmin(dist))
    u_single = u0.copy()
    u_single[rays[r]] = u0[rays[r]] + hi_t[r] * (ends[r] - u0[rays[r]])
    best_single = u_single
    # several parameters at once: COBYLA on the L1 distance, the share as constraint
    res = minimize(lambda u: float(np.abs(u - u0).sum()), best_single, method="COBYLA",
                   constraints=[{"type": "ineq", "fun": lambda u: target - float(s.upper(u)[0])},
                                *({"type": "ineq", "fun": (lambda u, k=k: u[k] - s.u_lo[k])}
                                  for k in range(J)),
                                *({"type": "ineq", "fun": (lambda u, k=k: s.u_hi[k] - u[k])}
                                  for k in range(J))],
                   options={"rhobeg": 0.02, "maxiter": 60, "catol": 0.0})
    u_best = best_single
    if res.x is not None and s.upper(res.x)[0] <= target and \
            np.abs(res.x - u0).sum() < (1.0 - MULTI_GAIN) * np.abs(best_single - u0).sum():
        u_best = np.clip(res.x, s.u_lo, s.u_hi)
    for k in np.argsort(np.abs(u_best - u0)):        # take small moves back
        if 0 < abs(u_best[k] - u0[k]) < SNAP:
            trial = u_best.copy()
            trial[k] = u0[k]
            if s.upper(trial)[0] <= target:
                u_best = trial
    return s.candidate(u_best), ""


def _lowest_note(s: Search, his, rays, ends, t) -> str:
    """Where the single-parameter rays came closest to the target."""
    r, i = np.unravel_index(int(np.argmin(his)), his.shape)
    k = rays[r]
    u = s.u0[s.j].copy()
    u[k] += t[i] * (ends[r] - u[k])
    v = float(s.designs(u[None, :])[0, s.j[k]])
    return (f"no single parameter reaches it; the lowest share's upper end found is "
            f"{100 * his[r, i]:.3g} %, at {s.names[k]} = {v:.4g}")


def minimize_share(s: Search, n_start: int = 64) -> Candidate:
    """The design of least share (module docstring)."""
    from scipy.optimize import minimize
    from scipy.stats import qmc
    J = len(s.names)
    u0 = s.u0[s.j]

    def neg_beta(U):
        U = np.atleast_2d(U)
        _, beta = s.cs.failure_points(s.designs(U), edge=True)
        s.count += len(U)
        return -beta.min(axis=1)

    lhs = s.u_lo + qmc.LatinHypercube(J, seed=0).random(n_start) * (s.u_hi - s.u_lo)
    starts = np.vstack([u0, lhs])
    nb = neg_beta(starts)
    best_u, best = None, np.inf
    for k in np.argsort(nb)[:3]:
        r = minimize(lambda u: float(neg_beta(u)[0]), starts[k], method="L-BFGS-B",
                     bounds=list(zip(s.u_lo, s.u_hi)), options={"maxiter": 40, "eps": 1e-3})
        if r.fun < best:
            best, best_u = float(r.fun), r.x
    return s.candidate(best_u)


def pareto(s: Search, ctq: str, pop: int = 24, generations: int = 18,
           seed: int = 0) -> list[Candidate]:
    """The front of the share's upper end against ``ctq``'s nominal value (module
    docstring), sorted by share."""
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.problem import Problem
    from pymoo.optimize import minimize as moo_minimize
    from surrogate.data import CTQS
    sign = -1.0 if ctq in MAXIMIZED else 1.0
    k = list(CTQS).index(ctq)
    J = len(s.names)

    class _P(Problem):
        def __init__(self):
            super().__init__(n_var=J, n_obj=2, xl=s.u_lo, xu=s.u_hi)

        def _evaluate(self, U, out, *args, **kw):
            est = s.shares(U)
            y = s.model.predict_array(s.designs(U))[:, k]
            out["F"] = np.column_stack([np.log10(np.maximum([e.hi for e in est], 1e-12)),
                                        sign * y])

    res = moo_minimize(_P(), NSGA2(pop_size=pop), ("n_gen", generations), seed=seed,
                       verbose=False)
    U = np.atleast_2d(res.X)
    order = np.argsort(np.atleast_2d(res.F)[:, 0])
    U = U[order]
    if len(U) > 8:           # at most eight, spread along the share
        U = U[np.unique(np.linspace(0, len(U) - 1, 8).round().astype(int))]
    return [s.candidate(u) for u in U]


def search(lm, tf, start: dict, mode: str, target: float | None = None,
           ctq: str | None = None, fixed: dict | None = None, vary=(), seed: int = 0,
           progress=None) -> SearchResult:
    """Answer ``mode`` (``nearest`` with ``target``, ``minimize``, ``pareto`` with
    ``ctq``) on the surrogate ``lm`` (a ``queries.Loaded``) from design ``start``."""
    t0, c0 = time.perf_counter(), time.process_time()
    fixed = dict(fixed or {})
    names = movable(lm, fixed, vary)
    bar = _bar(progress, f"robust {mode}")
    s = Search(lm, tf, start, names, fixed, seed=seed, progress=bar.update)
    first = s.candidate(s.u0[s.j])
    out = SearchResult(mode, first, None, target=target, ctq=ctq, movable=names,
                       fixed=fixed)
    if mode == "nearest":
        out.best, out.note = nearest(s, target)
        out.feasible = out.best is not None
    elif mode == "minimize":
        out.best = minimize_share(s)
    elif mode == "pareto":
        out.front = pareto(s, ctq, seed=seed)
        out.best = out.front[0] if out.front else None
    else:
        raise ValueError(f"mode = {mode!r}: one of nearest, minimize, pareto")
    bar.close()
    out.candidates = s.count
    out.model_evaluations = s.cs.evaluations
    out.cpu_s, out.wall_s = time.process_time() - c0, time.perf_counter() - t0
    return out


class _NoBar:
    def update(self, n=1):
        pass

    def close(self):
        pass


def _bar(enabled: bool | None, what: str):
    """A tqdm bar of candidates on stderr (``enabled`` None: when it is a terminal)."""
    import sys
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        return _NoBar()
    from tqdm import tqdm
    return tqdm(desc=what, unit="candidate", dynamic_ncols=True)
