"""The answer a report reader came for, on its first screen: per CTQ the model to trust,
how close it is to its target and to the repeatability limit of the labels, what the
spot check and the paper's test data say, and a one-line verdict.

Computed from an ``Evaluation`` (``pipelines.jobs.evaluation``); nothing here scores a model, it
only picks and compares the numbers the evaluation holds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from highfid.ctq import CTQ_UNITS, NEUTRAL_CTQS
from pipelines.reports.tables import fmt
from surrogate.share import Share, band_verdict

TARGET_R2 = 0.995
"""The accuracy target of the recommended model on the held-out designs, every CTQ
(issue 11: "best model R^2 >= 0.995 for every CTQ")."""

NEAR_CEILING = 0.5
"""A model is "at the repeatability limit" when its shortfall from R^2 = 1 is within this
fraction above the label noise's own (1 - R^2 <= (1 + NEAR_CEILING) (1 - ceiling))."""

SPOT_AGREES = 2.0
"""The spot check agrees when its max |error| is at most this many times the held-out max
|error| (K fresh designs: a handful, so only a gross miss is a finding)."""

TABLE4_CTQ = dict(zip(NEUTRAL_CTQS, ("fn", "rn")))
"""The CTQs the paper's table 4 measures, and the prefix of their table-4 columns."""


@dataclass
class CtqSummary:
    """One CTQ's line of the summary."""

    ctq: str
    model: str
    r2: float
    max_error: float
    spot_r2: float
    spot_max_error: float
    ceiling: float
    table4_model_pct: float      # max |error| [%] of the model on table 4 (neutral CTQs)
    table4_full_pct: float       # the same of the full model
    verdict: str
    boundary_r2: float = math.nan          # on the boundary test set (faces and corners)
    boundary_max_error: float = math.nan
    coverage: float = math.nan             # 95 % band coverage, interior test designs
    boundary_coverage: float = math.nan
    band_test: Share | None = None         # inside the 95 % band: interior test designs
    band_boundary: Share | None = None     # ... boundary test designs
    band_pool: Share | None = None         # ... the designs that calibrated the band
    pool_unbounded: str = ""               # classes of design whose band is unbounded

    @property
    def meets_target(self) -> bool:
        return self.r2 >= TARGET_R2


def _value(frame: pd.DataFrame | None, model: str, ctq: str, col: str) -> float:
    if frame is None or not len(frame) or col not in frame:
        return math.nan
    v = frame[(frame.model == model) & (frame.ctq == ctq)][col]
    return float(v.iloc[0]) if len(v) else math.nan


def recommended(metrics: pd.DataFrame, ctq: str, choice: pd.DataFrame | None = None) -> str:
    """The model the per-CTQ champion answers ``ctq`` with (``choice``: its choice table,
    ``pipelines.jobs.training.compose_champion``), else the one with the highest held-out R^2
    (the first listed on a tie)."""
    if choice is not None and len(choice):
        c = choice[(choice.ctq == ctq) & choice.chosen.astype(bool)]
        if len(c):
            return str(c.model.iloc[0])
    t = metrics[(metrics.ctq == ctq) & (metrics.model != "champion")]
    return str(t.loc[t["r2"].astype(float).idxmax(), "model"])


def table4_max_error_pct(table4: pd.DataFrame | None, model: str, prefix: str) -> float:
    """The largest |error| [%] of ``model`` over the cases of table 4 for one direction."""
    if table4 is None or not len(table4):
        return math.nan
    v = table4[table4.model == model][f"{prefix}_error_pct"].astype(float).abs()
    return float(v.max()) if len(v) and v.notna().any() else math.nan


def band_share(coverage: float, n) -> Share | None:
    """The designs inside a 95 % band as ``Share``, from a coverage fraction on ``n``
    designs (None where there is no band)."""
    if not np.isfinite(coverage) or not np.isfinite(n) or int(n) == 0:
        return None
    return Share(int(round(float(coverage) * int(n))), int(n))


