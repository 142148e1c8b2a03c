"""How repeatable are a data set's labels? Re-label a random subset under perturbations
that must not move a well-posed CTQ, and compare.

A CTQ is a deterministic function of the design only if the trajectory behind it is
well-conditioned: MODEL.md 4 and 6 ask that a halved step, halved smoothing scales or a
different loaded phase before the destroke move a neutral pressure by a fraction of a
psi. Each perturbation (PERTURBATIONS) re-runs the chosen designs once:

* ``step``: the step and every local-error tolerance divided by ``tighten``;
* ``smoothing``: every numerical smoothing scale (``highfid.smooth.SmoothingScales``)
  divided by ``tighten``;
* ``load600`` / ``load1500``: the loaded phase before the destroke at 600 / 1500 psi
  instead of the design's load (a unique neutral equilibrium forgets where it came
  from); only the neutral pressures are compared, the load sets the ripple by definition.
* ``reference``: the reference formulation of the CTQ runs (``highfid.formulation``):
  the labels of the data set's own formulation against it.

Per perturbation and CTQ:

    noise sd   sigma = rms(y_rerun - y) / sqrt(2)    (the two runs as independent draws)
    ceiling    R^2_max = 1 - sigma^2 / var(y over the data set)

the best held-out R^2 any model can reach on labels that scatter so.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd

from highfid import CTQ_NAMES, NEUTRAL_CTQS
from highfid.formulation import REFERENCE
from highfid.specs import ParameterError

from . import store
from .cluster import dask_client
from .label import evaluate_design
from .space import DesignSpace

TIGHTENED = ("dt", "step_angle", "lte_rtol", "lte_pressure_line", "lte_pressure_chamber",
             "lte_position", "lte_velocity", "lte_speed")
"""SolverSettings fields divided by ``tighten`` (perturbation ``step``)."""

PERTURBATIONS = {
    "step": "step and local-error tolerances / F",
    "smoothing": "every smoothing scale / F",
    "load600": "loaded phase at 600 psi (neutral pressures)",
    "load1500": "loaded phase at 1500 psi (neutral pressures)",
    "reference": "reference formulation (highfid.formulation)",
}
"""Perturbations of ``relabel``, with the line the summary prints for each."""
COMPARED = {"load600": NEUTRAL_CTQS, "load1500": NEUTRAL_CTQS}
"""CTQs a perturbation compares (default: all of them)."""


def check_perturbations(names) -> tuple[str, ...]:
    names = tuple(names)
    bad = [n for n in names if n not in PERTURBATIONS]
    if bad or not names:
        raise ParameterError("perturb", f"= {','.join(bad) or '(none)'} is not a "
                             f"perturbation; choices: {', '.join(PERTURBATIONS)} or all")
    return names


def perturbed(kind: str, changes: dict, settings: dict, tighten: float) -> tuple[dict, dict]:
    """The (changes, solver settings) of one design under perturbation ``kind``."""
    if kind == "step":
        return dict(changes), tightened_settings(settings, tighten)
    if kind == "smoothing":
        out = dict(settings)
        out["smoothing"] = settings.get("smoothing", 1.0) / tighten
        return dict(changes), out
    if kind == "reference":
        return dict(changes), {**settings, "formulation": REFERENCE.name}
    if kind.startswith("load"):
        return {**changes, "load_pressure_psi": float(kind[4:])}, dict(settings)
    raise ValueError(f"unknown perturbation {kind!r}")


def tightened_settings(settings: dict, tighten: float) -> dict:
    """The data set's solver settings with the step and local-error tolerances / tighten."""
    if not (isinstance(tighten, (int, float)) and math.isfinite(tighten) and tighten >= 1.0):
        raise ParameterError("tighten", f"= {tighten!r} is out of range: a number >= 1")
    out = dict(settings)
    for k in TIGHTENED:
        if k in settings:     # a data set pinned before a field existed runs its default
            out[k] = settings[k] / tighten
    return out


