"""Production variation: from tolerances to the share of built units outside spec.

A tolerance file (``tolerance_file``) says how the fields of a design vary from unit to
unit. ``analyse`` samples built units (a scrambled Sobol' sequence mapped through each
field's distribution, a Gaussian copula for correlated fields), predicts their CTQs on
the per-CTQ champion with its calibrated standard deviation, and gives per CTQ the mean,
sd, percentiles, the share outside spec and Cpk, and which tolerance to tighten first
(first-order and total Sobol indices on the tolerance distribution, SALib).

The model's own error is part of the answer, not left out. Inside a tolerance cloud a
surrogate's error hardly changes from unit to unit: it is one offset for all of them,
not noise that averages out. The share's interval is therefore taken with the whole cloud
shifted to either edge of the model's 95 % band, ``[share(mean - 1.96 std), share(mean +
1.96 std)]``, widened by the sampling error of N units (Clopper-Pearson); the expected
share under the model's predictive law, ``mean(Phi((mean - max) / std))``, is reported
beside the share of the means.

``verify_units`` labels K of the sampled units with the full model (a data set of their
own, generated like any other: on Dask, crash-safe) and compares: the full model's share
with its Clopper-Pearson interval, the Kolmogorov-Smirnov distance per CTQ and each
unit's error against its interval. ``one_at_a_time`` ranks the tolerances on the full
model (each field moved by +-1 sd alone) to check the Sobol ranking. ``allocate`` finds
the widest tolerance of one field that keeps the share at or below a target.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from surrogate.metrics import Z95
from surrogate.share import Share, clopper_pearson  # noqa: F401  (clopper_pearson: re-export)

N_DEFAULT = 100_000
SOBOL_N = 2048
"""Base samples of the tolerance Sobol indices (SALib: N (d + 2) model evaluations; at
2048 the total index of a field that carries 1 % of the variance is resolved to about
+-0.005, its bootstrap confidence, which ranks every tolerance that matters)."""
OUTSIDE_MAX = 0.01
"""Largest share of sampled units outside the trained space that an analysis accepts
(those few are predicted with the extrapolation flag and counted in the report)."""


# --- the design and its units -------------------------------------------------------------
def check_against_space(tf, space, center: dict) -> None:
    """Every toleranced field is a design parameter of the model; a truncnormal's bounds
    hold the design's value; the distribution leaves at most ``OUTSIDE_MAX`` of the units
    outside the trained space. Errors name the file, line and field."""
    from pipelines.design.tolerance_file import _fail
    dims = {d.name: d for d in space.dims}
    derived = {r["name"]: r["source"] for r in getattr(space, "derived", ())}
    for t in tf.tolerances:
        line = tf.lines.get(t.field)
        if t.field in derived:
            raise _fail(tf.path, line, f"[{t.field}] follows {derived[t.field]} in the model's "
                        f"design space (a derived field); give the tolerance to "
                        f"{derived[t.field]}")
        if t.field not in dims:
            raise _fail(tf.path, line, f"[{t.field}] is not a design parameter of the model "
                        f"(it keeps the base design's value); the model varies "
                        f"{', '.join(dims)}")
        d, x0 = dims[t.field], center[t.field]
        if t.kind == "truncnormal" and not t.lo < x0 < t.hi:
            raise _fail(tf.path, line, f"[{t.field}] the design's value {x0:g} is not inside "
                        f"lo = {t.lo:g}, hi = {t.hi:g}")
        dist = t.frozen(x0)
        out = float(dist.cdf(d.lo) + dist.sf(d.hi))
        if out > OUTSIDE_MAX:
            raise _fail(tf.path, line, f"[{t.field}] {t.describe(x0)} around {x0:g} puts "
                        f"{100 * out:.2g} % of the units outside the trained range "
                        f"[{d.lo:g}, {d.hi:g}]{' ' + d.unit if d.unit else ''}; narrow it, "
                        f"truncate it (truncnormal with lo and hi) or train on a space that "
                        "holds it")


def unit_cube_sample(d: int, n: int, seed: int) -> np.ndarray:
    """(n, d) points of a scrambled Sobol' sequence (Owen scrambling, seeded), strictly
    inside (0, 1)."""
    import warnings

    from scipy.stats import qmc
    with warnings.catch_warnings():      # n need not be a power of two
        warnings.simplefilter("ignore", UserWarning)
        u = qmc.Sobol(d, scramble=True, seed=seed).random(n)
    return np.clip(u, 1e-12, 1.0 - 1e-12)


def to_fields(tf, center: dict, u: np.ndarray) -> np.ndarray:
    """Unit-cube points ``u`` (columns in ``tf.fields`` order) to field values: the copula
    first (normal scores correlated by the Cholesky factor of ``tf.correlation_matrix``),
    then each field's inverse CDF."""
    from scipy.special import ndtr, ndtri
    if tf.correlation:
        L = np.linalg.cholesky(tf.correlation_matrix())
        u = np.clip(ndtr(ndtri(u) @ L.T), 1e-12, 1.0 - 1e-12)
    return np.column_stack([t.ppf(center[t.field], u[:, j])
                            for j, t in enumerate(tf.tolerances)])