def pool_share(pool: pd.DataFrame | None, model: str, ctq: str) -> tuple[Share | None, str]:
    """(inside the band of ``model`` for ``ctq`` on the designs that calibrated it, summed
    over the classes of design whose band is bounded; the classes whose band is not)."""
    if pool is None or not len(pool):
        return None, ""
    t = pool[(pool.model == model) & (pool.ctq == ctq)]
    ok = t[t.finite.astype(bool)]
    unbounded = ", ".join(f"{r['class']} ({r.n} designs)" for _, r in t[~t.finite.astype(bool)]
                          .iterrows())
    if not len(ok):
        return None, unbounded
    return Share(int(ok.inside.sum()), int(ok.n.sum())), unbounded


def pool_band_text(s: CtqSummary) -> str:
    """The 95 % band on the designs that calibrated it, "k of n (interval): verdict"
    (``surrogate.share``), and the classes of design where it is unbounded."""
    bits = [f"{s.band_pool.text}: {band_verdict(s.band_pool)}"] if s.band_pool else []
    if s.pool_unbounded:
        bits.append(f"unbounded on the {s.pool_unbounded}: too few to calibrate")
    return "; ".join(bits) or "-"


def test_band_text(s: CtqSummary) -> str:
    """The 95 % band on the interior and boundary test designs, each "k of n (interval):
    verdict"."""
    bits = [f"{what} {sh.text}: {band_verdict(sh)}" for what, sh in
            (("interior", s.band_test), ("boundary", s.band_boundary)) if sh is not None]
    return "; ".join(bits) or "-"


def verdict(s: CtqSummary) -> str:
    """One line: trust it or not, and why."""
    bits = [f"{'meets' if s.meets_target else 'BELOW'} the R^2 >= {TARGET_R2} target"]
    if math.isfinite(s.boundary_r2):
        bits.append(f"{'meets' if s.boundary_r2 >= TARGET_R2 else 'BELOW'} it on the "
                    f"faces and corners (R^2 {s.boundary_r2:.4f})")
    if math.isfinite(s.ceiling):
        if (1.0 - s.r2) <= (1.0 + NEAR_CEILING) * (1.0 - s.ceiling):
            bits.append("at the repeatability limit of the labels")
        else:
            ratio = (1.0 - s.r2) / max(1.0 - s.ceiling, 1e-300)
            bits.append(f"its unexplained variance is {ratio:.3g} x the label noise's "
                        "(more designs or a better model can still help)")
    if math.isfinite(s.spot_max_error) and math.isfinite(s.max_error):
        bits.append("spot check agrees" if s.spot_max_error <= SPOT_AGREES * s.max_error
                    else f"SPOT CHECK MISSES ({s.spot_max_error:.3g} against "
                         f"{s.max_error:.3g} held out)")
    narrow = [f"{what} {sh.text}" for what, sh in (("calibration designs", s.band_pool),
                                                   ("interior test designs", s.band_test),
                                                   ("boundary test designs", s.band_boundary))
              if sh is not None and band_verdict(sh) == "too narrow"]
    if narrow:
        bits.append("its 95 % band is TOO NARROW on the " + " and the ".join(narrow))
    head = f"use {s.model}" if s.meets_target else f"{s.model} is the best, but check it"
    return f"{head}: " + "; ".join(bits)


def summarise_ctqs(ev) -> list[CtqSummary]:
    """One ``CtqSummary`` per CTQ of the evaluation's held-out metrics."""
    out = []
    spot = ev.spot.metrics if ev.spot is not None else None
    t4 = ev.all_table4()
    bm = getattr(ev, "boundary_metrics", None)
    for ctq in dict.fromkeys(ev.metrics.ctq):
        name = recommended(ev.metrics, ctq, getattr(ev, "choice", None))
        prefix = TABLE4_CTQ.get(ctq)
        s = CtqSummary(
            ctq=ctq, model=name, r2=_value(ev.metrics, name, ctq, "r2"),
            max_error=_value(ev.metrics, name, ctq, "max_error"),
            spot_r2=_value(spot, name, ctq, "r2"),
            spot_max_error=_value(spot, name, ctq, "max_error"),
            ceiling=_value(ev.metrics, name, ctq, "r2_ceiling"),
            table4_model_pct=table4_max_error_pct(t4, name, prefix) if prefix else math.nan,
            table4_full_pct=table4_max_error_pct(t4, "full model", prefix) if prefix
            else math.nan, verdict="",
            boundary_r2=_value(bm, name, ctq, "r2"),
            boundary_max_error=_value(bm, name, ctq, "max_error"),
            coverage=_value(ev.metrics, name, ctq, "coverage95"),
            boundary_coverage=_value(bm, name, ctq, "coverage95"))
        s.band_test = band_share(s.coverage, _value(ev.metrics, name, ctq, "n"))
        s.band_boundary = band_share(s.boundary_coverage, _value(bm, name, ctq, "n"))
        s.band_pool, s.pool_unbounded = pool_share(getattr(ev, "pool", None), name, ctq)
        s.verdict = verdict(s)
        out.append(s)
    return out


