"""One tolerance analysis on the surrogate: the units, their CTQs, the shares and the ranking.

``analyse`` samples built units around a design (``sampling``), predicts them on the
per-CTQ champion with its calibrated standard deviation (``surface``), and gives per CTQ
the mean, sd, percentiles, the share outside spec with the model's error and Cpk
(``share``), the small shares by importance sampling (``failure_point``) and which
tolerance to tighten first (``sensitivity``). ``Analysis`` holds it all, and what the
full model says once it is asked (``full_model``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import pandas as pd

from pipelines.jobs.options import OptionError
from pipelines.design.tolerance.failure_point import small_shares
from pipelines.design.tolerance.sampling import units
from pipelines.design.tolerance.sensitivity import SOBOL_N, ranking, tolerance_sobol
from pipelines.design.tolerance.share import ctq_summary
from pipelines.design.tolerance.surface import SURFACE_FIT, ResponseSurface, predict
from pipelines.design.tolerance_file import check_against_space

N_DEFAULT = 100_000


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
        from highfid.ctq import CTQ_UNITS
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
                share = (f"{100 * sm['share']:.3g} % of units {lim} {CTQ_UNITS.get(r['ctq'], '')} "
                         f"(importance sampling at the most probable failure point, beta "
                         f"{sm['beta']:.2f}; 95 % interval with the model's error "
                         f"{100 * sm['lo']:.3g}-{100 * sm['hi']:.3g} %)")
            else:
                share = (f"{100 * r['share']:.2f} % of units {lim} {CTQ_UNITS.get(r['ctq'], '')} "
                         f"(95 % interval with the model's error "
                         f"{100 * r['share_lo']:.2f}-{100 * r['share_hi']:.2f} %)")
            out.append(f"{r['ctq']}: {share}, Cpk {cp}; tighten first: "
                       f"{', '.join(top) or 'n/a'}")
        return out


def analyse(lm, tf, center: dict, n: int = N_DEFAULT, seed: int = 0,
            sobol_n: int = SOBOL_N) -> Analysis:
    """Sample ``n`` units of the tolerance file ``tf`` around design ``center`` (the
    model's design parameters) and predict them on ``lm`` (a ``queries.Loaded``).

    Parameters
    ----------
    lm : queries.Loaded
        The model and where it came from.
    tf : tolerance_file.ToleranceFile
    center : dict
        The design: every design parameter of the model's space.
    n : int
        Units (at least 2).
    seed : int
    sobol_n : int
        Base samples of the tolerance Sobol indices.

    Returns
    -------
    Analysis

    Raises
    ------
    OptionError
        ``n`` below 2.
    tolerance_file.ToleranceFileError
        The file does not fit the model's space (``check_against_space``).
    """
    if n < 2:
        raise OptionError(f"{{n}} = {n} is out of range: at least 2 units", "n")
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

def samples_frame(a) -> pd.DataFrame:
    """Every sampled unit: its design parameters under their Params names, the model's
    mean CTQs and their ``<ctq>_std``."""
    return pd.concat([a.X.reset_index(drop=True), a.P.reset_index(drop=True)], axis=1)