def units(tf, space, center: dict, n: int, seed: int = 0) -> pd.DataFrame:
    """``n`` built units: one row each, the model's design parameters (``space.names``),
    the toleranced ones drawn, the others at the design's value."""
    return units_from_cube(tf, space, center, unit_cube_sample(len(tf.tolerances), n, seed))


def units_from_cube(tf, space, center: dict, u: np.ndarray) -> pd.DataFrame:
    """The units of unit-cube points ``u`` (``to_fields``), as ``units`` gives them."""
    vals = to_fields(tf, center, u)
    X = pd.DataFrame({nm: np.full(len(u), float(center[nm])) for nm in space.names})
    for j, t in enumerate(tf.tolerances):
        X[t.field] = vals[:, j]
    return X


# --- a response surface of the champion over the tolerance cloud -----------------------------
SURFACE_FIT = 512
SURFACE_CHECK = 256
SURFACE_TOL = 0.1
"""Largest error of the response surface against the model, as a share of the model's
median std (of the CTQ's spread for a model without one): well below the model's own
error, so the surface adds nothing to the answer's uncertainty."""


class ResponseSurface:
    """A full cubic polynomial in the toleranced fields' standard scores, fitted by least
    squares to the model's means (and stds) on ``SURFACE_FIT`` units of the tolerance
    distribution and checked on ``SURFACE_CHECK`` others: the per-CTQ champion costs
    about 0.5 ms a unit (the reduced model's balance), the surface a few microseconds,
    so that 10^6 units cost less CPU than one full-model design. ``check`` holds, per
    CTQ, the largest error on the check units; ``ok`` whether every CTQ meets
    ``SURFACE_TOL`` (else ``predict`` goes to the model itself)."""

    def __init__(self, model, tf, space, center: dict, seed: int = 0):
        from itertools import combinations_with_replacement
        self.model, self.tf, self.space, self.center = model, tf, space, center
        d = len(tf.tolerances)
        self.terms = [()] + [c for k in (1, 2, 3)
                             for c in combinations_with_replacement(range(d), k)]
        index = {t: k for k, t in enumerate(self.terms)}
        self._parent = [0] + [index[t[:-1]] for t in self.terms[1:]]
        self.x0 = np.array([center[t.field] for t in tf.tolerances])
        self.sd = np.array([t.sd(center[t.field]) for t in tf.tolerances])
        u = unit_cube_sample(d, SURFACE_FIT + SURFACE_CHECK, seed + 104729)
        X = units_from_cube(tf, space, center, u)
        P, _ = predict(model, X)
        self.columns = list(P.columns)
        A = self._features(self._scores(X)).T
        fit, chk = slice(0, SURFACE_FIT), slice(SURFACE_FIT, None)
        self.coef, *_ = np.linalg.lstsq(A[fit], P.to_numpy(float)[fit], rcond=None)
        err = np.abs(A[chk] @ self.coef - P.to_numpy(float)[chk])
        self.check, self.ok = {}, True
        from surrogate.data import CTQS
        for c in CTQS:
            j = self.columns.index(c)
            ref = (float(np.median(P[f"{c}_std"])) if f"{c}_std" in P
                   else float(P[c].std()) or 1.0)
            e = float(err[:, j].max())
            self.check[c] = {"max_error": e, "reference": ref, "ratio": e / ref}
            self.ok &= e <= SURFACE_TOL * ref
        self.n_model_evaluations = len(X)

    def _features(self, Z: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """(terms, n) monomials of the standard scores ``Z`` (n, d), each the product of a
        lower one (the term without its last factor) and one score (into ``out``)."""
        A = np.empty((len(self.terms), len(Z))) if out is None else out[:, :len(Z)]
        A[0] = 1.0
        Zt = np.ascontiguousarray(Z.T)
        for k, t in enumerate(self.terms[1:], 1):
            np.multiply(A[self._parent[k]], Zt[t[-1]], out=A[k])
        return A

    def _scores(self, X: pd.DataFrame) -> np.ndarray:
        return (X[[t.field for t in self.tf.tolerances]].to_numpy(float) - self.x0) / self.sd

    def predict(self, X: pd.DataFrame, chunk: int = 2048) -> pd.DataFrame:
        """The surface's means and stds of units ``X``, in chunks that stay in cache."""
        Z = self._scores(X)
        out = np.empty((len(Z), len(self.columns)))
        cT = np.ascontiguousarray(self.coef.T)
        buf = np.empty((len(self.terms), chunk))
        for i in range(0, len(Z), chunk):
            out[i:i + chunk] = (cT @ self._features(Z[i:i + chunk], buf)).T
        return pd.DataFrame(out, columns=self.columns)


# --- shares and capability -------------------------------------------------------------------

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
    as one offset (``lo``, ``hi``: module docstring) and the sampling error."""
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
    the model's median std, and against its spec the share outside and Cpk."""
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


# --- which tolerance to tighten -----------------------------------------------------------
def tolerance_sobol(model, tf, space, center: dict, n: int = SOBOL_N, seed: int = 0,
                    ctqs=None, surface=None) -> pd.DataFrame:
    """First-order and total Sobol indices of each tolerance for each CTQ over the
    tolerance distribution (SALib's Saltelli/Sobol' design on the unit cube, mapped by
    ``to_fields``). The indices assume independent fields: with correlations the copula
    is applied to the design (the variance shares then include the correlated part)."""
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


# --- the analysis -----------------------------------------------------------------------------
@dataclass
class Analysis:
    """What ``analyse`` found (and, after ``verify_units``, what the full model says)."""

    model_label: str
    center: dict
    tf: object
    X: pd.DataFrame
    P: pd.DataFrame
    summary: pd.DataFrame
    sobol: pd.DataFrame
    n_extrapolated: int
    seed: int
    verify: dict | None = None
    oat: pd.DataFrame | None = None
    allocation: dict | None = None
    small: dict = field(default_factory=dict)
    """Per CTQ with a share below ``SMALL_SHARE``: the importance-sampling estimate."""
    near_limit: dict | None = None
    info: dict = field(default_factory=dict)

    def headline(self) -> list[str]:
        """The answer, a line per spec'd CTQ: share outside, its interval, Cpk, and the
        tolerance to tighten first."""
        from pipelines.reports.tables import UNITS
        out = []
        for _, r in self.summary.iterrows():
            if not r["spec"]:
                continue
            lim = " and ".join(f"{'above' if k == 'max' else 'below'} {v:g}"
                               for k, v in r["spec"].items())
            top = ranking(self.sobol, r["ctq"])[:2] if len(self.sobol) else []
            cp = "n/a" if r["cpk"] is None else f"{r['cpk']:.2f}"
            sm = self.small.get(r["ctq"])
            if sm and "se" in sm:      # a small share: the importance-sampling estimate
                share = (f"{100 * sm['share']:.3g} % of units {lim} {UNITS.get(r['ctq'], '')} "
                         f"(importance sampling at the most probable failure point, beta "
                         f"{sm['beta']:.2f}; 95 % interval with the model's error "
                         f"{100 * sm['lo']:.3g}-{100 * sm['hi']:.3g} %)")
            else:
                share = (f"{100 * r['share']:.2f} % of units {lim} {UNITS.get(r['ctq'], '')} "
                         f"(95 % interval with the model's error "
                         f"{100 * r['share_lo']:.2f}-{100 * r['share_hi']:.2f} %)")
            out.append(f"{r['ctq']}: {share}, Cpk {cp}; tighten first: "
                       f"{', '.join(top) or 'n/a'}")
        return out


def predict(model, X: pd.DataFrame, surface: "ResponseSurface | None" = None
            ) -> tuple[pd.DataFrame, int]:
    """(predictions with ``<ctq>_std`` where the model has them, units extrapolated): on
    ``surface`` when it is given and passed its check, else on the model itself."""
    if surface is not None and surface.ok:     # only the toleranced fields move
        dims = {d.name: d for d in model.space_.dims}
        out = np.zeros(len(X), bool)
        for t in surface.tf.tolerances:
            x = X[t.field].to_numpy()
            out |= (x < dims[t.field].lo) | (x > dims[t.field].hi)
        return surface.predict(X), int(out.sum())
    P = model.predict(X, return_std=model.supports_std, extrapolate=True)
    n_out = int(P.pop("extrapolated").sum())
    return P.reset_index(drop=True), n_out


def analyse(lm, tf, center: dict, n: int = N_DEFAULT, seed: int = 0,
            sobol_n: int = SOBOL_N) -> Analysis:
    """Sample ``n`` units of the tolerance file ``tf`` around design ``center`` (the
    model's design parameters) and predict them on ``lm`` (a ``queries.Loaded``)."""
    if n < 2:
        raise ValueError(f"--n = {n} is out of range: at least 2 units")
    model = lm.model
    space = model.space_
    check_against_space(tf, space, center)
    X = units(tf, space, center, n, seed)
    surface = ResponseSurface(model, tf, space, center, seed) if n > SURFACE_FIT else None
    P, n_out = predict(model, X, surface)
    summary = ctq_summary(P, tf.specs)
    sob = tolerance_sobol(model, tf, space, center, sobol_n, seed, surface=surface)
    a = Analysis(lm.label, dict(center), tf, X, P, summary, sob, n_out, seed,
                 info={"n": n, "sobol_n": sobol_n,
                       "sobol_evaluations": sob.attrs.get("n_evaluations"),
                       "surface": None if surface is None else
                       {"used": surface.ok, "terms": len(surface.terms),
                        "model_evaluations": surface.n_model_evaluations,
                        "check": surface.check}})
    a.small = small_shares(a, lm)
    return a


# --- small shares: the most probable failure point and importance sampling -------------------
SMALL_SHARE = 0.01
"""Below this share outside spec the plain sample is refined by importance sampling."""
IS_UNITS = 20_000
NEIGHBOURS = 4
"""Units around the most probable failure point labelled with the full model."""


def _fields_of_normal(tf, center: dict, z: np.ndarray) -> np.ndarray:
    """Field values of standard-normal points ``z`` (the copula's independent scores)."""
    from scipy.special import ndtr
    if tf.correlation:
        z = z @ np.linalg.cholesky(tf.correlation_matrix()).T
    u = np.clip(ndtr(z), 1e-15, 1.0 - 1e-15)
    return np.column_stack([t.ppf(center[t.field], u[:, j])
                            for j, t in enumerate(tf.tolerances)])


def _designs(tf, space, center: dict, vals: np.ndarray) -> np.ndarray:
    X = np.tile([float(center[nm]) for nm in space.names], (len(vals), 1))
    for j, t in enumerate(tf.tolerances):
        X[:, space.names.index(t.field)] = vals[:, j]
    return np.clip(X, [d.lo for d in space.dims], [d.hi for d in space.dims])


def margin(y: np.ndarray, lim: dict) -> np.ndarray:
    """Distance inside the spec (negative outside): min(max - y, y - min)."""
    m = np.full(len(y), np.inf)
    if "max" in lim:
        m = np.minimum(m, lim["max"] - y)
    if "min" in lim:
        m = np.minimum(m, y - lim["min"])
    return m


def most_probable_failure(model, tf, space, center: dict, ctq: str, seed: int = 0) -> dict:
    """The most probable failure point (FORM, Hasofer & Lind 1974): the standard-normal
    point of least norm on the limit state, the surrogate's mean at the spec limit
    (SLSQP from several starts). Returns {"z", "beta", "design"} or None when the
    optimiser finds no point outside spec."""
    from scipy.optimize import minimize

    from surrogate.data import CTQS
    lim, k, d = tf.specs[ctq], CTQS.index(ctq), len(tf.tolerances)

    def g(z):
        X = _designs(tf, space, center, _fields_of_normal(tf, center, np.atleast_2d(z)))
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
    vals = _fields_of_normal(tf, center, best[None, :])
    return {"z": best, "beta": float(np.sqrt(best @ best)),
            "design": dict(zip(space.names, _designs(tf, space, center, vals)[0]))}


def importance_share(model, tf, space, center: dict, ctq: str, mpp: dict,
                     n: int = IS_UNITS, seed: int = 0) -> dict:
    """The share outside ``ctq``'s spec by importance sampling: standard-normal points
    drawn around the most probable failure point ``mpp`` (a unit normal shifted there)
    and weighted by phi(z) / phi(z - z*). Returns the share of the means and, with the
    model's std, of mean -+ 1.96 std (the same offsets as ``share_outside``), each with
    its standard error."""
    from surrogate.data import CTQS
    lim, k = tf.specs[ctq], CTQS.index(ctq)
    zs = mpp["z"]
    rng = np.random.default_rng(seed)
    z = zs + rng.standard_normal((n, len(zs)))
    w = np.exp(-z @ zs + 0.5 * zs @ zs)
    X = pd.DataFrame(_designs(tf, space, center, _fields_of_normal(tf, center, z)),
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
    return pd.DataFrame(_designs(tf, space, center, _fields_of_normal(tf, center, z)),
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


# --- the full model's check ---------------------------------------------------------------------
def full_model_units(lm, X: pd.DataFrame, directory, workers: int | None = None,
                     progress: bool | None = None, evaluator=None, inline: bool = False,
                     scheduler: str | None = None) -> pd.DataFrame:
    """The full model's CTQs of units ``X`` (rows in order, ``status``): labelled as a data
    set of their own in ``directory`` (``dataset.generate``: on Dask, every unit written
    as it finishes, a rerun resumes), on the model's data-set base design and solver
    settings."""
    from dataset import store
    from dataset.generate import generate
    from dataset.label import evaluate_design
    from dataset.sample import BatchPlan, space_filling
    from dataset.space import DesignSpace, sample_id

    manifest = lm.info.get("manifest")
    if not manifest or "space" not in manifest:
        raise ValueError("the full-model check needs the model's data-set manifest (a models "
                         "directory written by `hst train`, or a registry version); this "
                         f"model ({lm.label}) has none")
    space = DesignSpace.from_manifest(manifest)
    names = list(space.names)
    rows = X[names].to_numpy(float)
    ids = [sample_id(dict(zip(names, r)), names) for r in rows]

    def planner(sp, m, k, n, values, have):
        keep = [i for i, s in enumerate(ids) if s not in have][:n]
        return BatchPlan(k, 0, 0, sp.hash, names, [ids[i] for i in keep],
                         [[float(v) for v in rows[i]] for i in keep],
                         space_filling(sp.to_unit(rows[keep])) if len(keep) > 1
                         else {"discrepancy_cd": 0.0, "min_distance": 0.0},
                         {"rule": "tolerance units"})

    kw = {"evaluator": evaluator} if evaluator is not None else {}
    have = set()
    if os.path.isfile(os.path.join(directory, store.MANIFEST)):
        have = set(store.existing_designs(directory, names)[0])
    generate(directory, len(have | set(ids)), space=space, seed=0, planner=planner,
             n_workers=workers, scheduler=scheduler, progress=progress, inline=inline,
             settings=manifest.get("solver_settings"), batch_size=max(len(ids), 1), **kw)
    done = store.load_dataset(directory)
    done = done.drop_duplicates("sample_id").set_index("sample_id")
    missing = [i for i in ids if i not in done.index]
    if missing:
        raise RuntimeError(f"{len(missing)} units were not labelled into {directory} "
                           f"(e.g. {missing[0]})")
    from surrogate.data import CTQS
    return done.loc[ids, list(CTQS) + ["status"]].reset_index(drop=True)


KS_MAX = 0.06
"""Largest Kolmogorov-Smirnov distance between the surrogate's and the full model's
units that counts as agreement (1.36 / sqrt(500) = 0.061 is the 95 % critical value of a
500-unit sample against a large one)."""
COVERAGE_MIN = 0.90


def surrogate_is_off(cmp: dict) -> list[str]:
    """Why the full model contradicts the surrogate on the verified units (``compare_full``):
    a KS distance of ``KS_MAX`` or more, or a 95 % interval holding under ``COVERAGE_MIN``
    of the units' errors; empty when it does not."""
    why = []
    # a KS distance below the 95 % critical value of the sample (1.358 / sqrt K) is no
    # evidence: with 20 units that is 0.30, with 500 it is KS_MAX
    crit = max(KS_MAX, 1.358 / math.sqrt(max(cmp["n_ok"], 1)))
    for c, r in cmp["ctqs"].items():
        if r["ks"] >= crit:
            why.append(f"{c}: KS distance {r['ks']:.3f} >= {crit:.3g}")
        if r.get("coverage95") is not None and r["coverage95"] < COVERAGE_MIN:
            why.append(f"{c}: the 95 % interval holds {100 * r['coverage95']:.0f} % of the "
                       "units' errors")
    return why


def ks_mixture(y: np.ndarray, mean: np.ndarray, std: np.ndarray) -> float:
    """Kolmogorov-Smirnov distance of the sample ``y`` from the surrogate's predictive law
    over the same units: the mixture of N(mean_i, std_i), its uncertainty included."""
    from scipy.special import ndtr
    y = np.sort(np.asarray(y, float))
    G = np.mean(ndtr((y[:, None] - mean[None, :]) / np.maximum(std, 1e-300)[None, :]), axis=1)
    n = len(y)
    return float(max(np.max(np.arange(1, n + 1) / n - G), np.max(G - np.arange(n) / n)))


def compare_full(P: pd.DataFrame, F: pd.DataFrame, specs: dict) -> dict:
    """Surrogate predictions ``P`` against the full model ``F`` on the same units: per
    CTQ the KS distance of the two samples, the share outside spec of each (the full
    model's with its Clopper-Pearson interval), and each unit's error against its 95 %
    interval."""
    from scipy.stats import ks_2samp

    from surrogate.data import CTQS
    ok = (F["status"] == "ok").to_numpy()
    out = {"n": int(len(F)), "n_ok": int(ok.sum()), "ctqs": {}}
    for c in CTQS:
        y, m = F[c].to_numpy(float)[ok], P[c].to_numpy(float)[ok]
        r = {"ks": float(ks_2samp(y, m, method="asymp").statistic), "rmse": float(np.sqrt(np.mean((y - m) ** 2))),
             "max_error": float(np.max(np.abs(y - m))), "bias": float(np.mean(m - y)),
             "full_mean": float(y.mean()), "full_sd": float(y.std(ddof=1)),
             "surrogate_mean": float(m.mean()), "surrogate_sd": float(m.std(ddof=1))}
        if f"{c}_std" in P:
            s = P[f"{c}_std"].to_numpy(float)[ok]
            r["inside95"] = int(np.sum(np.abs(y - m) <= Z95 * s))
            r["coverage95"] = r["inside95"] / len(y)
            r["ks_predictive"] = ks_mixture(y, m, s)
        lim = specs.get(c)
        if lim:
            k = int(outside(y, lim).sum())
            lo, hi = clopper_pearson(k, len(y))
            r.update(full_outside=k, full_n=int(len(y)), full_share=k / len(y),
                     full_share_lo=lo, full_share_hi=hi,
                     surrogate_share_same_units=float(outside(m, lim).mean()))
        out["ctqs"][c] = r
    return out


def check_near_limit(lm, a, directory, workers=None, scheduler=None, progress=None,
                     models_dir: str | None = None) -> dict:
    """Label the most probable failure point of each small-share CTQ and its neighbours
    (``near_limit_units``) with the full model; where the full model leaves a unit's 95 %
    interval, add those units to the model's data set as an infill batch (with
    ``models_dir``, a models directory written by ``hst train``) so that the next
    training sees the limit state. Returns per CTQ the units' errors and the batch."""
    import json

    from surrogate.data import CTQS
    out = {}
    space = lm.model.space_
    for c, sm in a.small.items():
        if "z" not in sm:
            continue
        X = near_limit_units(a.tf, space, a.center, {"z": np.asarray(sm["z"])}, seed=a.seed)
        F = full_model_units(lm, X, os.path.join(directory, c), workers=workers,
                             scheduler=scheduler, progress=progress)
        P, _ = predict(lm.model, X)
        ok = (F.status == "ok").to_numpy()
        err = (F[c] - P[c]).to_numpy(float)
        std = P[f"{c}_std"].to_numpy(float) if f"{c}_std" in P else np.full(len(P), np.nan)
        off = ok & ~(np.abs(err) <= Z95 * std)
        rec = {"n": int(len(X)), "n_ok": int(ok.sum()), "errors": err[ok].tolist(),
               "std": std[ok].tolist(), "n_outside_interval": int(off.sum()),
               "full_outside_spec": int(outside(F[c].to_numpy(float)[ok], a.tf.specs[c]).sum()),
               "infill_batch": None}
        if off.any() and models_dir:
            from pipelines.design.infill import add_infill
            from pipelines.tracking.model_dir import SPLIT_FILE
            split = json.loads(open(os.path.join(models_dir, SPLIT_FILE)).read())
            try:
                rec["infill_batch"] = add_infill(
                    split["dataset"], X[list(space.names)].to_numpy(float),
                    {"purpose": "tolerance near limit", "ctq": c, "spec": a.tf.specs[c],
                     "tolerance_file": os.path.abspath(a.tf.path), "seed": a.seed},
                    workers=workers)
            except ValueError as exc:          # every unit is in the data set already
                rec["infill_note"] = str(exc)
        out[c] = rec
    return out


def one_at_a_time(lm, tf, center: dict, workers: int | None = None, evaluator=None,
                  directory=None, inline: bool = False) -> pd.DataFrame:
    """The full model's variance share of each tolerance, one field at a time: the field
    at its value +- 1 sd, every other at the design's, the linear variance
    ((y+ - y-) / 2)^2 per CTQ, as a share of their sum (rows: field, ctq, var, share)."""
    space = lm.model.space_
    rows = []
    for t in tf.tolerances:
        sd = t.sd(center[t.field])
        for sign in (-1.0, 1.0):
            d = dict(center)
            d[t.field] = center[t.field] + sign * sd
            rows.append(d)
    X = pd.DataFrame(rows, columns=space.names)
    F = full_model_units(lm, X, directory, workers=workers, evaluator=evaluator,
                         progress=False, inline=inline)
    from surrogate.data import CTQS
    out = []
    for j, t in enumerate(tf.tolerances):
        lo, hi = F.iloc[2 * j], F.iloc[2 * j + 1]
        for c in CTQS:
            v = ((hi[c] - lo[c]) / 2.0) ** 2 if lo["status"] == hi["status"] == "ok" \
                else math.nan
            out.append({"field": t.field, "ctq": c, "var": v})
    T = pd.DataFrame(out)
    T["share"] = T["var"] / T.groupby("ctq")["var"].transform("sum")
    return T


# --- tolerance allocation ----------------------------------------------------------------------
def allocate(lm, tf, center: dict, fieldname: str, ctqs, target: float,
             n: int = N_DEFAULT, seed: int = 0, conservative: bool = True,
             iterations: int = 40) -> dict:
    """The widest tolerance of ``fieldname`` (its spread times a factor found by
    bisection on a log scale) that keeps the share of units outside spec at or below
    ``target`` for each of ``ctqs``: on the upper end of the share's interval
    (``conservative``: the model's error included) or on the share of the means. The
    same units (seed) at every width, so the share is monotone in it. Returns
    {"feasible", "factor", "tolerance", "share", "share_lo", "share_hi", "tf", ...} with
    the shares of the worst of ``ctqs``."""
    if not 0.0 < target < 1.0:
        raise ValueError(f"--target = {target!r} is out of range: a share in (0, 1)")
    for c in ctqs:
        if not tf.specs.get(c):
            raise ValueError(f"--allocate needs a spec on {c} in {tf.path}'s [spec] (it has "
                             f"{', '.join(tf.specs) or 'none'})")
    tol = tf.tolerance(fieldname)
    model, space = lm.model, lm.model.space_
    key = "hi" if conservative else "share"
    u = unit_cube_sample(len(tf.tolerances), n, seed)

    def share_at(factor):
        t2 = tf.with_tolerance(tol.scaled(factor))
        X = units_from_cube(t2, space, center, u)
        P, _ = predict(model, X, ResponseSurface(model, t2, space, center, seed)
                       if n > SURFACE_FIT else None)
        worst = None
        for c in ctqs:
            std = P[f"{c}_std"].to_numpy(float) if f"{c}_std" in P else None
            sh = share_outside(P[c].to_numpy(float), std, tf.specs[c])
            if worst is None or sh[key] > worst[key]:
                worst = dict(sh, ctq=c)
        return worst

    def inside(factor):
        try:
            check_against_space(tf.with_tolerance(tol.scaled(factor)), space, center)
            return True
        except ValueError:
            return False

    tiny = 1e-3
    s0 = share_at(tiny)
    if s0[key] > target:
        return {"feasible": False, "factor": 0.0, "share": s0["share"], "share_lo": s0["lo"],
                "share_hi": s0["hi"], "tolerance": None,
                "why": f"even {fieldname}'s tolerance 1000x narrower leaves "
                       f"{100 * s0[key]:.2f} % of units outside {s0['ctq']}'s spec: the "
                       "other tolerances (or the design itself) put them there"}
    lo, hi, limited = tiny, 1.0, False
    while share_at(hi)[key] <= target:          # widen until the target fails
        if not inside(2.0 * hi) or hi >= 1e3:
            lo, limited = hi, True
            break
        lo, hi = hi, 2.0 * hi
    if not limited:
        for _ in range(iterations):
            mid = math.sqrt(lo * hi)
            if share_at(mid)[key] <= target:
                lo = mid
            else:
                hi = mid
            if hi / lo < 1.002:
                break
    sh = share_at(lo)
    new = tol.scaled(lo)
    return {"feasible": True, "factor": lo, "tolerance": new, "share": sh["share"],
            "share_lo": sh["lo"], "share_hi": sh["hi"], "share_expected": sh["expected"],
            "worst_ctq": sh["ctq"], "limited_by_space": limited,
            "criterion": "upper end of the 95 % interval" if conservative
            else "share of the means", "tf": tf.with_tolerance(new)}


# --- outputs ----------------------------------------------------------------------------------
def samples_frame(a) -> pd.DataFrame:
    """Every sampled unit: its design parameters under their Params names, the model's
    mean CTQs and their ``<ctq>_std``."""
    return pd.concat([a.X.reset_index(drop=True), a.P.reset_index(drop=True)], axis=1)


def check_verifiable(lm) -> None:
    """A full-model check needs the model's data-set manifest (base design, settings)."""
    m = lm.info.get("manifest")
    if not m or "space" not in m:
        raise ValueError("--verify needs the model's data-set manifest (a models directory "
                         f"written by `hst train`, or a registry version); {lm.label} has none")


def log_to_mlflow(a, paths: dict, tracking_uri: str | None = None) -> str:
    """One MLflow run of its own (stage ``tolerance``): the file, design and settings as
    parameters, per CTQ the share, its interval, Cpk (and the full model's share and KS
    distance), the report as artifacts. Returns the run id."""
    import mlflow

    from pipelines.tracking import store as tracking
    tracker = tracking.setup(tracking_uri)
    name = f"tolerance {os.path.basename(a.tf.path)}"
    with tracker.run(name, "tolerance") as run:
        mlflow.log_params({"tolerance_file": os.path.abspath(a.tf.path), "model": a.model_label,
                           "n_units": len(a.X), "seed": a.seed,
                           **{f"design.{k}": v for k, v in a.center.items()},
                           **{f"tolerance.{t.field}": t.describe(a.center[t.field])
                              for t in a.tf.tolerances}})
        ms = {}
        for _, r in a.summary.iterrows():
            c = r["ctq"]
            ms[f"{c}.mean"], ms[f"{c}.sd"] = r["mean"], r["sd"]
            if r["spec"]:
                ms.update({f"{c}.share_outside": r["share"], f"{c}.share_lo": r["share_lo"],
                           f"{c}.share_hi": r["share_hi"]})
                if r["cpk"] is not None:
                    ms[f"{c}.cpk"] = r["cpk"]
        for c, r in (a.verify or {}).get("ctqs", {}).items():
            ms[f"full.{c}.ks"] = r["ks"]
            if "full_share" in r:
                ms[f"full.{c}.share_outside"] = r["full_share"]
        mlflow.log_metrics({k: float(v) for k, v in ms.items() if v is not None
                            and np.isfinite(v)})
        for k in ("html", "md", "json"):
            mlflow.log_artifact(str(paths[k]), "tolerance")
        for f in paths["plots"]:
            mlflow.log_artifact(str(f), "tolerance/plots")
        return run.info.run_id
