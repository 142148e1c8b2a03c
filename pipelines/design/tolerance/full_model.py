"""The full model's check of a tolerance analysis.

``full_model_units`` labels units with the full model (a data set of their own, generated
like any other: on Dask, crash-safe); ``compare_full`` sets them against the surrogate:
the full model's share with its Clopper-Pearson interval, the Kolmogorov-Smirnov distance
per CTQ and each unit's error against its interval (``surrogate_is_off`` says when they
disagree). ``check_near_limit`` labels the most probable failure points, and
``one_at_a_time`` ranks the tolerances on the full model (each field moved by +-1 sd
alone) to check the Sobol ranking.
"""
from __future__ import annotations

import math
import os

import numpy as np
import pandas as pd

from pipelines.jobs.options import OptionError
from pipelines.design.tolerance.failure_point import near_limit_units
from pipelines.design.tolerance.share import outside
from pipelines.design.tolerance.surface import predict
from surrogate.metrics import Z95
from surrogate.share import clopper_pearson

def full_model_units(lm, X: pd.DataFrame, directory, workers: int | None = None,
                     progress: bool | None = None, evaluator=None, inline: bool = False,
                     scheduler: str | None = None) -> pd.DataFrame:
    """The full model's CTQs of units ``X`` (rows in order, ``status``): labelled as a data
    set of their own in ``directory`` (``dataset.generate``: on Dask, every unit written
    as it finishes, a rerun resumes), on the model's data-set base design and solver
    settings.

    Parameters
    ----------
    lm : queries.Loaded
        A model with its data-set manifest.
    X : pandas.DataFrame
        The units, one row each of the model's design parameters.
    directory : path
        The units' data set.
    workers, progress, evaluator, inline, scheduler
        ``dataset.generate``'s labelling.

    Returns
    -------
    pandas.DataFrame
        The CTQs and ``status``, a row per unit of ``X`` in order.

    Raises
    ------
    ValueError
        The model has no data-set manifest.
    RuntimeError
        A unit was not labelled.
    """
    from dataset import store
    from dataset.generate import generate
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
    interval.

    Parameters
    ----------
    P : pandas.DataFrame
        The surrogate's means (and ``<ctq>_std``) of the units.
    F : pandas.DataFrame
        The full model's CTQs and ``status`` of the same units.
    specs : dict
        Spec limits per CTQ.

    Returns
    -------
    dict
        ``n``, ``n_ok`` and per CTQ (``ctqs``) the distances, errors and shares.
    """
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
            from pipelines.tracking.model_dir import read_split
            split = read_split(models_dir)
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


def check_verifiable(lm) -> None:
    """A full-model check needs the model's data-set manifest (base design, settings).

    Raises
    ------
    OptionError
        Of ``verify``, when ``lm`` has no data-set manifest.
    """
    m = lm.info.get("manifest")
    if not m or "space" not in m:
        raise OptionError("{verify} needs the model's data-set manifest (a models "
                          "directory written by `hst train`, or a registry version); "
                          f"{lm.label} has none", "verify")
