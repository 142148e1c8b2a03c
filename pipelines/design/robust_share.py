"""The share of built units outside spec at a candidate design, estimated where it lives.

A built unit is the design with its toleranced fields drawn from the tolerance file
(``pipelines.design.tolerance_file``). In the copula's independent standard-normal scores
``z`` of those fields (``tolerance._fields_of_normal``), the units outside the spec of CTQ
``k`` are those where its margin ``g_k(z)`` (``tolerance.margin``: distance inside the
limits, on the surrogate) is negative. ``CloudShares`` estimates the share of units outside
any spec limit of the file, for many candidate designs at once:

* the most probable failure point of each spec'd CTQ (FORM, Hasofer & Lind 1974), found by
  the HL-RF iteration (Rackwitz & Fiessler 1978) on forward differences of the surrogate:
  ``z <- ((grad g . z - g) / |grad g|^2) grad g``; ``beta = |z*|``, negative where the
  design itself is outside spec;
* defensive mixture importance sampling (Hesterberg 1995) around those points:
  ``q(z) = a_0 phi(z) + sum_k a_k phi(z - z*_k)``, a defensive share ``a_0`` (about
  ``DEFENSIVE``) of the units drawn from the tolerance distribution itself and the rest
  split over the failure points, each unit weighted by ``w = phi(z) / q(z) <= 1 / a_0``;
  the share is ``mean(w 1[outside])`` with its standard error. Most units land where the
  share is decided, yet the estimate stays unbiased for any shape of the limit state (the
  defensive component keeps the weights bounded). On a limit state linear in the scores,
  at beta 2.3 (a 1 % share), the relative variance of one unit's term is about 3
  (``REL_VAR``): 500 units give the share within about +-15 % (95 %);
* common random numbers: every candidate's units are the same base scores ``E`` (one
  scrambled Sobol' sequence per mixture component, through the normal quantile), shifted
  to its own failure points, so that the estimate is a smooth function of the design and a
  search can compare candidates (Kleijnen 1975);
* the model's own uncertainty as in ``tolerance.share_outside``: inside a cloud a
  surrogate's error is one offset, not noise, so ``lo`` and ``hi`` are the shares of the
  units' 95 % band edges (mean -+ 1.96 std, towards and away from the limit), each with
  its sampling error.

OpenTURNS has FORM and importance sampling as objects (``ot.FORM``,
``ot.ProbabilitySimulationAlgorithm``); here the surrogate is evaluated in numpy batches
of many candidates and units at once, and the same estimator must run on full-model labels
made on Dask (``robust_proof``), which a callback-driven algorithm does not fit; the
formulas above are the whole of it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from surrogate.metrics import Z95

N_PER_POINT = 1024
"""Importance-sampling units per failure point and candidate in a search, and
``N_DEFENSIVE`` from the distribution itself (powers of two: each component's units are
a whole scrambled Sobol' sequence of its own; every third point of one sequence is not
uniform, and biased a first trial by 14 %). With two spec'd CTQs, 2304 units: the
standard error of a 1 % share is then about 4 % of it."""
N_DEFENSIVE = 256
DEFENSIVE = 0.1
"""The defensive share of the proof's units (``robust_proof``)."""
REL_VAR = 3.0
"""Relative variance of one unit's term of the estimate (var(w 1) / share^2) at the
failure point of a linear limit state at beta 2.3 (a 1 % share; the defensive mixture
above): what a proof of K units can promise (``robust_rounds.expected_half_width``)."""
FD_STEP = 0.05
"""Forward-difference step of the margin's gradient, in standard scores: the reduced
model's regime changes make a smaller step noisy."""
HLRF_ITER = 25
HLRF_TOL = 1e-3


@dataclass
class ShareEstimate:
    """The share of units outside any spec limit at one design, on the surrogate."""

    share: float               # of the units' means
    se: float                  # its standard error (importance sampling)
    lo: float                  # 95 % interval: model band edges and sampling error
    hi: float
    beta: dict = field(default_factory=dict)     # CTQ -> reliability index
    mpp: dict = field(default_factory=dict)      # CTQ -> failure point (standard scores)
    n_units: int = 0
    model_evaluations: int = 0

    def to_dict(self) -> dict:
        return {"share": self.share, "se": self.se, "lo": self.lo, "hi": self.hi,
                "beta": dict(self.beta), "mpp": {k: list(map(float, v))
                                                 for k, v in self.mpp.items()},
                "n_units": self.n_units, "model_evaluations": self.model_evaluations}


