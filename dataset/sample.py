"""Seeded, optimised Latin-hypercube batches that extend a data set without repeats.

The design of batch ``k`` is a deterministic function of the space, the data set's seed,
``k``, the batch size and the designs already in the store: ``CANDIDATES`` optimised
Latin hypercubes (``scipy.stats.qmc.LatinHypercube(optimization='random-cd')``) are
drawn from seeds derived from (seed, k, candidate), any candidate that repeats an
existing ``sample_id`` is rejected, and the one whose points lie farthest from each other
and from the existing designs (largest minimum distance in the unit cube) is kept. So a
new batch fills the gaps the earlier batches left, and a re-run of the same request
plans the same batch.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import distance
from scipy.stats import qmc

from highfid.specs import ParameterError

from .space import DesignSpace, sample_id

CANDIDATES = 4
"""Optimised Latin hypercubes drawn per batch; the most space-filling one is kept."""
MAX_DRAWS = 64
"""Draws before giving up on finding a batch that repeats no existing design."""
LHS_RULE = {"rule": "lhs"}
"""The sampling rule of a space-filling batch (``dataset.adaptive`` writes the others)."""
BOUNDARY_P = 0.6
"""Probability that a coordinate of a boundary design sits at one of its bounds (either
bound equally likely): a design has on average 0.6 d of its d coordinates on a bound, the
faces, edges and corners where optimisers end (issue 22's trials: 8 or more of 12)."""


def batch_seed(seed: int, batch: int, draw: int = 0) -> int:
    """The 63-bit seed of draw ``draw`` of batch ``batch`` of a data set seeded ``seed``."""
    state = np.random.SeedSequence([int(seed), int(batch), int(draw)]).generate_state(2)
    return int((int(state[0]) << 31) ^ int(state[1]))


def latin_hypercube(d: int, n: int, seed: int) -> np.ndarray:
    """``n`` points of an optimised (centred-discrepancy) Latin hypercube in [0, 1)^d."""
    if n < 1:
        raise ValueError(f"a batch needs at least 1 design, got n = {n}")
    optimization = "random-cd" if n >= 2 else None
    return qmc.LatinHypercube(d, optimization=optimization, rng=seed).random(n)


def is_test_batch(rec: dict) -> bool:
    """Whether a batch record (``sampling``) or a plan (``rule``) belongs to the data set's
    boundary test set (``plan_boundary_test``: role "test", never trained on)."""
    return (rec.get("sampling") or rec.get("rule") or {}).get("role") == "test"


def sampling_of(batch: dict) -> str:
    """How a batch was chosen, in words: ``lhs``, the boundary designs it holds, the test
    set, or the adaptive rule and the model's version (the infill batch: the models
    directory it served).

    >>> sampling_of({"sampling": {"rule": "lhs", "n_boundary": 4}})
    'lhs + 4 on the boundary'
    """
    rule = batch.get("sampling") or {"rule": "lhs"}
    model = rule.get("model")
    if rule.get("role") == "test":
        return f"{rule['rule']} (test set, never trained on)"
    if rule.get("n_boundary"):
        return f"{rule['rule']} + {rule['n_boundary']} on the boundary"
    if not model:
        return rule["rule"]
    if not isinstance(model, dict):      # an infill batch: the models directory it served
        return f"{rule['rule']} (for {model}" + (f", round {rule['round']}"
                                                  if rule.get("round") else "") + ")"
    return f"{rule['rule']} ({model.get('name')}, version {model.get('version') or '-'})"


def boundary_points(d: int, n: int, seed: int, p_bound: float = BOUNDARY_P) -> np.ndarray:
    """``n`` points of [0, 1]^d on the faces, edges and corners of the cube: each
    coordinate is at 0 or 1 (equally likely) with probability ``p_bound``, otherwise
    uniform in [0, 1). A pure function of (d, n, seed, p_bound).

    >>> u = boundary_points(12, 4000, seed=1)
    >>> round(float(np.isin(u, (0.0, 1.0)).mean()), 2)
    0.6
    """
    if n < 1:
        raise ValueError(f"a batch needs at least 1 design, got n = {n}")
    if not 0.0 <= p_bound <= 1.0:
        raise ValueError(f"p_bound = {p_bound!r} is out of range: 0 to 1")
    rng = np.random.default_rng(seed)
    u = rng.random((n, d))
    on = rng.random((n, d)) < p_bound
    u[on] = (rng.random((n, d)) < 0.5)[on].astype(float)
    return u


def space_filling(u: np.ndarray) -> dict:
    """Space-filling figures of unit-cube points: centred L2 discrepancy (lower is more
    uniform) and the minimum pairwise distance (higher is better spread)."""
    u = np.atleast_2d(np.asarray(u, dtype=float))
    if len(u) == 0:
        return {"discrepancy_cd": None, "min_distance": None}
    cd = float(qmc.discrepancy(np.clip(u, 0.0, 1.0), method="CD"))
    md = float(distance.pdist(u).min()) if len(u) >= 2 else None
    return {"discrepancy_cd": cd, "min_distance": md}


def min_distance_to(u: np.ndarray, others: np.ndarray | None) -> float:
    """Smallest distance between the points of ``u`` and of ``others``, or within ``u``."""
    within = distance.pdist(u).min() if len(u) >= 2 else np.inf
    if others is None or len(others) == 0:
        return float(within)
    return float(min(within, distance.cdist(u, others).min()))


@dataclass
class BatchPlan:
    """The designs of one batch, fixed before any of them is evaluated."""

    batch: int
    seed: int
    draw: int
    space_hash: str
    names: list[str]
    sample_ids: list[str]
    values: list[list[float]]
    figures: dict = field(default_factory=dict)
    rule: dict = field(default_factory=lambda: dict(LHS_RULE))

    @property
    def n(self) -> int:
        return len(self.sample_ids)

    def design(self, i: int) -> dict[str, float]:
        return dict(zip(self.names, self.values[i]))

    def to_dict(self) -> dict:
        return {"batch": self.batch, "seed": self.seed, "draw": self.draw,
                "space_hash": self.space_hash, "names": self.names,
                "sample_ids": self.sample_ids, "values": self.values,
                "figures": self.figures, "rule": self.rule}

    @classmethod
    def from_dict(cls, d: dict) -> "BatchPlan":
        return cls(int(d["batch"]), int(d["seed"]), int(d["draw"]), d["space_hash"],
                   list(d["names"]), list(d["sample_ids"]),
                   [[float(v) for v in row] for row in d["values"]], dict(d["figures"]),
                   dict(d.get("rule") or LHS_RULE))


def n_boundary_of(n: int, share: float) -> int:
    """Designs of an ``n``-design batch that go to the faces and corners at ``share``."""
    if not 0.0 <= share < 1.0:
        raise ParameterError("boundary_share", f"= {share!r} is out of range: 0 to below 1")
    return min(int(round(share * n)), max(n - 1, 0))


def boundary_seed(seed: int, batch: int, draw: int = 0) -> int:
    """The seed of the boundary designs of batch ``batch``: a stream of its own (the
    Latin hypercube of the same batch keeps ``batch_seed``)."""
    state = np.random.SeedSequence([int(seed), int(batch), int(draw), 22]).generate_state(2)
    return int((int(state[0]) << 31) ^ int(state[1]))


def boundary_designs(space: DesignSpace, seed: int, batch: int, n: int,
                     taken: set[str], p_bound: float = BOUNDARY_P):
    """(unit points, values, ids, seed) of ``n`` boundary designs (``boundary_points``)
    that repeat none of ``taken``."""
    for draw in range(MAX_DRAWS):
        s = boundary_seed(seed, batch, draw)
        u = boundary_points(space.d, n, s, p_bound)
        x = space.from_unit(u)
        ids = [sample_id(dict(zip(space.names, row)), space.names) for row in x]
        if len(set(ids)) == n and not taken.intersection(ids):
            return u, x, ids, s
    raise RuntimeError(f"batch {batch}: {MAX_DRAWS} boundary draws all repeat existing designs")


def plan_boundary_test(space: DesignSpace, seed: int, batch: int, n: int,
                       existing_ids: set[str] | None = None,
                       p_bound: float = BOUNDARY_P) -> BatchPlan:
    """A batch of the data set's boundary test set: ``n`` designs on the faces, edges and
    corners (``boundary_points``), labelled like any batch and never trained on."""
    u, x, ids, s = boundary_designs(space, seed, batch, n, existing_ids or set(), p_bound)
    return BatchPlan(batch, s, 0, space.hash, list(space.names), ids,
                     [[float(v) for v in row] for row in x], space_filling(u),
                     {"rule": "boundary", "role": "test", "p_bound": p_bound})


def plan_batch(space: DesignSpace, seed: int, batch: int, n: int,
               existing_values: np.ndarray | None = None,
               existing_ids: set[str] | None = None,
               candidates: int = CANDIDATES, boundary_share: float = 0.0,
               p_bound: float = BOUNDARY_P) -> BatchPlan:
    """Plan batch ``batch`` of ``n`` designs that repeats none of ``existing_ids``.

    ``existing_values`` (m, d) are the designs already in the data set, in the units of
    the space; the kept candidate maximises the minimum distance to them and within
    itself. Space-filling figures of the batch, and of the data set with it, are attached.
    ``boundary_share`` of the designs (``n_boundary_of``) are boundary designs
    (``boundary_points``), the last ones of the batch; the rest is the Latin hypercube.
    """
    existing_ids = existing_ids or set()
    n_b = n_boundary_of(n, boundary_share)
    if n_b:
        n = n - n_b
    prior = (space.to_unit(existing_values) if existing_values is not None
             and len(existing_values) else None)
    best = None
    kept = 0
    for draw in range(MAX_DRAWS):
        s = batch_seed(seed, batch, draw)
        u = latin_hypercube(space.d, n, s)
        x = space.from_unit(u)
        ids = [sample_id(dict(zip(space.names, row)), space.names) for row in x]
        if len(set(ids)) < n or existing_ids.intersection(ids):
            continue  # a repeated design: draw again
        score = min_distance_to(u, prior)
        if best is None or score > best[0]:
            best = (score, draw, s, u, x, ids)
        kept += 1
        if kept >= candidates:
            break
    if best is None:
        raise RuntimeError(f"batch {batch}: {MAX_DRAWS} Latin-hypercube draws all repeat "
                           "existing designs")
    score, draw, s, u, x, ids = best
    figures = space_filling(u)
    if prior is not None:
        whole = space_filling(np.vstack([prior, u]))
        figures.update(min_distance_to_existing=score,
                       dataset_discrepancy_cd=whole["discrepancy_cd"],
                       dataset_min_distance=whole["min_distance"])
    rule = dict(LHS_RULE)
    if n_b:
        _, xb, idb, _ = boundary_designs(space, seed, batch, n_b, existing_ids | set(ids),
                                         p_bound)
        x, ids = np.vstack([x, xb]), ids + idb
        rule.update(boundary_share=boundary_share, n_boundary=n_b, p_bound=p_bound)
    return BatchPlan(batch, s, draw, space.hash, list(space.names), ids,
                     [[float(v) for v in row] for row in x], figures, rule)
