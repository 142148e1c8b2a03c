"""Adaptive batches: the next designs go where the current surrogate is least sure.

A large scrambled-Sobol candidate set of the design space is scored by the model's
predictive variance of each CTQ, normalised by that CTQ's mean variance over the
candidates, and averaged over the CTQs: every CTQ has the same say, so the batch serves
the CTQ the model knows well as much as the one it knows badly (normalised by the CTQs'
spread instead, the neutral pressures took the batches and the ripple fell behind LHS;
``benchmarks/adaptive_vs_lhs.py``). The batch is taken greedily:
the best-scoring candidate, then the best among those at least ``r_min`` away (in the
unit cube) from every existing and already chosen design, and so on. ``r_min`` is
``RADIUS`` times the median nearest-neighbour distance of the existing designs, so the
batch spreads over the uncertain regions instead of piling into one.

The dataset layer knows no surrogate: the caller passes ``uncertainty(X) -> (n, k)``
(the model's standard deviations per CTQ) and a description of the model for the
record. Everything a batch was chosen by (rule, model, version, seed, candidates,
radius) goes into its ``BatchPlan.rule`` and from there into the manifest; the plan is
written before labelling starts, so a killed batch resumes with exactly these designs.
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree
from scipy.stats import qmc

from highfid.specs import ParameterError

from .sample import (BOUNDARY_P, BatchPlan, batch_seed, boundary_points, min_distance_to,
                     space_filling)
from .space import DesignSpace, sample_id

RULE = "adaptive-balanced-variance-maxmin"
CANDIDATES = 20000
"""Default size of the candidate set (``--candidates``)."""
RADIUS = 0.5
"""Minimum distance of a chosen design to every other design, as a fraction of the
existing designs' median nearest-neighbour distance in the unit cube."""
CANDIDATE_DRAW = 1
"""The ``draw`` index of the candidate seed (draw 0 is the LHS draw of the same batch)."""


def candidates(space: DesignSpace, n: int, seed: int, boundary_share: float = 0.0,
               p_bound: float = BOUNDARY_P) -> np.ndarray:
    """``n`` candidates of the unit cube: scrambled-Sobol points (the first of
    2^ceil(log2 n)), the last ``round(boundary_share n)`` of them replaced by boundary
    points (``sample.boundary_points``) so that the rule can choose the faces and corners
    too (the data set's boundary share)."""
    m = max(1, math.ceil(math.log2(max(n, 2))))
    u = qmc.Sobol(space.d, scramble=True, rng=seed).random_base2(m)[:n]
    k = int(round(boundary_share * n))
    if k:
        u[n - k:] = boundary_points(space.d, k, seed ^ 0x2222, p_bound)
    return u


def median_spacing(u: np.ndarray) -> float:
    """Median distance of each design to its nearest neighbour (unit cube)."""
    if len(u) < 2:
        return 0.0
    d, _ = cKDTree(u).query(u, k=2)
    return float(np.median(d[:, 1]))


def acquisition(sd: np.ndarray) -> np.ndarray:
    """Score of each candidate: mean over CTQs of its variance over that CTQ's mean
    variance on all candidates (1 on average for every CTQ)."""
    var = np.asarray(sd, float) ** 2
    mean = np.nanmean(var, axis=0)
    return np.nanmean(var / np.where(mean > 0, mean, 1.0), axis=1)


def pick_spread(score: np.ndarray, u: np.ndarray, existing: np.ndarray | None, n: int,
                r_min: float) -> list[int]:
    """Greedy max-score picks, each at least ``r_min`` from the existing designs and the
    earlier picks; when the rule leaves fewer than ``n``, the radius halves."""
    order = np.argsort(-score, kind="stable")
    while True:
        chosen: list[int] = []
        far = np.ones(len(u), bool)
        if existing is not None and len(existing) and r_min > 0:
            far &= cKDTree(existing).query(u, k=1)[0] >= r_min
        for i in order:
            if not far[i]:
                continue
            chosen.append(int(i))
            if len(chosen) == n:
                return chosen
            if r_min > 0:
                far &= np.linalg.norm(u - u[i], axis=1) >= r_min
            far[i] = False
        if r_min == 0.0:
            return chosen
        r_min = r_min / 2 if r_min > 1e-6 else 0.0


def plan_adaptive_batch(space: DesignSpace, seed: int, batch: int, n: int,
                        existing_values: np.ndarray, existing_ids: set[str],
                        labels: np.ndarray, uncertainty: Callable[[pd.DataFrame], np.ndarray],
                        model: dict, n_candidates: int = CANDIDATES,
                        radius: float = RADIUS, boundary_share: float = 0.0) -> BatchPlan:
    """Plan batch ``batch`` of ``n`` designs by the adaptive rule.

    ``labels`` (m, k) are the data set's ok CTQ values (recorded: their spread against
    the model's sd); ``uncertainty(X)`` returns the model's sd per CTQ (n, k) for the design
    frame ``X``; ``model`` describes it for the record (``ref``, ``name``, ``version``,
    ``run_id``). ``boundary_share`` of the candidates lie on the faces and corners."""
    if existing_values is None or len(existing_values) < 2:
        raise ValueError("an adaptive batch needs an existing data set (space-filling "
                         "batches first)")
    if not 1 <= n_candidates <= 2**22:
        raise ParameterError("n_candidates", f"= {n_candidates} is out of range [1, {2**22}]")
    s = batch_seed(seed, batch, CANDIDATE_DRAW)
    u = candidates(space, max(n_candidates, n), s, boundary_share)
    x = space.from_unit(u)
    ids = [sample_id(dict(zip(space.names, row)), space.names) for row in x]
    fresh = np.array([i not in existing_ids for i in ids])
    prior = space.to_unit(existing_values)
    sd = np.asarray(uncertainty(pd.DataFrame(x, columns=list(space.names))), float)
    spread = np.nanstd(np.asarray(labels, float), axis=0)
    score = np.where(fresh, acquisition(sd), -np.inf)
    r_min = radius * median_spacing(prior)
    pick = pick_spread(score, u, prior, n, r_min)
    if len(pick) < n:
        raise RuntimeError(f"batch {batch}: only {len(pick)} new candidates for {n} designs")
    figures = space_filling(u[pick])
    whole = space_filling(np.vstack([prior, u[pick]]))
    figures.update(min_distance_to_existing=min_distance_to(u[pick], prior),
                   dataset_discrepancy_cd=whole["discrepancy_cd"],
                   dataset_min_distance=whole["min_distance"])
    rule = {"rule": RULE, "model": dict(model), "candidate_seed": s,
            "candidates": int(len(u)), "boundary_candidates": int(round(boundary_share *
                                                                         len(u))),
            "radius": radius, "min_distance": r_min,
            "score_candidates_mean": float(np.mean(score[np.isfinite(score)])),
            "score_chosen_mean": float(np.mean(score[pick])),
            "score_chosen_min": float(np.min(score[pick])),
            "sd_over_spread_mean": [float(v) for v in np.nanmean(sd, axis=0) /
                                    np.where(spread > 0, spread, 1.0)]}
    return BatchPlan(batch, s, CANDIDATE_DRAW, space.hash, list(space.names),
                     [ids[i] for i in pick], [[float(v) for v in x[i]] for i in pick],
                     figures, rule)