def headline(rows: list[CtqSummary]) -> str:
    """The report's first sentence."""
    met = [r for r in rows if r.meets_target]
    models = ", ".join(dict.fromkeys(f"{r.model} for {r.ctq}" for r in rows))
    if len(met) == len(rows):
        return (f"All {len(rows)} CTQs meet the held-out target R^2 >= {TARGET_R2}: "
                f"{models}.")
    missed = ", ".join(r.ctq for r in rows if not r.meets_target)
    return (f"{len(met)} of {len(rows)} CTQs meet the held-out target R^2 >= {TARGET_R2}; "
            f"below it: {missed}. Recommended: {models}.")


SUMMARY_TITLE = "Summary: which model to trust for which CTQ"
SUMMARY_TEXT = ("The recommended model of each CTQ is the one the champion answers it with: "
                "the lowest worse-of-interior-and-boundary error on the calibration designs "
                "(without a boundary test set: the highest held-out R^2). Interior: held-out "
                "designs inside the space; boundary: the boundary test set, designs on the "
                "faces, edges and corners where optimisers end, never trained on. 95 % band: "
                "the designs whose error lies inside the model's calibrated interval, as k "
                "of n with the 95 % Clopper-Pearson interval of the share, on the designs "
                "that calibrated it (the training designs out of fold and the calibration "
                "halves) and on the test designs; judged by that interval: 'holds' when it "
                "contains 95 % and is at most 5 points wide on either side, 'too few "
                "designs to judge' when it contains 95 % but is wider, 'too narrow' when it "
                "lies below. "
                "R^2 ceiling: the R^2 the labels' own noise allows (`hst dataset repeat`, "
                "`hst report --repeat`); a model at it cannot be improved by more data. "
                "Table 4: the largest error over the paper's test cases, the model beside "
                "the full model it learnt from.")


def summary_rows(rows) -> tuple[list[str], list[list[str]]]:
    """The summary table (``pipelines.reports.summary``): one row per CTQ."""
    headers = ["CTQ", "recommended", "interior R^2", "max abs err", "boundary R^2",
               "boundary max abs err", "95% band on its calibration designs (k of n inside, "
               "95% CP interval)", "95% band on the test designs",
               "spot-check R^2", "spot max abs err", "target R^2", "R^2 ceiling (repeat)",
               "table 4 max err model / full [%]", "verdict"]
    out = []
    for r in rows:
        unit = f" {CTQ_UNITS.get(r.ctq, '')}"
        t4 = (f"{fmt(r.table4_model_pct)} / {fmt(r.table4_full_pct)}"
              if np.isfinite(r.table4_full_pct) else "-")
        cov = [pool_band_text(r), test_band_text(r)]
        out.append([r.ctq, r.model, fmt(r.r2, "r2fine"), fmt(r.max_error) + unit,
                    fmt(r.boundary_r2, "r2fine") if np.isfinite(r.boundary_r2) else "-",
                    (fmt(r.boundary_max_error) + unit) if np.isfinite(r.boundary_max_error)
                    else "-", *cov, fmt(r.spot_r2, "r2fine"), fmt(r.spot_max_error) + unit, f"{TARGET_R2}",
                    fmt(r.ceiling, "r2fine") if np.isfinite(r.ceiling) else "not measured",
                    t4, r.verdict])
    return headers, out