def normal_scores(d: int, n: int, seed: int) -> np.ndarray:
    """(n, d) standard-normal scores of a scrambled Sobol' sequence (seeded)."""
    from scipy.special import ndtri

    from pipelines.design.tolerance.sampling import unit_cube_sample
    return ndtri(unit_cube_sample(d, n, seed))


class CloudShares:
    """Shares outside spec of the tolerance cloud around candidate designs (module
    docstring). ``model``: a fitted surrogate (the per-CTQ champion); ``tf``: the tolerance
    file (its ``specs`` are the event); the candidates are rows of the model's design
    parameters (``space.names`` order)."""

    def __init__(self, model, tf, n_per_point: int = N_PER_POINT,
                 n_defensive: int = N_DEFENSIVE, seed: int = 0):
        from surrogate.data import CTQS
        if not tf.specs:
            raise ValueError(f"tolerance file {tf.path} has no [spec]: a share outside spec "
                             "needs spec limits (e.g. neutral_pressure_fn_psi = "
                             "{ max = 30.0 })")
        self.model, self.tf = model, tf
        self.space = model.space_
        self.names = list(self.space.names)
        self.ctqs = [c for c in CTQS if c in tf.specs]
        self.k_of = [list(CTQS).index(c) for c in self.ctqs]
        self.wanted = np.array([c in tf.specs for c in CTQS])
        self.d = len(tf.tolerances)
        self.cols = [self.names.index(t.field) for t in tf.tolerances]
        self.L = (np.linalg.cholesky(tf.correlation_matrix()) if tf.correlation else None)
        K = len(self.ctqs)
        sizes = [int(n_defensive)] + [int(n_per_point)] * K
        self.E = np.vstack([normal_scores(self.d, n, seed + 7919 * k)
                            for k, n in enumerate(sizes)])
        self.label = np.repeat(np.arange(K + 1), sizes)                 # 0: defensive
        self.n_units = len(self.E)
        self.evaluations = 0

    # --- the units of candidates ---------------------------------------------------------
    def designs(self, C: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """(m, n, D) designs of units with standard scores ``Z`` (m, n, d) around the
        candidates ``C`` (m, D): each toleranced field at its quantile, centred on the
        candidate's value (relative spreads scale with it)."""
        from scipy.special import ndtr
        if self.L is not None:
            Z = Z @ self.L.T
        U = np.clip(ndtr(Z), 1e-15, 1.0 - 1e-15)
        X = np.repeat(C[:, None, :], Z.shape[1], axis=1).astype(float)
        for j, (t, col) in enumerate(zip(self.tf.tolerances, self.cols)):
            X[:, :, col] = t.ppf(C[:, col][:, None], U[:, :, j])
        return X

    def _predict(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(mean, std) of the spec'd CTQs (..., K) at designs ``X`` (..., D)."""
        shape = X.shape[:-1]
        Xa = X.reshape(-1, X.shape[-1])
        mean, std = self.model._predict_calibrated(Xa, True, self.wanted)
        self.evaluations += len(Xa)
        k = self.k_of
        # no std (a model, or a champion's part, without an interval): no model error
        std = np.zeros_like(mean) if std is None else np.nan_to_num(std, nan=0.0)
        return (mean[:, k].reshape(*shape, len(k)), std[:, k].reshape(*shape, len(k)))

    def margins(self, Y: np.ndarray, shift: np.ndarray | None = None) -> np.ndarray:
        """Per spec'd CTQ the distance inside its limits (..., K); ``shift`` (..., K) moves
        each value towards its nearer limit first (a band edge)."""
        out = np.full(Y.shape, np.inf)
        for j, c in enumerate(self.ctqs):
            lim = self.tf.specs[c]
            y = Y[..., j]
            s = 0.0 if shift is None else shift[..., j]
            if "max" in lim:
                out[..., j] = np.minimum(out[..., j], lim["max"] - (y + s))
            if "min" in lim:
                out[..., j] = np.minimum(out[..., j], (y - s) - lim["min"])
        return out

    # --- FORM ------------------------------------------------------------------------------
    def failure_points(self, C: np.ndarray, start: np.ndarray | None = None,
                       edge: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(z* (m, K, d), beta (m, K)): each spec'd CTQ's most probable failure point of
        every candidate (HL-RF on forward differences, all candidates and CTQs at once;
        ``start``: a previous z* to begin from; ``edge``: of the 95 % band's edge away from
        the limit instead of the mean). A CTQ whose margin does not reach zero along the
        iteration keeps a large point (beta up to ~8: a share below 1e-15)."""
        m, K, d = len(C), len(self.ctqs), self.d
        z = np.zeros((m, K, d)) if start is None else np.array(start, float)
        steps = np.vstack([np.zeros(d), FD_STEP * np.eye(d)])            # (d + 1, d)
        for _ in range(HLRF_ITER):
            Zs = z[:, :, None, :] + steps[None, None, :, :]                   # (m, K, d+1, d)
            X = self.designs(C, Zs.reshape(m, K * (d + 1), d))
            Y, S = self._predict(X)
            G = self.margins(Y, Z95 * S if edge else None).reshape(m, K, d + 1, K)
            g = np.einsum("mkjk->mkj", G)                                     # own CTQ's
            g0, grad = g[..., 0], (g[..., 1:] - g[..., :1]) / FD_STEP
            n2 = np.maximum((grad ** 2).sum(-1), 1e-300)
            znew = (((grad * z).sum(-1) - g0) / n2)[..., None] * grad
            znew = np.clip(znew, -8.0, 8.0)
            done = np.abs(znew - z).max() < HLRF_TOL
            z = znew
            if done:
                break
        X = self.designs(C, np.zeros((m, 1, d)))
        Y, S = self._predict(X)
        g_at_design = self.margins(Y, Z95 * S if edge else None)[:, 0, :]     # (m, K)
        beta = np.linalg.norm(z, axis=-1) * np.where(g_at_design < 0, -1.0, 1.0)
        return z, beta

    # --- importance sampling -----------------------------------------------------------------
    def unit_scores(self, zstar: np.ndarray, E: np.ndarray | None = None,
                    label: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(Z (m, n, d), w (m, n)): the units' scores of the defensive mixture around each
        candidate's failure points ``zstar`` (m, K, d), and their weights phi / q, the
        mixture's shares those of the ``label`` counts (component 0: defensive)."""
        E = self.E if E is None else E
        label = self.label if label is None else label
        m, K, d = zstar.shape
        a = np.bincount(label, minlength=K + 1) / len(label)                # (K+1,)
        shifts = np.concatenate([np.zeros((m, 1, d)), zstar], axis=1)       # (m, K+1, d)
        Z = E[None, :, :] + shifts[:, label, :]
        # phi(z - s) / phi(z) = exp(z.s - s.s / 2), per component
        ratio = np.exp(np.einsum("mnd,mkd->mnk", Z, shifts)
                       - 0.5 * (shifts ** 2).sum(-1)[:, None, :])
        return Z, 1.0 / (ratio * a).sum(axis=-1)

    def estimate(self, C: np.ndarray, start: np.ndarray | None = None) -> list[ShareEstimate]:
        """The ``ShareEstimate`` of every candidate design (rows of ``C``)."""
        C = np.atleast_2d(np.asarray(C, float))
        before = self.evaluations
        zstar, beta = self.failure_points(C, start)
        Z, w = self.unit_scores(zstar)
        Y, S = self._predict(self.designs(C, Z))
        out = []
        n = self.n_units
        shares = {}
        for key, shift in (("mean", None), ("lo", -Z95 * S), ("hi", Z95 * S)):
            bad = (self.margins(Y, shift) < 0).any(axis=-1)                   # (m, n)
            f = w * bad
            shares[key] = (f.mean(axis=1), f.std(axis=1, ddof=1) / math.sqrt(n))
        per = (self.evaluations - before) / len(C)
        for i in range(len(C)):
            s, se = (float(v[i]) for v in shares["mean"])
            lo = max(0.0, float(shares["lo"][0][i] - Z95 * shares["lo"][1][i]))
            hi = min(1.0, float(shares["hi"][0][i] + Z95 * shares["hi"][1][i]))
            out.append(ShareEstimate(s, se, lo, hi,
                                     dict(zip(self.ctqs, map(float, beta[i]))),
                                     dict(zip(self.ctqs, zstar[i])), n, int(per)))
        self.last_start = zstar
        return out