def pick(frame: pd.DataFrame, n: int, seed: int) -> pd.DataFrame:
    """``n`` of the data set's ok designs, drawn without replacement with ``seed``."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 2 <= n <= len(frame):
        raise ParameterError("n", f"= {n!r} is out of range: an integer in [2, "
                             f"{len(frame)}] (the data set's usable designs)")
    idx = np.random.default_rng(seed).choice(len(frame), size=int(n), replace=False)
    return frame.iloc[np.sort(idx)]


def relabel(directory, n: int = 40, tighten: float = 2.0, seed: int = 0,
            workers: int | None = None, scheduler: str | None = None,
            progress=None, inline: bool = False, evaluator=evaluate_design,
            perturbations=("step",)) -> pd.DataFrame:
    """Re-run ``n`` random ok designs of the data set under each of ``perturbations``.

    Returns one row per design and perturbation: ``perturbation``, ``sample_id``, the
    design parameters, ``<ctq>`` (the stored label), ``<ctq>_tight`` (the re-run; NaN
    for a CTQ the perturbation does not compare) and ``status_tight`` / ``error_tight``.
    ``inline`` runs in this process without Dask; ``evaluator`` replaces the
    high-fidelity model (tests).
    """
    perturbations = check_perturbations(perturbations)
    m = store.read_manifest(directory)
    space = DesignSpace.from_manifest(m, source=f"{directory}/{store.MANIFEST}")
    chosen = pick(store.load_dataset(directory), n, seed)
    tightened_settings(m["solver_settings"], tighten)          # validates tighten
    base = m["base_params"]
    designs = [space.changes_for({k: float(r[k]) for k in space.names})
               for _, r in chosen.iterrows()]
    jobs = [(kind, i, *perturbed(kind, ch, m["solver_settings"], tighten))
            for kind in perturbations for i, ch in enumerate(designs)]
    results = [None] * len(jobs)
    if inline:
        for j, (_, _, ch, st) in enumerate(jobs):
            results[j] = evaluator(ch, base, st)
            if progress is not None:
                progress(1)
    else:
        from distributed import as_completed
        with dask_client(scheduler, workers) as client:
            futures = {client.submit(evaluator, ch, base, st, pure=False): j
                       for j, (_, _, ch, st) in enumerate(jobs)}
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                if progress is not None:
                    progress(1)
    rows = []
    stored = [r for _, r in chosen.iterrows()]
    for (kind, i, _, _), res in zip(jobs, results):
        r = stored[i]
        row = {"perturbation": kind, "sample_id": r["sample_id"],
               **{k: r[k] for k in space.names}}
        compared = COMPARED.get(kind, CTQ_NAMES)
        for c in CTQ_NAMES:
            row[c] = r[c]
            ok = res["status"] == "ok" and c in compared
            row[f"{c}_tight"] = res.get(c, np.nan) if ok else np.nan
        row["status_tight"], row["error_tight"] = res["status"], res["error"]
        rows.append(row)
    out = pd.DataFrame(rows)
    out.attrs.update(tighten=tighten, seed=seed, directory=str(directory),
                     perturbations=perturbations)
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
    perturbation: str = "step"
    within: dict = dataclasses.field(default_factory=dict)
    """Fraction of the pairs whose |difference| is at most each of WITHIN (CTQ unit)."""


WITHIN = (0.2, 0.5)
"""Differences counted in the summary (psi for the neutral pressures, issue 7: at most
0.2 psi on 99 % of the designs and 0.5 psi on all)."""


def summarise(pairs: pd.DataFrame, frame: pd.DataFrame) -> list[Repeatability]:
    """Per perturbation and CTQ: label noise sd, the data set's sd and the R^2 ceiling
    (module doc). Pairs without a ``perturbation`` column are ``step`` pairs."""
    kinds = pairs["perturbation"].unique() if "perturbation" in pairs else ["step"]
    out = []
    for kind in kinds:
        part = pairs[pairs["perturbation"] == kind] if "perturbation" in pairs else pairs
        for c in CTQ_NAMES:
            d = (part[f"{c}_tight"] - part[c]).dropna().to_numpy(float)
            sd_data = float(frame[c].std())
            if d.size < 2:
                continue
            sigma = float(np.sqrt(np.mean(d ** 2) / 2.0))
            ceiling = 1.0 - sigma ** 2 / sd_data ** 2 if sd_data > 0 else math.nan
            within = {w: float(np.mean(np.abs(d) <= w)) for w in WITHIN}
            out.append(Repeatability(c, int(d.size), float(d.mean()), sigma, sd_data,
                                     ceiling, float(np.abs(d).max()), str(kind), within))
    return out


@dataclasses.dataclass
class RepeatRun:
    """The outcome of ``repeat_labels``.

    Attributes
    ----------
    pairs : pandas.DataFrame
        One row per design and perturbation (``relabel``).
    rows : list of Repeatability
        Per perturbation and CTQ, the label noise and the R^2 ceiling (``summarise``).
    """
    pairs: pd.DataFrame
    rows: list


def repeat_labels(directory, n: int = 40, tighten: float = 2.0, seed: int = 0,
                  workers: int | None = None, scheduler: str | None = None, progress=None,
                  perturbations=tuple(PERTURBATIONS)) -> RepeatRun:
    """Re-label ``n`` random ok designs of data set ``directory`` under ``perturbations``
    and summarise how far the labels move (``hst dataset repeat``).

    Parameters
    ----------
    directory : str or Path
        The data set.
    n : int
        Designs re-run, 2 to the data set's ok designs.
    tighten : float
        Divisor (>= 1) of the step and tolerances, or of the smoothing scales.
    seed : int
        Seed of the choice of designs.
    workers, scheduler
        The Dask cluster (``cluster.dask_client``).
    progress : callable, optional
        Called with 1 after each run.
    perturbations : sequence of str
        Names of PERTURBATIONS.

    Returns
    -------
    RepeatRun
        The pairs and their summary.

    Raises
    ------
    highfid.specs.ParameterError
        ``tighten``, ``n`` or ``perturb`` out of range, checked in that order before any
        run.
    """
    tightened_settings(dict.fromkeys(TIGHTENED, 1.0), tighten)
    pick(store.load_dataset(directory), n, seed)
    check_perturbations(perturbations)
    pairs = relabel(directory, n=n, tighten=tighten, seed=seed, workers=workers,
                    scheduler=scheduler, progress=progress, perturbations=perturbations)
    return RepeatRun(pairs, summarise(pairs, store.load_dataset(directory)))


def ceiling_by_ctq(rows: list[Repeatability]) -> dict:
    """CTQ -> the lowest R^2 ceiling over the perturbations (the one no model can beat)."""
    out = {}
    for r in rows:
        if math.isfinite(r.r2_ceiling):
            out[r.ctq] = min(out.get(r.ctq, 1.0), r.r2_ceiling)
    return out


def format_summary(rows: list[Repeatability], tighten: float) -> str:
    head = (f"{'perturbation':<44} {'ctq':<24} {'pairs':>5} {'mean shift':>10} "
            f"{'noise sd':>9} {'data sd':>8} {'max |diff|':>10} "
            + " ".join(f"{'<=' + format(w, 'g'):>6}" for w in WITHIN) + f" {'R^2 ceiling':>11}")
    lines = [head, "-" * len(head)]
    for r in rows:
        what = PERTURBATIONS.get(r.perturbation, r.perturbation).replace("F", f"{tighten:g}")
        cells = " ".join(f"{100 * r.within.get(w, math.nan):>5.0f}%" for w in WITHIN)
        lines.append(f"{what:<44} {r.ctq:<24} {r.n_pairs:>5d} {r.mean_shift:>10.3g} "
                     f"{r.noise_sd:>9.3g} {r.data_sd:>8.3g} {r.worst:>10.3g} {cells} "
                     f"{r.r2_ceiling:>11.5f}")
    return "\n".join(lines)
