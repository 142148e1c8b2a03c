"""Tolerance allocation: the widest tolerance of one field that keeps the share at a target.
"""
from __future__ import annotations

import math

from pipelines.jobs.options import OptionError
from pipelines.design.tolerance.analysis import N_DEFAULT
from pipelines.design.tolerance_file import check_against_space
from pipelines.design.tolerance.sampling import unit_cube_sample, units_from_cube
from pipelines.design.tolerance.share import share_outside
from pipelines.design.tolerance.surface import SURFACE_FIT, ResponseSurface, predict

def allocate(lm, tf, center: dict, fieldname: str, ctqs, target: float,
             n: int = N_DEFAULT, seed: int = 0, conservative: bool = True,
             iterations: int = 40) -> dict:
    """The widest tolerance of ``fieldname`` (its spread times a factor found by
    bisection on a log scale) that keeps the share of units outside spec at or below
    ``target`` for each of ``ctqs``: on the upper end of the share's interval
    (``conservative``: the model's error included) or on the share of the means. The
    same units (seed) at every width, so the share is monotone in it. Returns
    {"feasible", "factor", "tolerance", "share", "share_lo", "share_hi", "tf", ...} with
    the shares of the worst of ``ctqs``.

    Parameters
    ----------
    lm : queries.Loaded
    tf : tolerance_file.ToleranceFile
    center : dict
        The design.
    fieldname : str
        The toleranced field whose tolerance is widened or narrowed.
    ctqs : list of str
        The CTQs ``target`` limits; each needs a spec in ``tf``.
    target : float
        The largest share outside spec, in (0, 1).
    n, seed : int
        The units and their seed.
    conservative : bool
        Hold the interval's upper end (True) or the share of the means to ``target``.
    iterations : int
        Bisection steps at most.

    Returns
    -------
    dict

    Raises
    ------
    OptionError
        ``target`` outside (0, 1), a CTQ of ``ctqs`` without a spec.
    """
    if not 0.0 < target < 1.0:
        raise OptionError(f"{{target}} = {target!r} is out of range: a share in (0, 1)",
                          "target")
    for c in ctqs:
        if not tf.specs.get(c):
            raise OptionError(f"{{allocate}} needs a spec on {c} in {tf.path}'s [spec] (it "
                              f"has {', '.join(tf.specs) or 'none'})", "allocate")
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

