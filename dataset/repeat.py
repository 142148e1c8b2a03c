"""How repeatable are a data set's labels? Re-label a random subset with tighter solver
settings and compare.

A CTQ is a deterministic function of the design only if the trajectory behind it is
well-conditioned. The neutral pressures are not, everywhere: once the motor stalls, the
loop holds dp = Q_residual / G_leak - (p_charge - p_case), a small difference of large
numbers (about 20 times the relative error of the residual pump flow), and the residual
swash angle is wherever the swash sticks during the decaying line/flywheel oscillation.
A change of the integration error then moves the label as much as a change of design.
No surrogate can predict that part, so this measures it:

    noise sd   sigma = rms(y_tight - y) / sqrt(2)    (the two runs as independent draws)
    ceiling    R^2_max = 1 - sigma^2 / var(y over the data set)

the best held-out R^2 any model can reach on these labels. ``y_tight`` uses
``SolverSettings`` with the step and every local-error tolerance divided by ``tighten``
(MODEL.md 6: halving the step moves a well-posed CTQ by well under 1%).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd

from highfid import CTQ_NAMES

from . import store
from .generate import dask_client, evaluate_design
from .space import DesignSpace

TIGHTENED = ("dt", "lte_rtol", "lte_pressure_line", "lte_pressure_chamber", "lte_position",
             "lte_velocity", "lte_speed")
"""SolverSettings fields divided by ``tighten``."""


def tightened_settings(settings: dict, tighten: float) -> dict:
    """The data set's solver settings with the step and local-error tolerances / tighten."""
    if not (isinstance(tighten, (int, float)) and math.isfinite(tighten) and tighten >= 1.0):
        raise ValueError(f"tighten = {tighten!r} is out of range: a number >= 1")
    out = dict(settings)
    for k in TIGHTENED:
        out[k] = settings[k] / tighten
    return out


def pick(frame: pd.DataFrame, n: int, seed: int) -> pd.DataFrame:
    """``n`` of the data set's ok designs, drawn without replacement with ``seed``."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 2 <= n <= len(frame):
        raise ValueError(f"n = {n!r} is out of range: an integer in [2, {len(frame)}] "
                         "(the data set's usable designs)")
    idx = np.random.default_rng(seed).choice(len(frame), size=int(n), replace=False)
    return frame.iloc[np.sort(idx)]


def relabel(directory, n: int = 40, tighten: float = 2.0, seed: int = 0,
            workers: int | None = None, scheduler: str | None = None,
            progress=None, inline: bool = False, evaluator=evaluate_design) -> pd.DataFrame:
    """Re-run ``n`` random ok designs of the data set with tightened settings.

    Returns one row per design: ``sample_id``, the design parameters, ``<ctq>`` (the
    stored label), ``<ctq>_tight`` and ``status_tight`` / ``error_tight``. ``inline``
    runs in this process without Dask; ``evaluator`` replaces the high-fidelity model
    (tests).
    """
    m = store.read_manifest(directory)
    space = DesignSpace.from_manifest(m, source=f"{directory}/{store.MANIFEST}")
    chosen = pick(store.load_dataset(directory), n, seed)
    settings = tightened_settings(m["solver_settings"], tighten)
    base = m["base_params"]
    designs = [space.changes_for({k: float(r[k]) for k in space.names})
               for _, r in chosen.iterrows()]
    results = [None] * len(designs)
    if inline:
        for i, ch in enumerate(designs):
            results[i] = evaluator(ch, base, settings)
            if progress is not None:
                progress(1)
    else:
        from distributed import as_completed
        with dask_client(scheduler, workers) as client:
            futures = {client.submit(evaluator, ch, base, settings, pure=False): i
                       for i, ch in enumerate(designs)}
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                if progress is not None:
                    progress(1)
    rows = []
    for (_, r), res in zip(chosen.iterrows(), results):
        row = {"sample_id": r["sample_id"], **{k: r[k] for k in space.names}}
        for c in CTQ_NAMES:
            row[c] = r[c]
            row[f"{c}_tight"] = res.get(c, np.nan) if res["status"] == "ok" else np.nan
        row["status_tight"], row["error_tight"] = res["status"], res["error"]
        rows.append(row)
    out = pd.DataFrame(rows)
    out.attrs.update(tighten=tighten, seed=seed, directory=str(directory))
    return out


@dataclasses.dataclass
class Repeatability:
    ctq: str
    n_pairs: int
    mean_shift: float
    noise_sd: float
    data_sd: float
    r2_ceiling: float
    worst: float


def summarise(pairs: pd.DataFrame, frame: pd.DataFrame) -> list[Repeatability]:
    """Per CTQ: label noise sd, the data set's sd and the R^2 ceiling (module doc)."""
    out = []
    for c in CTQ_NAMES:
        d = (pairs[f"{c}_tight"] - pairs[c]).dropna().to_numpy(float)
        sd_data = float(frame[c].std())
        if d.size < 2:
            out.append(Repeatability(c, int(d.size), math.nan, math.nan, sd_data, math.nan,
                                     math.nan))
            continue
        sigma = float(np.sqrt(np.mean(d ** 2) / 2.0))
        ceiling = 1.0 - sigma ** 2 / sd_data ** 2 if sd_data > 0 else math.nan
        out.append(Repeatability(c, int(d.size), float(d.mean()), sigma, sd_data, ceiling,
                                 float(np.abs(d).max())))
    return out


def format_summary(rows: list[Repeatability], tighten: float) -> str:
    head = (f"{'ctq':<26} {'pairs':>5} {'mean shift':>11} {'noise sd':>9} {'data sd':>9} "
            f"{'max |diff|':>10} {'R^2 ceiling':>11}")
    lines = [f"labels re-run with step and tolerances / {tighten:g}", head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r.ctq:<26} {r.n_pairs:>5d} {r.mean_shift:>11.4g} {r.noise_sd:>9.4g} "
                     f"{r.data_sd:>9.4g} {r.worst:>10.4g} {r.r2_ceiling:>11.4f}")
    return "\n".join(lines)
